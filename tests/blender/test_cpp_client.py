"""The C++ client's example against a real `mss serve` (Blender, the test scene, 32×24)."""

import re
import subprocess
import sys

import numpy as np
import pytest

from mss_client.client import Client
from tests.cpp_build import cpp_example, read_netpbm, run_example  # noqa: F401 - cpp_example is a fixture
from tests.ports import free_port_run

pytestmark = pytest.mark.blender

LINE = re.compile(r"camera=(\S+) seq=(\d+) tick=(\d+) sim_time_s=(\S+) size=(\d+)x(\d+)")


@pytest.fixture(scope="module")
def endpoint():
    endpoint = f"tcp://127.0.0.1:{free_port_run()}"
    proc = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", endpoint],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        Client(endpoint, timeout_s=20.0).close()  # waits until Blender has loaded the scene
        yield endpoint
    finally:
        proc.kill()
        proc.wait(timeout=10)


def test_example_saves_a_rendered_frame(cpp_example, endpoint, tmp_path):
    with Client(endpoint, timeout_s=10.0) as c:
        class_ids = {cls.id for cls in c.server.classes}
        watcher = c.subscribe("cpp_cam")  # sees the same broadcast as the C++ client
        result = run_example(cpp_example, "--connect", endpoint, "--camera", "cpp_cam", "--width", "32", "--height", "24",
                             "--out", str(tmp_path))
        assert result.returncode == 0, result.stderr
        line = LINE.fullmatch(result.stdout.strip())
        assert line is not None, result.stdout
        camera, seq, tick, sim_time_s, width, height = line.groups()
        assert (camera, width, height) == ("cpp_cam", "32", "24")
        magic, w, h, rgb_bytes = read_netpbm(tmp_path / "frame.ppm")
        assert (magic, w, h, len(rgb_bytes)) == (b"P6", 32, 24, 32 * 24 * 3)
        rgb = np.frombuffer(rgb_bytes, np.uint8).reshape(24, 32, 3)
        assert rgb.std() > 5  # a rendered view, not a blank image
        magic, w, h, semantic_bytes = read_netpbm(tmp_path / "semantic.pgm")
        assert (magic, w, h, len(semantic_bytes)) == (b"P5", 32, 24, 32 * 24)
        ids = set(np.frombuffer(semantic_bytes, np.uint8).tolist())
        assert ids <= class_ids and len(ids) >= 3  # ground, buildings, ... in view, nothing but scene classes
        frames = {}
        while int(seq) not in frames and (frame := watcher.recv(10.0)) is not None:
            frames[frame.header.seq] = frame
        seen = frames[int(seq)]  # the same frame as the Python client decoded it
        assert seen.header.tick == int(tick) and float(sim_time_s) == pytest.approx(seen.header.sim_time_s, rel=1e-5)
        assert rgb_bytes == seen["rgb"].tobytes() and semantic_bytes == seen["semantic"].tobytes()
        assert "cpp_cam" not in {cam.name for cam in c.list_cameras()}  # the example deleted it


def test_an_error_reply_is_a_nonzero_exit_with_the_servers_code(cpp_example, endpoint, tmp_path):
    result = run_example(cpp_example, "--connect", endpoint, "--camera", "cpp_bad", "--width", "5", "--out", str(tmp_path))
    assert result.returncode == 1
    assert "server error bad_request:" in result.stderr and "width_px" in result.stderr
    assert not (tmp_path / "frame.ppm").exists()
