"""People in Blender: one object per person on screen, its mesh, UVs and texture atlas
those of the person's identity (:mod:`scenes.people`), posed by rewriting its vertices.

An object is ONE mesh with ONE material (a CPU render pays per object and per triangle):
the Principled BSDF reads the identity's atlas, and Workbench's texture colour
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
from mss_server.blender.planar_shadows import LIFT_M, PlanarShadows, caster_plane_z, contact_blob, ground_from_world
from mss_server.renderer import CameraView
from mss_server.world import EntityState
from scenes import people
from scenes.people.model import ATLAS_PX, PersonModel
from scenes.people.texture import atlas

SPARE_OBJECTS = 256
FABRIC_ROUGHNESS = 0.75
# Level of detail (PeoplePool.level_of_detail): a person whose bounding box spans fewer than
# FAR_BELOW_PX on screen in every view of an instant is drawn by their far stand-in
# (scenes.people PersonModel.far, ~30 % of the triangles, same texture). Workbench on the CPU
# pays per triangle; at that size the coarse outline is within a pixel of the full one
# (tests/blender/test_render_people_lod.py), and ground truth measures the stand-in for exactly
# the people a render call drew so (RenderOutput.coarse_ids).
FAR_BELOW_PX = 120.0
# How far the stand-in's surface may stand outside the full mesh's box (5 mm measured over 60
# identities walking): culling pads the full mesh's box by this, so it never hides a stand-in
# that would show.
FAR_MARGIN_M = 0.02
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
        A = ground_from_world(shadows.direction, caster_plane_z(g, M[2, 3]))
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


def screen_size_px(corners: np.ndarray, views: list[CameraView]) -> np.ndarray:
    """N: the largest on-screen size (pixels) of each box's diagonal over ``views``, from its
    centre's depth (infinite for a box reaching behind a camera's near plane)."""
    centre = corners.mean(axis=1)
    diagonal = np.linalg.norm(corners.max(axis=1) - corners.min(axis=1), axis=1)
    size = np.zeros(len(corners))
    for view in views:
        if view.ortho_width_m is not None:
            size = np.maximum(size, diagonal * view.width_px / view.ortho_width_m)
            continue
        camera_from_world = np.linalg.inv(view.world_from_camera)
        depth = centre @ camera_from_world[2, :3] + camera_from_world[2, 3]
        focal_px = view.width_px / 2 / np.tan(np.radians(view.fov_deg) / 2)
        near = depth - diagonal / 2 <= view.near_m
        size = np.maximum(size, np.where(near, np.inf, focal_px * diagonal / np.maximum(depth, 1e-9)))
    return size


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
    shadow_local: np.ndarray | None = None  # the shadow proxy posed as the person is (person frame)
    pose_key: tuple | None = None
    bounds: np.ndarray | None = None  # 2×3: the posed mesh's lowest and highest corner (person frame)
    world_from_entity: np.ndarray | None = None
    mesh: bpy.types.Mesh | None = None  # the full mesh (obj.data unless the far one is drawn)
    pose: dict | None = None
    far_mesh: bpy.types.Mesh | None = None  # the far stand-in (PersonModel.far), made when first needed
    far_pose_key: tuple | None = None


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
        self.far: list[_Person] = []  # drawn by their far stand-in in the render call under way
        self._shadow_object: bpy.types.Object | None = None  # every person's planar shadow (_cast_shadows)
        self._shadow_layout: tuple = ()
        self._contact_blob = contact_blob()  # under overhead lamps (planar_shadows.CONTACT_RINGS)
        # On: far people drawn by their stand-in (FAR_BELOW_PX); ground truth measures the same
        # (coarse_ids). Off draws everyone at full detail (benchmarks compare the two).
        self.level_of_detail = True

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

    @staticmethod
    def _mesh_of(name: str, model: PersonModel) -> bpy.types.Mesh:
        """A Blender mesh of ``model`` at rest, with its texture coordinates (one material slot,
        linked to the object, so the far stand-in swapped in wears the same material)."""
        mesh = scene_build.mesh_from_arrays(name, model.vertices.astype(np.float32), model.faces,
                                            np.zeros(len(model.faces), np.int32), 1)
        uv = mesh.uv_layers.new(name="UVMap")
        uv.data.foreach_set("uv", model.corner_uv.ravel())
        mesh.shade_smooth()
        return mesh

    def _new_person(self, identity: int) -> _Person:
        model = people.person_model(identity)
        mesh = self._mesh_of(f"person_{identity}", model)
        obj = bpy.data.objects.new(f"person_{identity}#{self.created}", mesh)
        self.created += 1
        self.scene.collection.objects.link(obj)
        obj.material_slots[0].link = "OBJECT"
        obj.material_slots[0].material = self._material(identity)
        return _Person(identity, obj, model, mesh=mesh)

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
            mesh = old.mesh
            bpy.data.objects.remove(old.obj)
            bpy.data.meshes.remove(mesh)
            if old.far_mesh is not None:
                bpy.data.meshes.remove(old.far_mesh)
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
                person.pose = dict(state.joints)
                if self.shadows.enabled and not self.shadows.contact_materials:
                    person.shadow_local = person.model.shadow_posed(state.joints)
                person.pose_key = key
        self._cast_shadows()

    def _cast_shadows(self) -> None:
        """Every person's Workbench planar shadow (planar_shadows.py: a coarse copy squashed
        onto the plane of the feet along the light; for a person the 96-triangle proxy, posed
        as they are) in ONE object, rebuilt when people come or go: Workbench on the CPU pays
        for each object it draws, and a shadow needs no label of its own."""
        if not self.shadows.enabled:
            return
        persons = list(self.active.values())
        obj = self._shadow_object
        if not persons:
            if obj is not None:
                obj.hide_render = True
            return
        contact = self.shadows.contact_materials  # overhead lamps: soft pools, not silhouettes
        verts = []
        for p in persons:
            M = p.world_from_entity
            if contact:  # the blob turns with the heading and lies on the feet's plane
                blob = self._contact_blob[0] @ M[:3, :3].T + M[:3, 3]
                blob[:, 2] = caster_plane_z(None, M[2, 3]) + LIFT_M
                verts.append(blob)
                continue
            A = ground_from_world(self.shadows.direction, caster_plane_z(None, M[2, 3])) @ M  # the feet's plane
            verts.append(p.shadow_local @ A[:3, :3].T + A[:3, 3])
        verts = np.concatenate(verts).astype(np.float32)
        layout = tuple(id(p) for p in persons)
        if obj is None or layout != self._shadow_layout:
            faces, slots, offset = [], [], 0
            for p in persons:
                v, f, slot = self._contact_blob if contact else (p.model.shadow_proxy[0], p.model.shadow_proxy[1], None)
                faces.append(f + offset)
                slots.append(np.zeros(len(f), np.int32) if slot is None else slot)
                offset += len(v)
            faces = np.concatenate(faces)
            materials = contact or [self.shadows.material]
            mesh = scene_build.mesh_from_arrays("people_shadows", verts, faces, np.concatenate(slots), len(materials))
            if obj is None:
                obj = self._shadow_object = bpy.data.objects.new("shadow:people", mesh)
                self.shadows.collection.objects.link(obj)
            else:
                old, obj.data = obj.data, mesh
                bpy.data.meshes.remove(old)
            for slot, material in zip(obj.material_slots, materials):
                slot.link = "OBJECT"
                slot.material = material
            self._shadow_layout = layout
        else:
            scene_build.set_positions(obj.data, verts)
            obj.data.update()
        obj.hide_render = False

    # -- what a render call draws ------------------------------------------------------------
    def cull(self, views: list[CameraView], size_views: list[CameraView] | None = None) -> None:
        """Hide the people whom none of ``views`` can see (EntityPool.cull); their shadows stay
        (one object for all, _cast_shadows). Draw by their stand-in those small in every one
        of ``size_views`` (default ``views``): all the views of an instant, so a camera's RGB
        and label calls draw the same mesh whatever else shares each call."""
        self.uncull()
        persons = [p for p in self.active.values() if p.bounds is not None]
        if not persons:
            return
        worlds = np.stack([p.world_from_entity for p in persons])
        pad = FAR_MARGIN_M if self.level_of_detail else 0.0
        corners = box_corners(np.stack([p.bounds for p in persons]) + [[-pad], [pad]], worlds)
        seen = in_any_view(corners, views)
        small = (screen_size_px(corners, size_views or views) < FAR_BELOW_PX if self.level_of_detail
                 else np.zeros(len(persons), bool))
        for person, visible, far in zip(persons, seen, small):
            if not visible:
                person.obj.hide_render = True
                self.culled.append(person)
            elif far:
                person.obj.data = self._posed_far_mesh(person)
                self.far.append(person)

    def coarse_ids(self) -> frozenset[int]:
        """The instance ids of the people drawn by their far stand-in in the call under way."""
        return frozenset(p.obj.pass_index for p in self.far)

    def uncull(self) -> None:
        for person in self.culled:
            person.obj.hide_render = False
        self.culled = []
        for person in self.far:
            person.obj.data = person.mesh
        self.far = []

    # -- level of detail -----------------------------------------------------------------------
    def _posed_far_mesh(self, person: _Person) -> bpy.types.Mesh:
        """The person's far stand-in (PersonModel.far) in their current pose."""
        far = person.model.far
        if person.far_mesh is None:
            person.far_mesh = self._mesh_of(f"person_{person.identity}_far", far)
        if person.far_pose_key != person.pose_key:
            scene_build.set_positions(person.far_mesh, far.posed(person.pose))
            person.far_mesh.update()
            person.far_pose_key = person.pose_key
        return person.far_mesh
