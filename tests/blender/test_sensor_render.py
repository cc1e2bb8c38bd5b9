"""The camera as a sensor on real renders: lenses (OpenCV reads the served K and dist_coeffs
back), motion blur's streak length, a noisy frame's pass-through of labels."""

import math

import cv2
import numpy as np
import pytest

import scenes
from mss_client import geometry
from mss_client import protocol as p
from mss_client.decoding import decode_frame
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.sensor import lens as lens_mod
from scenes.spec import SceneObject, SceneSpec, Sphere
from tests.test_service import Harness

FAST = RenderQuality(engine="workbench", samples=1)
BROWN = [-0.3, 0.08, 0.0, 0.0, 0.0]


@pytest.fixture
def served(renderer):
    renderer.load_scene(scenes.load("test"))
    h = Harness(renderer=renderer)

    def frames(n):
        out = []
        for _ in range(n):
            (done,) = h.frame()
            assert isinstance(done, p.FrameDone), done
            out.append({f.camera: decode_frame(*h.sink.buffer.get(f.camera, f.seq)) for f in done.frames})
        return out

    h.frames = frames
    return h


def _project(frame, points):
    """World points through the frame's served calibration, with OpenCV."""
    camera_from_world = frame.camera_from_world
    rvec, _ = cv2.Rodrigues(camera_from_world[:3, :3])
    tvec = camera_from_world[:3, 3]
    pts = np.asarray(points, dtype=float).reshape(-1, 1, 3)
    dist = np.array(frame.header.dist_coeffs)
    if frame.header.lens_model == "fisheye":
        uv, _ = cv2.fisheye.projectPoints(pts, rvec, tvec, np.array(frame.header.K), dist)
    else:
        uv, _ = cv2.projectPoints(pts, rvec, tvec, np.array(frame.header.K), dist)
    return uv.reshape(-1, 2)


def test_projected_centres_land_in_their_masks_as_often_as_through_a_pinhole(served):
    views = [((-24.0, -18.0, 7.0), (0.0, 2.0, 2.0)), ((22.0, -4.5, 4.0), (-5.0, 0.0, 1.5)), ((-6.0, 14.0, 9.0), (0.0, -1.0, 1.0))]
    for k, (eye, target) in enumerate(views):
        common = dict(type="mobile", position_m=eye, look_at_m=target, width_px=160, height_px=120, passes=["instance"], fps=10)
        served.create(name=f"pin{k}", fov_deg=70.0, **common)
        served.create(name=f"bc{k}", fov_deg=70.0, lens_model="brown_conrady", dist_coeffs=BROWN, **common)
        served.create(name=f"fe{k}", fov_deg=120.0, lens_model="fisheye", dist_coeffs=[0.01, -0.005, 0.0, 0.0], **common)
    hits = {"pin": [], "bc": [], "fe": []}
    for instant in served.frames(20):
        for name, frame in instant.items():
            for o in frame.objects:
                if o.visible_fraction < 0.99 or o.truncation > 0 or o.silhouette_px < 25:
                    continue  # hidden, cut off, or a few pixels (a far drone's rotors), where a centre need not be on it
                u, v = np.round(_project(frame, [o.center_m])[0]).astype(int)
                inside = 0 <= u < frame.header.width_px and 0 <= v < frame.header.height_px
                hits[name[:-1]].append(inside and frame["instance"][v, u] == o.instance_id)
                # The tight box is the warped mask's box.
                rows, cols = np.nonzero(frame["instance"] == o.instance_id)
                assert o.box_px == (cols.min(), rows.min(), cols.max() + 1, rows.max() + 1)
                assert o.visible_px <= o.silhouette_px * 1.01 + 1
    rates = {k: np.mean(v) for k, v in hits.items()}
    assert min(len(v) for v in hits.values()) >= 25, {k: len(v) for k, v in hits.items()}
    assert abs(rates["bc"] - rates["pin"]) <= 0.01 and abs(rates["fe"] - rates["pin"]) <= 0.01, rates


