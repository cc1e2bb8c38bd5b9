"""Ground truth on real renders of the `test` scene, through the service: the K, pose and
objects a client receives in each frame header against the frame's own instance pass."""

import math

import cv2
import numpy as np
import pytest

import scenes
from mss_client import geometry
from mss_client import protocol as p
from mss_client.decoding import decode_frame
from mss_server.world import World
from tests.test_service import Harness

W, H = 160, 120


@pytest.fixture
def served(renderer):
    """A service on the real renderer; ``frames(n)`` advances n instants and returns, per
    instant, {camera: decoded frame}."""
    renderer.load_scene(scenes.load("test"))
    h = Harness(renderer=renderer)

    def frames(n: int) -> list[dict[str, object]]:
        instants = []
        for _ in range(n):
            (done,) = h.frame()
            assert isinstance(done, p.FrameDone), done
            instants.append({f.camera: decode_frame(*h.sink.buffer.get(f.camera, f.seq)) for f in done.frames})
        return instants

    h.frames = frames
    return h


def _camera(h, name, position, look_at=None, pan_tilt=None, width_px=W, height_px=H, fov_deg=60.0, **extra):
    fields = dict(name=name, type="mobile", position_m=position, width_px=width_px, height_px=height_px, fov_deg=fov_deg,
                  passes=["instance"], fps=10, **extra)
    if look_at is not None:
        fields["look_at_m"] = look_at
    else:
        fields["pan_deg"], fields["tilt_deg"] = pan_tilt
    reply = h.create(**fields)
    assert isinstance(reply, p.CameraCreated), reply


def _opencv_extrinsics(frame):
    camera_from_world = frame.camera_from_world
    rvec, _ = cv2.Rodrigues(camera_from_world[:3, :3])
    return rvec, camera_from_world[:3, 3]


def _project(frame, point_m) -> np.ndarray:
    rvec, tvec = _opencv_extrinsics(frame)
    uv, _ = cv2.projectPoints(np.array([point_m], dtype=float), rvec, tvec, frame.K, frame.dist_coeffs)
    return uv.reshape(2)


def _around_the_corner(h):
    # Three views of the street corner from different sides (the scene's corner, street and top cameras).
    _camera(h, "corner_view", (-24.0, -18.0, 7.0), look_at=(0.0, 2.0, 2.0))
    _camera(h, "street_view", (22.0, -4.5, 4.0), look_at=(-5.0, 0.0, 1.5), fov_deg=70.0)
    _camera(h, "top_view", (0.0, 0.0, 45.0), pan_tilt=(90.0, -90.0))


def test_centres_project_into_their_masks_and_tight_boxes_are_the_masks_boxes(served):
    _around_the_corner(served)
    checked = set()
    for instant in served.frames(6)[::2]:
        for frame in instant.values():
            instance = frame["instance"]
            entity_ids = {e["instance_id"] for e in frame.header.entities}
            listed = {o.instance_id for o in frame.objects}
            # Every entity the instance pass shows is listed, once.
            assert entity_ids & set(np.unique(instance).tolist()) <= listed and len(listed) == len(frame.objects)
            for o in frame.objects:
                mask = instance == o.instance_id
                if o.box_px is None:
                    assert not mask.any()
                else:
                    rows, cols = np.nonzero(mask)
                    assert o.box_px == (cols.min(), rows.min(), cols.max() + 1, rows.max() + 1)
                    assert o.visible_px == mask.sum()
                # A centre can only land on its object's pixels where nothing hides it: every
                # object seen whole (nothing in front, nothing cut off) is checked.
                if o.visible_fraction == 1.0 and o.truncation == 0.0:
                    u, v = np.round(_project(frame, o.center_m)).astype(int)
                    assert mask[v, u], (frame.header.camera, o.name, (u, v), o.box_px)
                    checked.add(o.name)
    assert checked == {"bus", "walker", "drone"}


