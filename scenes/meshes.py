"""Triangle meshes for the declarative shapes, built with trimesh (no Blender here).

Meshes are cached per shape, so a renderer gives identical shapes one shared mesh — the
measured difference between 10,000 shared and 10,000 separate meshes is 1 s vs 20 s a frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import trimesh

from scenes.spec import Box, Cylinder, EntityPart, Joint, MeshShape, Plane, Shape, Sphere


@lru_cache(maxsize=None)
def mesh_for(shape: Shape) -> trimesh.Trimesh:
    """A watertight (planes: single-sided) mesh centred on the origin, in metres."""
    if isinstance(shape, Box):
        mesh = trimesh.creation.box(extents=shape.size_m)
    elif isinstance(shape, Sphere):
        mesh = trimesh.creation.icosphere(subdivisions=shape.subdivisions, radius=shape.radius_m)
    elif isinstance(shape, Cylinder):
        mesh = trimesh.creation.cylinder(radius=shape.radius_m, height=shape.height_m, sections=shape.sections)
    elif isinstance(shape, MeshShape):
        mesh = trimesh.Trimesh(vertices=np.asarray(shape.vertices_m, dtype=float), faces=np.asarray(shape.faces, dtype=np.int64), process=False)
    elif isinstance(shape, Plane):
        sx, sy = shape.size_m[0] / 2, shape.size_m[1] / 2
        vertices = np.array([[-sx, -sy, 0], [sx, -sy, 0], [sx, sy, 0], [-sx, sy, 0]], dtype=float)
        mesh = trimesh.Trimesh(vertices=vertices, faces=[[0, 1, 2], [0, 2, 3]], process=False)
    else:  # pragma: no cover - the discriminated union admits nothing else
        raise TypeError(f"no mesh builder for {type(shape).__name__}")
    return mesh


def parts_geometry(parts) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Several rigid parts (each placed by its offset and rotation) as one mesh: vertices
    (N×3), triangles (M×3), the part of each triangle (its material slot) and of each vertex."""
    pieces, face_part, vertex_part = [], [], []
    for k, part in enumerate(parts):
        tri = mesh_for(part.shape).copy()
        T = trimesh.transformations.euler_matrix(*[math.radians(a) for a in part.rotation_deg], axes="sxyz")
        T[:3, 3] = part.offset_m
        tri.apply_transform(T)
        pieces.append(tri)
        face_part.append(np.full(len(tri.faces), k, dtype=np.int32))
        vertex_part.append(np.full(len(tri.vertices), k, dtype=np.int32))
    merged = trimesh.util.concatenate(pieces)
    return (np.asarray(merged.vertices, dtype=np.float32), np.asarray(merged.faces, dtype=np.int32),
            np.concatenate(face_part), np.concatenate(vertex_part))


def axis_rotation(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float32)
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float32)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float32)


@dataclass(frozen=True)
class EntityModel:
    """An entity's parts merged into one mesh (its frame: x forward, y left, z up) and how
    its joints move the vertices. The renderer draws exactly these vertices, and ground
    truth measures them, so both see the same posed model."""

    parts: tuple[EntityPart, ...]
    joints: dict[str, Joint]
    vertices: np.ndarray  # rest pose, N×3 float32 (parts on a joint already at its pivot)
    faces: np.ndarray  # M×3 int32
    face_part: np.ndarray  # M, the part of each triangle
    vertex_part: np.ndarray  # N, the part of each vertex
    vertex_joint: tuple[tuple[str, np.ndarray | slice], ...]  # joint → the vertices it moves (indices or a slice), children first

    @classmethod
    def build(cls, parts, joints=()) -> "EntityModel":
        vertices, faces, face_part, vertex_part = parts_geometry(parts)
        vertex_joint = []
        parent = {j.name: j.parent for j in joints}

        def on(joint: str | None, ancestor: str) -> bool:  # the joint is the ancestor or hangs from it
            while joint is not None and joint != ancestor:
                joint = parent.get(joint)
            return joint == ancestor

        for j in joints:
            # A part on a joint is placed relative to the joint's pivot: move it there at rest.
            own = np.nonzero(np.isin(vertex_part, [k for k, p in enumerate(parts) if p.joint == j.name]))[0]
            vertices[own] += np.asarray(j.pivot_m, dtype=np.float32)
        # Children before their parents (joints list parents first): a wheel spins on its
        # axle, then the axle steers with the wheel on it.
        for j in reversed(list(joints)):
            moved = [k for k, p in enumerate(parts) if on(p.joint, j.name)]
            idx = np.nonzero(np.isin(vertex_part, moved))[0]
            if len(idx) and idx[-1] - idx[0] + 1 == len(idx):  # one run of vertices (a wheel): a slice is cheaper to index
                idx = slice(int(idx[0]), int(idx[-1]) + 1)
            vertex_joint.append((j.name, idx))
        return cls(tuple(parts), {j.name: j for j in joints}, vertices, faces, face_part, vertex_part, tuple(vertex_joint))

    def posed(self, joint_angles: dict[str, float]) -> np.ndarray:
        """The vertices (N×3 float32, entity frame) with each joint turned by its angle (radians)."""
        vertices = self.vertices.copy()
        for name, idx in self.vertex_joint:
            angle = joint_angles.get(name, 0.0)
            if angle:
                joint = self.joints[name]
                pivot = _pivot(joint)
                R = axis_rotation(joint.axis, angle)
                vertices[idx] = (vertices[idx] - pivot) @ R.T + pivot
        return vertices


@lru_cache(maxsize=4096)
def _pivot(joint: Joint) -> np.ndarray:  # a vehicle is posed every tick: its pivots made once
    pivot = np.asarray(joint.pivot_m, dtype=np.float32)
    pivot.setflags(write=False)
    return pivot


class _Models(dict):
    """Models by template name; a person's (``human.<identity>``) is built when first asked for."""

    def __missing__(self, template: str):
        from scenes import people

        identity = people.identity_from_template(template)
        if identity is None:
            raise KeyError(template)
        return people.person_model(identity)  # cached per process, shared with the renderer

    def get(self, template, default=None):
        try:
            return self[template]
        except KeyError:
            return default


def entity_models(spec) -> dict[str, EntityModel]:
    """Every model a scene's entities are drawn with, by the name an
    :class:`~mss_server.world.EntityState` gives as its ``template``: the scene's templates,
    each entity that has its own parts under the entity's name, and every person's identity."""
    models = _Models((t.name, EntityModel.build(t.parts, t.joints)) for t in spec.templates)
    for entity in spec.entities:
        if entity.template is None:
            models[entity.name] = EntityModel.build(entity.parts)
    return models
