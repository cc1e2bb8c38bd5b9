"""Per-object ground truth without Blender: the geometry against independent references
(ray casting a box, OpenCV's projectPoints, analytic projections), and its place in the
frame header. The same checks on real renders are in tests/blender/test_ground_truth_render.py."""

import math

import cv2
import numpy as np
import pytest

import scenes
from mss_client import geometry
from mss_client import protocol as p
from mss_client.decoding import decode_frame
from mss_client.semantics import CLASS_BY_NAME
from mss_server.ground_truth import GroundTruth, rasterise_pieces
from mss_server.renderer import CameraView, RenderPass
from mss_server.world import EntityState, WorldState
from scenes import templates
from scenes.spec import Box, EntityPart, SceneEntity, SceneSpec
from tests.test_service import Harness

W, H, FOV = 64, 48, 90.0  # f = 32 px, cx = 31.5, cy = 23.5
SIZE = (2.0, 1.5, 1.0)  # the test box: length, width, height


def _spec() -> SceneSpec:
    box = EntityPart(shape=Box(size_m=SIZE), offset_m=(0.0, 0.0, SIZE[2] / 2))
    return SceneSpec(name="gt", description="one box entity and one person", objects=[], templates=[templates.person()],
                     entities=[SceneEntity(name="box", class_name="car", parts=[box], instance_id=5),
                               SceneEntity(name="walker", class_name="person", template="person", instance_id=6)])


def _state(entities: dict[str, tuple], tick: int = 1) -> WorldState:
    """entities: name → (position, yaw_deg[, joints])."""
    states = {}
    for name, (position, yaw_deg, *joints) in entities.items():
        c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
        pose = geometry.pose(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), position)
        iid, cls, template = (5, "car", "box") if name == "box" else (6, "person", "person")
        states[name] = EntityState(name, iid, cls, pose, np.zeros(3), template=template, joints=joints[0] if joints else {})
    return WorldState(tick=tick, sim_time_s=0.1 * tick, entities=states)


def _view(position=(0.0, 0.0, 0.5), pan_deg=0.0, tilt_deg=0.0, width_px=W, height_px=H, fov_deg=FOV) -> CameraView:
    T = geometry.pose(geometry.rotation_from_pan_tilt_roll(pan_deg, tilt_deg), position)
    return CameraView(name="cam", width_px=width_px, height_px=height_px, fov_deg=fov_deg, world_from_camera=T)


def _ray_cast_box(view: CameraView, centre, yaw_deg, size) -> np.ndarray:
    """Pixels whose centre's ray meets the box at a depth within [near, far] (slab method)."""
    K = view.K
    rays_cam = geometry.pixel_rays(K, geometry.pixel_grid(view.width_px, view.height_px))  # depth 1 along each
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    box_from_world = geometry.invert_pose(geometry.pose(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), centre))
    box_from_cam = box_from_world @ view.world_from_camera
    origin = box_from_cam[:3, 3]
    direction = rays_cam @ box_from_cam[:3, :3].T
    half = np.asarray(size) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t_a, t_b = (-half - origin) / direction, (half - origin) / direction
    t_near = np.nanmax(np.minimum(t_a, t_b), axis=1)
    t_far = np.nanmin(np.maximum(t_a, t_b), axis=1)
    hit = np.maximum(t_near, view.near_m) <= np.minimum(t_far, view.far_m)
    return hit.reshape(view.height_px, view.width_px)


def _instance_of(gt: GroundTruth, view: CameraView, state: WorldState, names) -> np.ndarray:
    """An instance pass with each named entity's silhouette drawn in order (later ones in front)."""
    instance = np.zeros((view.height_px, view.width_px), np.uint32)
    for name in names:
        instance[gt.silhouette(view, state, name)] = state.entities[name].instance_id
    return instance


