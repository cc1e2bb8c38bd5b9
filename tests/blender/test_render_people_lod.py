"""With the level of detail on (PeoplePool.level_of_detail), people far from every camera of a
render call are drawn by a decimated copy of their mesh: skinned like the full one, textured,
the same silhouette within a pixel, and the full mesh again after the call and for near cameras.
Off (the default), everyone is drawn by the full mesh that ground truth measures."""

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
    assert faces_far <= 0.35 * faces_full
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


def test_the_far_copy_is_skinned_like_the_full_mesh(renderer):
    _load(renderer)
    pool = renderer._pool.people
    person = pool.active["walker"]
    v, weight, mesh = pool._far_rest_of(person)
    assert np.allclose(weight.sum(axis=1), 1.0)
    model = person.model
    assert np.allclose(model.skinned(v, weight, {}), v, atol=1e-9)  # the rest pose is the decimated bind mesh
    # Posed, the coarse vertices stay on the full posed body (within the decimation's error).
    import trimesh
    from scipy.spatial import cKDTree

    pose = gait.walk(0.4, 1.3, model.legs)
    body = trimesh.Trimesh(model.posed(pose), model.faces, process=False)
    surface = trimesh.sample.sample_surface(body, 60000, seed=1)[0]  # points ~5 mm apart
    gap_m = cKDTree(surface).query(model.skinned(v, weight, pose))[0]
    assert np.percentile(gap_m, 95) < 0.012 and gap_m.max() < 0.04, (np.percentile(gap_m, 95), gap_m.max())
    assert "UVMap" in mesh.uv_layers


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


def test_by_default_a_far_person_is_drawn_by_the_mesh_ground_truth_measures(renderer):
    spec, state = _load(renderer)
    renderer.load_scene(spec)  # a fresh pool: the default
    renderer.set_world_state(state)
    far = _view(12.0, 64, 80)
    out = renderer.render(far, frozenset({RenderPass.INSTANCE}), RenderQuality(engine="workbench"))
    np.testing.assert_array_equal(GroundTruth(spec).silhouette(far, state, "walker"), out.instance == 40)
