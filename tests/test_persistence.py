"""The camera registry and settings survive a restart of the service (state file)."""

import json

import pytest

import scenes
from mss_client import protocol as p
from mss_server.persistence import FORMAT_VERSION, StateFileError, StateStore
from mss_server.publisher import Publisher
from mss_server.service import Service, ServiceSettings
from tests.fakes import FakeRenderer


class Run:
    """One life of a server process: a service on the state file."""

    def __init__(self, state_path, scene="test"):
        self.svc = Service(scenes.load(scene), FakeRenderer(), Publisher(None, None, threaded=False),
                           ServiceSettings(mode="continuous", state_path=str(state_path)), 0.0)
        self.ids = iter(range(1, 10**6))

    def one(self, client, request):
        out = self.svc.handle(client, request.model_copy(update={"id": next(self.ids)}).model_dump_json().encode(), 0.0)
        assert len(out) == 1
        return out[0].reply


def _comparable(cameras):
    # What a restart keeps; the counters start again (docs/reliability.md).
    return {c.name: c.model_dump(exclude={"frames_sent", "next_seq"}) for c in cameras}


def test_every_camera_comes_back_with_its_parameters_owner_and_presets(tmp_path):
    state = tmp_path / "state.json"
    first = Run(state)
    assert first.one("alice", p.CreateCamera(id=0, camera=p.CameraSpec(
        name="rider", parent="bus", mount="front", width_px=48, height_px=32, fps=12, encoding="png", passes=["rgb", "depth"]))).type == "camera_created"
    first.one("alice", p.CreateCamera(id=0, camera=p.CameraSpec(name="head", type="ptz", position_m=(3, 4, 5), fov_deg=50,
                                                                ptz=p.PTZLimits(max_pan_dps=45), streaming=False)))
    first.one("alice", p.RotateCamera(id=0, name="head", pan_deg=30, tilt_deg=-10))
    first.one("alice", p.SavePreset(id=0, name="head", preset="door"))
    first.one("bob", p.CreateCamera(id=0, camera=p.CameraSpec(name="walker_cam", type="mobile", position_m=(1, 1, 2), buffer_frames=5)))
    first.one("bob", p.MoveCamera(id=0, name="walker_cam", position_m=(0.5, 0, 0), relative=True))
    first.one("bob", p.ZoomCamera(id=0, name="walker_cam", fov_deg=75))
    first.one("bob", p.SetCamera(id=0, name="corner", changes=p.CameraChanges(streaming=True, width_px=64, height_px=48, fps=5)))
    first.one("bob", p.SetMode(id=0, mode="on_demand", real_time_factor=2.5))
    before = _comparable(first.one("bob", p.ListCameras(id=0)).cameras)

    second = Run(state)  # a new process on the same file
    after = _comparable(second.one("carol", p.ListCameras(id=0)).cameras)
    assert after == before
    assert (second.svc.mode, second.svc.real_time_factor) == ("on_demand", 2.5)
    assert after["head"]["owner"] == "alice" and after["walker_cam"]["owner"] == "bob"
    assert after["head"]["presets"] == ["door"]
    # Ownership holds across the restart, and the restored cameras work.
    assert second.one("carol", p.DeleteCamera(id=0, name="head")).code == "not_owner"
    assert second.one("alice", p.GotoPreset(id=0, name="head", preset="door")).type == "camera_state"
    done = second.svc.handle("alice", p.RequestFrame(id=999).model_dump_json().encode(), 0.0)[0].reply
    assert {f.camera for f in done.frames} == {"rider", "walker_cam", "corner"}
    assert done.tick == 1 and all(f.seq == 0 for f in done.frames)  # the world and the seq numbers start again


def test_the_file_is_written_on_changes_only_and_atomically(tmp_path):
    run = Run(tmp_path)  # a folder: the file inside it
    store = run.svc._store
    assert store.path == tmp_path / "mss_state.json" and store.writes == 1  # at start: the check that it can be written
    run.one("a", p.CreateCamera(id=0, camera=p.CameraSpec(name="x", width_px=16, height_px=16)))
    assert store.writes == 2 and json.loads(store.path.read_text())["cameras"][-1]["name"] == "x"
    run.one("a", p.ListCameras(id=0))
    run.one("a", p.GetStatus(id=0))
    assert run.one("a", p.MoveCamera(id=0, name="x", position_m=(1, 0, 0))).code == "not_permitted"  # fixed: refused
    assert store.writes == 2  # reads and refused requests write nothing
    run.one("a", p.DeleteCamera(id=0, name="x"))
    assert store.writes == 3 and "x" not in {c["name"] for c in json.loads(store.path.read_text())["cameras"]}
    # A write that fails half-way leaves the previous file whole and no temporary file behind.
    good = store.path.read_text()
    with pytest.raises(TypeError):
        store.save({"format": 1, "cameras": [object()]})
    assert store.path.read_text() == good and [f.name for f in tmp_path.iterdir()] == ["mss_state.json"]