def test_pieces_cover_exactly_the_pixels_whose_centres_they_contain():
    rng = np.random.default_rng(1)
    v, u = np.mgrid[0:H, 0:W]
    # 60 random triangles (pieces given by their edges) of three items, one pass for all.
    triangles = rng.uniform([-8, -8], [W + 8, H + 8], (60, 3, 2))
    triangles[:4] = np.round(triangles[:4])  # edges along pixel rows and through pixel centres too
    segments = np.concatenate([np.column_stack([t, np.roll(t, -1, axis=0)]) for t in triangles])
    piece_item = np.arange(60) % 3
    rois = [(0, 0, W, H), (10, 7, 40, 27), (0, 0, W, H)]
    canvases = rasterise_pieces(segments, np.repeat(np.arange(60), 3), piece_item, rois)
    for item, (x0, y0, x1, y1) in enumerate(rois):
        expected = np.zeros((H, W), bool)
        for t in triangles[piece_item == item]:
            sides = np.array([(b[0] - a[0]) * (v - a[1]) - (b[1] - a[1]) * (u - a[0]) for a, b in zip(t, np.roll(t, -1, axis=0))])
            expected |= (sides >= 0).all(axis=0) | (sides <= 0).all(axis=0)
        assert np.array_equal(canvases[item], expected[y0:y1, x0:x1])
        assert 0 < canvases[item].sum() < canvases[item].size


def test_a_box_face_on_projects_to_the_analytic_square():
    gt = GroundTruth(_spec())
    state = _state({"box": ((10.0, 0.0, 0.0), 0.0)})
    view = _view()
    (truth,) = gt.objects(view, state, _instance_of(gt, view, state, ["box"]))
    # Near face at x = 9: half-extents 32·0.75/9 = 2.67 px (y) and 32·0.5/9 = 1.78 px (z) about (31.5, 23.5).
    hu, hv = 32 * 0.75 / 9, 32 * 0.5 / 9
    assert truth.amodal_box_px == pytest.approx((31.5 - hu, 23.5 - hv, 31.5 + hu, 23.5 + hv))
    cols = [c for c in range(W) if abs(c - 31.5) <= hu]
    rows = [r for r in range(H) if abs(r - 23.5) <= hv]
    assert truth.box_px == (cols[0], rows[0], cols[-1] + 1, rows[-1] + 1)
    assert truth.silhouette_px == truth.visible_px == len(cols) * len(rows)
    assert truth.visible_fraction == 1.0 and truth.truncation == 0.0
    assert truth.center_m == pytest.approx((10.0, 0.0, 0.5)) and truth.size_m == pytest.approx(SIZE)
    assert truth.foot_m == pytest.approx((10.0, 0.0, 0.0)) and truth.yaw_deg == pytest.approx(0.0)
    assert (truth.instance_id, truth.name, truth.class_name, truth.class_id) == (5, "box", "car", CLASS_BY_NAME["car"].id)


