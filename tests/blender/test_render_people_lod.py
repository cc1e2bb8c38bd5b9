"""With the level of detail on (PeoplePool.level_of_detail, the default), people far from every
camera of a render call are drawn by their far stand-in (PersonModel.far): textured, the same
silhouette within a pixel, the full mesh again after the call and for near cameras; and the
frame says whom it drew so (RenderOutput.coarse_ids), so ground truth measures exactly that mesh."""

from __future__ import annotations

import numpy as np

from mss_client import geometry
from mss_server.blender import people as blender_people
from mss_server.ground_truth import GroundTruth
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import EntityState, WorldState
from scenes import people
from scenes.people import gait
from scenes.spec import Lighting, Plane, SceneObject, SceneSpec

IDENTITY = people.identity_for(5, "person.2")
PASSES = frozenset({RenderPass.RGB, RenderPass.INSTANCE})


def _view(distance_m: float, width_px: int, height_px: int) -> CameraView:
    return CameraView(name=f"cam_{distance_m}", width_px=width_px, height_px=height_px, fov_deg=15.0,
                      world_from_camera=geometry.look_at(eye_m=[-distance_m, 0.0, 1.0], target_m=[0.0, 0.0, 0.9]))


def _load(renderer) -> tuple[SceneSpec, WorldState]:
    spec = SceneSpec(name="lod_test", description="one walker", lighting=Lighting(sun_elevation_deg=45.0),
                     objects=[SceneObject(name="floor", shape=Plane(size_m=(30.0, 30.0)), class_name="sidewalk", color_rgb=(120, 120, 120))])
    model = people.person_model(IDENTITY)
    pose = np.eye(4)
    pose[:3, :3] = [[-1, 0, 0], [0, -1, 0], [0, 0, 1]]  # facing the camera
    walker = EntityState("walker", 40, "person", pose, np.zeros(3), template=people.template_name(IDENTITY),
                         joints=gait.walk(0.4, 1.3, model.legs))
    state = WorldState(tick=0, sim_time_s=0.0, entities={"walker": walker})
    renderer.load_scene(spec)
    renderer._pool.people.level_of_detail = True
    renderer.set_world_state(state)
    return spec, state


def _render(renderer, view: CameraView, level_of_detail: bool):
    pool = renderer._pool.people
    pool.level_of_detail = level_of_detail
    return renderer.render(view, PASSES, RenderQuality(engine="workbench"))


def test_a_far_person_is_drawn_coarse_within_a_pixel_of_the_full_mesh(renderer):
    _load(renderer)
    far = _view(12.0, 64, 80)  # about 35 px tall
    pool = renderer._pool.people
    person = pool.active["walker"]
    renderer._pool.cull([far])
    assert pool.far == [person] and person.obj.data is person.far_mesh
    faces_far, faces_full = len(person.far_mesh.polygons), len(person.mesh.polygons)
    assert faces_far <= 0.35 * faces_full and "UVMap" in person.far_mesh.uv_layers
    renderer._pool.uncull()
    assert person.obj.data is person.mesh
    coarse, full = _render(renderer, far, True), _render(renderer, far, False)
    assert person.obj.data is person.mesh  # the full mesh again after the call
    a, b = coarse.instance == 40, full.instance == 40
    assert b.sum() > 150
    assert (a & b).sum() / (a | b).sum() > 0.9  # the same silhouette but for edge pixels
    ya, xa = np.nonzero(a)
    yb, xb = np.nonzero(b)
    assert max(abs(xa.min() - xb.min()), abs(xa.max() - xb.max()), abs(ya.min() - yb.min()), abs(ya.max() - yb.max())) <= 1
    # Textured like the full mesh: the same colours inside the body, not one flat colour.
    inside = a & b
    assert np.abs(coarse.rgb[inside].mean(axis=0) - full.rgb[inside].mean(axis=0)).max() < 6
    assert coarse.rgb[inside].std(axis=0).mean() > 12


