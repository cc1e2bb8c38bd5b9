"""Render calls give Blender only what their views can see: the frustum test, and images,
labels and depth the same as with every entity drawn."""

from __future__ import annotations

import numpy as np

from mss_client import geometry
from mss_server.blender.people import box_corners, in_any_view
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import EntityState, WorldState
from scenes import people
from scenes.people import gait
from scenes.spec import Lighting, Plane, SceneObject, SceneSpec

VIEW = CameraView(name="cam", width_px=64, height_px=48, fov_deg=40.0,
                  world_from_camera=geometry.look_at(eye_m=[-6.0, 0.0, 1.6], target_m=[0.0, 0.0, 0.5]))


def _cube(center, half_m: float = 0.01) -> np.ndarray:
    bounds = np.array([[-half_m] * 3, [half_m] * 3])[None]
    M = np.eye(4)[None].copy()
    M[0, :3, 3] = center
    return box_corners(bounds, M)


def test_a_box_is_seen_exactly_where_the_pinhole_projects_it_into_the_image():
    rng = np.random.default_rng(4)
    K = VIEW.K
    camera_from_world = np.linalg.inv(VIEW.world_from_camera)
    checked = {True: 0, False: 0}
    for p in rng.uniform([-12, -8, -4], [12, 8, 6], size=(3000, 3)):
        pc = camera_from_world[:3, :3] @ p + camera_from_world[:3, 3]
        if abs(pc[2]) < 0.2:
            continue
        u, v = (K @ pc)[:2] / pc[2] + 0.5  # K's pixel centres are whole numbers: the image spans [0, width] here
        inside = pc[2] > VIEW.near_m and 0 < u < VIEW.width_px and 0 < v < VIEW.height_px
        clearly_out = pc[2] < 0 or not (-8 < u < VIEW.width_px + 8 and -8 < v < VIEW.height_px + 8)  # a 2 cm cube spans under 8 px
        seen = bool(in_any_view(_cube(p), [VIEW])[0])
        if inside:
            assert seen, (p, u, v)
            checked[True] += 1
        elif clearly_out:
            assert not seen, (p, u, v, pc[2])
            checked[False] += 1
    assert min(checked.values()) > 100


def test_far_clip_orthographic_views_and_a_box_across_the_edge():
    far = CameraView(name="near", width_px=64, height_px=48, fov_deg=40.0, far_m=5.0, world_from_camera=VIEW.world_from_camera)
    assert not in_any_view(_cube([3.0, 0.0, 0.5]), [far])[0]  # 9 m away, the far clip at 5
    assert in_any_view(_cube([3.0, 0.0, 0.5]), [far, VIEW])[0]  # either view will do
    top = CameraView(name="map", width_px=64, height_px=64, fov_deg=60.0, ortho_width_m=4.0,
                     world_from_camera=geometry.look_at(eye_m=[0.0, 0.0, 30.0], target_m=[0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0]))
    assert in_any_view(_cube([1.9, 1.9, 0.0]), [top])[0]
    assert not in_any_view(_cube([2.1, 0.0, 0.0]), [top])[0]
    wide = np.array([[[-0.01, -5.0, -0.01], [0.01, 5.0, 0.01]]])  # corners far outside either side, the middle in view
    assert in_any_view(box_corners(wide, np.eye(4)[None]), [VIEW])[0]


def _walker(name: str, instance_id: int, xy, identity: int) -> EntityState:
    model = people.person_model(identity)
    pose = np.eye(4)
    pose[:2, 3] = xy
    return EntityState(name, instance_id, "person", pose, np.zeros(3), template=people.template_name(identity),
                       joints=gait.walk(0.3, 1.2, model.legs))


def test_culling_changes_no_pixel_and_keeps_a_shadow_that_falls_into_view(renderer):
    # The sun low in +y: a walker 4 m to the side is outside the view, its 4.7 m shadow is not.
    lighting = Lighting(sun_elevation_deg=20.0, sun_azimuth_deg=90.0, planar_shadows="sun")
    spec = SceneSpec(name="cull_test", description="walkers in and out of view", lighting=lighting,
                     objects=[SceneObject(name="floor", shape=Plane(size_m=(40.0, 40.0)), class_name="sidewalk", color_rgb=(150, 150, 150))])
    ids = [people.identity_for(7, f"person.{k}") for k in range(3)]
    walkers = {"in_view": _walker("in_view", 11, (0.0, 0.5), ids[0]), "behind": _walker("behind", 12, (-10.0, 0.0), ids[1]),
               "shadow_only": _walker("shadow_only", 13, (0.0, 4.0), ids[2])}
    state = WorldState(tick=0, sim_time_s=0.0, entities=walkers)
    renderer.load_scene(spec)
    renderer.set_culling(True, level_of_detail=False)  # culling alone (the level of detail: test_render_people_lod.py)
    renderer.set_world_state(state)
    pool = renderer._pool
    pool.cull([VIEW])
    # The walker behind the camera and the one beside it: its shadow alone is in view, drawn by
    # the people's shadow object, which is never culled.
    assert {p.obj.pass_index for p in pool.people.culled} == {12, 13}
    pool.uncull()
    passes = frozenset({RenderPass.RGB, RenderPass.INSTANCE, RenderPass.DEPTH})
    quality = RenderQuality(engine="workbench")
    culled = renderer.render(VIEW, passes, quality)
    assert not any(p.obj.hide_render for p in pool.people.active.values())  # shown again after the call
    real_cull = pool.cull
    try:
        pool.cull = lambda views, size_views=None: None
        drawn_all = renderer.render(VIEW, passes, quality)
    finally:
        pool.cull = real_cull
    assert np.array_equal(culled.rgb, drawn_all.rgb)
    assert np.array_equal(culled.instance, drawn_all.instance)
    assert np.array_equal(culled.depth, drawn_all.depth)
    assert set(np.unique(culled.instance)) == {0, 1, 11}  # the floor, the walker in view
    # The third walker's shadow is in the picture: without the walker the image differs.
    renderer.set_world_state(WorldState(tick=1, sim_time_s=0.0, entities={k: v for k, v in walkers.items() if k != "shadow_only"}))
    alone = renderer.render(VIEW, frozenset({RenderPass.RGB}), quality)
    assert np.abs(alone.rgb.astype(int) - culled.rgb).sum(axis=2).astype(bool).sum() > 20
