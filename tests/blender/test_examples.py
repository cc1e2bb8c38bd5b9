"""Every example in examples/ runs against a real `mss serve` (Blender) and says what it should."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from mss_client.client import Client
from tests.ports import free_port_run

pytestmark = pytest.mark.blender
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _serve(scene: str):
    endpoint = f"tcp://127.0.0.1:{free_port_run()}"
    proc = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", scene, "--bind", endpoint],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # unread pipes would fill up
    Client(endpoint, timeout_s=60.0, retries=0).close()  # returns once Blender has loaded the scene
    return endpoint, proc


@pytest.fixture(scope="module")
def test_scene_server():
    endpoint, proc = _serve("test")
    yield endpoint
    proc.terminate()
    proc.wait(timeout=20)


def _run(example: str, endpoint: str, *args: str) -> str:
    result = subprocess.run([sys.executable, str(EXAMPLES / example), "--connect", endpoint, *args],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


def test_slow_algorithm_loses_no_frame(test_scene_server):
    out = _run("slow_algorithm.py", test_scene_server, "--frames", "4", "--work-s", "0.2", "--size", "32x24")
    seqs = [int(s) for s in re.findall(r"frame seq (\d+)", out)]
    assert len(seqs) == 4 and seqs == list(range(seqs[0], seqs[0] + 4))
    assert "lost 0" in out


def test_ptz_patrol_reaches_each_preset_at_its_speed_limit(test_scene_server, tmp_path):
    out = _run("ptz_patrol.py", test_scene_server, "--size", "32x24", "--out", str(tmp_path))
    legs = re.findall(r"reached in ([\d.]+) s of simulation \(speed limits allow ([\d.]+) s\)", out)
    assert len(legs) == 3
    for took, allowed in legs:  # never faster than the limits; at most two 10 fps frames later
        assert float(allowed) - 1e-6 <= float(took) <= float(allowed) + 0.2 + 1e-6
    assert len(list(tmp_path.glob("*.png"))) == 3


def test_bus_rider_moves_with_the_bus(test_scene_server, tmp_path):
    out = _run("bus_rider.py", test_scene_server, "--frames", "3", "--size", "32x24", "--out", str(tmp_path))
    offsets = {float(x) for x in re.findall(r"([\d.]+) m from the bus centre", out)}
    assert len(offsets) == 1  # rigidly mounted: always the same distance from the bus centre
    travelled = float(re.search(r"travelled ([\d.]+) m", out).group(1))
    assert travelled > 0.5


def test_recorder_writes_every_camera_of_every_instant(test_scene_server, tmp_path):
    out = _run("record_cameras.py", test_scene_server, "--frames", "3", "--size", "32x24", "--out", str(tmp_path))
    assert "north 3 frames, south 3 frames, east 3 frames" in out
    for cam in ("north", "south", "east"):
        assert len(list((tmp_path / cam).glob("*_rgb.png"))) == 3
        assert len(list((tmp_path / cam).glob("*_depth.png"))) == 3


def test_people_detector_is_scored_against_ground_truth_boxes(tmp_path):
    endpoint, proc = _serve("eps_lite")
    try:
        out = _run("detect_people.py", endpoint, "--frames", "2", "--size", "320x240", "--min-height-px", "32",
                   "--out", str(tmp_path))
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    m = re.search(r"people seen (\d+); scored: TP (\d+) FP (\d+) FN (\d+); precision (\S+) recall (\S+)", out)
    assert m, out
    seen, tp, fp, fn = (int(g) for g in m.groups()[:4])
    assert seen > 0 and tp + fn > 0  # the hall's crowd is in view and some of it is scored
    for value in m.groups()[4:]:
        assert value == "nan" or 0.0 <= float(value) <= 1.0
    assert len(list(tmp_path.glob("*.png"))) == 2


def test_render_one_view_finds_the_bus_where_its_centre_projects():
    result = subprocess.run([sys.executable, str(EXAMPLES / "render_one_view.py")], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    m = re.search(r"instance id there: (\d+) \(bus is (\d+)\)", result.stdout)
    assert m and m.group(1) == m.group(2), result.stdout


def test_demo_client_reports_every_camera_and_writes_its_images(test_scene_server, tmp_path):
    out = _run("demo_client.py", test_scene_server, "--seconds", "2", "--out", str(tmp_path))
    rows = re.findall(r"^(\w+) +(\d+) +([\d.]+) +([\d.]+) +(\d+)$", out, flags=re.M)  # camera frames requested delivered dropped
    table = {name: rest for name, *rest in rows}
    assert set(table) == {"fixed_cam", "mobile_cam", "ptz_cam", "bus_cam", "drone_down"}, out
    assert all(int(frames) > 0 for frames, *_ in table.values()), out  # each camera delivered frames
    assert len(re.findall(r"tick \d+ t=", out)) == 3  # three on-demand instants
    assert "fixed_cam ground truth" in out and len(list(tmp_path.glob("*.png"))) >= 7
