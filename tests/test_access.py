"""Ownership and per-client quotas, through the service (no sockets, no Blender)."""

import pytest

from mss_client import protocol as p
from mss_server.access import AccessPolicy, pixel_rate
from mss_server.service import ServiceSettings
from tests.test_service import Harness


def _harness(**policy):
    h = Harness(mode="continuous")
    h.svc.settings = ServiceSettings(mode="continuous", access=AccessPolicy(**policy))
    return h


def _steer_requests():
    """Every kind of change, on a mobile camera `m` and a PTZ camera `z` (deletes last)."""
    return [
        p.SetCamera(id=0, name="m", changes=p.CameraChanges(fps=5)),
        p.MoveCamera(id=0, name="m", position_m=(1, 2, 3)),
        p.RotateCamera(id=0, name="m", pan_deg=10),
        p.ZoomCamera(id=0, name="m", fov_deg=40),
        p.SavePreset(id=0, name="z", preset="home"),
        p.GotoPreset(id=0, name="z", preset="home"),
        p.DeleteCamera(id=0, name="m"),
        p.DeleteCamera(id=0, name="z"),
    ]


def _create_pair(h, client):
    h.create(client, name="m", type="mobile")
    h.create(client, name="z", type="ptz")


def test_only_the_owner_may_change_steer_or_delete_its_camera():
    h = _harness()
    _create_pair(h, "alice")
    before = h.one("alice", p.ListCameras(id=0)).cameras
    for request in _steer_requests():
        reply = h.one("bob", request)
        assert reply.code == "not_owner", (request.type, reply)
        assert "belongs to client alice" in reply.message and "--allow-foreign-control" in reply.message
    assert h.one("bob", p.ListCameras(id=0)).cameras == before  # reading is for everyone; nothing changed
    for request in _steer_requests():  # the owner may do all of it
        reply = h.one("alice", request)
        assert reply.type != "error", (request.type, reply)


def test_the_server_can_allow_foreign_control():
    h = _harness(allow_foreign_control=True)
    _create_pair(h, "alice")
    for request in _steer_requests():
        assert h.one("bob", request).type != "error", request.type


def test_scene_cameras_are_steered_by_anyone_and_deleted_by_no_one():
    h = _harness()
    assert h.one("alice", p.SetCamera(id=0, name="corner", changes=p.CameraChanges(streaming=True))).camera.params.streaming
    assert not h.one("bob", p.SetCamera(id=0, name="corner", changes=p.CameraChanges(streaming=False))).camera.params.streaming
    assert h.one("bob", p.DeleteCamera(id=0, name="corner")).code == "not_permitted"


def test_camera_count_quota_names_the_limit_and_changes_nothing():
    h = _harness(max_cameras=2)
    h.create("alice", name="a1")
    h.create("alice", name="a2")
    reply = h.create("alice", name="a3")
    assert reply.code == "quota_exceeded"
    assert "has 2 cameras" in reply.message and "limit is 2" in reply.message and "--max-cameras" in reply.message
    assert "a3" not in h.svc.cameras
    assert h.create("bob", name="b1").type == "camera_created"  # per client
    h.one("alice", p.DeleteCamera(id=0, name="a1"))
    assert h.create("alice", name="a3").type == "camera_created"


