"""The camera as a sensor, without Blender: lens math against OpenCV, the warp's maps, invalid
lenses refused, the noise model's photon transfer curve, auto-exposure, seeding."""

import json
import math

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from mss_client import geometry
from mss_client import protocol as p
from mss_server.renderer import CameraView, RenderOutput, RenderPass
from mss_server.sensor import lens as lens_mod
from mss_server.sensor import noise
from mss_client.decoding import decode_frame
from tests.fakes import FakeRenderer
from tests.test_service import Harness

BROWN = [-0.28, 0.07, 0.0012, -0.0008, -0.006]
RATIONAL = [-0.3, 0.08, 0.001, -0.001, -0.005, 0.1, 0.01, 0.002]
FISHEYE = [0.02, -0.01, 0.003, -0.0005]


def _points_in_front(n=400, seed=0):
    P = np.random.default_rng(seed).normal(size=(n, 3))
    P[:, 2] = np.abs(P[:, 2]) + 0.3
    return P


@pytest.mark.parametrize("coeffs", [BROWN, RATIONAL, [0.4, 0.2, 0.0, 0.0, 0.05]])
def test_brown_conrady_projection_is_opencvs(coeffs):
    K = geometry.lens_intrinsics(640, 480, 70.0, "brown_conrady")
    P = _points_in_front()
    uv, ok = geometry.project_lens(K, "brown_conrady", coeffs, P)
    ref = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, np.array(coeffs))[0].reshape(-1, 2)
    assert ok.all() and np.abs(uv - ref).max() < 1e-6


def test_fisheye_projection_is_opencvs_in_front_and_goes_on_past_90_degrees():
    K = geometry.lens_intrinsics(640, 480, 170.0, "fisheye")
    P = _points_in_front()
    uv, ok = geometry.project_lens(K, "fisheye", FISHEYE, P)
    ref = cv2.fisheye.projectPoints(P.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.array(FISHEYE))[0].reshape(-1, 2)
    assert ok.all() and np.abs(uv - ref).max() < 1e-6
    # 100° off the axis (behind the image plane): imaged, further out than 90°.
    side = [[math.sin(math.radians(a)), 0.0, math.cos(math.radians(a))] for a in (90.0, 100.0, 119.0, 121.0)]
    uv, ok = geometry.project_lens(K, "fisheye", [0, 0, 0, 0], side)
    assert ok.tolist() == [True, True, True, False]
    assert uv[0, 0] < uv[1, 0] < uv[2, 0]
    assert uv[0, 0] == pytest.approx(K[0, 2] + K[0, 0] * math.pi / 2)


@pytest.mark.parametrize("model, coeffs, fov", [("brown_conrady", BROWN, 90.0), ("brown_conrady", RATIONAL, 70.0),
                                                ("fisheye", FISHEYE, 170.0), ("fisheye", [0.0] * 4, 60.0)])
def test_pixel_rays_invert_the_lens_to_a_thousandth_of_a_pixel(model, coeffs, fov):
    W, H = 96, 72
    K = geometry.lens_intrinsics(W, H, fov, model)
    pix = geometry.pixel_grid(W, H)
    rays, ok = geometry.lens_rays(K, model, coeffs, pix)
    assert ok.all()
    back, seen = geometry.project_lens(K, model, coeffs, rays)
    assert seen.all() and np.abs(back - pix).max() < 1e-3


