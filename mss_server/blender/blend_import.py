"""A user's .blend file as an MSS scene.

Its camera objects become scene cameras, its animation plays on the simulation clock, and
each mesh object's semantic class comes from a custom property ``mss_class`` on the object
or from the name of a collection it is in that is a class name (e.g. a collection "car").
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector

from mss_client import geometry
from mss_client.semantics import CLASS_BY_NAME
from scenes.spec import BlendSource, SceneCamera, SceneSpec

CLASS_PROPERTY = "mss_class"
_OPENCV_FROM_BLENDER_CAMERA = np.diag([1.0, -1.0, -1.0, 1.0])


class BlendSceneError(ValueError):
    pass


def _class_of(obj) -> str | None:
    value = obj.get(CLASS_PROPERTY)
    if value is not None:
        return str(value)
    for collection in obj.users_collection:
        if collection.name in CLASS_BY_NAME:
            return collection.name
    return None


def describe(path: str | Path) -> SceneSpec:
    """Read a .blend file into a SceneSpec (opens it in this process's Blender)."""
    path = Path(path).resolve()
    if not path.is_file():
        raise BlendSceneError(f"no such .blend file: {path}")
    bpy.ops.wm.open_mainfile(filepath=str(path))
    scene = bpy.context.scene
    meshes = sorted((o for o in scene.objects if o.type == "MESH"), key=lambda o: o.name)
    classes, missing, bad = {}, [], {}
    for obj in meshes:
        cls = _class_of(obj)
        if cls is None:
            missing.append(obj.name)
        elif cls not in CLASS_BY_NAME:
            bad[obj.name] = cls
        else:
            classes[obj.name] = cls
    valid = ", ".join(CLASS_BY_NAME)
    if missing:
        raise BlendSceneError(
            f"{path.name}: objects without a semantic class: {', '.join(missing)}. Give each a custom property "
            f"'{CLASS_PROPERTY}' (one of {valid}) or put it in a collection named after its class")
    if bad:
        raise BlendSceneError(f"{path.name}: unknown classes {bad}; valid: {valid}")
    render = scene.render
    cameras = []
    for obj in sorted((o for o in scene.objects if o.type == "CAMERA"), key=lambda o: o.name):
        world_from_camera = np.array(obj.matrix_world) @ _OPENCV_FROM_BLENDER_CAMERA
        pan, tilt, _ = geometry.pan_tilt_roll_from_rotation(world_from_camera[:3, :3])
        width = min(max(int(render.resolution_x * render.resolution_percentage / 100), 16), 3840)
        height = min(max(int(render.resolution_y * render.resolution_percentage / 100), 16), 2160)
        fov = math.degrees(obj.data.angle_x) if obj.data.sensor_fit != "VERTICAL" else math.degrees(obj.data.angle_x)
        cameras.append(SceneCamera(name=obj.name.replace(" ", "_")[:63], type="mobile", position_m=tuple(world_from_camera[:3, 3]),
                                   pan_deg=pan, tilt_deg=float(np.clip(tilt, -90, 90)), width_px=width, height_px=height,
                                   fov_deg=float(np.clip(fov, 1.0, 170.0)), near_m=obj.data.clip_start, far_m=obj.data.clip_end))
    if not cameras:
        raise BlendSceneError(f"{path.name}: no camera objects; add at least one camera to use it as a scene")
    corners = np.array([(o.matrix_world @ Vector(c))[:] for o in meshes for c in o.bound_box]).reshape(-1, 3)
    bounds = (tuple(corners.min(axis=0).tolist()), tuple(corners.max(axis=0).tolist())) if len(corners) else None
    source = BlendSource(path=str(path), classes=classes, instance_ids={name: i + 1 for i, name in enumerate(sorted(classes))},
                         fps=render.fps / render.fps_base, frame_start=scene.frame_start, frame_end=scene.frame_end,
                         bounds_m=bounds)
    stem = "".join(c if c.isalnum() else "_" for c in path.stem.lower()).strip("_") or "blend"
    return SceneSpec(name=stem if stem[0].isalpha() else f"b_{stem}", description=f"user scene from {path.name}",
                     objects=[], cameras=cameras, blend=source)
