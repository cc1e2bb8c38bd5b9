"""Pools of lamp light at night in Workbench (mss_server/blender/light_pools.py): the ground
under a night lamp is lighter than the ground beyond its pool, in the Workbench RGB pass only;
labels and depth are those of a scene without pools; by day there are none."""

from __future__ import annotations

import numpy as np
import pytest

from mss_client import geometry
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import WorldState
from scenes.spec import Box, Lighting, Plane, PointLight, SceneObject, SceneSpec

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


def _facades(night: bool) -> SceneSpec:
    """Two walls side by side in the same plaster, one of class building, one not."""
    walls = [SceneObject(name=name, shape=Box(size_m=(6.0, 0.2, 6.0)), class_name=cls, position_m=(x, 0.0, 3.0), color_rgb=(200, 190, 170),
                         texture="plaster") for name, cls, x in (("facade", "building", -3.5), ("other", "wall", 3.5))]
    return SceneSpec(name="facades", description="a facade beside another wall", objects=walls,
                     lighting=Lighting.at_time_of_day(23.0 if night else 12.0))


def test_at_night_workbench_shows_building_surfaces_dimmed_and_nothing_else_changes(renderer):
    """Workbench's studio light is fixed, so by night a facade would be lit as evenly as by
    day: what Workbench shows of a (non-glowing) building surface is dimmed at night
    (scene_build.NIGHT_FACADE_DIM), its Cycles/EEVEE material keeps its own colour, and the
    labels are those of the undimmed wall beside it."""
    import bpy

    from mss_server.blender.scene_build import NIGHT_FACADE_DIM, srgb_to_linear

    view = CameraView(name="front", width_px=64, height_px=32, fov_deg=70.0,
                      world_from_camera=geometry.look_at(eye_m=[0.0, -12.0, 3.0], target_m=[0.0, 0.0, 3.0]))
    lumas, instances = {}, {}
    for night in (False, True):
        renderer.load_scene(_facades(night))
        renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
        out = renderer.render(view, ALL, RenderQuality(engine="workbench"))
        lumas[night] = (_luma_in(out.rgb, view, (-3.5, -0.1, 3.0)), _luma_in(out.rgb, view, (3.5, -0.1, 3.0)))
        instances[night] = out.instance
        bsdf = bpy.data.objects["facade"].material_slots[0].material.node_tree.nodes["Principled BSDF"]
        assert bsdf.inputs["Base Color"].default_value[:3] == pytest.approx(srgb_to_linear((200, 190, 170)))
    (day_f, day_o), (night_f, night_o) = lumas[False], lumas[True]
    assert day_f == pytest.approx(day_o, rel=0.05)  # by day the two look alike
    assert night_f < 0.6 * night_o, (night_f, night_o)  # by night the facade is darker than the wall beside it
    np.testing.assert_array_equal(instances[False], instances[True])
    assert night_f / night_o == pytest.approx(NIGHT_FACADE_DIM ** (1 / 2.2), abs=0.12)  # about the dim, in display values


def _luma_in(rgb: np.ndarray, view: CameraView, point_m) -> float:
    uv, _ = geometry.project_points(view.K, view.world_from_camera, np.asarray([point_m], float))
    u, v = (int(x) for x in uv[0])
    return float(rgb[v - 2:v + 3, u - 2:u + 3].astype(float).mean())


def test_a_window_shows_the_view_by_day_and_dark_glass_by_night(renderer):
    """The hall's panes carry the window view (sky over roofs and trees: blue at the top,
    darker below); after dark the view would be a lit picture, so they are dark glass."""
    import scenes.procedural as pg
    from scenes.hall import _pane_uv

    pane = pg.facade_quad(1.8, 2.0, (0.0, 0.0, 1.0), 0.0)
    shape = pg.shape_of("pane", pane, _pane_uv(0.3, 1.8, 2.0))
    view = CameraView(name="front", width_px=48, height_px=48, fov_deg=30.0,
                      world_from_camera=geometry.look_at(eye_m=[0.0, -3.0, 1.0], target_m=[0.0, 0.0, 1.0]))
    out = {}
    for night in (False, True):
        spec = SceneSpec(name="pane", description="one window", lighting=Lighting.at_time_of_day(23.0 if night else 12.0),
                         objects=[SceneObject(name="windows", shape=shape, class_name="window", color_rgb=(196, 214, 232), texture="window_view")])
        renderer.load_scene(spec)
        renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
        out[night] = renderer.render(view, ALL, RenderQuality(engine="workbench"))
    day = out[False].rgb.astype(float)
    top, bottom = day[4:12, 16:32].mean(axis=(0, 1)), day[43:47, 16:32].mean(axis=(0, 1))
    assert top[2] > top[0] + 20  # sky blue at the top
    assert bottom.mean() < top.mean() - 20  # trees and the pavement below
    assert out[True].rgb[4:47, 16:32].astype(float).mean() < 0.5 * day[4:47, 16:32].mean()
    np.testing.assert_array_equal(out[False].instance, out[True].instance)