@pytest.mark.parametrize("model, coeffs, fov", [
    ("brown_conrady", [-0.9, 0.6, 0.0, 0.0, -0.15], 40.0),        # strong barrel, still monotonic over the image
    ("brown_conrady", [2.0, 4.0, 0.02, -0.02, 8.0], 50.0),         # strong pincushion
    ("brown_conrady", RATIONAL, 70.0),                             # rational
    ("fisheye", [0.0, 0.0, 0.0, 0.0], 170.0),                      # 212° across the diagonal
    ("fisheye", [-0.05, 0.0, 0.0, 0.0], 170.0),                    # rays past the lens's 120° limit: an image circle
])
def test_extreme_lenses_and_fisheyes_past_180_degrees_stay_finite(model, coeffs, fov):
    assert geometry.lens_problem(64, 48, fov, model, coeffs) is None
    plan = lens_mod.plan_for(64, 48, fov, model, tuple(coeffs))
    view = CameraView("x", 64, 48, fov, np.eye(4))
    sources = plan.source_views(view)
    outs = []
    for v in sources:  # a smooth analytic image of every source view
        o = RenderOutput(view=v)
        o.rgb = np.full((v.height_px, v.width_px, 3), 128, np.uint8)
        o.depth = np.full((v.height_px, v.width_px), 7.0, np.float32)
        o.instance = np.full((v.height_px, v.width_px), 3, np.uint32)
        outs.append(o)
    out = plan.warp(view, outs)
    covered = np.zeros(64 * 48, bool)
    for face in plan.faces:
        covered[face.owned] = True
    assert np.isfinite(out.depth[covered.reshape(48, 64)]).all() and (out.rgb.reshape(-1, 3)[covered] == 128).all()
    assert (out.instance.reshape(-1)[covered] == 3).all()
    rays, ok = geometry.lens_rays(plan.K, model, coeffs, geometry.pixel_grid(64, 48))
    assert (covered == ok).all() and (ok.all() or coeffs[0] < 0)
    if coeffs[0] < 0 and model == "fisheye":
        assert not ok[0] and ok[24 * 64 + 32]  # corners outside the image circle
    if model == "fisheye" and fov >= 170:
        assert np.degrees(np.arccos(np.nanmin(rays[:, 2]))) > 90.0  # it sees behind its image plane
        assert len(plan.faces) >= 3


@pytest.mark.parametrize("model, coeffs, fov", [("brown_conrady", [-0.6, 0.0, 0.0, 0.0, 0.0], 90.0),
                                                ("brown_conrady", [0.0, -0.5, 0.0, 0.0, 0.0], 100.0),
                                                ("fisheye", [-0.3, 0.0, 0.0, 0.0], 170.0),
                                                ("fisheye", [0.1, 0.2], 90.0),
                                                ("pinhole", [0.1], 60.0)])
def test_an_invalid_lens_is_a_clear_bad_request(model, coeffs, fov):
    with pytest.raises(ValidationError, match="monotonic|takes 4|no distortion"):
        p.CameraParams(lens_model=model, dist_coeffs=coeffs, fov_deg=fov)
    h = Harness()
    raw = json.dumps({"type": "create_camera", "id": 5, "camera": {"name": "c", "lens_model": model, "dist_coeffs": coeffs, "fov_deg": fov}})
    reply = h.one("c1", None, raw=raw.encode())
    assert isinstance(reply, p.ErrorReply) and reply.code == "bad_request"
    assert "monotonic" in reply.message or "takes 4" in reply.message or "no distortion" in reply.message


def test_a_set_camera_that_makes_the_lens_fold_is_refused_and_changes_nothing():
    h = Harness()
    assert isinstance(h.create(name="c", lens_model="brown_conrady", dist_coeffs=BROWN, fov_deg=60.0), p.CameraCreated)
    reply = h.one("c1", p.SetCamera(id=0, name="c", changes=p.CameraChanges(dist_coeffs=[-0.9, 0, 0, 0, 0], fov_deg=120.0)))
    assert isinstance(reply, p.ErrorReply) and reply.code == "bad_request" and "monotonic" in reply.message
    assert h.svc.cameras["c"].params.dist_coeffs == BROWN


