"""People in Blender: one object per person on screen, its mesh, UVs and texture atlas
those of the person's identity (:mod:`scenes.people`), posed by rewriting its vertices.

An object is ONE mesh with ONE material (what a CPU render pays for is objects, not
triangles): the Principled BSDF reads the identity's atlas, and Workbench's texture colour
mode shows the same image. A person who leaves keeps their object hidden, so coming back
costs nothing; beyond :data:`SPARE_OBJECTS` hidden ones the longest unused are deleted with
their mesh, material and image, which bounds the memory of a city whose walkers never return.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import bpy
import numpy as np
from mathutils import Matrix

from mss_server.blender import scene_build
from mss_server.blender.planar_shadows import PlanarShadows, ground_from_world
from mss_server.renderer import CameraView
from mss_server.world import EntityState
from scenes import people
from scenes.people.model import ATLAS_PX, PersonModel
from scenes.people.texture import atlas

SPARE_OBJECTS = 256
FABRIC_ROUGHNESS = 0.75
_CORNER = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)])  # which of lo/hi per axis, for a box's 8 corners


def box_corners(bounds: np.ndarray, world_from_local: np.ndarray) -> np.ndarray:
    """N×8×3: the corners of N local boxes (N×2×3: lowest, highest corner) in the world."""
    local = bounds[:, _CORNER, np.arange(3)]  # N×8×3
    return np.einsum("nij,nkj->nki", world_from_local[:, :3, :3], local) + world_from_local[:, None, :3, 3]


def shadow_corners(shadows: PlanarShadows, corners: np.ndarray, ground_z_m: list, world_from_local: list) -> np.ndarray:
    """The corners of N boxes squashed onto their planar shadows' planes (planar_shadows.py:
    the plane of the object's own origin where ``ground_z_m`` is None, in cm steps as there)."""
    out = np.empty_like(corners)
    for k, (g, M) in enumerate(zip(ground_z_m, world_from_local)):
        A = ground_from_world(shadows.direction, round(float(M[2, 3]), 2) if g is None else g)
        out[k] = corners[k] @ A[:3, :3].T + A[:3, 3]
    return out


def frustum_planes(view: CameraView) -> np.ndarray:
    """6×4 world planes (n, d) of the volume ``view`` draws: a point x is inside where
    n·x + d ≥ 0 for all six (the image's four edges, the near and far clip)."""
    aspect = view.height_px / view.width_px
    if view.ortho_width_m is None:
        tx = float(np.tan(np.radians(view.fov_deg) / 2))
        ty = tx * aspect
        sides = [(-1, 0, tx, 0), (1, 0, tx, 0), (0, -1, ty, 0), (0, 1, ty, 0)]
    else:
        hx = view.ortho_width_m / 2
        sides = [(-1, 0, 0, hx), (1, 0, 0, hx), (0, -1, 0, hx * aspect), (0, 1, 0, hx * aspect)]
    camera = np.array([*sides, (0, 0, 1, -view.near_m), (0, 0, -1, view.far_m)], float)  # OpenCV camera axes
    R, t = view.world_from_camera[:3, :3], view.world_from_camera[:3, 3]
    n = camera[:, :3] @ R.T
    return np.column_stack([n, camera[:, 3] - n @ t])


def in_any_view(corners: np.ndarray, views: list[CameraView]) -> np.ndarray:
    """N booleans: may box k (its 8 world corners, N×8×3) show in one of ``views``? False
    only where all its corners lie outside one plane of every view's frustum."""
    seen = np.zeros(len(corners), bool)
    for view in views:
        planes = frustum_planes(view)
        side = corners @ planes[:, :3].T + planes[:, 3]  # N×8×6
        seen |= ~(side < 0).all(axis=1).any(axis=1)
    return seen


@dataclass(eq=False)
class _Person:
    identity: int
    obj: bpy.types.Object
    model: PersonModel
    shadow_mesh: bpy.types.Mesh | None = None  # the coarse copy that casts Workbench's planar shadow
    pose_key: tuple | None = None
    bounds: np.ndarray | None = None  # 2×3: the posed mesh's lowest and highest corner (person frame)
    world_from_entity: np.ndarray | None = None