def test_pixel_rate_quota_on_create_and_on_set_changes_nothing():
    # 100×100 at 10 fps = 0.1 Mpx/s; the limit allows 0.25 Mpx/s.
    h = _harness(max_pixel_rate=250_000)
    h.create("alice", name="a1", width_px=100, height_px=100, fps=10)
    h.create("alice", name="a2", width_px=100, height_px=100, fps=10)
    reply = h.create("alice", name="a3", width_px=100, height_px=100, fps=10)
    assert reply.code == "quota_exceeded" and "a3" not in h.svc.cameras
    assert "0.30 Mpx/s" in reply.message and "0.20 Mpx/s now" in reply.message and "limit is 0.25 Mpx/s" in reply.message
    # A stopped camera costs nothing…
    assert h.create("alice", name="a3", width_px=100, height_px=100, fps=10, streaming=False).type == "camera_created"
    # …until it starts; and a bigger size on a streaming one counts too. Nothing changes on refusal.
    before = h.svc.cameras["a3"].params
    reply = h.one("alice", p.SetCamera(id=0, name="a3", changes=p.CameraChanges(streaming=True)))
    assert reply.code == "quota_exceeded" and h.svc.cameras["a3"].params == before
    reply = h.one("alice", p.SetCamera(id=0, name="a1", changes=p.CameraChanges(width_px=200, fps=12)))
    assert reply.code == "quota_exceeded" and h.svc.cameras["a1"].params.width_px == 100
    # Within the limit: fine (0.1 + 0.1 → 0.1 + 0.15).
    assert h.one("alice", p.SetCamera(id=0, name="a1", changes=p.CameraChanges(fps=15))).camera.params.fps == 15
    # fps above 30 is clamped before the quota is checked.
    assert pixel_rate(h.svc.cameras["a1"].params) == pytest.approx(150_000)
    assert h.create("bob", name="b1", width_px=80, height_px=100, fps=45).camera.params.fps == 30  # 0.24 Mpx/s, not 0.36


def test_foreign_changes_count_against_the_owners_quota():
    h = _harness(allow_foreign_control=True, max_pixel_rate=150_000)
    h.create("alice", name="a1", width_px=100, height_px=100, fps=10)
    h.create("bob", name="b1", width_px=100, height_px=100, fps=10)
    reply = h.one("bob", p.SetCamera(id=0, name="a1", changes=p.CameraChanges(fps=20)))
    assert reply.code == "quota_exceeded" and "client alice" in reply.message


def test_a_scene_camera_counts_towards_the_client_that_started_it():
    # 100×100 at 10 fps = 0.1 Mpx/s; the limit allows 0.25 Mpx/s.
    h = _harness(max_pixel_rate=250_000)
    h.create("alice", name="a1", width_px=100, height_px=100, fps=10)
    corner = p.CameraChanges(streaming=True, width_px=100, height_px=100, fps=10)
    assert h.one("alice", p.SetCamera(id=0, name="corner", changes=corner)).type == "camera_state"  # alice: 0.2
    reply = h.create("alice", name="a2", width_px=100, height_px=100, fps=10)
    assert reply.code == "quota_exceeded" and "0.20 Mpx/s now" in reply.message
    big = p.CameraChanges(streaming=True, width_px=200, height_px=200, fps=10)  # 0.4 Mpx/s
    before = h.svc.cameras["drone_down"].params
    assert h.one("bob", p.SetCamera(id=0, name="drone_down", changes=big)).code == "quota_exceeded"
    assert h.svc.cameras["drone_down"].params == before
    # bob takes the corner over (changes it while it streams): it is now his to pay for, not alice's.
    assert h.one("bob", p.SetCamera(id=0, name="corner", changes=p.CameraChanges(fps=15))).type == "camera_state"
    assert h.create("alice", name="a2", width_px=100, height_px=100, fps=10).type == "camera_created"
    # Stopping it frees the rate.
    assert h.one("bob", p.SetCamera(id=0, name="corner", changes=p.CameraChanges(streaming=False))).type == "camera_state"
    assert h.svc.cameras["corner"].charged_to is None


def test_a_client_over_a_lowered_limit_may_still_lower_its_use():
    h = _harness(max_pixel_rate=10**9)
    h.create("alice", name="a1", width_px=100, height_px=100, fps=30)  # 0.3 Mpx/s
    h.svc.settings.access.max_pixel_rate = 100_000  # e.g. restarted with a lower --max-pixel-rate
    assert h.one("alice", p.SetCamera(id=0, name="a1", changes=p.CameraChanges(fps=20))).type == "camera_state"
    assert h.one("alice", p.SetCamera(id=0, name="a1", changes=p.CameraChanges(fps=25))).code == "quota_exceeded"
    assert h.one("alice", p.SetCamera(id=0, name="a1", changes=p.CameraChanges(encoding="png"))).type == "camera_state"
