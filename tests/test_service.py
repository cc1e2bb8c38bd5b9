"""The service without sockets or Blender: every rule of the protocol, driven directly."""

import json

import numpy as np
import pytest

import scenes
from mss_client import geometry
from mss_client import protocol as p
from mss_server.publisher import Publisher
from mss_server.service import RESEND_CACHE_SIZE, Service, ServiceSettings
from tests.fakes import FakeRenderer


class Harness:
    def __init__(self, mode="on_demand", lease_timeout_s=10.0, renderer=None):
        self.now = 100.0
        self.renderer = renderer or FakeRenderer()
        self.sink = Publisher(None, None, threaded=False)
        self.spec = scenes.load("test")
        self.svc = Service(self.spec, self.renderer, self.sink, ServiceSettings(mode=mode, lease_timeout_s=lease_timeout_s), self.now)
        self._ids = iter(range(1, 10**6))

    def send(self, client, request, raw=None):
        if raw is None:
            request = request.model_copy(update={"id": next(self._ids)})
            raw = request.model_dump_json().encode()
        return self.svc.handle(client, raw, self.now)

    def one(self, client, request, raw=None):
        out = self.send(client, request, raw)
        assert len(out) == 1 and out[0].client == client, out
        return out[0].reply

    def create(self, client="c1", **fields):
        fields.setdefault("width_px", 32)
        fields.setdefault("height_px", 24)
        return self.one(client, p.CreateCamera(id=0, camera=p.CameraSpec(**fields)))

    def frame(self, client="c1"):
        out = self.send(client, p.RequestFrame(id=0))
        return [o.reply for o in out if o.client == client]


@pytest.fixture
def h():
    return Harness()


def test_hello_describes_the_scene(h):
    reply = h.one("c1", p.Hello(id=0, client_name="tester"))
    assert isinstance(reply, p.HelloReply)
    assert reply.protocol_version == p.PROTOCOL_VERSION and reply.scene == "test"
    assert len(reply.classes) == 19 and reply.classes[6].name == "person"
    assert {"corner", "bus_front", "drone_down"} <= set(reply.scene_cameras)
    assert {e.name for e in reply.entities} == {"bus", "walker", "drone"}
    assert {e.name: e.mounts for e in reply.entities}["bus"] == ["front"]


def test_hello_lists_the_mounts_an_entity_has_from_its_template():
    """An entity drawn by a scene template (the city's bus line, drones) rides on the template's mounts."""
    from scenes import templates
    from scenes.spec import SceneEntity

    h = Harness()
    drone = templates.drone().model_copy(update={"name": "quad"})
    spec = h.spec.model_copy(update={"templates": [*h.spec.templates, drone],
                                     "entities": [*h.spec.entities, SceneEntity(name="quad_1", class_name="aircraft", template="quad",
                                                                                position_m=(0.0, 0.0, 20.0), instance_id=900)]})
    h.svc.close()
    h.svc = Service(spec, h.renderer, h.sink, ServiceSettings(mode="on_demand"), h.now)
    reply = h.one("c1", p.Hello(id=0, client_name="tester"))
    quad = next(e for e in reply.entities if e.name == "quad_1")
    assert quad.mounts == [m.name for m in drone.mounts] and "belly" in quad.mounts


def test_duplicate_name_is_rejected_naming_the_conflict(h):
    assert isinstance(h.create(name="cam"), p.CameraCreated)
    reply = h.create(client="c2", name="cam")
    assert isinstance(reply, p.ErrorReply) and reply.code == "name_taken"
    assert "'cam'" in reply.message and "client c1" in reply.message
    reply = h.create(name="corner")
    assert reply.code == "name_taken" and "scene camera" in reply.message


def test_fps_above_30_becomes_30_and_the_reply_says_so(h):
    reply = h.create(name="fast", fps=45)
    assert reply.camera.params.fps == 30
    assert reply.notes == ["fps 45 is above the maximum 30: set to 30"]
    reply = h.one("c1", p.SetCamera(id=0, name="fast", changes=p.CameraChanges(fps=100)))
    assert reply.camera.params.fps == 30 and "set to 30" in reply.notes[0]


