"""Daylight in Cycles (scenes/daylight.py): the measured sky table is what Blender's sky does,
a grey card in the sun renders grey (white balance for daylight), and one in the shade of a
clear sky is darker and bluer, as a camera set to daylight shows it."""

import math

import bpy
import numpy as np
import pytest

from mss_client import geometry
from mss_server.blender import sky_probe
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import state_at_once
from scenes import daylight
from scenes.spec import Box, Lighting, Plane, SceneObject, SceneSpec

CYCLES = RenderQuality(engine="cycles", samples=16)
GREY = (128, 128, 128)


def test_the_sky_table_is_what_blenders_sky_gives_a_level_surface():
    world = sky_probe.physical_sky_world(20.0)
    try:
        measured = sky_probe.level_irradiance(world, width_px=64, samples=8)  # coarser than the table's probe
    finally:
        bpy.data.worlds.remove(world)
    assert measured == pytest.approx(daylight.SKY_IRRADIANCE[20.0], rel=0.03)


SLAB_X_M = (3.0, 9.0)
SHADOW_CENTRE_X_M = 2.0  # the slab's height puts its shadow's middle here at any sun elevation (sun from +X)


def _cards(sun_elevation_deg: float) -> SceneSpec:
    # A grey floor, part of it in the shadow of a slab held up (a 6 m wide shadow, x -1…5 m).
    height_m = (np.mean(SLAB_X_M) - SHADOW_CENTRE_X_M) * math.tan(math.radians(sun_elevation_deg))
    objects = [SceneObject(name="floor", shape=Plane(size_m=(40.0, 40.0)), class_name="other", position_m=(0.0, 0.0, 0.0),
                           color_rgb=GREY, roughness=1.0),
               SceneObject(name="slab", shape=Box(size_m=(SLAB_X_M[1] - SLAB_X_M[0], 40.0, 0.2)), class_name="other",
                           position_m=(float(np.mean(SLAB_X_M)), 0.0, height_m), color_rgb=GREY, roughness=1.0)]
    return SceneSpec(name="grey_cards", description="a grey floor, sunlit and in a slab's shadow", objects=objects,
                     lighting=Lighting(sun_elevation_deg=sun_elevation_deg, sun_azimuth_deg=0.0, sun_strength=3.0, physical_sky=True))


@pytest.mark.parametrize("sun_elevation_deg", [60.0, 15.0])
def test_a_grey_card_renders_grey_in_the_sun_and_darker_and_bluer_in_the_shade(renderer, sun_elevation_deg):
    spec = _cards(sun_elevation_deg)
    renderer.load_scene(spec)
    renderer.set_world_state(state_at_once(spec))
    view = CameraView(name="down", width_px=48, height_px=32, fov_deg=50.0,
                      world_from_camera=geometry.look_at(eye_m=[0.0, 0.0, 30.0], target_m=[0.0, 0.0, 0.0], up=(1.0, 0.0, 0.0)))
    rgb = renderer.render(view, frozenset({RenderPass.RGB}), CYCLES).rgb.astype(float)

    def floor_mean(x_m):
        uv, _ = geometry.project_points(view.K, view.world_from_camera, [[x_m, 0.0, 0.0]])
        r, c = int(round(uv[0, 1])), int(round(uv[0, 0]))
        return rgb[r - 1:r + 2, c - 1:c + 2].reshape(-1, 3).mean(axis=0)

    sunlit, shaded = floor_mean(-6.0), floor_mean(SHADOW_CENTRE_X_M - 1.5)
    assert np.ptp(sunlit) <= 0.04 * sunlit.mean(), f"sunlit grey {sunlit} has a cast"
    assert shaded.mean() < 0.8 * sunlit.mean(), (sunlit, shaded)
    assert shaded[2] / shaded[0] > 1.05 * sunlit[2] / sunlit[0], (sunlit, shaded)
