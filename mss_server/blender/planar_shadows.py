"""Workbench's shadows at the price of a matrix: each caster drawn a second time, squashed
onto its ground plane along the light, in translucent black (Blinn's planar projected shadows).

Workbench's own shadows (stencil volumes) cost 6–7× a plain frame on the CPU
(``benchmarks/workbench_look.py``), so the fast preset had none and the world floated. The
projection onto the plane z = g along a light direction d is affine, so a shadow is an object
whose parent inverse matrix holds ``ground_from_world(d, g)`` and whose own matrix is its
caster's: moving it is one matrix per tick. Its mesh is a coarse stand-in for the caster's
(a person's skinned 96-triangle proxy, posed with the person, or under overhead lamps a
soft pool at the feet, :func:`contact_blob`; a vehicle's convex hull; a decimated static
mesh): Workbench's translucent pass pays per triangle, and full meshes cost 2× a hall frame. Where shadows overlap, Workbench mostly draws only the nearest translucent
surface (its depth pre-pass), so overlaps seldom darken twice, as one sun's shadows do not.

Only the Workbench RGB pass shows them: Cycles and EEVEE cast real shadows, and labels and
depth describe the objects, not their shadows. The ground is a plane per caster (its own
feet for a walker, the street for a car, the scene's ground for an aircraft and static
casters), so a shadow does not bend over a kerb or climb a wall; docs/scenes.md says so.
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix

from scenes.spec import Lighting

COLLECTION = "mss_planar_shadows"
LIFT_M = 0.015  # above the ground plane, clear of its depth at 100 m (24-bit depth, 0.1 m near clip)
SQUASH = 1e-3  # the shadow's height per metre of its caster: a non-singular matrix keeps Blender's normals finite
AIRBORNE = frozenset({"aircraft"})  # their shadow falls on the ground far below, not at their own height


# Under a hall's many ceiling lamps a person casts no sharp silhouette but a soft dark pool
# at the feet. The body projected straight down read as a dirty patch between the feet, so
# there each person's shadow is three nested ellipses instead, darkest inside (Workbench
# blends a material's alpha but not a texture's, hence rings): semi-axes along and across
# the heading (m), and each ring's share of the scene's shadow opacity.
CONTACT_RINGS = ((0.17, 0.12, 1.0), (0.28, 0.20, 0.55), (0.40, 0.29, 0.22))
CONTACT_SEGMENTS = 24


def contact_blob() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices in the person's frame at z = 0, triangles, ring index per triangle): a disc
    and two annuli (:data:`CONTACT_RINGS`) around the origin, between the feet."""
    angle = np.linspace(0.0, 2 * np.pi, CONTACT_SEGMENTS, endpoint=False)
    rings = [np.stack([a * np.cos(angle), b * np.sin(angle), np.zeros_like(angle)], axis=1) for a, b, _ in CONTACT_RINGS]
    vertices = np.concatenate([np.zeros((1, 3))] + rings)
    k = np.arange(CONTACT_SEGMENTS)
    nxt = (k + 1) % CONTACT_SEGMENTS
    faces = [np.stack([np.zeros_like(k), 1 + k, 1 + nxt], axis=1)]  # the inner disc, a fan
    slots = [np.zeros(CONTACT_SEGMENTS, np.int32)]
    for r in range(1, len(CONTACT_RINGS)):
        inner, outer = 1 + (r - 1) * CONTACT_SEGMENTS, 1 + r * CONTACT_SEGMENTS
        faces += [np.stack([inner + k, outer + k, outer + nxt], axis=1), np.stack([inner + k, outer + nxt, inner + nxt], axis=1)]
        slots += [np.full(2 * CONTACT_SEGMENTS, r, np.int32)]
    return vertices, np.concatenate(faces).astype(np.int32), np.concatenate(slots)


def ground_from_world(direction_to_light: np.ndarray, ground_z_m: float) -> np.ndarray:
    """4×4: a point p goes to p − d (p_z − g) / d_z, lifted to g + LIFT_M and squashed."""
    d = np.asarray(direction_to_light, float)
    if d[2] <= 1e-3:
        raise ValueError(f"a light at or below the horizon casts no ground shadow: {d}")
    g = ground_z_m + LIFT_M
    A = np.eye(4)
    A[0, 2], A[1, 2] = -d[0] / d[2], -d[1] / d[2]
    A[2, 2] = SQUASH
    A[:3, 3] = (d[0] / d[2] * g, d[1] / d[2] * g, g * (1 - SQUASH))
    return A


def caster_plane_z(ground_z_m: float | None, origin_z_m: float) -> float:
    """The plane a caster's shadow falls on: ``ground_z_m``, or (None) its own origin's height
    in centimetre steps, so a few matrices serve every walker."""
    return round(float(origin_z_m), 2) if ground_z_m is None else ground_z_m