@pytest.mark.parametrize(
    "fields, loc",
    [
        (dict(fps=0.5), "fps"),
        (dict(width_px=15), "width_px"),
        (dict(height_px=2161), "height_px"),
        (dict(fov_deg=0), "fov_deg"),
        (dict(passes=["rgb", "rgb"]), "passes"),
        (dict(passes=["normals"]), "passes"),
        (dict(name="has space"), "name"),
    ],
)
def test_out_of_range_parameters_are_errors(h, fields, loc):
    body = {"id": 5, "type": "create_camera", "camera": {"name": "x", **fields}}
    reply = h.one("c1", None, raw=json.dumps(body).encode())
    assert isinstance(reply, p.ErrorReply) and reply.code == "bad_request" and reply.id == 5
    assert any(loc in ".".join(map(str, d["loc"])) or loc in d["msg"] for d in reply.details), reply.details
    assert "x" not in h.svc.cameras


def test_small_resolutions_work(h):
    reply = h.create(name="tiny", width_px=64, height_px=64)
    assert (reply.camera.params.width_px, reply.camera.params.height_px) == (64, 64)
    h.svc.mode = "on_demand"
    h.frame()
    assert h.sink.get("tiny", 0)[0].passes[0].shape == [64, 64, 3]


@pytest.mark.parametrize(
    "raw, code",
    [
        (b"not json", "bad_request"),
        (b"[1, 2]", "bad_request"),
        (b'{"id": 1, "type": "launch_rocket"}', "bad_request"),
        (b'{"id": 1, "type": "delete_camera"}', "bad_request"),
        (b'{"id": 1, "type": "move_camera", "name": "x", "position_m": [NaN, 0, 0]}', "bad_request"),
        (b'{"id": 1, "type": "move_camera", "name": "x", "position_m": [1e400, 0, 0]}', "bad_request"),
        (b'{"id": 1, "v": 2, "type": "hello"}', "unsupported_version"),
        (b'{"id": 1, "type": "hello", "evil": true}', "bad_request"),
        ('{"id": 1, "type": "delete_camera", "name": "\u00e9\u6f22\U0001f600"}'.encode(), "bad_request"),
        (b'{"id": 1, "type": "delete_camera", "name": "ghost"}', "not_found"),
    ],
)
def test_malformed_requests_get_typed_errors(h, raw, code):
    reply = h.one("c1", None, raw=raw)
    assert isinstance(reply, p.ErrorReply) and reply.code == code, reply
    assert reply.message


def test_camera_type_permissions(h):
    for name, type_ in (("f", "fixed"), ("m", "mobile"), ("z", "ptz")):
        h.create(name=name, type=type_)
    move = lambda n: h.one("c1", p.MoveCamera(id=0, name=n, position_m=(1, 2, 3)))
    rotate = lambda n: h.one("c1", p.RotateCamera(id=0, name=n, pan_deg=10, tilt_deg=5))
    assert move("f").code == "not_permitted" and "fixed" in move("f").message
    assert rotate("f").code == "not_permitted"
    assert move("z").code == "not_permitted" and "never translates" in move("z").message
    assert isinstance(rotate("z"), p.CameraState)
    moved = move("m")
    assert moved.camera.position_m == (1, 2, 3)
    turned = rotate("m")
    assert (turned.camera.pan_deg, turned.camera.tilt_deg) == (10, 5)
    # No type rolls: the protocol has no roll at all.
    bad = h.one("c1", None, raw=b'{"id": 9, "type": "rotate_camera", "name": "m", "roll_deg": 5}')
    assert bad.code == "bad_request"
    # Zoom works on every type.
    assert h.one("c1", p.ZoomCamera(id=0, name="f", fov_deg=40)).camera.params.fov_deg == 40