class PeoplePool:
    def __init__(self, scene: bpy.types.Scene, shadows: PlanarShadows) -> None:
        self.scene = scene
        self.shadows = shadows
        self.active: dict[str, _Person] = {}  # entity name → its object
        self.spare: OrderedDict[int, list[_Person]] = OrderedDict()  # identity → hidden objects, least recently used first
        self._spare_count = 0
        self._materials: dict[int, bpy.types.Material] = {}
        self.created = 0
        self.culled: list[_Person] = []  # hidden for the render call under way (cull)

    # -- the look of an identity ---------------------------------------------------------------
    def _material(self, identity: int) -> bpy.types.Material:
        mat = self._materials.get(identity)
        if mat is not None:
            return mat
        pixels = np.ones((ATLAS_PX, ATLAS_PX, 4), np.float32)
        pixels[..., :3] = atlas(identity)[::-1] / 255.0  # Blender's rows start at the bottom
        image = bpy.data.images.new(f"person_{identity}", ATLAS_PX, ATLAS_PX, alpha=False)
        image.pixels.foreach_set(pixels.ravel())
        image.pack()  # keeps the pixels with the file data: they survive any reload of the image
        mat = bpy.data.materials.new(f"person_{identity}")
        tree = mat.node_tree
        bsdf = tree.nodes.get("Principled BSDF")
        tex = tree.nodes.new("ShaderNodeTexImage")
        tex.image = image
        tex.interpolation = "Linear"
        tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
        tree.nodes.active = tex  # what Workbench's texture mode shows
        bsdf.inputs["Roughness"].default_value = FABRIC_ROUGHNESS
        mat.roughness = FABRIC_ROUGHNESS
        mat.diffuse_color = (*[float(c) / 255.0 for c in np.median(atlas(identity).reshape(-1, 3), axis=0)], 1.0)
        self._materials[identity] = mat
        return mat

    def _new_person(self, identity: int) -> _Person:
        model = people.person_model(identity)
        mesh = scene_build.mesh_from_arrays(f"person_{identity}", model.vertices.astype(np.float32), model.faces,
                                            np.zeros(len(model.faces), np.int32), 1)
        uv = mesh.uv_layers.new(name="UVMap")
        uv.data.foreach_set("uv", model.corner_uv.ravel())
        mesh.shade_smooth()
        obj = bpy.data.objects.new(f"person_{identity}#{self.created}", mesh)
        self.created += 1
        self.scene.collection.objects.link(obj)
        obj.material_slots[0].link = "OBJECT"
        obj.material_slots[0].material = self._material(identity)
        shadow_mesh = None
        if self.shadows.enabled:
            v, f, _ = model.shadow_proxy
            shadow_mesh = scene_build.mesh_from_arrays(f"person_{identity}_shadow", v.astype(np.float32), f, np.zeros(len(f), np.int32), 1)
            self.shadows.cast(obj, mesh=shadow_mesh)  # on the plane of the person's feet
        return _Person(identity, obj, model, shadow_mesh)

    # -- coming and going ----------------------------------------------------------------------
    def _acquire(self, state: EntityState, identity: int) -> _Person:
        spares = self.spare.get(identity)
        if spares:
            person = spares.pop()
            self._spare_count -= 1
            if not spares:
                del self.spare[identity]
        else:
            person = self._new_person(identity)
        person.obj.color = scene_build.label_color(state.instance_id)
        person.obj.pass_index = state.instance_id
        person.obj.hide_render = False
        return person

    def _release(self, name: str) -> None:
        person = self.active.pop(name)
        person.obj.hide_render = True
        self.spare.setdefault(person.identity, []).append(person)
        self.spare.move_to_end(person.identity)
        self._spare_count += 1
        while self._spare_count > SPARE_OBJECTS:
            identity, spares = next(iter(self.spare.items()))
            old = spares.pop(0)
            self._spare_count -= 1
            if not spares:
                del self.spare[identity]
            mesh = old.obj.data
            self.shadows.forget(old.obj)
            bpy.data.objects.remove(old.obj)
            bpy.data.meshes.remove(mesh)
            if old.shadow_mesh is not None:
                bpy.data.meshes.remove(old.shadow_mesh)
            if not any(p.identity == identity for p in self.active.values()) and identity not in self.spare:
                mat = self._materials.pop(identity)
                image = mat.node_tree.nodes["Image Texture"].image
                bpy.data.materials.remove(mat)
                bpy.data.images.remove(image)

    def apply(self, humans: dict[str, EntityState]) -> None:
        self.uncull()
        for name in [n for n in self.active if n not in humans]:
            self._release(name)
        for name, state in humans.items():
            identity = people.identity_from_template(state.template)
            person = self.active.get(name)
            if person is None or person.identity != identity or person.obj.pass_index != state.instance_id:
                if person is not None:
                    self._release(name)
                person = self.active[name] = self._acquire(state, identity)
            person.obj.matrix_world = Matrix(state.world_from_entity.tolist())
            person.world_from_entity = state.world_from_entity
            key = tuple(sorted(state.joints.items()))
            if key != person.pose_key:
                mesh = person.obj.data
                vertices = person.model.posed(state.joints)
                scene_build.set_positions(mesh, vertices)
                mesh.update()
                person.bounds = np.stack([vertices.min(axis=0), vertices.max(axis=0)])
                if person.shadow_mesh is not None:
                    scene_build.set_positions(person.shadow_mesh, person.model.shadow_posed(state.joints))
                    person.shadow_mesh.update()
                person.pose_key = key

    # -- what a render call draws ------------------------------------------------------------
    def cull(self, views: list[CameraView]) -> None:
        """Hide the people whom none of ``views`` can see, nor their shadows (EntityPool.cull)."""
        self.uncull()
        persons = [p for p in self.active.values() if p.bounds is not None]
        if not persons:
            return
        worlds = np.stack([p.world_from_entity for p in persons])
        corners = box_corners(np.stack([p.bounds for p in persons]), worlds)
        seen = in_any_view(corners, views)
        if self.shadows.enabled:
            seen |= in_any_view(shadow_corners(self.shadows, corners, [None] * len(persons), worlds), views)
        for person, visible in zip(persons, seen):
            if not visible:
                person.obj.hide_render = True
                self.shadows.cast(person.obj, mesh=person.shadow_mesh)  # hides its shadow
                self.culled.append(person)

    def uncull(self) -> None:
        for person in self.culled:
            person.obj.hide_render = False
            self.shadows.cast(person.obj, mesh=person.shadow_mesh)
        self.culled = []