def light_direction(lighting: Lighting) -> np.ndarray | None:
    """Towards the light that casts the shadows; None for a scene without planar shadows."""
    if lighting.planar_shadows == "off":
        return None
    if lighting.planar_shadows == "overhead":
        return np.array([0.0, 0.0, 1.0])
    d = lighting.sun_direction()
    return d if d[2] > 0.05 else None  # a sun below 3° casts no useful ground shadow


class PlanarShadows:
    def __init__(self, scene: bpy.types.Scene, lighting: Lighting) -> None:
        self.direction = light_direction(lighting)
        self.lighting = lighting
        # caster name → [caster, shadow, ground z or None (its own), moves]
        self._casters: dict[str, list] = {}
        self._ground: dict[float, Matrix] = {}
        self.contact_materials: list[bpy.types.Material] = []  # people's pools under overhead lamps, one per ring
        if not self.enabled:  # leave out what the scene does not need
            return
        self.collection = bpy.data.collections.new(COLLECTION)
        scene.collection.children.link(self.collection)
        self.collection.hide_render = True  # until an RGB pass asks for it (show)
        # An object's own matrix is stored as location, rotation and scale, which cannot hold
        # a projection's shear; a parent's inverse matrix is kept as it is. So each shadow is
        # the child of this empty at the origin: world = I @ projection @ caster's matrix.
        self.ground = bpy.data.objects.new("planar_shadow_ground", None)
        self.collection.objects.link(self.ground)
        self.material = bpy.data.materials.new("planar_shadow")
        self.material.diffuse_color = (0.0, 0.0, 0.0, lighting.planar_shadow_opacity)
        self.material.surface_render_method = "BLENDED"  # Workbench blends it over what lies below
        self.material.roughness, self.material.metallic, self.material.specular_intensity = 1.0, 0.0, 0.0
        if lighting.planar_shadows == "overhead":
            for k, (_, _, share) in enumerate(CONTACT_RINGS):
                m = self.material.copy()
                m.name = f"planar_shadow_contact_{k}"
                m.diffuse_color = (0.0, 0.0, 0.0, lighting.planar_shadow_opacity * share)
                self.contact_materials.append(m)

    @property
    def enabled(self) -> bool:
        return self.direction is not None

    def _matrix(self, ground_z_m: float) -> Matrix:
        m = self._ground.get(ground_z_m)
        if m is None:
            m = self._ground[ground_z_m] = Matrix(ground_from_world(self.direction, ground_z_m).tolist())
        return m

    def cast(self, caster: bpy.types.Object, ground_z_m: float | None = None, moves: bool = True,
             mesh: bpy.types.Mesh | None = None) -> None:
        """``caster`` gets a shadow on the plane z = ``ground_z_m``; None: on the plane of its
        own origin (a walker on stairs). One that ``moves`` is followed by :meth:`follow`.
        ``mesh``: a coarser stand-in for the caster's own mesh, in the caster's frame (a
        person's; the caller keeps it posed). Casting again changes the plane (an instance
        handed to an aircraft)."""
        if not self.enabled:
            return
        entry = self._casters.get(caster.name)
        if entry is None:
            shadow = bpy.data.objects.new(f"shadow:{caster.name}", mesh or caster.data)
            self.collection.objects.link(shadow)
            shadow.parent = self.ground
            for slot in shadow.material_slots:
                slot.link = "OBJECT"
                slot.material = self.material
            entry = self._casters[caster.name] = [caster, shadow, ground_z_m, moves]
        entry[2] = ground_z_m
        self._place(*entry)

    def ground_for(self, class_name: str) -> float | None:
        """The shadow plane of an entity of ``class_name``: its own, or the scene's for aircraft."""
        return self.lighting.planar_shadow_ground_z_m if class_name in AIRBORNE else None

    def _place(self, caster, shadow, ground_z_m: float | None, moves: bool = True) -> None:
        basis = caster.matrix_basis  # from its location, rotation, scale: current before Blender re-evaluates
        shadow.matrix_parent_inverse = self._matrix(caster_plane_z(ground_z_m, basis.translation.z))
        shadow.matrix_basis = basis
        if shadow.hide_render != caster.hide_render:
            shadow.hide_render = caster.hide_render

    def follow(self) -> None:
        """After the world moved: each moving caster's shadow moves and hides with it."""
        for entry in self._casters.values():
            if entry[3]:
                if entry[0].hide_render:  # a spare: only its visibility
                    if not entry[1].hide_render:
                        entry[1].hide_render = True
                else:
                    self._place(*entry)

    def forget(self, caster: bpy.types.Object) -> None:
        """Before ``caster`` is removed from Blender."""
        entry = self._casters.pop(caster.name, None)
        if entry is not None:
            bpy.data.objects.remove(entry[1])


def show(scene: bpy.types.Scene, on: bool, collection_name: str = COLLECTION) -> None:
    """On for the Workbench RGB pass, off for labels, depth, Cycles and EEVEE: the scene's
    Workbench stand-ins in ``collection_name`` (planar shadows, light_pools' pools of lamp
    light); a no-op in a scene without that collection."""
    collection = scene.collection.children.get(collection_name)
    if collection is not None and collection.hide_render == on:
        collection.hide_render = not on