def test_tilt_beyond_vertical_is_clipped_with_a_note(h):
    h.create(name="m", type="mobile", tilt_deg=80)
    reply = h.one("c1", p.RotateCamera(id=0, name="m", tilt_deg=30, relative=True))
    assert reply.camera.tilt_deg == 90 and "set to 90" in reply.notes[0]


def test_ptz_turns_and_zooms_at_its_maximum_speeds(h):
    h.create(name="z", type="ptz", fps=10, fov_deg=60, ptz=p.PTZLimits(max_pan_dps=90, max_tilt_dps=20, max_zoom_dps=10))
    h.one("c1", p.RotateCamera(id=0, name="z", pan_deg=90, tilt_deg=-30))
    h.one("c1", p.ZoomCamera(id=0, name="z", fov_deg=30))
    h.frame()  # t = 0
    for _ in range(5):
        h.frame()  # t = 0.5 s
    info = h.one("c1", p.GetCamera(id=0, name="z")).camera
    assert info.pan_deg == pytest.approx(45) and info.tilt_deg == pytest.approx(-10) and info.params.fov_deg == pytest.approx(55)
    for _ in range(20):
        h.frame()  # t = 2.5 s: pan and tilt arrived, zoom still under way
    info = h.one("c1", p.GetCamera(id=0, name="z")).camera
    assert (info.pan_deg, info.tilt_deg) == (pytest.approx(90), pytest.approx(-30))
    assert info.params.fov_deg == pytest.approx(35)
    # Presets: store here, go back later at the same bounded speed.
    h.one("c1", p.SavePreset(id=0, name="z", preset="door"))
    h.one("c1", p.RotateCamera(id=0, name="z", pan_deg=0))
    assert h.one("c1", p.GotoPreset(id=0, name="z", preset="nope")).code == "not_found"
    assert h.one("c1", p.GotoPreset(id=0, name="z", preset="door")).camera.target_pan_deg == pytest.approx(90)
    h.create(name="m", type="mobile")
    assert h.one("c1", p.SavePreset(id=0, name="m", preset="x")).code == "not_permitted"


def test_a_special_cam_follows_its_bus(h):
    h.create(name="rider", parent="bus", mount="front", fps=10)
    bus = h.spec.entity("bus")
    mount = h.spec.mount("bus", "front")
    positions = []
    for _ in range(6):
        h.frame()
    for seq in range(6):
        header = h.sink.get("rider", seq)[0]
        bus_state = next(e for e in header.entities if e["name"] == "bus")
        world_from_bus = np.array(bus_state["world_from_entity"])
        expected = world_from_bus @ geometry.pose(geometry.body_rotation(mount.pan_deg, mount.tilt_deg), mount.offset_m) @ geometry.pose(
            geometry.rotation_from_pan_tilt_roll(0, 0), [0, 0, 0])
        np.testing.assert_allclose(header.world_from_camera, expected, atol=1e-9)
        positions.append(np.array(header.world_from_camera)[:3, 3])
    # 0.5 s at the bus's 8 m/s: the camera travelled 4 m with it.
    assert np.linalg.norm(positions[-1] - positions[0]) == pytest.approx(4.0, rel=1e-6)
    bad = h.create(name="rider2", parent="bus", mount="roof")
    assert bad.code == "not_found" and "front" in bad.message
    assert h.create(name="rider3", parent="ufo").code == "not_found"


def test_on_demand_loses_no_sequence_number(h):
    h.create(name="a", fps=10)
    seen = []
    for _ in range(25):
        (done,) = h.frame()
        assert isinstance(done, p.FrameDone)
        seen += [f.seq for f in done.frames if f.camera == "a"]
        h.now += 3.0  # a slow client: the world waits for it
    assert seen == list(range(25))
    assert h.sink.buffer.seqs("a") == list(range(25))  # the default buffer holds 30