@pytest.mark.parametrize("seed", range(12))
def test_silhouettes_equal_a_ray_cast_of_the_box_for_any_pose_even_across_the_near_plane(seed):
    rng = np.random.default_rng(seed)
    gt = GroundTruth(_spec())
    # Some boxes far, some beside the camera, some cut by the near plane (the camera at x 0).
    position = rng.uniform([-1.5, -3.0, -0.3], [12.0, 3.0, 0.3])
    yaw = float(rng.uniform(-180, 180))
    state = _state({"box": (position, yaw)})
    view = _view(pan_deg=float(rng.uniform(-20, 20)), tilt_deg=float(rng.uniform(-20, 20)))
    expected = _ray_cast_box(view, position + [0, 0, SIZE[2] / 2], yaw, SIZE)
    silhouette = gt.silhouette(view, state, "box")
    # Pixel centres within float rounding of an edge may fall either way.
    assert np.count_nonzero(silhouette != expected) <= max(2, expected.sum() // 500)
    objects = gt.objects(view, state, _instance_of(gt, view, state, ["box"]))
    if not expected.any():
        assert objects == []
    else:
        (truth,) = objects
        assert abs(truth.silhouette_px - expected.sum()) <= max(2, expected.sum() // 500)
        assert all(math.isfinite(a) for a in truth.amodal_box_px)


def test_the_3d_centre_projected_by_opencv_lands_in_the_mask_and_the_box_is_the_masks():
    gt = GroundTruth(_spec())
    state = _state({"box": ((9.0, 1.0, 0.0), 35.0), "walker": ((6.0, -1.5, 0.0), -60.0, {"left_hip": 0.4, "right_hip": -0.4})})
    view = _view(position=(0.0, 0.0, 1.2), tilt_deg=-5.0)
    instance = _instance_of(gt, view, state, ["box", "walker"])
    objects = gt.objects(view, state, instance)
    assert {o.name for o in objects} == {"box", "walker"}
    camera_from_world = geometry.invert_pose(view.world_from_camera)
    rvec, _ = cv2.Rodrigues(camera_from_world[:3, :3])
    for o in objects:
        uv, _ = cv2.projectPoints(np.array([o.center_m]), rvec, camera_from_world[:3, 3], view.K, np.zeros(5))
        u, v = np.round(uv.ravel()).astype(int)
        assert instance[v, u] == o.instance_id
        rows, cols = np.nonzero(instance == o.instance_id)
        assert o.box_px == (cols.min(), rows.min(), cols.max() + 1, rows.max() + 1)


def test_a_walkers_box_follows_its_swinging_legs():
    gt = GroundTruth(_spec())
    view = _view()
    still = _state({"walker": ((5.0, 0.0, 0.0), 0.0)}, tick=1)
    walking = _state({"walker": ((5.0, 0.0, 0.0), 0.0, {"left_hip": 0.5, "right_hip": -0.5})}, tick=2)
    (a,) = gt.objects(view, still, _instance_of(gt, view, still, ["walker"]))
    (b,) = gt.objects(view, walking, _instance_of(gt, view, walking, ["walker"]))
    assert b.size_m[0] > a.size_m[0] + 0.5  # legs apart: longer along its heading
    assert b.size_m[2] < a.size_m[2]  # and a little lower
    for o in (a, b):  # the foot point: the bottom centre of the box (the template's soles are 4.5 cm up)
        assert o.foot_m == pytest.approx((*o.center_m[:2], o.center_m[2] - o.size_m[2] / 2))
    assert a.foot_m[2] == pytest.approx(0.045, abs=1e-6)


def test_an_object_behind_the_camera_is_not_listed():
    gt = GroundTruth(_spec())
    state = _state({"box": ((-6.0, 0.0, 0.0), 0.0)})
    view = _view()
    assert gt.objects(view, state, np.zeros((H, W), np.uint32)) == []
    assert not gt.silhouette(view, state, "box").any()


def test_an_object_cut_by_the_near_plane_is_clipped_there():
    gt = GroundTruth(_spec())
    # Beside and around the camera: from 1 m behind to 1 m in front, 0.25 … 1.75 m to its right.
    state = _state({"box": ((0.0, -1.0, 0.0), 0.0)})
    view = _view()
    instance = _instance_of(gt, view, state, ["box"])
    (truth,) = gt.objects(view, state, instance)
    expected = _ray_cast_box(view, (0.0, -1.0, 0.5), 0.0, SIZE)
    assert abs(truth.silhouette_px - expected.sum()) <= 2 and truth.visible_px == truth.silhouette_px
    assert all(math.isfinite(a) for a in truth.amodal_box_px)
    # Its near end would project far off to the right: the amodal box is its part in the view frustum.
    x0, y0, x1, y1 = truth.amodal_box_px
    assert -0.5 <= x0 and x1 == W - 0.5 and -0.5 <= y0 < y1 <= H - 0.5
    ys, xs = np.nonzero(expected)
    assert x0 <= xs.min() and y0 <= ys.min() and y1 >= ys.max()  # it still holds every pixel of it
    assert 0.9 < truth.truncation < 1.0 and truth.box_px[2] == W


def test_visible_fraction_is_visible_over_silhouette_pixels_even_where_the_render_disagrees():
    gt = GroundTruth(_spec())
    state = _state({"box": ((6.0, 0.0, 0.0), 0.0)})
    view = _view()
    instance = _instance_of(gt, view, state, ["box"])
    ys, xs = np.nonzero(instance)
    instance[ys.min() - 1, xs.min():xs.max() + 1] = 5  # a row the render drew that the model does not cover
    (truth,) = gt.objects(view, state, instance)
    assert truth.visible_px == np.count_nonzero(instance == 5) and truth.silhouette_px >= truth.visible_px
    assert truth.visible_fraction == truth.visible_px / truth.silhouette_px == 1.0
    instance[ys.min():ys.min() + 3] = 0  # now three rows hidden: exactly the fraction counted
    (truth,) = gt.objects(view, state, instance)
    assert truth.visible_fraction == truth.visible_px / truth.silhouette_px < 1.0


def test_truncation_at_the_image_edge_matches_a_wider_camera():
    gt = GroundTruth(_spec())
    state = _state({"box": ((10.0, 9.8, 0.0), 20.0)})  # across the left edge of the image (45° off the axis)
    view = _view()
    (truth,) = gt.objects(view, state, _instance_of(gt, view, state, ["box"]))
    assert truth.box_px[0] == 0 and truth.amodal_box_px[0] < -0.5
    # The same focal length and centre over an image 2·pad wider: columns pad … pad + W are `view`.
    pad = 40
    wide = _view(width_px=W + 2 * pad, fov_deg=math.degrees(2 * math.atan((W + 2 * pad) / 2 / 32.0)))
    assert wide.K[0, 0] == pytest.approx(32.0)
    whole = gt.silhouette(wide, state, "box")
    assert whole[:, 0].sum() == 0 and whole[:, -1].sum() == 0  # all of it in the wide image
    assert np.array_equal(whole[:, pad:pad + W], gt.silhouette(view, state, "box"))
    expected = 1 - whole[:, pad:pad + W].sum() / whole.sum()
    assert 0.2 < expected < 0.8
    assert truth.truncation == pytest.approx(expected, abs=0.05)


def test_truncation_is_within_half_a_percent_of_the_exact_area_small_or_large():
    """Against the exact area (shapely) of the box's projection, a convex polygon: boxes a few
    pixels to hundreds across the image's edges (measured on a raster scaled to
    _TRUNCATION_PX, up for the small ones, whose own pixels would be too coarse)."""
    import shapely

    gt = GroundTruth(_spec())
    view = _view()
    image = shapely.box(-0.5, -0.5, W - 0.5, H - 0.5)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(100):
        d = rng.uniform(3.0, 80.0)
        bearing = rng.choice([-1, 1]) * rng.uniform(30.0, 60.0)  # about the image's side edges (±45°)
        centre = (d * math.cos(math.radians(bearing)), d * math.sin(math.radians(bearing)), rng.uniform(-2.0, 1.0))
        state = _state({"box": (centre, rng.uniform(0, 360))})
        truths = gt.objects(view, state, _instance_of(gt, view, state, ["box"]))
        if not truths:
            continue
        pose = state.entities["box"].world_from_entity
        lo, hi = np.array([-SIZE[0] / 2, -SIZE[1] / 2, 0.0]), np.array([SIZE[0] / 2, SIZE[1] / 2, SIZE[2]])
        corners = np.array([[hi[k] if i >> k & 1 else lo[k] for k in range(3)] for i in range(8)])
        cam = (corners @ pose[:3, :3].T + pose[:3, 3] - view.world_from_camera[:3, 3]) @ view.world_from_camera[:3, :3]
        if cam[:, 2].min() < view.near_m:
            continue
        uv = (cam @ view.K.T)[:, :2] / cam[:, 2:]
        hull = shapely.MultiPoint(uv).convex_hull
        exact = 1.0 - hull.intersection(image).area / hull.area
        assert truths[0].truncation == pytest.approx(exact, abs=0.005), (centre, hull.bounds)
        checked += exact > 0.0
    assert checked >= 15


def test_a_fully_occluded_object_is_listed_with_no_box():
    gt = GroundTruth(_spec())
    state = _state({"box": ((10.0, 0.0, 0.0), 0.0), "walker": ((4.0, 0.0, 0.0), 0.0)})
    view = _view()
    instance = np.full((H, W), 99, np.uint32)  # a wall in front of everything
    objects = {o.name: o for o in gt.objects(view, state, instance)}
    assert set(objects) == {"box", "walker"}
    for o in objects.values():
        assert o.box_px is None and o.visible_px == 0 and o.visible_fraction == 0.0 and o.silhouette_px > 0


def test_ids_and_3d_truth_are_the_same_in_every_camera():
    gt = GroundTruth(_spec())
    state = _state({"box": ((10.0, 0.0, 0.0), 10.0), "walker": ((8.0, 2.0, 0.0), 90.0)})
    views = [_view(), _view(position=(10.0, -12.0, 3.0), pan_deg=90.0, tilt_deg=-10.0)]
    seen = [{o.instance_id: o for o in gt.objects(v, state, _instance_of(gt, v, state, ["box", "walker"]))} for v in views]
    assert set(seen[0]) == set(seen[1]) == {5, 6}
    for iid in (5, 6):
        a, b = seen[0][iid], seen[1][iid]
        assert (a.name, a.center_m, a.size_m, a.yaw_deg, a.foot_m) == (b.name, b.center_m, b.size_m, b.yaw_deg, b.foot_m)
        assert a.box_px != b.box_px


def test_frame_headers_carry_ground_truth_and_the_instance_pass_only_when_asked():
    h = Harness()
    h.create(name="a", position_m=(-24.0, -18.0, 7.0), look_at_m=(0.0, 2.0, 2.0), width_px=64, height_px=48)
    h.create(name="b", position_m=(-24.0, -18.0, 7.0), look_at_m=(0.0, 2.0, 2.0), width_px=64, height_px=48, ground_truth=False)
    h.frame()
    calls = {view.name: passes for view, passes, _ in h.renderer.calls}
    assert calls["a"] == {RenderPass.RGB, RenderPass.INSTANCE} and calls["b"] == {RenderPass.RGB}
    header, parts = h.sink.buffer.get("a")
    assert [i.name for i in header.passes] == ["rgb"] and len(parts) == 1  # the instance pass is not sent
    assert header.dist_coeffs == [0.0] * 5
    bus = next(o for o in header.objects if o.name == "bus")
    # The fake renderer's instance pass holds only id 7 (scenery): the bus is in view but hidden.
    assert bus.instance_id == h.spec.entity("bus").instance_id and bus.box_px is None and bus.silhouette_px > 0
    assert h.sink.buffer.get("b")[0].objects == []
    frame = decode_frame(header, parts)
    assert frame.objects == header.objects and frame.object(bus.instance_id) == bus and frame.object(12345) is None
    assert frame.dist_coeffs.shape == (5,) and np.allclose(frame.camera_from_world @ frame.world_from_camera, np.eye(4))
    # The header's schema round-trips through JSON.
    assert p.FrameHeader.model_validate_json(header.model_dump_json()) == header


def test_every_template_and_scene_entity_has_a_model():
    spec = scenes.load("test")
    gt = GroundTruth(spec)
    assert {"bus", "walker", "drone"} <= set(gt.models)
    assert {t().name for t in templates.ALL} <= set(GroundTruth(_spec_with_all_templates()).models)


def _spec_with_all_templates() -> SceneSpec:
    return SceneSpec(name="all", description="every template", objects=[], templates=[t() for t in templates.ALL])


def test_objects_rasterised_in_small_batches_are_the_same(monkeypatch):
    from mss_server import ground_truth

    gt = GroundTruth(_spec())
    state = _state({"box": ((9.0, 1.0, 0.0), 35.0), "walker": ((6.0, -1.5, 0.0), -60.0, {"left_hip": 0.4})})
    view = _view(position=(0.0, 0.0, 1.2))
    instance = _instance_of(gt, view, state, ["box", "walker"])
    whole = gt.objects(view, state, instance)
    monkeypatch.setattr(ground_truth, "_BATCH_PX", 10)  # one object per batch
    assert gt.objects(view, state, instance) == whole and len(whole) == 2
