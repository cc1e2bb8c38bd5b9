"""`mss serve` with Blender, driven by `mss cameras` and `mss snapshot` as a user would."""

import json
import signal
import socket
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from mss_client.client import Client
from mss_client.semantics import PALETTE_RGB

pytestmark = pytest.mark.blender


def _free_port_pair() -> int:
    for _ in range(50):
        with socket.socket() as a, socket.socket() as b:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            try:
                b.bind(("127.0.0.1", port + 1))
            except OSError:
                continue
            return port
    raise RuntimeError("no free pair of ports")


@pytest.fixture
def served():
    port = _free_port_pair()
    endpoint = f"tcp://127.0.0.1:{port}"
    proc = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", endpoint],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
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
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "stopped" in out


def test_snapshot_of_a_missing_camera_is_a_clear_error(served, tmp_path):
    endpoint, _ = served
    Client(endpoint, timeout_s=20.0).close()  # wait until it serves
    result = _mss("snapshot", "--connect", endpoint, "--camera", "nope", "--out", str(tmp_path / "x.png"))
    assert result.returncode == 1 and "no camera 'nope'" in result.stderr and "Traceback" not in result.stderr