def test_a_zoom_that_would_make_the_lens_fold_is_refused_and_changes_nothing():
    h = Harness()
    strong = [-0.2, 0.02, 0.0, 0.0, 0.0]  # folds beyond ~90–120° across (32 × 24 and 640 × 480 alike)
    assert p.CameraParams(lens_model="brown_conrady", dist_coeffs=strong, fov_deg=60.0)  # fine at 60°
    with pytest.raises(ValidationError):
        p.CameraParams(lens_model="brown_conrady", dist_coeffs=strong, fov_deg=150.0)  # folds at 150°
    for kind in ("ptz", "mobile"):
        assert isinstance(h.create(name=kind, type=kind, lens_model="brown_conrady", dist_coeffs=strong, fov_deg=60.0), p.CameraCreated)
        reply = h.one("c1", p.ZoomCamera(id=0, name=kind, fov_deg=150.0))
        assert isinstance(reply, p.ErrorReply) and reply.code == "bad_request" and "zoom to 150°" in reply.message, reply
        cam = h.svc.cameras[kind]
        assert cam.params.fov_deg == 60.0 and cam.target_fov_deg == 60.0
    # A PTZ head's target is checked against a new lens too, and a preset against the lens it has now.
    h.one("c1", p.SavePreset(id=0, name="ptz", preset="wide"))
    reply = h.one("c1", p.SetCamera(id=0, name="ptz", changes=p.CameraChanges(fov_deg=150.0)))
    assert isinstance(reply, p.ErrorReply) and reply.code == "bad_request"
    assert h.svc.cameras["ptz"].target_fov_deg == 60.0
    assert isinstance(h.one("c1", p.SetCamera(id=0, name="ptz", changes=p.CameraChanges(lens_model="pinhole", dist_coeffs=[]))), p.CameraState)
    assert isinstance(h.one("c1", p.ZoomCamera(id=0, name="ptz", fov_deg=150.0)), p.CameraState)  # a pinhole zooms anywhere
    reply = h.one("c1", p.SetCamera(id=0, name="ptz", changes=p.CameraChanges(lens_model="brown_conrady", dist_coeffs=strong)))
    assert isinstance(reply, p.ErrorReply) and "the head zooms to 150°" in reply.message  # that lens cannot reach its target
    assert h.svc.cameras["ptz"].params.lens_model == "pinhole"


def test_the_frame_header_serves_the_lens_as_opencv_reads_it():
    h = Harness()
    h.create(name="bc", lens_model="brown_conrady", dist_coeffs=BROWN[:4], passes=["rgb", "depth", "semantic"])
    h.create(name="fe", lens_model="fisheye", dist_coeffs=FISHEYE, fov_deg=150.0)
    h.create(name="pin")
    (done,) = h.frame()
    headers = {f.camera: h.sink.buffer.get(f.camera, f.seq)[0] for f in done.frames}
    assert headers["bc"].lens_model == "brown_conrady" and headers["bc"].dist_coeffs == BROWN[:4] + [0.0]
    assert headers["fe"].lens_model == "fisheye" and headers["fe"].dist_coeffs == FISHEYE
    assert np.allclose(headers["fe"].K, geometry.lens_intrinsics(32, 24, 150.0, "fisheye"))
    assert headers["pin"].lens_model == "pinhole" and headers["pin"].dist_coeffs == [0.0] * 5
    # The fake renderer saw the lens cameras' wider pinhole source views, not the cameras themselves.
    names = {v.name for v, _, _ in h.renderer.calls}
    assert "bc~lens" in names and "pin" in names and "bc" not in names and any(n.startswith("fe~") for n in names)
    h.one("c1", p.DeleteCamera(id=0, name="bc"))
    assert "bc~lens" in h.renderer.dropped


