"""`mss record` against a real `mss serve --scene test`: 2 tiny cameras, 3 frames, then a
resume to 5; the files agree with each other and across cameras."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from mss_client.client import Client
from mss_client.dataset import image_path
from mss_client.images import rgb_from_instance_png
from tests.ports import free_port_run

pytestmark = pytest.mark.blender

RIG = """
[defaults]
width_px = 32
height_px = 24
fps = 5
type = "fixed"

[[camera]]
name = "west"
position_m = [-14, -9, 4]
look_at_m = [0, 0, 1]

[[camera]]
name = "east"
position_m = [12, -10, 5]
look_at_m = [0, 0, 1]
"""


@pytest.fixture
def served():
    endpoint = f"tcp://127.0.0.1:{free_port_run()}"
    proc = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", endpoint],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        Client(endpoint, timeout_s=30.0).close()  # waits for Blender to load
        yield endpoint
    finally:
        proc.kill()
        proc.wait(timeout=10)


def _record(endpoint, rig, out, frames):
    return subprocess.run([sys.executable, "-m", "mss_client.cli", "record", "--connect", endpoint, "--rig", str(rig),
                           "--frames", str(frames), "--out", str(out)], capture_output=True, text=True, timeout=300)


def test_record_two_cameras_then_resume(served, tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG)
    out = tmp_path / "data"
    result = _record(served, rig, out, 3)
    assert result.returncode == 0, result.stderr
    assert "6/6 frames" in result.stderr  # the progress bar
    for cam in ("west", "east"):
        records = [json.loads(line) for line in (out / cam / "frames.jsonl").read_text().splitlines()]
        assert [r["frame"] for r in records] == [0, 1, 2]
        for pass_name in ("rgb", "semantic", "instance", "depth"):
            assert image_path(out, cam, pass_name, 1).is_file()  # img1/000002.png, …, depth/000002.exr
        # Every visible object's box is the box of its id in the instance image on disk.
        for r in records:
            instance = rgb_from_instance_png(cv2.imread(str(out / cam / "instance" / f"{r['frame'] + 1:06d}.png"))[..., ::-1])
            for o in r["header"]["objects"]:
                if o["box_px"] is not None:
                    ys, xs = np.nonzero(instance == o["instance_id"])
                    assert [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1] == o["box_px"]
    west = [json.loads(x) for x in (out / "west" / "frames.jsonl").read_text().splitlines()]
    east = [json.loads(x) for x in (out / "east" / "frames.jsonl").read_text().splitlines()]
    assert [r["header"]["tick"] for r in west] == [r["header"]["tick"] for r in east]  # same instants
    # One id per entity, in every camera and file.
    name_of = {}
    for r in west + east:
        for o in r["header"]["objects"]:
            assert name_of.setdefault(o["instance_id"], o["name"]) == o["name"]
    assert name_of, "the cameras should see the bus, the walker or the drone"
    gt_ids = {int(line.split(",")[1]) for cam in ("west", "east") for line in (out / cam / "gt" / "gt.txt").read_text().splitlines()}
    mtmc_ids = {int(line.split()[1]) for line in (out / "mtmc_gt.txt").read_text().splitlines()}
    coco = json.loads((out / "coco.json").read_text())
    coco_ids = {a["track_id"] for a in coco["annotations"]}
    assert mtmc_ids == coco_ids and mtmc_ids <= gt_ids <= set(name_of)
    assert {a["entity"] for a in coco["annotations"]} <= set(name_of.values())
    cal = json.loads((out / "calibration.json").read_text())["cameras"]
    assert set(cal) == {"west", "east"} and not cal["west"]["moving"]
    assert json.loads((out / "events.json").read_text()).keys() == {"world_events", "view_events", "handovers"}
    with Client(served) as c:  # the server is as it was: continuous, the rig's cameras gone
        assert c.status().mode == "continuous"
        assert not {"west", "east"} & {cam.name for cam in c.list_cameras()}

    again = _record(served, rig, out, 5)
    assert again.returncode == 0, again.stderr
    west2 = [json.loads(x) for x in (out / "west" / "frames.jsonl").read_text().splitlines()]
    assert [r["frame"] for r in west2] == [0, 1, 2, 3, 4]
    assert west2[:3] == west
    ticks = [r["header"]["tick"] for r in west2]
    assert ticks == sorted(set(ticks))  # the world went on: later instants, no repeats
    assert len((out / "west" / "gt" / "gt.txt").read_text().splitlines()) >= len(gt_ids)
    manifest = json.loads((out / "dataset.json").read_text())
    assert [r["first_frames"] for r in manifest["runs"]] == [{"west": 0, "east": 0}, {"west": 3, "east": 3}]


def ctrl_c_as_in_a_terminal() -> None:
    """Popen's preexec_fn for a command the test interrupts: a suite started from a background
    job inherits SIGINT ignored (POSIX), and Python then leaves Ctrl-C ignored in the child."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_keeps_the_frames_so_far_and_the_same_command_resumes(served, tmp_path):
    import signal
    import time

    rig = tmp_path / "rig.toml"
    rig.write_text(RIG)
    out = tmp_path / "data"
    cmd = [sys.executable, "-m", "mss_client.cli", "record", "--connect", served, "--rig", str(rig), "--frames", "400", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=ctrl_c_as_in_a_terminal)
    frames_file = out / "west" / "frames.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not frames_file.is_file() or len(frames_file.read_text().splitlines()) < 3):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "run the same command again" in err and "Traceback" not in err
    done = {cam: len((out / cam / "frames.jsonl").read_text().splitlines()) for cam in ("west", "east")}
    assert 3 <= min(done.values()) < 400
    gt_lines = (out / "west" / "gt" / "gt.txt").read_text().splitlines()  # written on the way out
    assert {int(line.split(",")[0]) for line in gt_lines} <= set(range(1, done["west"] + 1))
    with Client(served) as c:
        assert c.status().mode == "continuous"
    target = max(done.values()) + 2
    again = _record(served, rig, out, target)
    assert again.returncode == 0, again.stderr
    for cam in ("west", "east"):
        frames = [json.loads(x)["frame"] for x in (out / cam / "frames.jsonl").read_text().splitlines()]
        assert frames == list(range(target))