def test_the_silhouette_agrees_with_blender_where_nothing_hides_the_object(served):
    # From 45 m above nothing stands between the camera and the bus, walker or drone (the
    # drone flies over the south side, away from the bus's lane at these instants).
    _camera(served, "top_view", (0.0, 0.0, 45.0), pan_tilt=(90.0, -90.0))
    counts = []
    for instant in served.frames(4):
        for o in instant["top_view"].objects:
            counts.append((o.name, o.visible_px, o.silhouette_px))
    assert {name for name, _, _ in counts} == {"bus", "walker", "drone"}
    for name, visible, silhouette in counts:
        assert abs(visible - silhouette) <= max(1, 0.01 * silhouette), (name, visible, silhouette)


def test_two_synchronized_cameras_triangulate_the_moving_bus_within_one_percent(served):
    """The served K and poses of two frames of one tick, with OpenCV: the bus's centre seen at
    its projection in each image (checked to be bus pixels) triangulates back to the centre."""
    _camera(served, "west", (-24.0, -18.0, 7.0), look_at=(0.0, -2.5, 1.8))
    _camera(served, "east", (22.0, -14.0, 6.0), look_at=(0.0, -2.5, 1.8))
    instants = served.frames(5)
    bus_id = served.spec.entity("bus").instance_id
    centres = []
    for instant in instants:
        a, b = instant["west"], instant["east"]
        assert a.header.tick == b.header.tick and a.header.sim_time_s == b.header.sim_time_s
        oa, ob = a.object(bus_id), b.object(bus_id)
        assert oa.center_m == ob.center_m  # one world state for both cameras
        observed = []
        for frame, o in ((a, oa), (b, ob)):
            uv = _project(frame, o.center_m)
            u, v = np.round(uv).astype(int)
            assert frame["instance"][v, u] == bus_id  # the point observed is on the bus in this image
            observed.append(uv.reshape(2, 1))
        P = [f.K @ f.camera_from_world[:3] for f in (a, b)]
        X = cv2.triangulatePoints(P[0], P[1], observed[0], observed[1])
        X = (X[:3] / X[3]).ravel()
        range_m = np.linalg.norm(np.array(oa.center_m) - a.world_from_camera[:3, 3])
        assert np.linalg.norm(X - oa.center_m) < 0.01 * range_m
        centres.append(np.array(oa.center_m))
    assert np.linalg.norm(centres[-1] - centres[0]) > 2.0  # it moved (8 m/s, 0.4 s)


def test_two_synchronized_cameras_triangulate_the_moving_drone_from_its_pixels_within_one_percent(served):
    """Image evidence only: the centroid of the drone's pixels in each of two frames of one tick,
    triangulated with their served K and poses (the drone is small, so the centroids of its
    two silhouettes are nearly the projections of one point: its centre)."""
    drone = World(served.spec).state_at(0, 0.3).entities["drone"].world_from_entity[:3, 3]
    _camera(served, "a", (-30.0, -25.0, 5.0), look_at=tuple(drone), fov_deg=40.0)
    _camera(served, "b", (0.0, -30.0, 5.0), look_at=tuple(drone), fov_deg=40.0)
    drone_id = served.spec.entity("drone").instance_id
    centres = []
    for instant in served.frames(5):
        a, b = instant["a"], instant["b"]
        assert a.header.tick == b.header.tick
        centroids = []
        for frame in (a, b):
            rows, cols = np.nonzero(frame["instance"] == drone_id)
            assert len(rows) >= 10
            centroids.append(np.array([[cols.mean()], [rows.mean()]]))
        P = [f.K @ f.camera_from_world[:3] for f in (a, b)]
        X = cv2.triangulatePoints(P[0], P[1], centroids[0], centroids[1])
        X = (X[:3] / X[3]).ravel()
        truth = np.array(a.object(drone_id).center_m)
        range_m = np.linalg.norm(truth - a.world_from_camera[:3, 3])
        assert np.linalg.norm(X - truth) < 0.01 * range_m
        centres.append(truth)
    assert np.linalg.norm(centres[-1] - centres[0]) > 1.5  # it moved (5 m/s, 0.4 s)