@pytest.mark.parametrize("model, coeffs, fov, corner", [
    ("brown_conrady", [-0.35, 0.1, 0.001, -0.001, -0.01], 70.0, (5, 4)),
    ("fisheye", [0.01, -0.005, 0.0, 0.0], 120.0, (5, 4)),
    ("fisheye", [0.0, 0.0, 0.0, 0.0], 170.0, (6, 5)),  # that corner's ray is 105° off the axis
])
def test_a_marker_lands_within_a_pixel_of_its_prediction_at_the_image_corner(renderer, model, coeffs, fov, corner):
    W, H = 160, 120
    T = geometry.look_at(np.array([0.0, 0.0, 1.5]), np.array([1.0, 0.2, 1.4]))
    K = geometry.lens_intrinsics(W, H, fov, model)
    ray, ok = geometry.lens_rays(K, model, coeffs, np.array([corner], dtype=float))
    centre = T[:3, :3] @ (ray[0] * 4.0) + T[:3, 3]
    radius_m = 3.5 * 4.0 / K[0, 0]  # about 3.5 px
    renderer.load_scene(SceneSpec(name="marker", description="", objects=[
        SceneObject(name="m", shape=Sphere(radius_m=radius_m, subdivisions=3), class_name="other", position_m=tuple(centre))]))
    view = CameraView("probe", W, H, fov, T)
    plan = lens_mod.plan_for(W, H, fov, model, tuple(coeffs))
    out = plan.warp(view, [renderer.render(v, frozenset({RenderPass.INSTANCE}), FAST) for v in plan.source_views(view)])
    rows, cols = np.nonzero(out.instance != 0)
    assert rows.size > 10
    predicted, seen = lens_mod.project_points(lens_mod.LensView(view, model, tuple(coeffs)), [centre])
    if np.degrees(np.arccos(ray[0, 2])) < 90:  # where OpenCV itself can project it
        rvec, _ = cv2.Rodrigues(T[:3, :3].T)
        tvec = -T[:3, :3].T @ T[:3, 3]
        project = cv2.fisheye.projectPoints if model == "fisheye" else cv2.projectPoints
        cv_uv = project(np.array([[centre]]), rvec, tvec, K, np.array(coeffs))[0].reshape(2)
        assert np.abs(cv_uv - predicted[0]).max() < 1e-6
    assert np.hypot(cols.mean() - predicted[0, 0], rows.mean() - predicted[0, 1]) < 1.0
    assert np.hypot(*(predicted[0] - corner)) < 1e-3