def test_cameras_due_at_one_instant_share_tick_time_and_world(h):
    h.create(name="a", fps=10)
    h.create(name="b", fps=10, position_m=(5, 0, 2))
    h.create(name="slow", fps=5)
    for _ in range(4):
        h.frame()
    for seq in range(4):
        a, b = h.sink.get("a", seq)[0], h.sink.get("b", seq)[0]
        assert (a.tick, a.sim_time_s) == (b.tick, b.sim_time_s)
        assert a.entities == b.entities
    # The 5 fps camera captured at k/5 on the same clock: every other instant of the others.
    times = [h.sink.get("slow", s)[0].sim_time_s for s in range(2)]
    assert times == [0.0, 0.2]
    assert h.sink.get("slow", 1)[0].tick == h.sink.get("a", 2)[0].tick


def test_capture_instants_are_k_over_fps_for_any_fps(h):
    h.create(name="seven", fps=7)
    h.create(name="ten", fps=10)
    for _ in range(30):
        h.frame()
    for name, fps in (("seven", 7), ("ten", 10)):
        seqs = h.sink.buffer.seqs(name)
        times = [h.sink.get(name, s)[0].sim_time_s for s in seqs]
        np.testing.assert_allclose(times, [k / fps for k in seqs], atol=1e-12)


def test_barrier_waits_for_every_on_demand_client_and_a_silent_one_leaves_it():
    h = Harness(lease_timeout_s=5.0)
    h.create(name="a", fps=10)
    assert len(h.frame("c1")) == 1  # alone in the barrier: served at once
    assert len(h.frame("c2")) == 0  # c2 joins; it waits for c1
    out = h.send("c1", p.RequestFrame(id=0))
    assert {o.client for o in out} == {"c1", "c2"} and all(isinstance(o.reply, p.FrameDone) for o in out)
    assert out[0].reply.tick == out[1].reply.tick
    # c2 asks again; c1 goes silent past the lease: c1 leaves and c2 is served.
    assert h.frame("c2") == []
    h.now += 6.0
    out = h.svc.poll(h.now)
    assert [o.client for o in out] == ["c2"] and isinstance(out[0].reply, p.FrameDone)


def test_goodbye_deletes_the_clients_cameras_and_leaves_the_barrier(h):
    h.create(name="mine", fps=10)
    h.create(client="c2", name="theirs", fps=10)
    h.frame("c1")
    assert h.frame("c2") == []  # waits for c1
    out = h.send("c1", p.Goodbye(id=0))
    replies = {o.client: o.reply for o in out}
    assert replies["c1"].deleted_cameras == ["mine"]
    assert h.renderer.dropped == ["mine"]  # the renderer forgets it too
    assert isinstance(replies["c2"], p.FrameDone)
    assert set(h.svc.cameras) == {c.name for c in h.spec.cameras} | {"theirs"}


def test_scene_cameras_start_stopped_and_cannot_be_deleted(h):
    assert h.frame()[0].code == "no_streaming_camera"
    reply = h.one("c1", p.SetCamera(id=0, name="corner", changes=p.CameraChanges(streaming=True, width_px=32, height_px=24)))
    assert reply.camera.kind == "scene" and reply.camera.params.streaming
    done = h.frame()[0]
    assert [f.camera for f in done.frames] == ["corner"]
    assert h.one("c1", p.DeleteCamera(id=0, name="corner")).code == "not_permitted"


def test_changes_take_effect_at_the_next_frame(h):
    h.create(name="a", fps=10)
    h.frame()
    h.one("c1", p.SetCamera(id=0, name="a", changes=p.CameraChanges(width_px=48, height_px=16, passes=["rgb", "depth"], encoding="png")))
    h.frame()
    first, second = h.sink.get("a", 0)[0], h.sink.get("a", 1)[0]
    assert first.passes[0].shape == [24, 32, 3] and [x.name for x in first.passes] == ["rgb"]
    assert second.passes[0].shape == [16, 48, 3] and second.passes[0].encoding == "png"
    assert second.passes[1].name == "depth" and second.passes[1].encoding == "raw"