def test_ids_match_across_cameras(served):
    _around_the_corner(served)
    for instant in served.frames(3):
        by_camera = {name: {o.instance_id: o for o in f.objects} for name, f in instant.items()}
        seen = [ids for ids in by_camera.values()]
        assert len({f.header.tick for f in instant.values()}) == 1
        names = {e.name: e.instance_id for e in served.spec.entities}
        for ids in seen:
            for iid, o in ids.items():
                assert names[o.name] == iid
        # The same entity in two cameras: one id and one 3-D box; its pixels carry that id in each.
        common = set(seen[0]) & set(seen[1])
        assert common
        for iid in common:
            a, b = by_camera["corner_view"][iid], by_camera["street_view"][iid]
            assert (a.name, a.center_m, a.size_m, a.yaw_deg) == (b.name, b.center_m, b.size_m, b.yaw_deg)
            for name in ("corner_view", "street_view"):
                o = by_camera[name][iid]
                if o.box_px is not None:
                    x0, y0, x1, y1 = o.box_px
                    assert (instant[name]["instance"][y0:y1, x0:x1] == iid).any()


def test_truncation_at_the_image_edge_matches_blenders_wider_view(served):
    # A narrow camera and a wide one with the same focal length and axis: the narrow image is
    # the wide one's central crop, and the bus lies across the narrow one's left edge.
    pad, f = 80, (W / 2) / math.tan(math.radians(30.0))
    wide_fov = math.degrees(2 * math.atan((W + 2 * pad) / 2 / f))
    target = np.array([-4.2, -2.5, 1.8])  # the bus at the first instant (0.1 s)
    eye = np.array([-20.0, -20.0, 10.0])  # south-west, clear of building_c
    pan, tilt, _ = geometry.pan_tilt_roll_from_rotation(geometry.look_at(eye, target)[:3, :3])
    pan -= math.degrees(math.atan((W / 2) / f))  # turn right by half the narrow view: the bus at its left edge
    _camera(served, "narrow", tuple(eye), pan_tilt=(pan, tilt))
    _camera(served, "wide", tuple(eye), pan_tilt=(pan, tilt), width_px=W + 2 * pad, fov_deg=wide_fov)
    (instant,) = served.frames(1)
    bus_id = served.spec.entity("bus").instance_id
    narrow, wide = instant["narrow"], instant["wide"]
    assert narrow.K[0, 0] == pytest.approx(wide.K[0, 0])
    o, o_wide = narrow.object(bus_id), wide.object(bus_id)
    assert o_wide.truncation == 0.0 and o_wide.visible_fraction == 1.0  # all of it seen in the wide view
    whole = wide["instance"] == bus_id
    assert np.array_equal(whole[:, pad:pad + W], narrow["instance"] == bus_id)
    expected = 1 - whole[:, pad:pad + W].sum() / whole.sum()
    assert 0.2 < expected < 0.8 and o.box_px[0] == 0 and o.amodal_box_px[0] < 0
    assert o.truncation == pytest.approx(expected, abs=0.02)


def test_an_object_behind_the_camera_or_cut_by_its_near_plane(served):
    bus_id = served.spec.entity("bus").instance_id
    # Looking away from the bus (it is 10 m behind): not listed, no pixels.
    _camera(served, "away", (5.0, -2.5, 2.0), pan_tilt=(0.0, 0.0))
    # Standing beside the bus's rear, looking along it: the bus runs from behind the camera to
    # 9 m ahead, so its silhouette is cut at the near plane.
    _camera(served, "beside", (-9.0, -0.8, 1.5), pan_tilt=(0.0, 0.0), fov_deg=90.0)
    (instant,) = served.frames(1)
    away, beside = instant["away"], instant["beside"]
    assert away.object(bus_id) is None and not (away["instance"] == bus_id).any()
    o = beside.object(bus_id)
    mask = beside["instance"] == bus_id
    assert o is not None and o.truncation > 0.3 and all(math.isfinite(a) for a in o.amodal_box_px)
    assert o.visible_px == mask.sum() and abs(o.silhouette_px - o.visible_px) <= max(2, 0.01 * o.visible_px)


def test_a_fully_occluded_object_has_no_box(served):
    # Behind building_c, looking at the bus: the building hides it completely.
    _camera(served, "hidden", (0.0, -26.0, 2.0), look_at=(-4.2, -2.5, 1.5))
    (instant,) = served.frames(1)
    o = instant["hidden"].object(served.spec.entity("bus").instance_id)
    assert o is not None and o.silhouette_px > 100
    assert o.box_px is None and o.visible_px == 0 and o.visible_fraction == 0.0