def test_undistorting_the_distorted_frame_gives_back_the_pinhole_render(served):
    """cv2.undistort with the served K and dist_coeffs against the pinhole camera at the same
    pose and K. Both images were resampled (the lens warp, then undistort), both bilinear: the
    threshold is the PSNR the pinhole render keeps after two bilinear half-pixel shifts (the
    interpolation's own loss on these un-anti-aliased edges) less 3 dB."""
    common = dict(type="mobile", position_m=(-24.0, -18.0, 7.0), look_at_m=(0.0, 2.0, 2.0), width_px=320, height_px=240, passes=["rgb"],
                  fov_deg=60.0, fps=10)
    served.create(name="pin", **common)
    served.create(name="bc", lens_model="brown_conrady", dist_coeffs=BROWN, **common)
    (instant,) = served.frames(1)
    pin, bc = instant["pin"], instant["bc"]
    K, dist = np.array(bc.header.K), np.array(bc.header.dist_coeffs)
    assert np.allclose(K, pin.header.K)
    back = cv2.undistort(bc["rgb"], K, dist)
    valid = cv2.undistort(np.full(bc["rgb"].shape[:2], 255, np.uint8), K, dist, None) == 255
    valid = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert valid.mean() > 0.8

    def psnr(a, b, mask):
        err = (a.astype(float) - b.astype(float))[mask] ** 2
        return 10 * math.log10(255 ** 2 / err.mean())

    shift = np.float32([[1, 0, 0.5], [0, 1, 0.5]])
    there = cv2.warpAffine(pin["rgb"], shift, (320, 240), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    round_trip = cv2.warpAffine(there, shift, (320, 240), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
    floor = psnr(round_trip, pin["rgb"], valid)
    got = psnr(back, pin["rgb"], valid)
    assert got >= floor - 3.0, (got, floor)
    # And the lens did something: the distorted frame itself is far from the pinhole one.
    assert psnr(bc["rgb"], pin["rgb"], valid) < got - 6.0


def test_the_blur_streak_of_the_bus_is_its_speed_times_the_shutter_time(served):
    """From above the bus at its start (t = 0, 8 m/s along +X): the blurred frame's bus, along
    the projected motion, is longer than the sharp one's by the image of speed × shutter time."""
    shutter_s = 0.25
    common = dict(type="mobile", position_m=(-5.0, -2.5, 40.0), pan_deg=90.0, tilt_deg=-90.0, width_px=160, height_px=120, fov_deg=30.0, fps=10)
    served.create(name="sharp", passes=["rgb", "instance"], **common)
    served.create(name="blur", passes=["rgb", "instance"], motion_blur=p.MotionBlur(shutter_s=shutter_s, subframes=16), **common)
    (instant,) = served.frames(1)
    sharp, blur = instant["sharp"], instant["blur"]
    bus = next(e for e in sharp.header.entities if e["name"] == "bus")
    velocity = np.array(bus["velocity_mps"])
    assert np.linalg.norm(velocity) == pytest.approx(8.0, rel=0.01)
    roof = np.array(bus["world_from_entity"])[:3, 3] + [0.0, 0.0, 3.0]
    a, b = geometry.project_points(np.array(sharp.header.K), sharp.world_from_camera, [roof - velocity * shutter_s / 2, roof + velocity * shutter_s / 2])[0]
    expected_px = float(np.hypot(*(b - a)))
    assert expected_px > 10
    # The profile along the motion through the roof's centre (its image is axis-aligned here).
    direction = (b - a) / expected_px
    axis = int(np.argmax(np.abs(direction)))
    assert abs(direction[axis]) > 0.999
    centre = np.round((a + b) / 2).astype(int)
    line = (lambda img: img[centre[1], :] if axis == 0 else img[:, centre[0]])
    bus_id = bus["instance_id"]
    on_bus = np.nonzero(line(sharp["instance"]) == bus_id)[0]
    sharp_len = on_bus[-1] - on_bus[0] + 1
    # Labels are the capture instant's: the same as the sharp camera's.
    assert np.array_equal(blur["instance"], sharp["instance"])
    linear = ((line(blur["rgb"]).astype(float) / 255 + 0.055) / 1.055) ** 2.4
    sharp_linear = ((line(sharp["rgb"]).astype(float) / 255 + 0.055) / 1.055) ** 2.4
    road = np.median(sharp_linear[line(sharp["instance"]) != bus_id], axis=0)
    contrast = np.abs(np.median(sharp_linear[on_bus], axis=0) - road).max()
    # Touched by the bus in some sub-frame: its own pixels, and those the blur changed.
    changed = np.abs(linear - sharp_linear).max(axis=1) > contrast / 32
    changed[on_bus[0]:on_bus[-1] + 1] = True
    touched = np.nonzero(changed)[0]
    streak = (touched[-1] - touched[0] + 1) - sharp_len
    assert abs(streak - expected_px) <= 1.0, (streak, expected_px)


def test_a_noisy_camera_keeps_exact_labels_and_reports_its_exposure(served):
    common = dict(type="mobile", position_m=(-24.0, -18.0, 7.0), look_at_m=(0.0, 2.0, 2.0), width_px=64, height_px=48, passes=["rgb", "semantic"], fps=10)
    served.create(name="clean", **common)
    served.create(name="noisy", sensor=p.SensorModel(exposure_s=0.002, iso=800.0), **common)
    (instant,) = served.frames(1)
    clean, noisy = instant["clean"], instant["noisy"]
    assert np.array_equal(clean["semantic"], noisy["semantic"])
    diff = noisy["rgb"].astype(float) - clean["rgb"].astype(float)
    assert 0.5 < diff.std() < 40 and noisy.header.exposure_s == 0.002 and noisy.header.iso == 800.0


def test_a_rolling_shutter_shears_the_passing_bus_by_its_speed_times_each_band_s_delay(served):
    """From above the bus (8 m/s along the image's x): each band of a rolling-shutter frame shows
    the bus where it is at that band's readout instant, so its front edge moves along the rows
    by the image of speed × delay; labels shear with the image."""
    readout_s, bands, H = 0.5, 12, 120
    common = dict(type="mobile", position_m=(-5.0, -2.5, 40.0), pan_deg=90.0, tilt_deg=-90.0, width_px=160, height_px=H, fov_deg=30.0, fps=10,
                  passes=["rgb", "instance"])
    served.create(name="global", **common)
    served.create(name="rolling", rolling_shutter=p.RollingShutter(readout_s=readout_s, bands=bands), **common)
    (instant,) = served.frames(1)
    sharp, rolling = instant["global"], instant["rolling"]
    bus = next(e for e in sharp.header.entities if e["name"] == "bus")
    velocity = np.array(bus["velocity_mps"])
    roof = np.array(bus["world_from_entity"])[:3, 3] + [0.0, 0.0, 3.0]
    a, b = geometry.project_points(np.array(sharp.header.K), sharp.world_from_camera, [roof, roof + velocity])[0]
    speed_px_s = b - a
    assert abs(speed_px_s[0]) > 20 and abs(speed_px_s[1]) < 0.01 * abs(speed_px_s[0])  # along the rows
    sign = 1 if speed_px_s[0] > 0 else -1
    bus_id = bus["instance_id"]

    def front(instance, row):  # the bus's leading column on a row
        cols = np.nonzero(instance[row] == bus_id)[0]
        return None if not len(cols) else (cols.max() if sign > 0 else cols.min())

    edges = np.linspace(0, H, bands + 1).round().astype(int)
    checked = 0
    for r0, r1 in zip(edges[:-1], edges[1:]):
        delay_s = ((r0 + r1) / 2 / H - 0.5) * readout_s
        for row in range(r0, r1):
            f0, f1 = front(sharp["instance"], row), front(rolling["instance"], row)
            if f0 is None or f1 is None or not (2 < f0 < 157 and 2 < f1 < 157):
                continue
            assert abs((f1 - f0) - speed_px_s[0] * delay_s) <= 1.0, (row, f0, f1, speed_px_s[0] * delay_s)
            checked += 1
    assert checked >= 10
    # The image shears with the labels: the bus's colour moved where its label moved.
    assert not np.array_equal(rolling["rgb"], sharp["rgb"])