def test_a_goodbye_deletes_the_clients_cameras_from_the_file_too(tmp_path):
    run = Run(tmp_path / "s.json")
    run.one("a", p.CreateCamera(id=0, camera=p.CameraSpec(name="x")))
    run.one("a", p.Goodbye(id=0))
    assert "x" not in Run(tmp_path / "s.json").svc.cameras


def test_a_state_file_of_another_scene_is_refused(tmp_path):
    state = tmp_path / "s.json"
    StateStore(state).save({"format": 1, "scene": "city", "mode": "continuous", "real_time_factor": 1.0, "cameras": []})
    with pytest.raises(ValueError, match="of scene 'city'"):
        Run(state)


def test_a_request_resent_to_the_restarted_server_is_answered_not_carried_out_twice(tmp_path):
    # The server created the camera and saved it, then died before its reply left: the client
    # resends the same request (same id, same bytes) to the restarted server.
    raw = p.CreateCamera(id=77, camera=p.CameraSpec(name="once", width_px=16, height_px=16)).model_dump_json().encode()
    (first,) = Run(tmp_path / "s.json").svc.handle("alice", raw, 0.0)
    (again,) = Run(tmp_path / "s.json").svc.handle("alice", raw, 0.0)
    assert isinstance(again.reply, p.CameraCreated) and again.reply == first.reply
    # A new request with that name is a new request: refused as usual.
    second = Run(tmp_path / "s.json")
    assert second.one("alice", p.CreateCamera(id=0, camera=p.CameraSpec(name="once"))).code == "name_taken"


def test_with_fsync_the_file_is_the_same(tmp_path):
    data = {"format": FORMAT_VERSION, "scene": "test", "mode": "continuous", "real_time_factor": 1.0, "cameras": [], "replies": {}}
    store = StateStore(tmp_path / "s.json", fsync=True)
    store.save(data)
    assert StateStore(tmp_path / "s.json").load() == data and [f.name for f in tmp_path.iterdir()] == ["s.json"]


def test_the_server_writes_once_per_batch_of_requests(tmp_path):
    run = Run(tmp_path / "s.json")
    store = run.svc._store
    for k in range(5):
        raw = p.CreateCamera(id=k + 1, camera=p.CameraSpec(name=f"c{k}", width_px=16, height_px=16)).model_dump_json().encode()
        run.svc.handle("a", raw, 0.0, save_state=False)
    assert store.writes == 1  # the start's
    run.svc.save_state()
    run.svc.save_state()  # nothing changed since: no write
    assert store.writes == 2 and {f"c{k}" for k in range(5)} <= set(Run(tmp_path / "s.json").svc.cameras)


def test_a_camera_or_reply_that_no_longer_fits_is_skipped_not_fatal(tmp_path):
    state = tmp_path / "s.json"
    run = Run(state)
    run.one("a", p.CreateCamera(id=0, camera=p.CameraSpec(name="good", width_px=16, height_px=16)))
    run.one("a", p.CreateCamera(id=0, camera=p.CameraSpec(name="gone", parent="bus", width_px=16, height_px=16)))
    data = json.loads(state.read_text())
    next(c for c in data["cameras"] if c["name"] == "gone")["parent"] = "no_such_bus"  # e.g. the scene changed
    data["replies"]["a"][2]["surprise"] = 1  # e.g. another version's reply
    state.write_text(json.dumps(data))
    again = Run(state).svc
    assert "good" in again.cameras and "gone" not in again.cameras and "a" not in again._last_reply


