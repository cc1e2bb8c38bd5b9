"""OpenCV camera views → Blender camera objects. The one place Blender's camera axes appear."""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix

from mss_client import geometry
from mss_server.renderer import CameraView

# A Blender camera looks down its local -Z with +Y up; OpenCV's looks down +z with y down.
_OPENCV_FROM_BLENDER_CAMERA = np.diag([1.0, -1.0, -1.0, 1.0])
_SENSOR_WIDTH_MM = 36.0


def new_camera(scene: bpy.types.Scene, name: str) -> bpy.types.Object:
    bpy_cam = bpy.data.cameras.new(name)
    bpy_cam.sensor_fit = "HORIZONTAL"
    bpy_cam.sensor_width = _SENSOR_WIDTH_MM
    bpy_obj = bpy.data.objects.new(name, bpy_cam)
    scene.collection.objects.link(bpy_obj)
    return bpy_obj


def place_camera(scene: bpy.types.Scene, bpy_obj: bpy.types.Object, view: CameraView) -> None:
    """Pose and lens of ``bpy_obj`` from ``view``, and the scene's output size."""
    blender_world_from_camera = view.world_from_camera @ _OPENCV_FROM_BLENDER_CAMERA
    bpy_obj.matrix_world = Matrix(blender_world_from_camera.tolist())
    bpy_cam = bpy_obj.data
    if view.ortho_width_m is not None:
        # With the horizontal sensor fit, ortho_scale is the view's width in metres.
        bpy_cam.type = "ORTHO"
        bpy_cam.ortho_scale = view.ortho_width_m
    else:
        bpy_cam.type = "PERSP"
        focal_px = geometry.focal_px_from_fov(view.width_px, view.fov_deg)
        bpy_cam.lens = focal_px * _SENSOR_WIDTH_MM / view.width_px
    bpy_cam.shift_x = bpy_cam.shift_y = 0.0
    bpy_cam.clip_start = view.near_m
    bpy_cam.clip_end = view.far_m
    render = scene.render
    render.resolution_x = view.width_px
    render.resolution_y = view.height_px
    render.resolution_percentage = 100
    render.pixel_aspect_x = render.pixel_aspect_y = 1.0
