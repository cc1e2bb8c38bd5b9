"""Camera math at ordinary and extreme settings, checked against OpenCV where it has the same thing."""

import math

import cv2
import numpy as np
import pytest

from mss_client import geometry as g


@pytest.mark.parametrize("fov_deg", [1.0, 30.0, 60.0, 90.0, 120.0, 170.0])
@pytest.mark.parametrize("size", [(16, 16), (32, 24), (640, 480), (3840, 2160)])
def test_intrinsics_round_trip(fov_deg, size):
    w, h = size
    K = g.intrinsics_from_fov(w, h, fov_deg)
    assert np.all(np.isfinite(K))
    assert K[0, 0] == K[1, 1] > 0
    assert (K[0, 2], K[1, 2]) == ((w - 1) / 2, (h - 1) / 2)
    assert g.fov_from_intrinsics(K, w) == pytest.approx(fov_deg, rel=1e-12)


@pytest.mark.parametrize("fov_deg", [1.0, 170.0])
def test_image_edges_are_at_half_the_fov(fov_deg):
    w, h = 3840, 2160
    K = g.intrinsics_from_fov(w, h, fov_deg)
    # The left edge of pixel 0 (u = -0.5) and the right edge of the last (u = w - 0.5).
    rays = g.pixel_rays(K, [[-0.5, (h - 1) / 2], [w - 0.5, (h - 1) / 2]])
    angles = np.degrees(np.arctan(rays[:, 0]))
    np.testing.assert_allclose(angles, [-fov_deg / 2, fov_deg / 2], rtol=1e-12)


@pytest.mark.parametrize("fov_deg", [0.0, -5.0, 180.0, 200.0, float("nan"), float("inf")])
def test_impossible_fov_is_refused(fov_deg):
    with pytest.raises(ValueError, match="fov_deg"):
        g.intrinsics_from_fov(640, 480, fov_deg)


def test_vertical_fov_follows_aspect():
    assert g.vertical_fov_deg(640, 640, 73.0) == pytest.approx(73.0)
    assert g.vertical_fov_deg(640, 480, 90.0) == pytest.approx(math.degrees(2 * math.atan(0.75)))


def _assert_rotation(R):
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_rest_pose_looks_along_x_with_z_up():
    R = g.rotation_from_pan_tilt_roll(0, 0, 0)
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-15)  # forward
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-15)  # image down = world down
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-15)  # right


def test_pan_tilt_roll_directions():
    # pan 90 looks along +Y; tilt up looks up; roll 90 makes the image's right point down.
    np.testing.assert_allclose(g.rotation_from_pan_tilt_roll(90, 0)[:, 2], [0, 1, 0], atol=1e-12)
    assert g.rotation_from_pan_tilt_roll(0, 30)[2, 2] == pytest.approx(math.sin(math.radians(30)))
    np.testing.assert_allclose(g.rotation_from_pan_tilt_roll(0, 0, 90)[:, 0], [0, 0, -1], atol=1e-12)


@pytest.mark.parametrize(
    "ptr",
    [(0, 0, 0), (45, 10, 5), (-170, -80, 179), (179.9, 89.0, -45), (10, -89.999, 0), (123, 60, -120)],
)
def test_pan_tilt_roll_round_trip(ptr):
    R = g.rotation_from_pan_tilt_roll(*ptr)
    _assert_rotation(R)
    back = g.pan_tilt_roll_from_rotation(R)
    np.testing.assert_allclose(g.rotation_from_pan_tilt_roll(*back), R, atol=1e-9)
    np.testing.assert_allclose(back, ptr, atol=1e-6)


@pytest.mark.parametrize("tilt", [90.0, -90.0])
@pytest.mark.parametrize("pan", [0.0, 37.0, -150.0])
def test_gimbal_lock_is_reported_as_pan(pan, tilt):
    R = g.rotation_from_pan_tilt_roll(pan, tilt, 0.0)
    p, t, r = g.pan_tilt_roll_from_rotation(R)
    assert (t, r) == (pytest.approx(tilt), 0.0)
    np.testing.assert_allclose(g.rotation_from_pan_tilt_roll(p, t, r), R, atol=1e-9)


def test_look_at_points_the_optical_axis_at_the_target():
    T = g.look_at([1, 2, 3], [11, -4, 0])
    _assert_rotation(T[:3, :3])
    f = np.array([10, -6, -3]) / np.linalg.norm([10, -6, -3])
    np.testing.assert_allclose(T[:3, 2], f, atol=1e-12)
    assert T[2, 0] == pytest.approx(0.0, abs=1e-12)  # no roll: the image's x stays horizontal
    assert T[2, 1] < 0  # image down points down