def test_labels_follow_each_pixels_ray_exactly():
    """A fake render that labels every source pixel by its ray's direction cell: the warped
    labels of the distorted image equal the cell of each output pixel's own ray (away from
    cell borders, where nearest-neighbour sampling may pick the neighbour)."""
    W, H = 80, 60
    for model, coeffs, fov in (("brown_conrady", BROWN, 90.0), ("fisheye", FISHEYE, 170.0)):
        plan = lens_mod.plan_for(W, H, fov, model, tuple(coeffs))
        view = CameraView("x", W, H, fov, np.eye(4))
        cell = np.radians(10.0)

        def label(rays):
            az = np.arctan2(rays[:, 0], rays[:, 2])
            el = np.arcsin(np.clip(rays[:, 1] / np.linalg.norm(rays, axis=1), -1, 1))
            return (np.floor(az / cell) * 100 + np.floor(el / cell) + 10000).astype(np.uint32), az, el

        outs = []
        for face, v in zip(plan.faces, plan.source_views(view)):
            rays = geometry.pixel_rays(v.K, geometry.pixel_grid(v.width_px, v.height_px)) @ face.camera_from_face.T
            o = RenderOutput(view=v)
            o.instance = label(rays)[0].reshape(v.height_px, v.width_px)
            outs.append(o)
        out = plan.warp(view, outs)
        rays, ok = geometry.lens_rays(plan.K, model, coeffs, geometry.pixel_grid(W, H))
        want, az, el = label(rays[ok])
        margin = np.radians(1.5)
        inner = (np.abs(az / cell - np.round(az / cell)) * cell > margin) & (np.abs(el / cell - np.round(el / cell)) * cell > margin)
        got = out.instance.reshape(-1)[ok]
        assert inner.sum() > 0.4 * ok.sum() and (got[inner] == want[inner]).all(), model


# -- noise and exposure ------------------------------------------------------------------------------------
def test_noise_follows_the_photon_transfer_curve_within_5_percent():
    model = p.SensorModel(full_well_e=5000.0, read_noise_e=4.0, iso=400.0, exposure_s=0.004)
    exposure = noise.Exposure(model.exposure_s, model.iso)
    g = (model.iso / 100) / model.full_well_e  # linear level per electron
    means, variances = [], []
    for k, radiance in enumerate((0.02, 0.05, 0.15, 0.4)):  # 40 … 800 e⁻: Poisson and normal regimes, unclipped
        patch = np.full((200, 200, 3), radiance, np.float32)
        level = noise.expose_linear(patch, model, exposure, np.random.default_rng(k))
        mean_e = radiance * model.full_well_e * model.exposure_s / p.REFERENCE_EXPOSURE_S
        assert level.mean() == pytest.approx(g * mean_e, rel=0.05)
        assert level.var() == pytest.approx(g * g * (mean_e + model.read_noise_e ** 2), rel=0.05)
        means.append(level.mean())
        variances.append(level.var())
    # The curve's slope is the gain (var = g · mean + read floor).
    slope = np.polyfit(means, variances, 1)[0]
    assert slope == pytest.approx(g, rel=0.05)
    # A scene 10× darker to the sensor than its render: a tenth of the electrons, the same curve.
    dim = model.model_copy(update={"scene_light": 0.1})
    level = noise.expose_linear(np.full((200, 200, 3), 0.4, np.float32), dim, exposure, np.random.default_rng(9))
    mean_e = 0.04 * model.full_well_e * model.exposure_s / p.REFERENCE_EXPOSURE_S
    assert level.mean() == pytest.approx(g * mean_e, rel=0.05) and level.var() == pytest.approx(g * g * (mean_e + 16.0), rel=0.05)


def test_noise_is_seeded_by_camera_and_tick():
    model = p.SensorModel(exposure_s=0.002, iso=1600.0)
    rgb = np.full((24, 32, 3), 90, np.uint8)
    a = noise.SensorState(model).develop(rgb, "cam", 7, 0.0)[0]
    b = noise.SensorState(model).develop(rgb, "cam", 7, 0.0)[0]
    c = noise.SensorState(model).develop(rgb, "cam", 8, 0.0)[0]
    d = noise.SensorState(model).develop(rgb, "other", 7, 0.0)[0]
    assert np.array_equal(a, b) and not np.array_equal(a, c) and not np.array_equal(a, d)