def test_a_resent_request_is_answered_again_without_acting_twice(h):
    raw = p.CreateCamera(id=77, camera=p.CameraSpec(name="once")).model_dump_json().encode()
    first = h.one("c1", None, raw=raw)
    again = h.one("c1", None, raw=raw)
    assert isinstance(first, p.CameraCreated) and again == first


def test_one_cameras_render_failure_leaves_the_others_streaming():
    h = Harness(renderer=FakeRenderer(fail_for={"broken"}))
    h.create(name="broken", fps=10)
    h.create(name="fine", fps=10)
    done = h.frame()[0]
    assert [f.camera for f in done.frames] == ["fine"]
    status = h.one("c1", p.GetStatus(id=0))
    stats = {c.name: c for c in status.cameras}
    assert stats["broken"].dropped == 1 and stats["fine"].frames_sent == 1


def test_continuous_mode_follows_wall_time_and_counts_drops():
    h = Harness(mode="continuous")
    h.create(name="a", fps=10)
    t0 = h.now
    while h.now < t0 + 1.0:  # a renderer that keeps up: poll every 10 ms for one second
        h.svc.poll(h.now)
        h.now += 0.01
    h.svc.poll(h.now)
    sent = h.svc.cameras["a"].frames_sent
    assert sent == 11  # t = 0.0 … 1.0 s
    assert h.svc.cameras["a"].dropped == 0
    h.now += 0.55  # the loop stalled for 0.55 s: 5 instants passed, the newest is rendered
    h.svc.poll(h.now)
    cam = h.svc.cameras["a"]
    assert cam.dropped == 4 and cam.frames_sent == 12
    assert h.sink.get("a", None)[0].sim_time_s == pytest.approx(1.5)


def test_request_frame_in_continuous_mode_says_what_to_do():
    h = Harness(mode="continuous")
    reply = h.frame()[0]
    assert reply.code == "wrong_mode" and "set_mode" in reply.message


def test_get_frame_from_the_buffer(h):
    h.create(name="a", fps=10, buffer_frames=3, passes=["rgb", "semantic", "instance", "depth"])
    for _ in range(5):
        h.frame()
    out = h.send("c1", p.GetFrame(id=0, name="a", seq=4))
    (o,) = out
    assert o.reply.header.seq == 4 and len(o.parts) == 4
    assert h.sink.buffer.seqs("a") == [2, 3, 4]
    assert h.one("c1", p.GetFrame(id=0, name="a", seq=0)).code == "not_found"


def test_a_failing_world_step_answers_every_waiting_client():
    h = Harness()
    h.create(name="a", fps=10)
    h.frame("c1")
    assert h.frame("c2") == []  # c2 waits for c1

    def broken(*_):
        raise RuntimeError("simulator crashed")

    h.svc.world.state_at = broken
    out = h.send("c1", p.RequestFrame(id=0))
    assert {o.client for o in out} == {"c1", "c2"}
    assert all(o.reply.code == "internal" and "simulator crashed" in o.reply.message for o in out)
    # …and the service still answers.
    assert isinstance(h.one("c1", p.GetStatus(id=0)), p.Status)


def test_a_deleted_cameras_frames_do_not_come_back_under_its_name():
    h = Harness()
    h.sink = Publisher(None, None, threaded=True)  # the real, threaded order of events
    h.svc.sink = h.sink
    try:
        h.create(name="x", fps=10)
        h.frame()
        h.one("c1", p.DeleteCamera(id=0, name="x"))
        h.create(name="x", fps=10, width_px=64, height_px=48)
        h.sink.flush()
        assert h.sink.get("x", 0) is None  # the old x's frame went with it
        h.frame()
        h.sink.flush()
        assert h.sink.get("x", None)[0].width_px == 64
    finally:
        h.sink.close()


