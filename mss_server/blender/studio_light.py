"""The scene's world-fixed Workbench light (``scenes/studio_light.py``) made a Blender studio
light. Blender builds a studio light from the preferences' four solid lights and ambient
(``studio_lights.new`` writes them to a ``.sl`` file and loads it); a factory reset (each
scene load) forgets it, so ``use`` creates it again when it is missing."""

from __future__ import annotations

import atexit
import json
import os
import shutil
import tempfile

import bpy

from scenes.studio_light import StudioLamp, StudioLight

PROPERTY = "mss_studio_light"  # a scene's light, as JSON, set by scene_build
_DIR = tempfile.mkdtemp(prefix="mss_studio_")  # the .sl files Blender reads; gone when the process ends
atexit.register(shutil.rmtree, _DIR, ignore_errors=True)


def store(scene: bpy.types.Scene, light: StudioLight) -> None:
    scene[PROPERTY] = json.dumps({"ambient": light.ambient_rgb, "lamps": [lamp.__dict__ for lamp in light.lamps]})


def _stored(scene: bpy.types.Scene) -> StudioLight | None:
    text = scene.get(PROPERTY)
    if not text:
        return None
    data = json.loads(text)
    return StudioLight(tuple(data["ambient"]), tuple(StudioLamp(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
                                                     for d in data["lamps"]))


def _studio_light(light: StudioLight) -> str:
    name = light.key() + ".sl"
    if name in bpy.context.preferences.studio_lights:
        return name
    system = bpy.context.preferences.system
    system.light_ambient = light.ambient_rgb
    for k, solid in enumerate(system.solid_lights):
        solid.use = k < len(light.lamps)
        if solid.use:
            lamp = light.lamps[k]
            solid.direction = lamp.direction_studio()
            solid.diffuse_color = lamp.diffuse_rgb
            solid.specular_color = lamp.specular_rgb
            solid.smooth = lamp.smooth
    made = bpy.context.preferences.studio_lights.new(os.path.join(_DIR, name))
    return made.name


def use(scene: bpy.types.Scene) -> None:
    """Light Workbench's RGB render with the scene's own light, or (a scene without one, such
    as a user's .blend) Blender's default light that follows the camera."""
    shading = scene.display.shading
    light = _stored(scene)
    if light is None:
        shading.studio_light = "Default"
        shading.use_world_space_lighting = False
        return
    shading.studio_light = _studio_light(light)
    shading.use_world_space_lighting = True
    shading.studiolight_rotate_z = 0.0
