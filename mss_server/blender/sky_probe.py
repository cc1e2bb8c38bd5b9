"""Measuring what Blender's physical sky does to a level surface: the irradiance it gives,
from an equirectangular Cycles render of the world alone (no objects) weighted by the
cosine of each pixel's zenith angle (scenes/daylight.py keeps the measured table)."""

from __future__ import annotations

import math

import bpy
import cv2
import numpy as np

from mss_server.blender import readback, scene_build


def physical_sky_world(sun_elevation_deg: float, strength: float = 1.0) -> bpy.types.World:
    """A world of the physical sky as scene_build makes it (multiple scattering, no sun disc)."""
    world = bpy.data.worlds.new("sky_probe")
    world.node_tree.nodes.get("Background").inputs["Strength"].default_value = strength
    scene_build.link_physical_sky(world, sun_elevation_deg)
    return world


def level_irradiance(world: bpy.types.World, width_px: int = 128, samples: int = 16) -> np.ndarray:
    """Linear RGB irradiance that ``world`` gives a level surface facing up."""
    height_px = width_px // 2
    probe = bpy.data.scenes.new("sky_probe")
    camera = bpy.data.cameras.new("sky_probe")
    obj = bpy.data.objects.new("sky_probe", camera)
    scratch = readback.ScratchDir()
    try:
        probe.world = world
        camera.type = "PANO"
        camera.panorama_type = "EQUIRECTANGULAR"
        probe.collection.objects.link(obj)
        obj.rotation_euler = (math.pi / 2, 0.0, 0.0)  # the horizon across the middle row, the zenith at the top
        probe.camera = obj
        probe.render.engine = "CYCLES"
        probe.cycles.samples = samples
        probe.cycles.device = "CPU"
        probe.render.resolution_x, probe.render.resolution_y, probe.render.resolution_percentage = width_px, height_px, 100
        settings = probe.render.image_settings
        settings.file_format = "OPEN_EXR"
        settings.color_depth = "32"
        probe.render.filepath = scratch.file("sky.exr")
        with readback.quiet_stdout():
            bpy.ops.render.render(write_still=True, scene=probe.name)
        image = cv2.imread(probe.render.filepath, cv2.IMREAD_UNCHANGED)
        if image is None:
            raise OSError(f"could not read {probe.render.filepath}")
        rgb = image[..., 2::-1].astype(np.float64)  # BGR(A) → RGB, top row first
    finally:
        bpy.data.scenes.remove(probe)
        bpy.data.objects.remove(obj)
        bpy.data.cameras.remove(camera)
        scratch.remove()
    elevation = (0.5 - (np.arange(height_px) + 0.5) / height_px) * math.pi
    solid_angle = (2 * math.pi / width_px) * (math.pi / height_px) * np.cos(elevation)
    weight = np.where(elevation > 0, np.sin(elevation) * solid_angle, 0.0)  # cos(zenith) = sin(elevation)
    return (rgb * weight[:, None, None]).sum(axis=(0, 1))
