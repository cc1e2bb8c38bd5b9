"""`mss serve` with Blender, driven by `mss cameras` and `mss snapshot` as a user would; its
process life: signals, SIGKILL and a restart from its state file."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import cv2
import pytest

from mss_client.client import Client
from mss_client.errors import NotOwner, ShuttingDown
from mss_client.semantics import PALETTE_RGB
from tests.ports import free_port_run

pytestmark = pytest.mark.blender


def _serve(endpoint: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", endpoint, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except OSError:
                continue
            children.setdefault(ppid, []).append(int(entry))
    found, todo = [], [pid]
    while todo:
        kids = children.get(todo.pop(), [])
        found += kids
        todo += kids
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.fixture
def served():
    port = free_port_run()
    endpoint = f"tcp://127.0.0.1:{port}"
    proc = _serve(endpoint)
    yield endpoint, proc
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=10)


def _mss(*args):
    return subprocess.run([sys.executable, "-m", "mss_client.cli", *args], capture_output=True, text=True, timeout=120)


def test_serve_snapshot_cameras_and_a_clean_shutdown(served, tmp_path):
    endpoint, proc = served
    with Client(endpoint, timeout_s=20.0) as c:  # waits for Blender to load
        assert c.server.scene == "test"
        c.create_camera("user_cam", type="mobile", position_m=(-20, -12, 5), look_at_m=(0, 0, 1), width_px=64, height_px=48, fps=5)
        result = _mss("snapshot", "--connect", endpoint, "--camera", "user_cam", "--out", str(tmp_path / "rgb.png"))
        assert result.returncode == 0, result.stderr
        rgb = cv2.imread(str(tmp_path / "rgb.png"))
        assert rgb.shape == (48, 64, 3) and rgb.std() > 5
        # A stopped scene camera, a pass it does not stream: snapshot starts, takes and restores.
        result = _mss("snapshot", "--connect", endpoint, "--camera", "corner", "--pass", "semantic", "--out", str(tmp_path / "sem.png"))
        assert result.returncode == 0, result.stderr
        semantic = cv2.imread(str(tmp_path / "sem.png"))[..., ::-1]
        assert {tuple(x) for x in semantic.reshape(-1, 3).tolist()} <= {tuple(x) for x in PALETTE_RGB.tolist()}
        corner = c.get_camera("corner")
        assert not corner.params.streaming and corner.params.passes == ["rgb"]
        listing = _mss("cameras", "--connect", endpoint)
        assert listing.returncode == 0, listing.stderr
        lines = {line.split()[0]: line.split() for line in listing.stdout.splitlines()[1:]}
        assert lines["user_cam"][1:4] == ["user", "mobile", "64×48"] and lines["corner"][1] == "scene"
        sub = c.subscribe("user_cam")
        assert sub.recv(20.0) is not None
        children = _descendants(proc.pid)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
        assert proc.returncode == 0, err
        assert "stopped" in out
        while sub.recv(5.0) is not None:  # the frames still on their way, then the goodbye
            pass
        assert sub.server_gone
        assert not [pid for pid in children if _alive(pid)], "a child process outlived the server"


@pytest.mark.parametrize("sig, workers", [(signal.SIGINT, 0), (signal.SIGTERM, 1)], ids=["sigint", "sigterm-with-a-worker"])
def test_a_signal_answers_the_waiting_client_says_goodbye_and_leaves_no_process(sig, workers):
    endpoint = f"tcp://127.0.0.1:{free_port_run()}"
    proc = _serve(endpoint, "--mode", "on_demand", "--workers", str(workers))
    try:
        with Client(endpoint, timeout_s=20.0) as a, Client(endpoint, timeout_s=20.0, retries=0) as b:
            a.create_camera("cam", width_px=32, height_px=24, fps=5)
            sub = b.subscribe("cam")
            a.request_frame()  # a is in the barrier: b's request waits for it
            result = {}

            def wait():
                try:
                    b.request_frame(timeout_s=60.0)
                except Exception as exc:
                    result["error"] = exc

            t = threading.Thread(target=wait)
            t.start()
            deadline = time.monotonic() + 20
            while a.status().on_demand_waiting != 1 and time.monotonic() < deadline:
                time.sleep(0.05)
            children = _descendants(proc.pid)
            assert len(children) >= workers  # a render worker is a child process: the check below is not vacuous
            proc.send_signal(sig)
            t.join(timeout=30)
            assert isinstance(result.get("error"), ShuttingDown), result
            out, err = proc.communicate(timeout=20)
            assert proc.returncode == 0 and "stopped" in out, err
            assert "Traceback" not in err, err
            while sub.recv(5.0) is not None:
                pass
            assert sub.server_gone
            assert not [pid for pid in children if _alive(pid)], "a child process outlived the server"
            a.timeout_s = b.timeout_s = 0.2  # their goodbyes go to a stopped server
            a.retries = 0
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)


def _comparable(cameras):
    # What a restart keeps: everything but the frame counters (the world starts again).
    return {c.name: c.model_dump(exclude={"frames_sent", "next_seq", "world_from_camera"}) for c in cameras}


def test_sigkill_and_restart_restore_every_camera_and_the_client_goes_on(tmp_path):
    endpoint = f"tcp://127.0.0.1:{free_port_run()}"
    state = tmp_path / "state.json"
    proc = _serve(endpoint, "--state", str(state))
    c = other = None
    try:
        Client(endpoint, timeout_s=60.0).close()  # wait until it serves (hello is tried once)
        # Retries that outlast a restart: 6 tries of 5 s.
        c = Client(endpoint, timeout_s=5.0, retries=5)
        other = Client(endpoint, timeout_s=5.0, retries=5)
        c.create_camera("walker", type="mobile", position_m=(-20, -12, 5), look_at_m=(0, 0, 1), width_px=32, height_px=24, fps=5)
        c.move_camera("walker", (1, 0, 0), relative=True)
        c.create_camera("rider", parent="bus", mount="front", width_px=24, height_px=16, fps=5, encoding="png", passes=["rgb", "depth"])
        c.create_camera("head", type="ptz", position_m=(0, -15, 6), width_px=16, height_px=16, fps=2, streaming=False)
        c.rotate_camera("head", pan_deg=40, tilt_deg=-20)
        deadline = time.monotonic() + 20
        while abs((head := c.get_camera("head")).pan_deg - head.target_pan_deg) > 1e-6 and time.monotonic() < deadline:
            time.sleep(0.1)  # the head turns at its speed limit; let it arrive
        c.save_preset("head", "gate")
        other.set_camera("corner", streaming=True, width_px=32, height_px=24, fps=2)
        c.set_mode("continuous", real_time_factor=0.5)
        before = _comparable(c.list_cameras())
        sub = c.subscribe("walker")
        first = sub.recv(20.0)
        assert first is not None

        proc.kill()  # SIGKILL: no goodbye, no chance to save anything more
        proc.wait(timeout=10)
        killed_at = time.time()
        proc = _serve(endpoint, "--state", str(state))

        after = _comparable(c.list_cameras())  # the same Client: its retries carry it over the restart
        assert after == before
        assert c.status().real_time_factor == 0.5
        assert c.get_camera("walker").owner == c.server.client_id
        with pytest.raises(NotOwner):
            other.delete_camera("walker")  # ownership survived the restart too
        c.goto_preset("head", "gate")
        c.move_camera("walker", (0, 1, 0), relative=True)
        # The subscription reconnects by itself. Frames still queued from the old server come
        # first (published before the kill); then the new server's, whose seq starts again from
        # 0 with the new world (docs/reliability.md).
        for _ in range(300):
            frame = sub.recv(30.0)
            assert frame is not None and frame.header.camera == "walker"
            if frame.header.wall_time_s > killed_at:
                break
        else:
            raise AssertionError("no frame of the restarted server")
        assert frame.header.seq <= (time.time() - killed_at) * 5  # counted from 0 again (5 fps), not continued
        assert frame["rgb"].shape == (24, 32, 3)
        saved = {cam["name"]: cam for cam in json.loads(state.read_text())["cameras"]}
        assert saved["walker"]["owner"] == c.server.client_id and saved["head"]["presets"] == {"gate": [40.0, -20.0, 60.0]}
    finally:
        for client in (c, other):  # also when an assertion failed: never leave a client to the garbage collector
            if client is not None:
                client.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            proc.communicate(timeout=20)


def test_snapshot_of_a_missing_camera_is_a_clear_error(served, tmp_path):
    endpoint, _ = served
    Client(endpoint, timeout_s=20.0).close()  # wait until it serves
    result = _mss("snapshot", "--connect", endpoint, "--camera", "nope", "--out", str(tmp_path / "x.png"))
    assert result.returncode == 1 and "no camera 'nope'" in result.stderr and "Traceback" not in result.stderr
