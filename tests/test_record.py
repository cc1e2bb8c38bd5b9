"""`record` against a real server with the fake renderer (no Blender): frames per camera
whatever their rates, the server's mode and cameras put back, a resume, a progress bar."""

import io
import json
import threading

import pytest

import scenes
from mss_client.client import Client
from mss_client.errors import InvalidArgument, NotOwner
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
        assert frames == list(range(8)) and (tmp_path / "top" / "depth" / "000007.exr").is_file()  # float metres by default
        assert not (tmp_path / "top" / "semantic").exists()
        with pytest.raises(InvalidArgument, match="at least 1"):
            record(owner, tmp_path, 0, cameras=["corner"])


def test_a_refused_recording_leaves_no_files(server, tmp_path):
    with Client(server.bind, timeout_s=5.0) as owner, Client(server.bind, timeout_s=5.0) as other:
        owner.create_camera("mine", width_px=32, height_px=24, fps=10)
        with pytest.raises(NotOwner):
            record(other, tmp_path / "ds", 3, cameras=["mine"], progress=None)
        assert not (tmp_path / "ds").exists()
        assert owner.status().mode == "continuous"  # put back


def test_the_same_owner_key_records_the_cameras_a_program_made(server, tmp_path):
    with Client(server.bind, timeout_s=5.0, owner_key="lab-42") as program:
        cam = program.create_camera("mine", width_px=32, height_px=24, fps=10)
        # What `mss record --owner-key lab-42` does: another connection, the same owner, no goodbye.
        with Client(server.bind, timeout_s=5.0, owner_key="lab-42", goodbye_on_close=False) as recorder:
            counts = record(recorder, tmp_path, 3, cameras=["mine"], passes=["rgb"], progress=None)
        assert counts["frames"] == {"mine": 3}
        assert program.get_camera("mine").owner == program.server.client_id  # still there, still the program's
        cam.fps = 5  # and the program still steers it
        assert program.get_camera("mine").params.fps == 5
        with Client(server.bind, timeout_s=5.0, owner_key="another") as stranger:
            with pytest.raises(NotOwner):
                stranger.set_camera("mine", fps=2)


def test_mss_record_owner_key_records_a_programs_cameras_and_a_refused_run_leaves_no_files(server, tmp_path, capsys):
    from mss_client.cli import main

    with Client(server.bind, timeout_s=5.0, owner_key="lab-7") as program:
        program.create_camera("mine", width_px=32, height_px=24, fps=10)
        base = ["record", "--connect", server.bind, "--cameras", "mine", "--frames", "2", "--passes", "rgb"]
        assert main(base + ["--out", str(tmp_path / "refused")]) == 1  # without the key: another owner's camera
        err = capsys.readouterr().err
        assert "[not_owner]" in err and "--owner-key KEY" in err, err
        assert not (tmp_path / "refused").exists()
        assert main(base + ["--out", str(tmp_path / "ds"), "--owner-key", "lab-7"]) == 0
        lines = (tmp_path / "ds" / "mine" / "frames.jsonl").read_text().splitlines()
        assert [json.loads(x)["frame"] for x in lines] == [0, 1]
        assert program.get_camera("mine").owner == program.server.client_id  # no goodbye: the program keeps its camera
