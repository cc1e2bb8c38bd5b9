"""The C++ client (mss_client/cpp) over real sockets without Blender: against the real server
with a fake renderer, and against a scripted ROUTER for the Lazy Pirate retry.
tests/blender/test_cpp_client.py runs it against `mss serve` with Blender."""

import json
import re
import threading

import cv2
import numpy as np
import pytest
import zmq

import scenes
from mss_client.client import Client
from mss_server.server import Server
from tests.cpp_build import cpp_example, read_netpbm, run_example  # noqa: F401 - cpp_example is a fixture
from tests.fakes import FakeRenderer

LINE = re.compile(r"camera=(\S+) seq=(\d+) tick=(\d+) sim_time_s=(\S+) size=(\d+)x(\d+)")


@pytest.fixture
def server():
    server = Server(scenes.load("test"), FakeRenderer(), "tcp://127.0.0.1:*")
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server
    server.stop()
    thread.join(timeout=10)
    assert not thread.is_alive(), "server did not stop"


def test_example_saves_exactly_the_broadcast_frame(cpp_example, server, tmp_path):
    with Client(server.bind, timeout_s=3.0) as c:
        watcher = c.subscribe("cpp_cam")  # sees the same broadcast as the C++ client
        result = run_example(cpp_example, "--connect", server.bind, "--camera", "cpp_cam", "--width", "32", "--height", "24",
                             "--out", str(tmp_path))
        assert result.returncode == 0, result.stderr
        line = LINE.fullmatch(result.stdout.strip())
        assert line is not None, result.stdout
        camera, seq, tick, sim_time_s, width, height = line.groups()
        assert (camera, width, height) == ("cpp_cam", "32", "24")
        frames = {}
        while int(seq) not in frames and (frame := watcher.recv(5.0)) is not None:
            frames[frame.header.seq] = frame
        seen = frames[int(seq)]
        assert seen.header.tick == int(tick) and float(sim_time_s) == pytest.approx(seen.header.sim_time_s, rel=1e-5)
        magic, w, h, rgb = read_netpbm(tmp_path / "frame.ppm")
        assert (magic, w, h) == (b"P6", 32, 24) and rgb == seen["rgb"].tobytes()
        assert np.all(np.frombuffer(rgb, np.uint8).reshape(24, 32, 3)[..., 1] == int(tick) % 256)  # the fake's tick mark
        magic, w, h, semantic = read_netpbm(tmp_path / "semantic.pgm")
        assert (magic, w, h) == (b"P5", 32, 24) and semantic == seen["semantic"].tobytes()
        assert "cpp_cam" not in {cam.name for cam in c.list_cameras()}  # the example deleted it


@pytest.mark.parametrize("encoding, rgb_file", [("png", "frame.png"), ("jpeg", "frame.jpg")])
def test_encoded_parts_are_saved_as_the_files_sent(cpp_example, server, tmp_path, encoding, rgb_file):
    with Client(server.bind, timeout_s=3.0) as c:
        watcher = c.subscribe("cpp_cam")
        result = run_example(cpp_example, "--connect", server.bind, "--encoding", encoding, "--out", str(tmp_path))
        assert result.returncode == 0, result.stderr
        seq = int(LINE.fullmatch(result.stdout.strip())[2])
        frames = {}
        while seq not in frames and (frame := watcher.recv(5.0)) is not None:
            frames[frame.header.seq] = frame
        rgb = cv2.imread(str(tmp_path / rgb_file), cv2.IMREAD_UNCHANGED)[..., ::-1]
        assert np.array_equal(rgb, frames[seq]["rgb"])  # the same bytes, decoded by the same codec
        semantic = cv2.imread(str(tmp_path / "semantic.png"), cv2.IMREAD_UNCHANGED)  # labels are never lossy
        assert np.array_equal(semantic, frames[seq]["semantic"])


def test_an_error_reply_is_a_nonzero_exit_with_the_servers_code(cpp_example, server, tmp_path):
    result = run_example(cpp_example, "--connect", server.bind, "--width", "5", "--out", str(tmp_path))
    assert result.returncode == 1
    assert "server error bad_request:" in result.stderr and "width_px" in result.stderr
    assert not (tmp_path / "frame.ppm").exists()


def test_a_silent_server_gets_the_same_request_again_and_stale_replies_are_ignored(cpp_example, tmp_path):
    context = zmq.Context()
    router = context.socket(zmq.ROUTER)
    router.setsockopt(zmq.ROUTER_HANDOVER, 1)  # as the server does: a reconnect takes over the identity
    port = router.bind_to_random_port("tcp://127.0.0.1")
    seen = []

    def serve():  # try 1: silence; try 2: a reply to an id given up on, then the answer
        while len(seen) < 2 and router.poll(20_000):
            seen.append(router.recv_multipart())
        if len(seen) == 2:
            identity, request = seen[1][0], json.loads(seen[1][1])
            for reply_id, code in ((request["id"] - 1, "internal"), (request["id"], "shutting_down")):
                reply = {"id": reply_id, "v": 1, "type": "error", "code": code, "message": f"answer to {reply_id}"}
                router.send_multipart([identity, json.dumps(reply).encode()])

    thread = threading.Thread(target=serve)
    thread.start()
    try:
        result = run_example(cpp_example, "--connect", f"tcp://127.0.0.1:{port}", "--timeout", "0.5", "--out", str(tmp_path))
    finally:
        thread.join(timeout=30)
        router.close(linger=0)
        context.term()
    assert len(seen) == 2, result.stderr
    (identity_1, request_1), (identity_2, request_2) = seen
    assert identity_1 == identity_2 and request_1 == request_2  # same identity, same id: the server answers once
    hello = json.loads(request_1)
    assert hello["type"] == "hello" and hello["v"] == 1
    assert result.returncode == 1
    assert f"server error shutting_down: answer to {hello['id']}" in result.stderr and "internal" not in result.stderr