def test_a_client_answered_after_a_long_wait_keeps_its_place_in_the_barrier():
    h = Harness(lease_timeout_s=5.0)
    h.create(name="a", fps=10)
    h.frame("c1")
    assert h.frame("c2") == []  # c2 joins and waits for c1
    assert len(h.send("c1", p.RequestFrame(id=0))) == 2  # both served
    assert h.frame("c1") == []  # c1 asks and waits…
    h.now += 8.0  # …for longer than the lease, while c2 thinks
    out = h.send("c2", p.RequestFrame(id=0))
    assert {o.client for o in out} == {"c1", "c2"}
    h.now += 2.0
    assert h.svc.poll(h.now) == []  # c1 was answered 2 s ago: still in the barrier
    assert h.frame("c2") == []  # so c2 waits for c1 again


def test_changing_fps_or_mode_never_renders_an_instant_twice(h):
    h.create(name="a", fps=10)
    h.frame()
    h.frame()  # t = 0.0, 0.1
    h.one("c1", p.SetCamera(id=0, name="a", changes=p.CameraChanges(fps=20)))
    h.one("c1", p.SetMode(id=0, mode="on_demand"))
    done = h.frame()[0]
    assert done.sim_time_s == pytest.approx(0.15)  # the next 20 fps instant, not 0.1 again
    times = [h.sink.get("a", s)[0].sim_time_s for s in h.sink.buffer.seqs("a")]
    assert len(set(times)) == len(times)


def test_a_ptz_zoom_through_set_camera_keeps_its_speed_limit(h):
    h.create(name="z", type="ptz", fps=10, fov_deg=60, ptz=p.PTZLimits(max_zoom_dps=10))
    reply = h.one("c1", p.SetCamera(id=0, name="z", changes=p.CameraChanges(fov_deg=20)))
    assert reply.camera.params.fov_deg == 60 and reply.camera.target_fov_deg == 20
    for _ in range(11):
        h.frame()  # 1 s
    assert h.one("c1", p.GetCamera(id=0, name="z")).camera.params.fov_deg == pytest.approx(50)


def test_a_reused_id_for_a_different_request_is_answered_not_mistaken_for_a_resend(h):
    first = h.one("c1", None, raw=b'{"id": 9, "type": "list_cameras"}')
    other = h.one("c1", None, raw=b'{"id": 9, "type": "get_status"}')
    assert isinstance(first, p.CameraList) and isinstance(other, p.Status)
    h.create(name="a", fps=10)
    assert h.frame("c1") and h.frame("c2") == []  # c2 waits with its request id
    waiting_id = h.svc.clients["c2"].pending_id
    clash = h.one("c2", None, raw=json.dumps({"id": waiting_id, "type": "get_status"}).encode())
    assert clash.code == "bad_request" and "still waiting" in clash.message


def test_non_utf8_bytes_get_a_bad_request_not_an_internal_error(h):
    reply = h.one("c1", None, raw=b"\xff\xfe{\x00")
    assert reply.code == "bad_request" and reply.details


def test_a_new_frame_request_supersedes_a_waiting_one_and_both_ids_get_one_reply(h):
    h.create("c1", name="a")
    h.create("c2", name="b")
    h.frame("c2")  # c2 alone in the barrier: done at once; from now on c1 waits for c2
    first = p.RequestFrame(id=501)
    assert h.send("c1", first, first.model_dump_json().encode()) == []
    second = p.RequestFrame(id=502)
    replies = h.send("c1", second, second.model_dump_json().encode())
    assert [(o.reply.id, o.reply.type) for o in replies] == [(501, "error")] and "superseded" in replies[0].reply.message
    out = h.send("c2", p.RequestFrame(id=0))  # the barrier completes: c1's newer request is answered
    assert [(o.client, o.reply.type) for o in out if o.client == "c1"] == [("c1", "frame_done")]
    assert [o.reply.id for o in out if o.client == "c1"] == [502]