@pytest.mark.parametrize("target_z, tilt", [(-10.0, -90.0), (10.0, 90.0)])
def test_look_at_straight_down_and_up(target_z, tilt):
    T = g.look_at([5, 5, 0], [5, 5, target_z])
    _assert_rotation(T[:3, :3])
    np.testing.assert_allclose(T[:3, 2], [0, 0, np.sign(target_z)], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], g.rotation_from_pan_tilt_roll(0, tilt, 0), atol=1e-12)
    # Continuous with looking almost straight down along +X.
    near = g.look_at([5, 5, 0], [5 + 1e-6, 5, target_z])
    np.testing.assert_allclose(near[:3, :3], T[:3, :3], atol=1e-5)


def test_look_at_refuses_a_target_on_the_eye():
    with pytest.raises(ValueError, match="distinct"):
        g.look_at([1, 1, 1], [1, 1, 1])


def test_look_at_agrees_with_pan_tilt():
    T = g.look_at([0, 0, 0], [math.cos(0.5), math.sin(0.5), 0.3])
    pan, tilt, roll = g.pan_tilt_roll_from_rotation(T[:3, :3])
    assert pan == pytest.approx(math.degrees(0.5))
    assert tilt == pytest.approx(math.degrees(math.atan2(0.3, 1.0)))
    assert roll == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("origin_m", [(0.0, 0.0, 0.0), (10_000.0, -10_000.0, 300.0)])
@pytest.mark.parametrize("size, fov_deg", [((16, 16), 170.0), ((3840, 2160), 1.0), ((640, 480), 60.0)])
def test_project_unproject_round_trip_far_from_origin(origin_m, size, fov_deg):
    w, h = size
    K = g.intrinsics_from_fov(w, h, fov_deg)
    origin = np.array(origin_m)
    T = g.look_at(origin, origin + [50.0, 20.0, -5.0])
    uv = np.array([[0.0, 0.0], [w - 1.0, h - 1.0], [(w - 1) / 2, (h - 1) / 2], [w / 3, h / 5]])
    depth = np.array([0.1, 5.0, 100.0, 2000.0])
    points = g.unproject_pixels(K, T, uv, depth)
    uv2, depth2 = g.project_points(K, T, points)
    np.testing.assert_allclose(depth2, depth, rtol=1e-9)
    # Round-off grows with distance from the origin and with focal length; stay far below a pixel.
    np.testing.assert_allclose(uv2, uv, atol=1e-4)


def test_projection_matches_opencv():
    K = g.intrinsics_from_fov(640, 480, 75.0)
    T = g.look_at([3, -2, 1.5], [0, 0, 1])
    rng = np.random.default_rng(1)
    points = rng.uniform(-2, 2, size=(50, 3)) + [0, 0, 1]
    uv, depth = g.project_points(K, T, points)
    camera_from_world = g.invert_pose(T)
    rvec, _ = cv2.Rodrigues(camera_from_world[:3, :3])
    uv_cv, _ = cv2.projectPoints(points, rvec, camera_from_world[:3, 3], K, None)
    np.testing.assert_allclose(uv, uv_cv.reshape(-1, 2), atol=1e-9)
    assert np.all(depth > 0)


def test_points_behind_the_camera_have_no_pixel():
    K = g.intrinsics_from_fov(32, 24, 60)
    T = g.look_at([0, 0, 0], [1, 0, 0])
    uv, depth = g.project_points(K, T, [[-1.0, 0, 0], [0.0, 1.0, 0.0], [2.0, 0, 0]])
    assert depth[0] < 0 and depth[1] == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(uv[:2]).all() and np.isfinite(uv[2]).all()


def test_invert_pose_is_exact_inverse():
    T = g.pose(g.rotation_from_pan_tilt_roll(20, -30, 10), [1e4, 2e4, -5])
    np.testing.assert_allclose(g.invert_pose(T) @ T, np.eye(4), atol=1e-9)


def test_range_from_depth_on_a_sphere():
    K = g.intrinsics_from_fov(32, 24, 120)
    rays = g.pixel_rays(K, g.pixel_grid(32, 24))
    depth = (10.0 / np.linalg.norm(rays, axis=1)).reshape(24, 32)
    np.testing.assert_allclose(g.range_from_depth(K, depth), 10.0, rtol=1e-12)


@pytest.mark.parametrize("pan, tilt", [(0, 0), (30, -20), (-120, 75)])
def test_body_rotation_is_pan_tilt_without_the_camera_axes(pan, tilt):
    np.testing.assert_allclose(
        g.body_rotation(pan, tilt) @ g.rotation_from_pan_tilt_roll(0, 0), g.rotation_from_pan_tilt_roll(pan, tilt), atol=1e-12
    )
    # The body's forward (x) is the camera's optical axis.
    np.testing.assert_allclose(g.body_rotation(pan, tilt)[:, 0], g.rotation_from_pan_tilt_roll(pan, tilt)[:, 2], atol=1e-12)
