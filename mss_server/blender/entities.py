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

from mss_server.blender import scene_build, vehicle_look
from mss_server.blender.people import PeoplePool, box_corners, in_any_view, shadow_corners
from mss_server.blender.planar_shadows import PlanarShadows
from mss_server.renderer import CameraView
from mss_server.world import EntityState
from scenes import people, vehicles
from scenes.meshes import EntityModel
from scenes.spec import EntityPart, Joint


@dataclass
class _Model:
    name: str
    geometry: EntityModel  # the mesh at rest and how its joints move it (shared with ground truth)
    mesh: bpy.types.Mesh  # shared by every instance when the model has no joints
    shadow_mesh: bpy.types.Mesh | None = None  # its convex hull: what casts Workbench's planar shadow
    free: list["_Instance"] = field(default_factory=list)
    count: int = 0


@dataclass(eq=False)
class _Instance:
    obj: bpy.types.Object
    model: _Model
    entity: str | None = None
    instance_id: int = 0
    pose: dict[str, float] = field(default_factory=dict)
    world_from_entity: np.ndarray = field(default_factory=lambda: np.eye(4))
    bounds: np.ndarray | None = None  # 2×3: the posed mesh's lowest and highest corner (entity frame)
    ground_z_m: float | None = None  # its shadow's plane (None: its own origin's)
    lamps: frozenset[str] = frozenset()  # the vehicle lamps lit now
    plate: "vehicle_look.Plate | None" = None  # its licence plates' material, when the model has plates