def test_a_near_camera_or_any_near_camera_of_a_batch_gets_the_full_mesh(renderer):
    _load(renderer)
    pool = renderer._pool.people
    near, far = _view(3.0, 96, 160), _view(12.0, 64, 80)
    assert blender_people.screen_size_px(np.zeros((1, 8, 3)) + [[0, 0, 0.9]], [near])[0] == 0.0  # a point has no size
    renderer._pool.cull([near])
    assert pool.far == []
    renderer._pool.cull([far, near])  # one multi-view call: the nearest view decides
    assert pool.far == []
    renderer._pool.cull([far])
    assert len(pool.far) == 1
    renderer._pool.uncull()


def test_ground_truth_measures_the_mesh_each_frame_drew(renderer):
    spec, state = _load(renderer)
    renderer.load_scene(spec)  # a fresh pool: the default
    renderer.set_world_state(state)
    far, near = _view(12.0, 128, 160), _view(6.0, 128, 160)  # the walker ~70 px tall (drawn coarse), ~140 px
    gt = GroundTruth(spec)
    labels = frozenset({RenderPass.INSTANCE})
    out = renderer.render(far, labels, RenderQuality(engine="workbench"))
    assert out.coarse_ids == {40}
    mask = out.instance == 40
    # Two pixel centres lie within 0.001 px of the stand-in's outline, closer than the GPU's
    # 1/256-px vertex snapping decides: they are the only difference.
    off_coarse = np.count_nonzero(gt.silhouette(far, state, "walker", coarse=True) ^ mask)
    off_full = np.count_nonzero(gt.silhouette(far, state, "walker") ^ mask)
    assert off_coarse <= 2 and off_full >= 20, (off_coarse, off_full)
    (truth,) = gt.objects(far, state, out.instance, out.coarse_ids)
    assert truth.visible_px == mask.sum() and truth.silhouette_px - truth.visible_px <= off_coarse  # nothing hides the walker
    # One multi-view call with a near camera draws the full mesh for both, and says so.
    outs = renderer.render_many([(far, labels, RenderQuality()), (near, labels, RenderQuality())])
    assert [o.coarse_ids for o in outs] == [frozenset(), frozenset()]
    np.testing.assert_array_equal(gt.silhouette(far, state, "walker"), outs[0].instance == 40)
    (truth,) = gt.objects(near, state, outs[1].instance, outs[1].coarse_ids)
    assert truth.visible_px == truth.silhouette_px


def test_a_cameras_rgb_and_labels_draw_the_same_mesh_whatever_shares_their_calls(renderer):
    """The far camera's RGB renders alone (no other RGB job) while its labels share a call
    with a near camera's: the stand-in is chosen over all the instant's views, so both of
    its passes draw the full mesh, as the near camera needs it."""
    spec, state = _load(renderer)
    renderer.load_scene(spec)
    renderer.set_world_state(state)
    far, near = _view(12.0, 128, 160), _view(6.0, 128, 160)
    rgb_labels, labels = frozenset({RenderPass.RGB, RenderPass.INSTANCE}), frozenset({RenderPass.INSTANCE})
    q = RenderQuality(engine="workbench")
    out_far, out_near = renderer.render_many([(far, rgb_labels, q), (near, labels, q)])
    assert out_far.coarse_ids == out_near.coarse_ids == frozenset()
    renderer._pool.people.level_of_detail = False
    full = renderer.render(far, rgb_labels, q)
    np.testing.assert_array_equal(out_far.rgb, full.rgb)  # the full mesh in the RGB pass too
    np.testing.assert_array_equal(out_far.instance, full.instance)
    renderer._pool.people.level_of_detail = True
    (alone,) = renderer.render_many([(far, rgb_labels, q)])  # alone, the far camera's people are drawn coarse
    assert alone.coarse_ids == {40} and not np.array_equal(alone.rgb, full.rgb)
