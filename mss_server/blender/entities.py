"""Entities in Blender: a pool of instances per 3-D model, posed from the world state.

Each instance is an empty (the entity's frame) with its parts hanging from it, directly or
through a joint's pivot empty. Instances are handed to entities as they appear and hidden
when they leave, so traffic that comes and goes creates no Blender data per frame. An
instance takes its entity's instance id as its label colour.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import bpy
from mathutils import Euler, Matrix

from mss_server.blender import scene_build
from mss_server.world import EntityState
from scenes.spec import EntityPart, Joint

_AXIS = {"x": 0, "y": 1, "z": 2}


@dataclass
class _Instance:
    root: bpy.types.Object
    # One object per rigid group (the root's parts, each joint's parts) and its parts, in slot order.
    groups: list[tuple[bpy.types.Object, list[EntityPart]]]
    pivots: dict[str, tuple[bpy.types.Object, int]]
    entity: str | None = None
    instance_id: int = 0


@dataclass
class _Model:
    name: str
    parts: list[EntityPart]
    joints: list[Joint]
    free: list[_Instance] = field(default_factory=list)
    count: int = 0
    meshes: dict = field(default_factory=dict)  # joint (None: the root) → (shared mesh, its parts)


class EntityPool:
    def __init__(self, scene: bpy.types.Scene, library: "scene_build.Library", night: bool) -> None:
        self.scene = scene
        self.library = library
        self.night = night
        self.models: dict[str, _Model] = {}
        self.active: dict[str, _Instance] = {}

    def add_model(self, name: str, parts: list[EntityPart], joints: list[Joint]) -> None:
        model = _Model(name, parts, joints)
        for joint in [None, *(j.name for j in joints)]:
            group = [p for p in parts if p.joint == joint]
            if group:
                model.meshes[joint] = (scene_build.parts_mesh(f"{name}.{joint or 'body'}", group), group)
        self.models[name] = model

    def _new_instance(self, model: _Model) -> _Instance:
        tag = f"{model.name}#{model.count}"
        model.count += 1
        root = bpy.data.objects.new(tag, None)
        self.scene.collection.objects.link(root)
        pivots = {}
        for j in model.joints:
            pivot = bpy.data.objects.new(f"{tag}.{j.name}", None)
            self.scene.collection.objects.link(pivot)
            pivot.parent = root
            pivot.location = j.pivot_m
            pivots[j.name] = (pivot, _AXIS[j.axis])
        groups = []
        for joint, (bpy_mesh, parts) in model.meshes.items():
            obj = bpy.data.objects.new(f"{tag}.{joint or 'body'}", bpy_mesh)
            self.scene.collection.objects.link(obj)
            obj.parent = pivots[joint][0] if joint else root
            for slot, part in zip(obj.material_slots, parts):
                slot.link = "OBJECT"
                slot.material = self.library.material(part.color_rgb, part.roughness, part.emissive and self.night)
            groups.append((obj, parts))
        return _Instance(root, groups, pivots)

    def _acquire(self, state: EntityState) -> _Instance:
        model = self.models[state.template]
        inst = model.free.pop() if model.free else self._new_instance(model)
        inst.entity, inst.instance_id = state.name, state.instance_id
        for obj, parts in inst.groups:
            obj.color = scene_build.label_color(state.instance_id)
            obj.pass_index = state.instance_id
            for slot, part in zip(obj.material_slots, parts):
                if part.color_choices:  # variety: paint and clothes chosen by the instance id
                    rgb = part.color_choices[state.instance_id % len(part.color_choices)]
                    slot.material = self.library.material(rgb, part.roughness, part.emissive and self.night)
            obj.hide_render = False
        return inst

    def _release(self, name: str) -> None:
        inst = self.active.pop(name)
        for obj, _ in inst.groups:
            obj.hide_render = True
        inst.entity = None
        self.models[self._model_of(inst)].free.append(inst)

    @staticmethod
    def _model_of(inst: _Instance) -> str:
        return inst.root.name.rsplit("#", 1)[0]

    def apply(self, entities: dict[str, EntityState]) -> None:
        for name in [n for n in self.active if n not in entities]:
            self._release(name)
        for name, state in entities.items():
            inst = self.active.get(name)
            if inst is None or inst.instance_id != state.instance_id:
                if inst is not None:
                    self._release(name)
                inst = self.active[name] = self._acquire(state)
            inst.root.matrix_world = Matrix(state.world_from_entity.tolist())
            for joint, angle in state.joints.items():
                pivot, axis = inst.pivots[joint]
                rotation = [0.0, 0.0, 0.0]
                rotation[axis] = angle
                pivot.rotation_euler = Euler(rotation, "XYZ")
