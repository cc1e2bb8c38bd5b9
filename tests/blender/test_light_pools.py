"""Pools of lamp light at night in Workbench (mss_server/blender/light_pools.py): the ground
under a night lamp is lighter than the ground beyond its pool, in the Workbench RGB pass only;
labels and depth are those of a scene without pools; by day there are none."""

from __future__ import annotations

import numpy as np
import pytest

from mss_client import geometry
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import WorldState
from scenes.spec import Lighting, Plane, PointLight, SceneObject, SceneSpec

pytestmark = pytest.mark.blender

VIEW = CameraView(name="top", width_px=64, height_px=48, fov_deg=60.0,
                  world_from_camera=geometry.look_at(eye_m=[0.0, -14.0, 12.0], target_m=[0.0, 0.0, 0.0]))
ALL = frozenset({RenderPass.RGB, RenderPass.INSTANCE, RenderPass.DEPTH})


def _scene(night: bool) -> SceneSpec:
    return SceneSpec(name="pool_test", description="a lamp over a street",
                     objects=[SceneObject(name="street", shape=Plane(size_m=(60.0, 60.0)), class_name="road", color_rgb=(62, 62, 66))],
                     lights=[PointLight(position_m=(0.0, 0.0, 6.0))],
                     lighting=Lighting.at_time_of_day(23.0 if night else 12.0))


def _luma_at(rgb: np.ndarray, point_m) -> float:
    uv, _ = geometry.project_points(VIEW.K, VIEW.world_from_camera, np.asarray([point_m], float))
    u, v = (int(x) for x in uv[0])
    return float(rgb[v - 1:v + 2, u - 1:u + 2].astype(float).mean())


def _render(renderer, night: bool, quality=RenderQuality(engine="workbench")):
    renderer.load_scene(_scene(night))
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    return renderer.render(VIEW, ALL, quality)


def test_at_night_the_ground_under_a_lamp_is_lit_in_the_workbench_rgb_pass_only(renderer):
    import bpy

    from mss_server.blender import light_pools

    out = _render(renderer, night=True)
    under, beyond = _luma_at(out.rgb, (0.0, 0.0, 0.0)), _luma_at(out.rgb, (0.0, 12.0, 0.0))
    assert under > 1.8 * beyond, (under, beyond)
    # The pools are the only difference: without them the ground is even, and labels and depth are unchanged.
    bpy.context.scene.collection.children[light_pools.COLLECTION].hide_render = True
    bpy.data.collections.remove(bpy.data.collections[light_pools.COLLECTION])
    plain = renderer.render(VIEW, ALL, RenderQuality(engine="workbench"))
    assert _luma_at(plain.rgb, (0.0, 0.0, 0.0)) == pytest.approx(_luma_at(plain.rgb, (0.0, 12.0, 0.0)), abs=4.0)
    np.testing.assert_array_equal(out.instance, plain.instance)
    np.testing.assert_array_equal(out.depth, plain.depth)


def test_by_day_there_are_no_pools(renderer):
    import bpy

    from mss_server.blender import light_pools

    _render(renderer, night=False)
    assert light_pools.COLLECTION not in bpy.context.scene.collection.children
