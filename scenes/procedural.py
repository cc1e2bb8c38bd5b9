"""Procedural geometry helpers: trimesh meshes in, declarative MeshShapes out.

Static geometry is merged into a few large meshes per class and material before it goes to
the renderer: object count, not triangle count, is what costs on the CPU (design notes:
10,000 separate meshes 19.6 s a frame, 1 M triangles in 9 objects 0.18 s).
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import trimesh
from shapely.geometry import LineString, Polygon

from scenes.spec import MeshShape, SceneObject


def shape_of(name: str, mesh: trimesh.Trimesh, uv: np.ndarray | None = None) -> MeshShape:
    v = np.round(np.asarray(mesh.vertices, dtype=float), 4)
    return MeshShape(name=name, vertices_m=tuple(map(tuple, v.tolist())), faces=tuple(map(tuple, np.asarray(mesh.faces).tolist())),
                     uv=None if uv is None else tuple(map(tuple, np.round(np.asarray(uv, dtype=float), 5).tolist())))


def merged_object(name: str, meshes: list[trimesh.Trimesh], class_name: str, uv: list[np.ndarray] | None = None,
                  **material) -> SceneObject | None:
    """One scene object from many meshes (None when there are none); ``uv``: each mesh's
    texture coordinates per vertex, in the same order (see MeshShape.uv)."""
    keep = [k for k, m in enumerate(meshes) if len(m.faces)]
    if not keep:
        return None
    merged = trimesh.util.concatenate([meshes[k] for k in keep])  # keeps each mesh's vertices, in order
    uv_all = None if uv is None else np.concatenate([np.asarray(uv[k], dtype=float) for k in keep])
    return SceneObject(name=name, shape=shape_of(name, merged, uv_all), class_name=class_name, **material)


def flat(polygon: Polygon, z: float) -> trimesh.Trimesh:
    """A horizontal polygon (with holes) at height z, facing up."""
    v2, faces = trimesh.creation.triangulate_polygon(polygon)
    vertices = np.column_stack([v2, np.full(len(v2), z)])
    return trimesh.Trimesh(vertices, faces, process=False)


def prism(polygon: Polygon, z0: float, z1: float) -> trimesh.Trimesh:
    mesh = trimesh.creation.extrude_polygon(polygon, z1 - z0)
    mesh.apply_translation([0.0, 0.0, z0])
    return mesh


def box(size, center, yaw_rad: float = 0.0) -> trimesh.Trimesh:
    T = trimesh.transformations.rotation_matrix(yaw_rad, [0, 0, 1])
    T[:3, 3] = center
    return trimesh.creation.box(extents=size, transform=T)


def facade_quad(width: float, height: float, center, yaw_rad: float) -> trimesh.Trimesh:
    """A vertical rectangle (a window) in the plane of a facade running along ``yaw_rad``,
    two triangles instead of a box's twelve: the city has ~25,000 windows."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    hw, hh = width / 2, height / 2
    x, y, z = center
    vertices = [[x - c * hw, y - s * hw, z - hh], [x + c * hw, y + s * hw, z - hh], [x + c * hw, y + s * hw, z + hh], [x - c * hw, y - s * hw, z + hh]]
    return trimesh.Trimesh(vertices, [[0, 1, 2], [0, 2, 3]], process=False)


def quad_uv(u0: float, v0: float, u1: float, v1: float) -> np.ndarray:
    """Texture coordinates of a :func:`facade_quad` (its corner order: bottom-left,
    bottom-right, top-right, top-left along its yaw) spanning (u0, v0) … (u1, v1)."""
    return np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]])


def cylinder(radius: float, height: float, base_center, sections: int = 12) -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    m.apply_translation([base_center[0], base_center[1], base_center[2] + height / 2])
    return m


def sphere(radius: float, center, subdivisions: int = 1) -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    m.apply_translation(center)
    return m