class EntityPool:
    def __init__(self, scene: bpy.types.Scene, library: "scene_build.Library", night: bool, shadows: PlanarShadows) -> None:
        self.scene = scene
        self.library = library
        self.night = night
        self.shadows = shadows  # Workbench's ground shadow of each instance
        self.models: dict[str, _Model] = {}
        self.active: dict[str, _Instance] = {}
        self.look = vehicle_look.VehicleLook(library, night)
        self.people = PeoplePool(scene, shadows)  # people: one skinned, textured identity each
        self.culled: list[_Instance] = []  # hidden for the render call under way: outside all its views
        self.culling = True  # False: every entity drawn, at full detail (for measuring what culling saves)

    def add_model(self, name: str, parts: list[EntityPart], joints: list[Joint]) -> None:
        geometry = EntityModel.build(parts, joints)
        mesh = scene_build.mesh_from_arrays(f"model_{name}", geometry.vertices, geometry.faces, geometry.face_part, len(parts))
        vehicle_look.prepare_mesh(mesh, geometry)
        shadow_mesh = None
        if self.shadows.enabled:  # a hull has a tenth of a car's triangles and nearly its shadow
            import trimesh

            hull = trimesh.Trimesh(geometry.vertices, geometry.faces, process=False).convex_hull
            shadow_mesh = scene_build.mesh_from_arrays(f"model_{name}_shadow", np.asarray(hull.vertices, np.float32),
                                                       np.asarray(hull.faces, np.int32), np.zeros(len(hull.faces), np.int32), 1)
        self.models[name] = _Model(name, geometry, mesh, shadow_mesh)

    def _new_instance(self, model: _Model) -> _Instance:
        mesh = model.mesh.copy() if model.geometry.joints else model.mesh
        obj = bpy.data.objects.new(f"{model.name}#{model.count}", mesh)
        model.count += 1
        self.scene.collection.objects.link(obj)
        inst = _Instance(obj, model)
        if any(p.plate for p in model.geometry.parts):
            inst.plate = self.look.new_plate()
        for slot, part in zip(obj.material_slots, model.geometry.parts):
            slot.link = "OBJECT"
            slot.material = inst.plate.material if part.plate else self.look.material(part, part.color_rgb)
        return inst

    def _acquire(self, state: EntityState) -> _Instance:
        model = self.models[state.template]
        inst = model.free.pop() if model.free else self._new_instance(model)
        inst.entity, inst.instance_id = state.name, state.instance_id
        obj = inst.obj
        obj.color = scene_build.label_color(state.instance_id)
        obj.pass_index = state.instance_id
        key = vehicles.appearance_key(state.name)  # the name's, not the instance id's: ids shift with the scene
        for slot, part in zip(obj.material_slots, model.geometry.parts):
            if part.color_choices:  # variety: paint and clothes chosen by the name
                rgb = part.color_choices[key % len(part.color_choices)]
                slot.material = self.look.material(part, rgb)
        if inst.plate is not None:
            self.look.show_plate(inst.plate, key)
        obj.hide_render = False
        inst.ground_z_m = self.shadows.ground_for(state.class_name)
        self.shadows.cast(obj, inst.ground_z_m, mesh=model.shadow_mesh)
        inst.bounds = np.stack([model.geometry.vertices.min(axis=0), model.geometry.vertices.max(axis=0)])
        return inst

    def _release(self, name: str) -> None:
        inst = self.active.pop(name)
        inst.obj.hide_render = True
        inst.entity = None
        if inst.pose:  # back to the rest pose, so the next entity starts from it
            scene_build.set_positions(inst.obj.data, inst.model.geometry.vertices)
            inst.obj.data.update()
            inst.pose = {}
        inst.model.free.append(inst)

    def _pose(self, inst: _Instance, joints: dict[str, float]) -> None:
        if not joints or joints == inst.pose:
            return
        vertices = inst.model.geometry.posed(joints)
        mesh = inst.obj.data
        scene_build.set_positions(mesh, vertices)
        mesh.update()
        inst.pose = dict(joints)
        inst.bounds = np.stack([vertices.min(axis=0), vertices.max(axis=0)])

    def _light(self, inst: _Instance, lamps: frozenset[str]) -> None:
        if lamps == inst.lamps:
            return
        for slot, part in zip(inst.obj.material_slots, inst.model.geometry.parts):
            if part.lamp is not None and ((part.lamp in lamps) != (part.lamp in inst.lamps)):
                slot.material = self.look.material(part, part.color_rgb, lit=part.lamp in lamps)
        inst.lamps = lamps

    def apply(self, entities: dict[str, EntityState]) -> None:
        self.uncull()
        humans = {n: e for n, e in entities.items() if people.identity_from_template(e.template) is not None}
        self.people.apply(humans)
        entities = {n: e for n, e in entities.items() if n not in humans}
        for name in [n for n in self.active if n not in entities]:
            self._release(name)
        for name, state in entities.items():
            inst = self.active.get(name)
            if inst is None or inst.instance_id != state.instance_id:
                if inst is not None:
                    self._release(name)
                inst = self.active[name] = self._acquire(state)
            inst.obj.matrix_world = Matrix(state.world_from_entity.tolist())
            inst.world_from_entity = state.world_from_entity
            self._pose(inst, state.joints)
            self._light(inst, state.lamps)

    # -- what a render call draws ------------------------------------------------------------
    def cull(self, views: list[CameraView], size_views: list[CameraView] | None = None) -> None:
        """Hide every person and vehicle that ``views`` cannot see, nor its ground shadow,
        until :meth:`uncull`: Workbench on the CPU pays for each object it is given, in view or
        not (its depsgraph copy and GPU batches), and a hidden one is neither drawn nor labelled,
        so the images and labels are the same. The test is each posed mesh's bounding box (and
        its shadow's) against each view's frustum: conservative, never hides a visible pixel."""
        self.uncull()
        if not self.culling:
            return
        self.people.cull(views, size_views)  # far people by their stand-in (PeoplePool.cull)
        insts = [i for i in self.active.values() if i.bounds is not None]
        if not insts:
            return
        corners = box_corners(np.stack([i.bounds for i in insts]), np.stack([i.world_from_entity for i in insts]))
        seen = in_any_view(corners, views)
        if self.shadows.enabled:
            seen |= in_any_view(shadow_corners(self.shadows, corners, [i.ground_z_m for i in insts], [i.world_from_entity for i in insts]), views)
        for inst, visible in zip(insts, seen):
            if not visible:
                inst.obj.hide_render = True
                self.shadows.cast(inst.obj, inst.ground_z_m, mesh=inst.model.shadow_mesh)  # hides its shadow
                self.culled.append(inst)

    def uncull(self) -> None:
        """Show again what :meth:`cull` hid (with its shadow, placed where it is now)."""
        self.people.uncull()
        for inst in self.culled:
            inst.obj.hide_render = False
            self.shadows.cast(inst.obj, inst.ground_z_m, mesh=inst.model.shadow_mesh)
        self.culled = []