RIG_REPLAY = RIG + """
[[camera]]
name = "north"
fps = 3
position_m = [0, 14, 6]
look_at_m = [0, 0, 1]
"""


def _serve(*args):
    endpoint = f"tcp://127.0.0.1:{free_port_run()}"
    proc = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", endpoint, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    Client(endpoint, timeout_s=30.0).close()
    return endpoint, proc


def test_a_recorded_world_replayed_with_another_rig_gives_the_same_frames(tmp_path):
    """Both servers on demand, so both recordings start at t = 0 (in continuous mode the
    clock runs from the server's start)."""
    import signal

    world = tmp_path / "world.jsonl.gz"
    (tmp_path / "rig.toml").write_text(RIG)
    (tmp_path / "rig2.toml").write_text(RIG_REPLAY)
    endpoint, proc = _serve("--mode", "on_demand", "--record-world", str(world))
    try:
        result = _record(endpoint, tmp_path / "rig.toml", tmp_path / "live", 8)
        assert result.returncode == 0, result.stderr
    finally:
        proc.send_signal(signal.SIGTERM)  # closes the recording
        proc.communicate(timeout=30)
    endpoint, proc = _serve("--mode", "on_demand", "--replay-world", str(world))
    try:
        result = _record(endpoint, tmp_path / "rig2.toml", tmp_path / "replay", 4)
        assert result.returncode == 0, result.stderr
    finally:
        proc.kill()
        proc.wait(timeout=10)
    live = [json.loads(x) for x in (tmp_path / "live" / "west" / "frames.jsonl").read_text().splitlines()]
    replay = [json.loads(x) for x in (tmp_path / "replay" / "west" / "frames.jsonl").read_text().splitlines()]
    assert len(replay) == 4 and image_path(tmp_path / "replay", "north", "rgb", 3).is_file()
    for a, b in zip(live, replay):
        assert a["header"]["sim_time_s"] == b["header"]["sim_time_s"]
        assert a["header"]["entities"] == b["header"]["entities"] and a["header"]["objects"] == b["header"]["objects"]
        for pass_name in ("rgb", "semantic", "instance", "depth"):
            live_file, replay_file = (image_path(tmp_path / run, "west", pass_name, a["frame"]) for run in ("live", "replay"))
            assert live_file.read_bytes() == replay_file.read_bytes()


def test_recording_a_scene_camera_puts_its_settings_back(served, tmp_path):
    with Client(served) as c:
        c.set_camera("corner", width_px=32, height_px=24)
        before = c.get_camera("corner").params
    out = tmp_path / "data"
    result = subprocess.run([sys.executable, "-m", "mss_client.cli", "record", "--connect", served, "--cameras", "corner",
                             "--frames", "2", "--passes", "rgb,instance", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in (out / "corner").iterdir()) == ["frames.jsonl", "gt", "img1", "instance", "seqinfo.ini"]
    with Client(served) as c:
        after = c.get_camera("corner").params
    assert after == before and not after.streaming and after.passes == ["rgb"]
    missing = subprocess.run([sys.executable, "-m", "mss_client.cli", "record", "--connect", served, "--cameras", "nope",
                              "--frames", "2", "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=60)
    assert missing.returncode == 1 and "no camera 'nope'" in missing.stderr and "Traceback" not in missing.stderr