def test_on_demand_frames_wait_for_room_in_the_publisher_queue_instead_of_dropping():
    sink = Publisher(None, None, queue_size=2)  # threaded; a tiny queue
    try:
        svc = Service(scenes.load("test"), FakeRenderer(), sink, ServiceSettings(mode="on_demand"), 0.0)
        for i in range(8):
            raw = p.CreateCamera(id=i + 1, camera=p.CameraSpec(name=f"c{i}", width_px=16, height_px=16)).model_dump_json().encode()
            svc.handle("me", raw, 0.0)
        out = svc.handle("me", p.RequestFrame(id=99).model_dump_json().encode(), 0.0)
        done = out[0].reply
        assert isinstance(done, p.FrameDone) and len(done.frames) == 8
        sink.flush()
        assert all(sink.get(f.camera, f.seq) is not None for f in done.frames)  # every frame named is buffered
        assert sum(sink.dropped_frames(f"c{i}") for i in range(8)) == 0
    finally:
        sink.close()


def test_a_forgotten_clients_cameras_become_orphans_that_another_client_can_take_over(h):
    h.create("c1", name="left_behind", type="mobile")
    h.one("c2", p.GetStatus(id=0))
    with pytest.raises(AssertionError):  # not c2's camera
        assert isinstance(h.one("c2", p.MoveCamera(id=0, name="left_behind", position_m=(1, 0, 0))), p.CameraState)
    h.now += 120.0  # c1 is killed: no goodbye, silence
    h.one("c2", p.GetStatus(id=0))
    h.svc.poll(h.now)
    assert h.svc.cameras["left_behind"].owner is None
    moved = h.one("c2", p.MoveCamera(id=0, name="left_behind", position_m=(1, 0, 0)))
    assert isinstance(moved, p.CameraState) and moved.camera.owner == "c2"  # taken over
    refused = h.one("c1", p.MoveCamera(id=0, name="left_behind", position_m=(2, 0, 0)))  # c1 comes back: too late
    assert isinstance(refused, p.ErrorReply) and refused.code == "not_owner"


def test_a_pipelining_client_resending_an_earlier_request_gets_its_answer_not_a_second_action(h):
    h.create(name="ptz", type="ptz", fps=10, pan_deg=0.0)
    rotate = b'{"id": 500, "type": "rotate_camera", "name": "ptz", "pan_deg": 10.0, "relative": true}'
    first = h.one("c1", None, raw=rotate)
    create = b'{"id": 501, "type": "create_camera", "camera": {"name": "extra", "width_px": 32, "height_px": 24}}'
    h.one("c1", None, raw=create)
    delete = b'{"id": 502, "type": "delete_camera", "name": "extra"}'
    h.one("c1", None, raw=delete)
    for k in range(RESEND_CACHE_SIZE - 3):  # more requests in flight, up to the cache's size
        h.one("c1", p.GetStatus(id=0))
    # The three early answers were lost; the client resends them, oldest first.
    assert h.one("c1", None, raw=rotate) == first  # not turned twice
    assert h.one("c1", None, raw=create).type == "camera_created"  # the same answer, not re-created after its delete
    assert "extra" not in {c.name for c in h.one("c1", p.ListCameras(id=0)).cameras}
    assert h.one("c1", p.GetCamera(id=0, name="ptz")).camera.target_pan_deg == first.camera.target_pan_deg
    assert RESEND_CACHE_SIZE >= 16


@pytest.mark.parametrize("raw, echoed", [
    (b'{"id": "17", "type": "list_cameras", "colour": 1}', 17),
    (b'{"id": 18.0, "type": "list_cameras", "colour": 1}', 18),
    (b'{"id": -3, "type": "list_cameras"}', -3),
    (b'{"id": 19, "type": "no_such_request"}', 19),
    (b'{"id": 20, "type": "create_camera", "camera": {"name": "x", "type": "bogus"}}', 20),
    (b'{"id": 99999999999999999999, "type": "list_cameras"}', 99999999999999999999),
    (b'{"id": "x", "type": "list_cameras"}', None),
    (b'{"id": true, "type": "list_cameras", "colour": 1}', None),
])
def test_an_invalid_request_is_answered_with_its_id_whenever_it_reads_as_an_integer(h, raw, echoed):
    reply = h.one("c1", None, raw=raw)
    assert reply.type == "error" and reply.code == "bad_request" and reply.id == echoed