def test_auto_exposure_moves_towards_the_target_no_faster_than_its_rate():
    model = p.SensorModel(auto_exposure=True, exposure_s=0.01, ae_rate_ev_per_s=2.0, read_noise_e=0.0, max_exposure_s=1 / 30, max_iso=6400)
    state = noise.SensorState(model)
    dark = np.full((24, 32, 3), 20, np.uint8)  # linear 0.007: about 5 stops under the 0.18 target
    stops = []
    for k in range(12):
        _, used = state.develop(dark, "cam", k, k * 0.1)
        stops.append(math.log2(used.exposure_s * used.iso))
    steps = np.diff(stops)
    assert np.all(steps <= 2.0 * 0.1 + 1e-9) and np.all(steps[1:] > 0.19)  # 0.2 EV per 0.1 s, brightening
    assert state.exposure.exposure_s == pytest.approx(1 / 30) and state.exposure.iso > 100  # time first, then gain


def test_vignetting_darkens_the_corners_to_the_level_asked():
    v = noise.vignetting_map(65, 49, 0.6)
    assert v[24, 32] == pytest.approx(1.0) and v[0, 0] == pytest.approx(0.6, abs=1e-6)


def test_a_camera_without_sensor_effects_gets_its_render_untouched():
    h = Harness()
    h.create(name="pin", passes=["rgb"])
    h.create(name="noisy", passes=["rgb"], sensor=p.SensorModel(exposure_s=0.001, iso=3200.0))
    (done,) = h.frame()
    frames = {f.camera: h.sink.buffer.get(f.camera, f.seq) for f in done.frames}
    raw = {name: np.frombuffer(bytes(parts[0]), np.uint8) for name, (_, parts) in frames.items()}
    clean = h.renderer.render(h.svc.cameras["pin"].view(h.svc.state), frozenset({RenderPass.RGB}), h.svc.settings.quality).rgb
    assert np.array_equal(raw["pin"], clean.reshape(-1))
    assert not np.array_equal(raw["noisy"], clean.reshape(-1))
    assert frames["noisy"][0].exposure_s == 0.001 and frames["noisy"][0].iso == 3200.0 and frames["pin"][0].exposure_s is None


# -- rolling shutter ------------------------------------------------------------------------------------
class _ClockRenderer(FakeRenderer):
    """Every depth pixel says the world time it was rendered at (10 m + t): the instant of each band."""

    def render(self, view, passes, quality):
        out = super().render(view, passes, quality)
        if out.depth is not None:
            out.depth[:] = 10.0 + (self.state.sim_time_s if self.state else 0.0)
        return out


def test_a_rolling_shutter_reads_each_band_at_the_instant_of_its_middle_row():
    h = Harness(renderer=_ClockRenderer())
    h.one("c1", p.RequestFrame(id=0))  # the world moves on from t = 0
    h.create(name="rs", passes=["rgb", "depth"], ground_truth=False, rolling_shutter=p.RollingShutter(readout_s=0.024, bands=4))
    h.create(name="global", passes=["rgb", "depth"], ground_truth=False)
    (done,) = h.frame()
    frames = {f.camera: decode_frame(*h.sink.buffer.get(f.camera, f.seq)) for f in done.frames}
    t = frames["global"].header.sim_time_s
    assert np.all(frames["global"]["depth"] == np.float32(10.0 + t))
    rows = frames["rs"]["depth"][:, 0] - 10.0
    # 24 rows in 4 bands of 6; band b is read at t + ((6b + 3) / 24 − 1/2) · 24 ms: −9, −3, +3, +9 ms.
    for b, dt_ms in enumerate((-9.0, -3.0, 3.0, 9.0)):
        assert np.allclose(rows[6 * b:6 * b + 6], t + dt_ms / 1000, atol=1e-5), (b, rows)
    assert np.all(frames["rs"]["depth"] == frames["rs"]["depth"][:, :1])  # a band is one instant across the row
    assert frames["rs"]["rgb"].shape == (24, 32, 3)
    assert h.renderer.state.sim_time_s == t  # the capture instant's world is back for the next camera
    assert frames["rs"].header.readout_s == 0.024 and frames["global"].header.readout_s is None
    # Off again: one instant for the whole frame.
    h.one("c1", p.SetCamera(id=0, name="rs", changes=p.CameraChanges(rolling_shutter=False)))
    (done,) = h.frame()
    frame = next(decode_frame(*h.sink.buffer.get(f.camera, f.seq)) for f in done.frames if f.camera == "rs")
    assert np.all(frame["depth"] == np.float32(10.0 + frame.header.sim_time_s))


