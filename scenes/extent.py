"""How far a scene reaches: the axis-aligned box around its static objects.

Computed from the spec alone (each shape's own box, turned and placed like the renderer
places it), so the map the server renders and the mapping it reports agree without asking
Blender. A scene from a .blend file carries the box Blender measured (``BlendSource.bounds_m``).
"""

from __future__ import annotations

import math

import numpy as np

from scenes.spec import Box, Cylinder, MeshShape, Plane, SceneObject, SceneSpec, Sphere


def _rotation(rotation_deg) -> np.ndarray:
    """Euler XYZ (X first, then Y, then Z), as Blender and the scene builder apply it."""
    ax, ay, az = (math.radians(a) for a in rotation_deg)
    cx, sx, cy, sy, cz, sz = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay), math.cos(az), math.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _local_points(shape) -> np.ndarray:
    """Points whose hull contains the shape, in its own frame."""
    if isinstance(shape, MeshShape):
        return np.asarray(shape.vertices_m, dtype=float).reshape(-1, 3)
    if isinstance(shape, Box):
        half = np.asarray(shape.size_m) / 2.0
    elif isinstance(shape, Plane):
        half = np.array([shape.size_m[0] / 2.0, shape.size_m[1] / 2.0, 0.0])
    elif isinstance(shape, Sphere):
        half = np.full(3, shape.radius_m)
    elif isinstance(shape, Cylinder):
        half = np.array([shape.radius_m, shape.radius_m, shape.height_m / 2.0])
    else:  # pragma: no cover - a new shape type must be added here
        raise TypeError(f"no extent for shape {type(shape).__name__}")
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    return signs * half


def object_bounds_m(obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    """(min xyz, max xyz) of one object in the world."""
    points = _local_points(obj.shape) @ _rotation(obj.rotation_deg).T + np.asarray(obj.position_m)
    return points.min(axis=0), points.max(axis=0)


def scene_bounds_m(spec: SceneSpec) -> tuple[np.ndarray, np.ndarray]:
    """(min xyz, max xyz) of the scene's static objects. Raises ValueError for a scene with
    none (and no measured box)."""
    if spec.blend is not None and spec.blend.bounds_m is not None:
        lo, hi = spec.blend.bounds_m
        return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if not spec.objects:
        raise ValueError(f"scene {spec.name!r} has no static objects: its extent is unknown")
    boxes = [object_bounds_m(o) for o in spec.objects]
    return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)


DEFAULT_NEAR_M = 0.05
_FAR_CACHE: dict[int, tuple[object, float]] = {}  # id(spec) → (spec, far plane): a scene is built once, asked per camera


def default_far_m(spec: SceneSpec) -> float:
    """A camera's far plane when it names none: anything in the scene can be seen from
    anywhere in it — the diagonal of its box, rounded up to 100 m, at least 100 m."""
    hit = _FAR_CACHE.get(id(spec))
    if hit is not None and hit[0] is spec:
        return hit[1]
    try:
        lo, hi = scene_bounds_m(spec)
        far = max(100.0, math.ceil(float(np.linalg.norm(hi - lo)) / 100.0) * 100.0)
    except ValueError:  # no static objects: the old fixed plane
        far = 2000.0
    if len(_FAR_CACHE) > 16:
        _FAR_CACHE.clear()
    _FAR_CACHE[id(spec)] = (spec, far)
    return far