def crown(radius: float, center, subdivisions: int = 1) -> trimesh.Trimesh:
    """A tree's crown: an icosphere made lumpy by a few random lobes (seeded by where it
    stands, so the same tree looks the same in every build) and flattened below, as foliage
    hangs — instead of a ball."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    u = np.asarray(m.vertices)
    rng = np.random.default_rng(zlib.crc32(repr([round(float(c), 2) for c in center]).encode()))
    lobes = rng.normal(size=(7, 3))
    lobes /= np.linalg.norm(lobes, axis=1, keepdims=True)
    bumps = np.cos(rng.uniform(2.0, 4.5, 7)[None, :] * (u @ lobes.T) + rng.uniform(0, 2 * np.pi, 7)[None, :]).mean(axis=1)
    r = 1.0 + 0.35 * bumps
    v = u * r[:, None]
    v[:, 2] = np.where(v[:, 2] < -0.55, -0.55 + 0.5 * (v[:, 2] + 0.55), v[:, 2]) * 0.92  # a flatter underside
    return trimesh.Trimesh(v * radius + np.asarray(center, float), m.faces, process=False)


def strip(line: np.ndarray, width: float, z: float) -> trimesh.Trimesh | None:
    """A flat band of ``width`` along a polyline (lane markings)."""
    band = LineString(line).buffer(width / 2, cap_style="flat", join_style="mitre")
    if band.is_empty or band.area <= 0:
        return None
    return flat(band, z)


def dashes(line: np.ndarray, on_m: float, off_m: float) -> list[np.ndarray]:
    """Pieces of a polyline: ``on_m`` drawn, ``off_m`` skipped, repeating."""
    ls = LineString(line)
    pieces, s = [], off_m / 2
    while s < ls.length:
        e = min(s + on_m, ls.length)
        seg = [ls.interpolate(t) for t in np.linspace(s, e, 2)]
        pieces.append(np.array([[p.x, p.y] for p in seg]))
        s = e + off_m
    return pieces


def along(line: np.ndarray, spacing_m: float, offset_m: float = 0.0):
    """Points every ``spacing_m`` along a polyline, with the local heading (radians)."""
    ls = LineString(line)
    for s in np.arange(offset_m, ls.length, spacing_m):
        p, q = ls.interpolate(s), ls.interpolate(min(s + 0.5, ls.length))
        heading = math.atan2(q.y - p.y, q.x - p.x) if (q.x, q.y) != (p.x, p.y) else 0.0
        yield np.array([p.x, p.y]), heading


def prism_top_and_sides(polygon: Polygon, z0: float, z1: float) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """A prism split into its top face and its sides (the bottom is never seen), so the two
    can take different materials (a sidewalk's paving and its kerb)."""
    return split_top(prism(polygon, z0, z1))


def boxes_top_and_sides(rects: np.ndarray, heights_m: np.ndarray, bases_m=0.0) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """Axis-aligned boxes — footprints (x0, y0, x1, y1) per row, tops at ``heights_m``, bottoms
    at ``bases_m`` — as one mesh of their tops and one of their sides (outward, each face its
    own vertices; no bottoms), in a few array operations: prism + split_top cost 4 ms a
    building, a trimesh box 0.5 ms."""
    r, h = np.asarray(rects, float).reshape(-1, 4), np.asarray(heights_m, float).reshape(-1)
    x0, y0, x1, y1 = r.T
    corners = np.stack([np.column_stack([x0, y0]), np.column_stack([x1, y0]), np.column_stack([x1, y1]), np.column_stack([x0, y1])], axis=1)  # N×4×2, counter-clockwise
    n = len(r)
    top_v = np.concatenate([corners, np.repeat(h[:, None, None], 4, axis=1)], axis=2).reshape(-1, 3)
    base = 4 * np.arange(n)[:, None, None]
    top_f = (base + np.array([[0, 1, 2], [0, 2, 3]])).reshape(-1, 3)
    a, b = corners, np.roll(corners, -1, axis=1)  # each wall from corner a to b, outside on its right
    z0 = np.repeat(np.broadcast_to(np.asarray(bases_m, float), (n,))[:, None, None], 4, axis=1)
    z1 = np.repeat(h[:, None, None], 4, axis=1)
    quad = np.stack([np.concatenate([a, z0], 2), np.concatenate([b, z0], 2), np.concatenate([b, z1], 2), np.concatenate([a, z1], 2)], axis=2)  # N×4×4×3
    side_v = quad.reshape(-1, 3)
    base = 4 * np.arange(4 * n)[:, None, None]
    side_f = (base + np.array([[0, 1, 2], [0, 2, 3]])).reshape(-1, 3)
    return trimesh.Trimesh(top_v, top_f, process=False), trimesh.Trimesh(side_v, side_f, process=False)


def boxes(rects: np.ndarray, heights_m: np.ndarray, bases_m=0.0) -> trimesh.Trimesh:
    """:func:`boxes_top_and_sides` as one mesh."""
    top, sides = boxes_top_and_sides(rects, heights_m, bases_m)
    return trimesh.util.concatenate([top, sides])


def split_top(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """(faces looking up, vertical faces) of a mesh; faces looking down are dropped."""
    up = mesh.face_normals[:, 2]
    top = mesh.submesh([np.nonzero(up > 0.5)[0]], append=True)
    sides = mesh.submesh([np.nonzero(np.abs(up) <= 0.5)[0]], append=True)
    return top, sides


def city_blocks(rng, cells: list[tuple[float, float, float, float]], heights_m: list[float], margin_m: float = 1.0,
                split: bool = True) -> list[tuple[Polygon, float]]:
    """Cheap static buildings for the surroundings: in each cell (x0, y0, x1, y1) one or four
    box footprints with a random height from ``heights_m``."""
    from shapely.geometry import box as rect

    out = []
    for x0, y0, x1, y1 in cells:
        if split:
            mx, my = (x0 + x1) / 2, (y0 + y1) / 2
            parts = [(x0, y0, mx - 1, my - 1), (mx + 1, y0, x1, my - 1), (x0, my + 1, mx - 1, y1), (mx + 1, my + 1, x1, y1)]
        else:
            parts = [(x0, y0, x1, y1)]
        for a0, b0, a1, b1 in parts:
            if a1 - a0 < 2 * margin_m + 2 or b1 - b0 < 2 * margin_m + 2:
                continue
            out.append((rect(a0 + margin_m, b0 + margin_m, a1 - margin_m, b1 - margin_m), rng.choice(heights_m)))
    return out
