"""Pools of lamp light on the ground at night, for Workbench, which has no lamps.

Workbench lights a night scene with the same studio light as by day, darkened by the
exposure (``Lighting.workbench_exposure_ev``), so the city read as dusk: street lamps shone
(emissive heads) but lit nothing. Under each night lamp this draws a few concentric rings of
warm, translucent colour on the ground, more opaque towards the middle — a stepped stand-in
for the light's fall-off (Workbench blends the nearest translucent surface over what lies
below, so rings must not overlap). Like the planar shadows it is shown in the Workbench RGB
pass only (``engines.configure_rgb``): labels and depth describe the objects, and Cycles and
EEVEE light the ground with the lamps themselves (point lights).
"""

from __future__ import annotations

import math

import bpy
import numpy as np

from mss_server.blender import planar_shadows
from scenes.spec import SceneSpec

COLLECTION = "mss_light_pools"
COLOUR_RGB = (1.0, 0.80, 0.52)  # a sodium-white lamp's light on grey ground
# (outer radius as a fraction of the lamp's height, opacity) from the middle out.
RINGS = ((0.20, 0.80), (0.40, 0.68), (0.60, 0.53), (0.80, 0.38), (1.00, 0.24), (1.25, 0.10))
SEGMENTS = 32
LIFT_M = 0.015  # above the ground, clear of its depth (as planar_shadows.LIFT_M)


def ring_mesh(centre_xy, z_m: float, r_in_m: float, r_out_m: float, segments: int = SEGMENTS) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles) of a flat annulus (a disc when r_in_m is 0), facing up."""
    a = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a)], axis=1)
    cx, cy = centre_xy
    outer = np.column_stack([cx + r_out_m * ring[:, 0], cy + r_out_m * ring[:, 1], np.full(segments, z_m)])
    k = np.arange(segments)
    if r_in_m <= 0.0:
        vertices = np.vstack([[cx, cy, z_m], outer])
        faces = np.column_stack([np.zeros(segments, int), 1 + k, 1 + (k + 1) % segments])
        return vertices, faces
    inner = np.column_stack([cx + r_in_m * ring[:, 0], cy + r_in_m * ring[:, 1], np.full(segments, z_m)])
    vertices = np.vstack([inner, outer])
    nxt = (k + 1) % segments
    faces = np.vstack([np.column_stack([k, segments + k, segments + nxt]), np.column_stack([k, segments + nxt, nxt])])
    return vertices, faces


def build(scene: bpy.types.Scene, spec: SceneSpec) -> bpy.types.Collection | None:
    """The pools of the scene's night lamps; None (nothing made) by day or without lamps."""
    lamps = [light for light in spec.lights if light.night_only] if spec.lighting.night else []
    if not lamps:
        return None
    collection = bpy.data.collections.new(COLLECTION)
    scene.collection.children.link(collection)
    collection.hide_render = True  # until a Workbench RGB pass asks for it (show)
    ground_z = spec.lighting.planar_shadow_ground_z_m + LIFT_M
    r_in = 0.0
    for k, (fraction, opacity) in enumerate(RINGS):
        parts = []
        for lamp in lamps:
            height = max(lamp.position_m[2] - ground_z, 1.0)
            parts.append(ring_mesh(lamp.position_m[:2], ground_z, r_in * height, fraction * height))
        offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
        vertices = np.vstack([v for v, _ in parts])
        faces = np.vstack([f + o for (_, f), o in zip(parts, offsets)])
        from mss_server.blender.scene_build import mesh_from_arrays  # scene_build builds the pools

        mesh = mesh_from_arrays(f"light_pool_{k}", vertices.astype(np.float32), faces.astype(np.int32), np.zeros(len(faces), np.int32), 1)
        material = bpy.data.materials.new(f"light_pool_{k}")
        material.diffuse_color = (*COLOUR_RGB, opacity)
        material.surface_render_method = "BLENDED"
        material.roughness, material.metallic, material.specular_intensity = 1.0, 0.0, 0.0
        mesh.materials[0] = material
        obj = bpy.data.objects.new(f"light_pool_{k}", mesh)
        collection.objects.link(obj)
        r_in = fraction
    return collection


def show(scene: bpy.types.Scene, on: bool) -> None:
    """On for the Workbench RGB pass, off for everything else (a no-op without pools)."""
    planar_shadows.show(scene, on, COLLECTION)
