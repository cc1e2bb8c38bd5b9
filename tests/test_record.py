"""`record` against a real server with the fake renderer (no Blender): frames per camera
whatever their rates, the server's mode and cameras put back, a resume, a progress bar."""

import io
import json
import threading

import pytest

import scenes
from mss_client.client import Client
from mss_client.record import record
from mss_server.server import Server
from mss_server.service import ServiceSettings
from tests.fakes import FakeRenderer


@pytest.fixture
def server():
    srv = Server(scenes.load("test"), FakeRenderer(), "tcp://127.0.0.1:*", settings=ServiceSettings(mode="continuous"))
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    yield srv
    srv.stop()
    thread.join(timeout=10)


def test_record_cameras_at_two_rates_restores_the_server_and_resumes(server, tmp_path):
    with Client(server.bind, timeout_s=5.0) as owner:
        owner.set_camera("corner", width_px=32, height_px=24, fps=10)
        owner.set_camera("top", width_px=32, height_px=24, fps=4)
        bar = io.StringIO()
        counts = record(owner, tmp_path, 5, cameras=["corner", "top"], passes=["rgb", "depth"], progress=bar)
        assert counts["frames"] == {"corner": 5, "top": 5}
        assert "10/10 frames" in bar.getvalue()
        assert owner.status().mode == "continuous"
        for name in ("corner", "top"):
            params = owner.get_camera(name).params
            assert not params.streaming and params.passes == ["rgb"]
        ticks = {name: [json.loads(x)["header"]["tick"] for x in (tmp_path / name / "frames.jsonl").read_text().splitlines()]
                 for name in ("corner", "top")}
        times = [json.loads(x)["header"]["sim_time_s"] for x in (tmp_path / "top" / "frames.jsonl").read_text().splitlines()]
        assert times == pytest.approx([times[0] + k * 0.25 for k in range(5)])  # every instant of the 4 fps camera
        assert ticks["corner"] == sorted(set(ticks["corner"]))
        more = record(owner, tmp_path, 8, cameras=["corner", "top"], passes=["rgb", "depth"], progress=None)
        assert more["frames"] == {"corner": 8, "top": 8}
        frames = [json.loads(x)["frame"] for x in (tmp_path / "top" / "frames.jsonl").read_text().splitlines()]
        assert frames == list(range(8)) and (tmp_path / "top" / "depth" / "000007.png").is_file()
        assert not (tmp_path / "top" / "semantic").exists()
        with pytest.raises(ValueError, match="at least 1"):
            record(owner, tmp_path, 0, cameras=["corner"])
