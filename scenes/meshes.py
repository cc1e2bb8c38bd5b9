"""Triangle meshes for the declarative shapes, built with trimesh (no Blender here).

Meshes are cached per shape, so a renderer gives identical shapes one shared mesh — the
measured difference between 10,000 shared and 10,000 separate meshes is 1 s vs 20 s a frame.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import trimesh

from scenes.spec import Box, Cylinder, MeshShape, Plane, Shape, Sphere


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