def test_an_unwritable_state_path_refuses_to_start(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    with pytest.raises(StateFileError, match="cannot write the state file"):
        Run(blocker / "state.json")
    with pytest.raises(StateFileError, match="cannot write"):
        StateStore(blocker / "state.json").probe()
    # mss serve says so and exits 2 before it loads Blender or binds anything.
    from mss_client.cli import main as cli_main

    assert cli_main(["serve", "--state", str(blocker / "state.json"), "--bind", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert "mss serve: --state" in err and "cannot write the state file" in err


def test_a_write_that_fails_later_is_reported_and_retried_until_it_succeeds(tmp_path):
    folder = tmp_path / "state"
    run = Run(folder / "s.json")
    events = []
    run.svc.sink.announce = lambda payload, block=True: events.append(json.loads(payload))
    run.one("a", p.CreateCamera(id=0, camera=p.CameraSpec(name="kept", width_px=16, height_px=16)))
    assert run.one("a", p.GetStatus(id=0)).state_error is None
    (folder / "s.json").unlink()
    folder.rmdir()
    folder.write_text("now a file: no write can reach the state file")
    # The change stands (it is answered as done) and everyone is told the file is not written.
    assert run.one("a", p.CreateCamera(id=0, camera=p.CameraSpec(name="late", width_px=16, height_px=16))).type == "camera_created"
    error = run.one("a", p.GetStatus(id=0)).state_error
    assert error is not None and str(folder / "s.json") in error
    assert [e["type"] for e in events] == ["state_write_failed"] and events[0]["message"] == error
    run.svc.poll(0.5)  # retried at most once a second: no new notice, the same error
    run.svc.poll(2.0)
    assert [e["type"] for e in events] == ["state_write_failed"]
    folder.unlink()
    folder.mkdir()
    run.svc.poll(4.0)  # the next retry succeeds without any new request
    assert run.one("a", p.GetStatus(id=0)).state_error is None
    assert [e["type"] for e in events] == ["state_write_failed", "state_write_recovered"]
    assert {"kept", "late"} <= set(Run(folder / "s.json").svc.cameras)


def _ptz_pose(run, name):
    cam = run.svc.cameras[name]
    return cam.pan_deg, cam.tilt_deg, cam.params.fov_deg


def test_a_ptz_head_resumes_after_a_restart_where_it_was(tmp_path):
    from mss_server.service import _MOTION_SAVE_S

    state = tmp_path / "s.json"
    run = Run(state)
    run.one("a", p.CreateCamera(id=0, camera=p.CameraSpec(name="head", type="ptz", position_m=(0, 0, 5), pan_deg=0, tilt_deg=0,
                                                            fov_deg=60, streaming=False,
                                                            ptz=p.PTZLimits(max_pan_dps=45, max_tilt_dps=20, max_zoom_dps=10))))
    run.one("a", p.RotateCamera(id=0, name="head", pan_deg=120, tilt_deg=-30))
    run.one("a", p.ZoomCamera(id=0, name="head", fov_deg=40))
    for k in range(1, 15):  # 1.4 s of motion, then a kill (no goodbye, no request since the rotate)
        run.svc.poll(0.1 * k)
    pan, tilt, fov = _ptz_pose(run, "head")
    assert 0 < pan < 120 and -30 < tilt < 0 and 40 < fov < 60  # still turning
    back = _ptz_pose(Run(state), "head")
    # Back at most _MOTION_SAVE_S of motion behind, never ahead, and going on to the same target.
    for now, then, speed_dps in zip((pan, tilt, fov), back, (45, 20, 10)):
        assert abs(now - then) <= speed_dps * _MOTION_SAVE_S + 1e-9
    assert 0 < back[0] <= pan and tilt <= back[1] < 0 and fov <= back[2] < 60
    for k in range(15, 60):  # 6 s: the head arrives (tilt is the slowest: 1.5 s)
        run.svc.poll(0.1 * k)
    assert _ptz_pose(run, "head") == (120, -30, 40)
    again = Run(state)
    assert _ptz_pose(again, "head") == (120, -30, 40)  # its arrival was written
    assert not again.svc.cameras["head"].is_moving()


def test_a_format_1_file_keeps_its_owners_under_their_new_ids(tmp_path):
    from mss_server.access import client_id_of

    identity = b"mss-\x01\x02old-client"
    old_id = identity.hex()
    curve_id = "K" * 40 + ":" + identity.hex()
    state = tmp_path / "s.json"
    run = Run(state)
    run.one(old_id, p.CreateCamera(id=0, camera=p.CameraSpec(name="plain", width_px=16, height_px=16)))
    run.one(curve_id, p.CreateCamera(id=0, camera=p.CameraSpec(name="curved", width_px=16, height_px=16)))
    data = json.loads(state.read_text())
    data["format"] = 1  # as the previous version wrote it: ids were the identity in hex
    state.write_text(json.dumps(data))
    cams = Run(state).svc.cameras
    assert cams["plain"].owner == client_id_of(identity)
    assert cams["curved"].owner == client_id_of(identity, "K" * 40)
