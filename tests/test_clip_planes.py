"""Near and far planes per camera (issue 13): in the protocol, the scene's extent by default,
checked at the boundary, carried in every frame header, renderer's view and calibration."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

import scenes
from mss_client import protocol as p
from mss_client.dataset import calibration
from mss_client.decoding import decode_frame
from scenes import extent
from tests.test_service import Harness


def _header(h, camera: str) -> p.FrameHeader:
    (done,) = h.frame()
    frame = next(f for f in done.frames if f.camera == camera)
    return decode_frame(*h.sink.buffer.get(frame.camera, frame.seq)).header


def test_the_default_far_plane_is_the_scenes_extent():
    spec = scenes.load("test")
    lo, hi = extent.scene_bounds_m(spec)
    far = extent.default_far_m(spec)
    assert far >= np.linalg.norm(hi - lo) and far % 100 == 0  # the whole scene, from anywhere in it
    assert extent.default_far_m(scenes.load("city_day")) > 2000.0  # the old fixed plane cut the city's horizon off


def test_a_camera_renders_with_its_planes_and_headers_carry_them():
    h = Harness()
    h.create(name="near", near_m=0.5, far_m=15_000.0)
    h.create(name="plain")
    assert _header(h, "near").near_m == 0.5 and _header(h, "near").far_m == 15_000.0
    views = {view.name: view for view, _, _ in h.renderer.calls}
    assert (views["near"].near_m, views["near"].far_m) == (0.5, 15_000.0)
    plain = _header(h, "plain")
    assert (plain.near_m, plain.far_m) == (extent.DEFAULT_NEAR_M, extent.default_far_m(h.spec))


def test_planes_change_while_streaming_and_false_goes_back_to_the_default():
    h = Harness()
    h.create(name="cam")
    reply = h.one("c1", p.SetCamera(id=0, name="cam", changes=p.CameraChanges(far_m=30_000.0)))
    assert isinstance(reply, p.CameraState) and reply.camera.params.far_m == 30_000.0
    assert _header(h, "cam").far_m == 30_000.0
    h.one("c1", p.SetCamera(id=0, name="cam", changes=p.CameraChanges(far_m=False)))
    assert _header(h, "cam").far_m == extent.default_far_m(h.spec)


@pytest.mark.parametrize("fields", [{"near_m": 0.0}, {"near_m": -1.0}, {"far_m": float("inf")}, {"near_m": 5.0, "far_m": 5.0},
                                    {"near_m": 10.0, "far_m": 2.0}, {"far_m": 2e6}])
def test_bad_planes_are_refused_at_the_boundary(fields):
    with pytest.raises(ValidationError):
        p.CameraParams(**fields)


def test_a_near_plane_beyond_the_scenes_far_one_is_a_bad_request_that_changes_nothing():
    h = Harness()
    far = extent.default_far_m(h.spec)
    reply = h.create(name="cam", near_m=min(1000.0, far + 1.0))
    assert isinstance(reply, p.ErrorReply) and reply.code == "bad_request" and "far" in reply.message
    h.create(name="ok")
    reply = h.one("c1", p.SetCamera(id=0, name="ok", changes=p.CameraChanges(near_m=min(1000.0, far + 1.0))))
    assert isinstance(reply, p.ErrorReply) and reply.code == "bad_request"
    assert _header(h, "ok").near_m == extent.DEFAULT_NEAR_M  # unchanged


def test_calibration_json_states_the_planes():
    h = Harness()
    h.create(name="cam", far_m=9000.0)
    header = _header(h, "cam")
    cal = calibration({"cam": [{"frame": 1, "header": header.model_dump()}]})
    assert cal["cameras"]["cam"]["near_m"] == extent.DEFAULT_NEAR_M and cal["cameras"]["cam"]["far_m"] == 9000.0
