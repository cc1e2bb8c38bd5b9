"""Engine settings for the two kinds of render: the RGB (beauty) pass and the label pass.

The label pass is a Workbench render with flat, un-anti-aliased object colours in the Raw
view transform: every pixel is exactly one object's 24-bit instance id (0 = background),
from which semantic classes follow by lookup. Depth comes from the same render's Z pass.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import bpy

from mss_server.blender import light_pools, planar_shadows, readback, studio_light
from mss_server.renderer import RenderQuality

_ENGINE_IDS = {"workbench": "BLENDER_WORKBENCH", "cycles": "CYCLES", "eevee": "BLENDER_EEVEE"}
# Workbench offers these anti-aliasing sample counts; a request takes the nearest not below it.
# 2–4 ask for FXAA, Blender's one-sample screen-space filter: +96 ms on a 200 ms VGA hall
# frame on the CPU (llvmpipe), where 5 samples cost 4.8× (docs/scenes.md, "Anti-aliasing").
_WORKBENCH_AA = ((1, "OFF"), (4, "FXAA"), (5, "5"), (8, "8"), (11, "11"), (16, "16"), (32, "32"))


EXPOSURE_PROPERTY = "mss_exposure_ev"  # set by scene_build from the scene's Lighting.exposure_ev
WORKBENCH_EXPOSURE_PROPERTY = "mss_workbench_exposure_ev"  # and from its workbench_exposure_ev
WHITE_POINT_PROPERTY = "mss_white_point"  # set by scene_build: daylight's colour (scenes/daylight.py), [] at night
CYCLES_DEVICE_PROPERTY = "mss_cycles_device"  # "GPU" when the renderer was made with device="gpu" and Cycles has one


def _color_management(scene: bpy.types.Scene, view_transform: str, exposure_ev: float = 0.0,
                      white_point: tuple[float, float, float] | None = None) -> None:
    view = scene.view_settings
    view.view_transform = view_transform
    view.look = "None"
    view.exposure = exposure_ev
    view.gamma = 1.0
    view.use_white_balance = white_point is not None
    if white_point is not None:
        view.white_balance_whitepoint = white_point
    scene.render.dither_intensity = 0.0


def _daylight_white_point(scene: bpy.types.Scene) -> tuple[float, float, float] | None:
    white = list(scene.get(WHITE_POINT_PROPERTY, []))
    return tuple(float(c) for c in white) if len(white) == 3 else None


def workbench_aa(samples: int) -> str:
    for count, identifier in _WORKBENCH_AA:
        if samples <= count:
            return identifier
    return _WORKBENCH_AA[-1][1]


@dataclass(frozen=True)
class WorkbenchLook:
    """Workbench's optional shading effects for the RGB pass."""

    shadows: bool = False  # the sun's direction (scene.display.light_direction)
    cavity: Literal["off", "SCREEN", "WORLD", "BOTH"] = "off"
    textures: bool = True  # image textures (colour mode TEXTURE) or the materials' flat colours (MATERIAL)
    planar_shadows: bool = True  # the scene's projected ground shadows (planar_shadows.py), where it has them


def workbench_look(samples: int) -> WorkbenchLook:
    """The defaults per preset, measured at VGA (benchmarks/workbench_look.py, docs/scenes.md):
    shadows cost 6–7× the plain render in eps_full and city_day and screen-space cavity
    1.2–2×, so the fast preset (no anti-aliasing, held to the scene budget) has neither; with
    multi-sample anti-aliasing (quality over speed) the sun's shadows and screen-space
    cavity; FXAA (2–4 samples) keeps the fast look."""
    if samples > 4:
        return WorkbenchLook(shadows=True, cavity="SCREEN", planar_shadows=False)  # its own shadows instead
    return WorkbenchLook()


def configure_rgb(scene: bpy.types.Scene, quality: RenderQuality, look: WorkbenchLook | None = None) -> None:
    scene.render.engine = _ENGINE_IDS[quality.engine]
    scene.render.film_transparent = False
    look = look or workbench_look(quality.samples)
    # Workbench's stand-in for shadows; Cycles and EEVEE cast their own.
    planar_shadows.show(scene, quality.engine == "workbench" and look.planar_shadows)
    light_pools.show(scene, quality.engine == "workbench")  # Workbench's stand-in for lamps at night
    if quality.engine == "workbench":
        shading = scene.display.shading
        shading.light = "STUDIO"
        studio_light.use(scene)  # fixed in the world, from the scene's sun or lamps
        # The active image texture of each material (scenes/textures.py, people's clothes);
        # a material without one shows its colour.
        shading.color_type = "TEXTURE" if look.textures else "MATERIAL"
        shading.show_shadows = look.shadows
        shading.shadow_intensity = 0.5
        shading.show_cavity = look.cavity != "off"
        if look.cavity != "off":
            shading.cavity_type = look.cavity
        shading.show_specular_highlight = True
        shading.show_object_outline = False
        scene.display.render_aa = workbench_aa(quality.samples)
        _color_management(scene, "Standard", float(scene.get(WORKBENCH_EXPOSURE_PROPERTY, 0.0)))
    elif quality.engine == "cycles":
        cycles = scene.cycles
        cycles.device = scene.get(CYCLES_DEVICE_PROPERTY, "CPU")  # "GPU" with --device gpu (devices.py)
        cycles.samples = quality.samples
        cycles.use_adaptive_sampling = False  # exactly the samples asked for
        cycles.seed = 0
        cycles.use_denoising = quality.denoise
        if quality.denoise:
            cycles.denoiser = "OPENIMAGEDENOISE"
            # Measured: the prefilter is ~2 s of the 2.5 s OIDN costs at VGA on 2 cores.
            cycles.denoising_input_passes = "RGB_ALBEDO_NORMAL"
            cycles.denoising_prefilter = "NONE"
            cycles.denoising_quality = "FAST"
        scene.render.use_persistent_data = quality.persistent_data
        _color_management(scene, "AgX", float(scene.get(EXPOSURE_PROPERTY, 0.0)), _daylight_white_point(scene))
    else:
        scene.eevee.taa_render_samples = quality.samples
        _color_management(scene, "AgX", float(scene.get(EXPOSURE_PROPERTY, 0.0)), _daylight_white_point(scene))


def configure_labels(scene: bpy.types.Scene) -> None:
    scene.render.engine = _ENGINE_IDS["workbench"]
    scene.render.film_transparent = False
    planar_shadows.show(scene, False)  # labels and depth describe the objects, not their shadows
    light_pools.show(scene, False)
    shading = scene.display.shading
    shading.light = "FLAT"
    shading.color_type = "OBJECT"
    shading.show_shadows = False
    shading.show_cavity = False
    shading.show_specular_highlight = False
    shading.show_object_outline = False
    shading.show_xray = False
    scene.display.render_aa = "OFF"
    _color_management(scene, "Raw")


def timed_rgb_render_ms(quality: RenderQuality, look: WorkbenchLook | None = None) -> float:
    """Blender's render call alone for the RGB pass with ``look`` (for benchmarks: the current
    scene and its current camera)."""
    scene = bpy.context.scene
    configure_rgb(scene, quality, look)
    scene.render.use_compositing = False
    t0 = time.perf_counter()
    with readback.quiet_stdout():
        bpy.ops.render.render(write_still=False, scene=scene.name)
    return (time.perf_counter() - t0) * 1e3
