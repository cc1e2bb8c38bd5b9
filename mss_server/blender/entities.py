"""Entities in Blender: a pool of instances per 3-D model, posed from the world state.

Each instance is ONE object (object count is what a CPU render pays for): all the model's
parts in one mesh, one material slot per part. A model without joints shares its mesh
among its instances; a jointed one (a walking person) gets its own mesh per instance, whose
limbs are posed by rewriting its vertices when the joint angles change. Instances are
handed to entities as they appear and hidden when they leave, so traffic that comes and
goes creates no Blender data per frame. An instance takes its entity's instance id as its
label colour.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Matrix

from mss_server.blender import scene_build
from mss_server.world import EntityState
from scenes.spec import EntityPart, Joint


def _axis_rotation(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float32)
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float32)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float32)


@dataclass
class _Model:
    name: str
    parts: list[EntityPart]
    joints: dict[str, Joint]
    vertices: np.ndarray  # rest pose, N×3 float32
    vertex_joint: list[tuple[str, np.ndarray]]  # joint → indices of the vertices it moves
    mesh: bpy.types.Mesh  # shared by every instance when the model has no joints
    free: list["_Instance"] = field(default_factory=list)
    count: int = 0


@dataclass
class _Instance:
    obj: bpy.types.Object
    model: _Model
    entity: str | None = None
    instance_id: int = 0
    pose: dict[str, float] = field(default_factory=dict)


class EntityPool:
    def __init__(self, scene: bpy.types.Scene, library: "scene_build.Library", night: bool) -> None:
        self.scene = scene
        self.library = library
        self.night = night
        self.models: dict[str, _Model] = {}
        self.active: dict[str, _Instance] = {}

    def add_model(self, name: str, parts: list[EntityPart], joints: list[Joint]) -> None:
        vertices, faces, face_part, vertex_part = scene_build.parts_geometry(parts)
        vertex_joint = []
        for j in joints:
            moved = [k for k, p in enumerate(parts) if p.joint == j.name]
            # A part on a joint is placed relative to the joint's pivot: move it there at rest.
            idx = np.nonzero(np.isin(vertex_part, moved))[0]
            vertices[idx] += np.asarray(j.pivot_m, dtype=np.float32)
            vertex_joint.append((j.name, idx))
        mesh = scene_build.mesh_from_arrays(f"model_{name}", vertices, faces, face_part, len(parts))
        self.models[name] = _Model(name, parts, {j.name: j for j in joints}, vertices, vertex_joint, mesh)

    def _new_instance(self, model: _Model) -> _Instance:
        mesh = model.mesh.copy() if model.joints else model.mesh
        obj = bpy.data.objects.new(f"{model.name}#{model.count}", mesh)
        model.count += 1
        self.scene.collection.objects.link(obj)
        for slot, part in zip(obj.material_slots, model.parts):
            slot.link = "OBJECT"
            slot.material = self.library.material(part.color_rgb, part.roughness, part.emissive and self.night)
        return _Instance(obj, model)

    def _acquire(self, state: EntityState) -> _Instance:
        model = self.models[state.template]
        inst = model.free.pop() if model.free else self._new_instance(model)
        inst.entity, inst.instance_id = state.name, state.instance_id
        obj = inst.obj
        obj.color = scene_build.label_color(state.instance_id)
        obj.pass_index = state.instance_id
        for slot, part in zip(obj.material_slots, model.parts):
            if part.color_choices:  # variety: paint and clothes chosen by the instance id
                rgb = part.color_choices[state.instance_id % len(part.color_choices)]
                slot.material = self.library.material(rgb, part.roughness, part.emissive and self.night)
        obj.hide_render = False
        return inst

    def _release(self, name: str) -> None:
        inst = self.active.pop(name)
        inst.obj.hide_render = True
        inst.entity = None
        if inst.pose:  # back to the rest pose, so the next entity starts from it
            inst.obj.data.vertices.foreach_set("co", inst.model.vertices.ravel())
            inst.obj.data.update()
            inst.pose = {}
        inst.model.free.append(inst)

    def _pose(self, inst: _Instance, joints: dict[str, float]) -> None:
        if not joints or joints == inst.pose:
            return
        model = inst.model
        vertices = model.vertices.copy()
        for name, idx in model.vertex_joint:
            angle = joints.get(name, 0.0)
            if angle:
                pivot = np.asarray(model.joints[name].pivot_m, dtype=np.float32)
                R = _axis_rotation(model.joints[name].axis, angle)
                vertices[idx] = (vertices[idx] - pivot) @ R.T + pivot
        mesh = inst.obj.data
        mesh.vertices.foreach_set("co", vertices.ravel())
        mesh.update()
        inst.pose = dict(joints)

    def apply(self, entities: dict[str, EntityState]) -> None:
        for name in [n for n in self.active if n not in entities]:
            self._release(name)
        for name, state in entities.items():
            inst = self.active.get(name)
            if inst is None or inst.instance_id != state.instance_id:
                if inst is not None:
                    self._release(name)
                inst = self.active[name] = self._acquire(state)
            inst.obj.matrix_world = Matrix(state.world_from_entity.tolist())
            self._pose(inst, state.joints)
