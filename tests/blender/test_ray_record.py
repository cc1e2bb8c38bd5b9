"""`mss record --ray` (mss_server/distributed/ray_record.py) against the single process: a
local Ray with 2 actors writes the dataset that `mss record` writes against `mss serve
--mode on_demand --replay-world FILE`, byte for byte (2 tiny cameras at different rates, few
frames), also when an actor is killed mid-run, and when the run is interrupted and resumed
(in process, and by SIGINT to `mss record --ray`, whose same command then resumes)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mss_client.client import Client
from tests.blender.test_record_cli import RIG as RECORD_RIG, ctrl_c_as_in_a_terminal
from tests.ports import free_port_run

if os.environ.get("CI"):
    import ray  # in CI (bootstrap.sh test installs the extra) a missing ray is a failure, never a skip
else:
    ray = pytest.importorskip("ray", reason="the Ray tests need the ray extra: pip install 'mss[ray]'")

from mss_server.distributed.ray_record import WORLD_FILE, record_on_ray  # noqa: E402

pytestmark = [pytest.mark.blender, pytest.mark.slow]

RIG = RECORD_RIG + "fps = 3\n"  # mss record's rig, its last camera (east) at another rate
FRAMES = 6


@pytest.fixture(scope="module")
def local_ray():
    # ray.init replaces SIGTERM's handler with one that exits: later tests must get theirs back.
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
    yield
    ray.shutdown()
    for sig, handler in handlers.items():
        signal.signal(sig, handler)


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    path = tmp_path_factory.mktemp("rig") / "rig.toml"
    path.write_text(RIG)
    return path


@pytest.fixture(scope="module")
def ray_dataset(local_ray, rig, tmp_path_factory):
    out = tmp_path_factory.mktemp("ray") / "data"
    record_on_ray(out, FRAMES, "test", rig=rig, actors_per_node=2, chunk_frames=2, progress=None)
    return out


def _files(root: Path) -> dict[str, bytes]:
    """Every file's bytes, with what differs between any two runs taken out: the frames'
    wall-clock times and the run log (dataset.json's ``runs``), and the kept world file."""
    files = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).as_posix()
        if not path.is_file() or rel == WORLD_FILE:
            continue
        data = path.read_bytes()
        if path.name == "frames.jsonl":
            lines = [json.loads(line) for line in data.splitlines()]
            for line in lines:
                line["header"].pop("wall_time_s")
            data = json.dumps(lines).encode()
        elif path.name == "dataset.json":
            manifest = json.loads(data)
            manifest.pop("runs")
            data = json.dumps(manifest).encode()
        files[rel] = data
    return files


def _single_process(world: Path, rig: Path, out: Path) -> None:
    endpoint = f"tcp://127.0.0.1:{free_port_run()}"
    server = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", endpoint,
                               "--mode", "on_demand", "--replay-world", str(world)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        Client(endpoint, timeout_s=60.0).close()  # waits for Blender to load
        result = subprocess.run([sys.executable, "-m", "mss_client.cli", "record", "--connect", endpoint, "--rig", str(rig),
                                 "--frames", str(FRAMES), "--out", str(out)], capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
    finally:
        server.kill()
        server.wait(timeout=10)


def test_two_actors_write_the_single_process_dataset_byte_for_byte(ray_dataset, rig, tmp_path):
    reference = tmp_path / "single"
    _single_process(ray_dataset / WORLD_FILE, rig, reference)
    ours, theirs = _files(ray_dataset), _files(reference)
    assert sorted(ours) == sorted(theirs)
    assert len([f for f in ours if f.endswith(".png")]) == 2 * FRAMES * 3  # rgb, semantic, instance per frame
    differ = [name for name in ours if ours[name] != theirs[name]]
    assert differ == []
    manifest = json.loads((ray_dataset / "dataset.json").read_text())
    nodes = manifest["runs"][-1]["ray"]["nodes"]
    assert sum(n["frames"] for n in nodes.values()) == 2 * FRAMES and sum(n["actors"] for n in nodes.values()) == 2


def test_an_actor_killed_mid_run_loses_no_frame_and_duplicates_none(ray_dataset, rig, tmp_path):
    out = tmp_path / "killed"
    killed, result_pids = [], []

    def kill_one(result, actors):
        result_pids.append(result["pid"])
        if not killed:  # the actor that just finished a task, with its next one queued or running
            os.kill(result["pid"], signal.SIGKILL)
            killed.append(result["pid"])

    record_on_ray(out, FRAMES, "test", rig=rig, replay_world=str(ray_dataset / WORLD_FILE), actors_per_node=2, chunk_frames=1,
                  progress=None, on_result=kill_one)
    before = set(result_pids[:1])
    assert killed and len(set(result_pids) - before) >= 2  # the other actor and the restarted one rendered the rest
    assert _files(out) == _files(ray_dataset)


def test_an_interrupted_run_resumes_to_the_same_dataset(ray_dataset, rig, tmp_path):
    out = tmp_path / "resumed"

    def interrupt(result, actors):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        record_on_ray(out, FRAMES, "test", rig=rig, replay_world=str(ray_dataset / WORLD_FILE), actors_per_node=2,
                      chunk_frames=2, progress=None, on_result=interrupt)
    first = json.loads((out / "dataset.json").read_text())["runs"][-1]["last_frames"]
    assert 0 < sum(first.values()) < 2 * FRAMES
    record_on_ray(out, FRAMES, "test", rig=rig, replay_world=str(ray_dataset / WORLD_FILE), actors_per_node=2, chunk_frames=2,
                  progress=None)
    assert _files(out) == _files(ray_dataset)


def test_ctrl_c_stops_mss_record_ray_and_the_same_command_resumes(local_ray, rig, tmp_path):
    """The CLI: SIGINT mid-run exits 130 with the frames so far; the same command (no
    --replay-world: it takes DIR's kept world recording) writes the rest, and the result is
    the dataset of an uninterrupted run over that world."""
    out, frames = tmp_path / "cli", 40
    command = [sys.executable, "-m", "mss_client.cli", "record", "--ray", "--scene", "test", "--rig", str(rig), "--frames", str(frames),
               "--chunk-frames", "1", "--out", str(out)]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, preexec_fn=ctrl_c_as_in_a_terminal)
    first_frame = out / "west" / "frames.jsonl"
    try:
        deadline = time.monotonic() + 300  # bounds a failing test only: Ray's and the actors' start
        while not (first_frame.is_file() and first_frame.read_text().count("\n") >= 1) and run.poll() is None:
            assert time.monotonic() < deadline, "no frame written"
            time.sleep(0.05)
        run.send_signal(signal.SIGINT)
        _, err = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 130, err
    assert "interrupted" in err and "run the same command again" in err
    done = json.loads((out / "dataset.json").read_text())["runs"][-1]["last_frames"]
    assert 0 < sum(done.values()) < 2 * frames
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env)
    assert resumed.returncode == 0, resumed.stderr
    reference = tmp_path / "reference"
    record_on_ray(reference, frames, "test", rig=rig, replay_world=str(out / WORLD_FILE), actors_per_node=2, chunk_frames=8, progress=None)
    assert _files(out) == _files(reference)
