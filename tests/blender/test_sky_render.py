"""The painted sky behind a Workbench RGB render by day: each background pixel is the sky
along its own ray; labels and depth still see the background (id 0, infinite depth)."""

from __future__ import annotations

import numpy as np
import pytest

from mss_client import geometry
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import WorldState
from scenes import sky
from scenes.spec import Lighting, Plane, SceneObject, SceneSpec

pytestmark = pytest.mark.blender

VIEW = CameraView(name="horizon", width_px=64, height_px=48, fov_deg=70.0,
                  world_from_camera=geometry.look_at(eye_m=[0.0, 0.0, 1.6], target_m=[10.0, 3.0, 3.0]))


def _spec(physical_sky: bool, night: bool = False) -> SceneSpec:
    light = Lighting(sun_elevation_deg=40.0, sun_azimuth_deg=20.0, sky_rgb=(150, 185, 225), physical_sky=physical_sky, night=night)
    return SceneSpec(name="sky_test", description="a floor under the sky", lighting=light,
                     objects=[SceneObject(name="floor", shape=Plane(size_m=(60.0, 60.0)), class_name="sidewalk", color_rgb=(120, 120, 120))])


def test_background_pixels_show_the_sky_along_their_rays_and_labels_do_not(renderer):
    renderer.load_scene(_spec(True))
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    out = renderer.render(VIEW, frozenset({RenderPass.RGB, RenderPass.INSTANCE, RenderPass.DEPTH}), RenderQuality(engine="workbench"))
    background = out.instance == 0
    assert background.sum() > 200 and (~background).sum() > 200  # sky above, floor below
    assert np.isinf(out.depth[background]).all()
    ys, xs = np.nonzero(background)
    rays = geometry.pixel_rays(VIEW.K, np.column_stack([xs, ys])) @ VIEW.world_from_camera[:3, :3].T
    light = _spec(True).lighting
    want = sky.sky_along(sky.sky_image(light.sky_rgb, light.sun_azimuth_deg, light.sun_elevation_deg), rays)
    assert np.abs(out.rgb[background].astype(float) - want).max() <= 1.0
    assert out.rgb[background].std(axis=0).max() > 3  # a gradient and clouds, not one flat colour
    # A view seen again has its whole sky kept: the same frame, byte for byte.
    again = [renderer.render(VIEW, frozenset({RenderPass.RGB}), RenderQuality(engine="workbench")).rgb for _ in range(2)]
    assert all(np.array_equal(out.rgb, rgb) for rgb in again)
    # Without a physical sky (an indoor or analytic scene) the flat background colour stays.
    renderer.load_scene(_spec(False))
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    flat = renderer.render(VIEW, frozenset({RenderPass.RGB, RenderPass.INSTANCE}), RenderQuality(engine="workbench"))
    assert (flat.rgb[flat.instance == 0] == (150, 185, 225)).all()


def test_workbench_exposes_a_night_scene_by_its_own_stops(renderer):
    """Workbench lights every scene with one studio light; a scene's ``workbench_exposure_ev``
    darkens its render by that many stops (in linear light). The city at night uses it."""
    linear = {}
    for ev in (0.0, -1.6):
        spec = _spec(False)
        spec = spec.model_copy(update={"lighting": spec.lighting.model_copy(update={"workbench_exposure_ev": ev})})
        renderer.load_scene(spec)
        renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
        out = renderer.render(VIEW, frozenset({RenderPass.RGB, RenderPass.INSTANCE}), RenderQuality(engine="workbench"))
        floor = out.instance != 0
        linear[ev] = (((out.rgb[floor].astype(float) / 255 + 0.055) / 1.055) ** 2.4).mean()
    assert linear[-1.6] / linear[0.0] == pytest.approx(2 ** -1.6, rel=0.1)
    assert Lighting.at_time_of_day(23.0).workbench_exposure_ev < 0.0 == Lighting.at_time_of_day(13.0).workbench_exposure_ev
