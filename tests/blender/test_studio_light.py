"""Workbench's light is fixed in the world (scenes/studio_light.py): a white ball lit by a
low sun in the +X direction is bright on its +X side whichever side the camera looks from,
and under a hall's overhead lamps a ceiling seen from below is grey, not black."""

from __future__ import annotations

import numpy as np
import pytest

from mss_client import geometry
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import WorldState
from scenes.spec import Lighting, Plane, SceneObject, SceneSpec, Sphere

pytestmark = pytest.mark.blender

RGB = frozenset({RenderPass.RGB})


BALL = [SceneObject(name="ball", shape=Sphere(radius_m=1.0, subdivisions=4), class_name="other", color_rgb=(230, 230, 230))]


def _render(renderer, lighting: Lighting, eye_m, objects=BALL, target_m=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, CameraView]:
    spec = SceneSpec(name="studio_light_test", description="lit by Workbench", objects=objects, lighting=lighting)
    renderer.load_scene(spec)
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    view = CameraView(name="c", width_px=64, height_px=48, fov_deg=40.0,
                      world_from_camera=geometry.look_at(eye_m=list(eye_m), target_m=list(target_m)))
    return renderer.render(view, RGB, RenderQuality(engine="workbench")).rgb.astype(float).mean(axis=2), view


def _at(luma: np.ndarray, view: CameraView, point_m) -> float:
    K = geometry.intrinsics_from_fov(view.width_px, view.height_px, view.fov_deg)
    (u, v), = geometry.project_points(K, view.world_from_camera, np.asarray([point_m], float))[0]
    return float(luma[int(v) - 1:int(v) + 2, int(u) - 1:int(u) + 2].mean())


@pytest.mark.parametrize("eye_m", [(0.0, -6.0, 0.0), (0.0, 6.0, 0.0)])
def test_the_sunny_side_stays_in_the_world_when_the_camera_goes_round(renderer, eye_m):
    sun_from_plus_x = Lighting(sun_elevation_deg=10.0, sun_azimuth_deg=0.0, sky_rgb=(150, 185, 225))
    luma, view = _render(renderer, sun_from_plus_x, eye_m)
    toward = np.sign(eye_m[1]) * 0.7  # points on the ball's half that faces the camera
    sunny, shaded = _at(luma, view, (0.7, toward, 0.0)), _at(luma, view, (-0.7, toward, 0.0))
    assert sunny > 1.5 * shaded, (sunny, shaded)


def test_under_overhead_lamps_a_ceiling_seen_from_below_is_grey_not_black(renderer):
    """A hall's cameras look across and down; Blender's default light, following the camera,
    left the ceiling near black (docs/images/look/studio_light_before_after.jpg)."""
    hall = Lighting(sun_elevation_deg=40.0, sun_azimuth_deg=-70.0, workbench_light="overhead")
    room = [SceneObject(name="floor", shape=Plane(size_m=(40.0, 40.0)), class_name="structure", color_rgb=(200, 195, 185)),
            SceneObject(name="ceiling", shape=Plane(size_m=(40.0, 40.0)), position_m=(0.0, 0.0, 4.0), class_name="structure",
                        color_rgb=(235, 235, 232))]
    luma, view = _render(renderer, hall, (0.0, -10.0, 3.0), objects=room, target_m=(0.0, 0.0, 1.5))
    floor, ceiling = _at(luma, view, (0.0, 2.0, 0.0)), _at(luma, view, (0.0, 2.0, 4.0))
    assert ceiling > 0.75 * floor, (floor, ceiling)  # 0.85 measured; 0.6 with the light that follows the camera


def test_a_scene_without_its_own_light_keeps_blenders_default(renderer):
    import bpy

    from mss_server.blender import engines, studio_light

    _render(renderer, Lighting(), (0.0, -6.0, 0.0))
    scene = bpy.context.scene
    assert scene.display.shading.use_world_space_lighting
    del scene[studio_light.PROPERTY]  # as a user's own .blend has none
    engines.configure_rgb(scene, RenderQuality(engine="workbench"))
    assert scene.display.shading.studio_light == "Default" and not scene.display.shading.use_world_space_lighting