def test_a_rolling_shutter_is_validated_at_the_boundary():
    with pytest.raises(ValidationError):
        p.RollingShutter(readout_s=0.0)
    with pytest.raises(ValidationError):
        p.RollingShutter(bands=1)


# -- the client side: rig files, the controller's HUD --------------------------------------------------
def test_a_rig_file_carries_lens_sensor_and_blur_and_names_the_line_of_a_folding_lens():
    from mss_client.rig import RigError, parse_rig

    rig = """
[[camera]]
name = "fish"
fov_deg = 170
lens_model = "fisheye"
dist_coeffs = [0.02, -0.01, 0.0, 0.0]
sensor = { exposure_s = 0.02, iso = 1600, auto_exposure = true }
motion_blur = { shutter_s = 0.02, subframes = 4 }
rolling_shutter = { readout_s = 0.03, bands = 12 }
"""
    (spec,) = parse_rig(rig)
    assert spec.lens_model == "fisheye" and spec.sensor.iso == 1600 and spec.sensor.auto_exposure and spec.motion_blur.subframes == 4
    assert spec.rolling_shutter == p.RollingShutter(readout_s=0.03, bands=12)
    bad = rig.replace('lens_model = "fisheye"', 'lens_model = "brown_conrady"').replace("[0.02, -0.01, 0.0, 0.0]", "[-0.8, 0, 0, 0, 0]")
    with pytest.raises(RigError, match=r"rig.toml:6: camera 'fish', field dist_coeffs: .*monotonic"):
        parse_rig(bad, "rig.toml")


def test_the_controller_hud_shows_the_lens_exposure_and_blur_only_when_there():
    from mss_client.gui import controller
    from tests.test_gui_state import _frame

    frame = _frame()
    state = controller.ControllerState(cameras=["cam"])
    plain = " ".join(t for t, _ in controller.hud_lines(frame, state))
    assert "lens" not in plain and "exposure" not in plain
    frame.header = frame.header.model_copy(update={"lens_model": "fisheye", "dist_coeffs": [0.02, -0.01, 0.0, 0.0], "exposure_s": 0.004, "iso": 800.0})
    params = p.CameraParams(motion_blur=p.MotionBlur(shutter_s=0.01, subframes=4))
    text = controller.sensor_text(frame.header, params)
    assert "lens fisheye [0.02 -0.01 0 0]" in text and "exposure 4.00 ms  ISO 800" in text and "blur 10.0 ms x4" in text
    assert "rolling" not in text
    rolling = p.CameraParams(rolling_shutter=p.RollingShutter(readout_s=0.03, bands=12))
    assert "rolling 30.0 ms /12" in controller.sensor_text(frame.header, rolling)
    assert len(controller.hud_lines(frame, state)) == 2  # the frame stays where frame_rect says


def test_calibration_json_carries_the_lens_for_cv2_undistort():
    from mss_client.dataset import calibration

    K = geometry.lens_intrinsics(32, 24, 150.0, "fisheye").tolist()
    header = p.FrameHeader(camera="fe", seq=0, tick=1, sim_time_s=0.0, wall_time_s=0.0, width_px=32, height_px=24, fov_deg=150.0, K=K,
                           world_from_camera=np.eye(4).tolist(), passes=[], dist_coeffs=FISHEYE, lens_model="fisheye")
    cal = json.loads(json.dumps(calibration({"fe": [{"frame": 1, "header": header.model_dump()}]})))
    entry = cal["cameras"]["fe"]
    assert entry["lens_model"] == "fisheye" and entry["dist_coeffs"] == FISHEYE and "cv2.fisheye" in cal["convention"]
    image = np.random.default_rng(0).integers(0, 255, (24, 32, 3), dtype=np.uint8)
    out = cv2.fisheye.undistortImage(image, np.array(entry["K"]), np.array(entry["dist_coeffs"]), Knew=np.array(entry["K"]))
    assert out.shape == image.shape
