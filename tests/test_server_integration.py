"""Real ZeroMQ sockets on loopback, a fake renderer: the server and client talking."""

import time

import numpy as np
import pytest
import zmq

from mss_client import protocol as p
from mss_client.client import Client
from mss_client.errors import NameTaken, NotPermitted, TransportError, WrongMode


def _client(server, **kw):
    return Client(server.bind, timeout_s=kw.pop("timeout_s", 3.0), **kw)


def test_two_clients_each_receive_only_their_topics(server_factory):
    server = server_factory()
    with _client(server, name="a") as a, _client(server, name="b") as b:
        a.create_camera("cam_a", width_px=32, height_px=24, fps=20)
        b.create_camera("cam_b", width_px=40, height_px=30, fps=20)
        b.create_camera("cam_ab", width_px=16, height_px=16, fps=20)  # 'cam_a' must not match it
        sub_a, sub_b = a.subscribe("cam_a"), b.subscribe("cam_b", "cam_ab")
        got_a, got_b = set(), set()
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and (len(got_a) < 5 or len(got_b) < 10):
            if (f := sub_a.recv(0.05)) is not None:
                got_a.add((f.header.camera, f.header.seq))
                assert f["rgb"].shape == (24, 32, 3)
            if (f := sub_b.recv(0.05)) is not None:
                got_b.add((f.header.camera, f.header.seq))
        assert {c for c, _ in got_a} == {"cam_a"}
        assert {c for c, _ in got_b} == {"cam_b", "cam_ab"}


def test_camera_rules_over_the_wire(server_factory):
    server = server_factory()
    with _client(server) as c:
        info = c.create_camera("fast", fps=45, width_px=64, height_px=64)
        assert info.params.fps == 30 and "set to 30" in c.last_notes[0]
        assert (info.params.width_px, info.params.height_px) == (64, 64)
        with pytest.raises(NameTaken, match="'fast' exists already"):
            c.create_camera("fast")
        c.create_camera("still", type="fixed")
        with pytest.raises(NotPermitted, match="fixed"):
            c.move_camera("still", (1, 1, 1))
        c.create_camera("head", type="ptz")
        with pytest.raises(NotPermitted, match="never translates"):
            c.move_camera("head", (1, 0, 0), relative=True)
        with pytest.raises(WrongMode):
            c.request_frame()
        names = {cam.name for cam in c.list_cameras()}
        assert {"fast", "still", "head", "corner", "bus_front"} <= names


def test_on_demand_with_a_sleeping_client_loses_no_frame(server_factory):
    server = server_factory(mode="on_demand")
    with _client(server) as c:
        c.create_camera("slow_algo", width_px=32, height_px=24, fps=10, passes=["rgb", "depth"])
        sub = c.subscribe("slow_algo")
        seqs = []
        for _ in range(6):
            frames = c.next_frames(sub)
            seqs.append(frames["slow_algo"].header.seq)
            assert frames["slow_algo"]["depth"].dtype == np.float32
            time.sleep(0.15)  # a slow algorithm: the world waits
        assert seqs == list(range(6))
        assert c.status().sim_time_s == pytest.approx(0.5)


def test_cameras_at_one_tick_see_the_same_world_and_the_special_cam_follows_its_bus(server_factory):
    server = server_factory(mode="on_demand")
    with _client(server) as c:
        c.create_camera("rider", parent="bus", mount="front", width_px=32, height_px=24, fps=10)
        c.create_camera("watcher", position_m=(0, -20, 5), look_at_m=(0, 0, 1), width_px=32, height_px=24, fps=10)
        sub = c.subscribe("rider", "watcher")
        positions = []
        for _ in range(3):
            frames = c.next_frames(sub)
            r, w = frames["rider"].header, frames["watcher"].header
            assert (r.tick, r.sim_time_s) == (w.tick, w.sim_time_s)
            assert r.entities == w.entities
            positions.append(np.array(r.world_from_camera)[:3, 3])
        assert np.linalg.norm(positions[2] - positions[0]) == pytest.approx(1.6)  # 0.2 s at 8 m/s


def test_garbage_on_the_control_socket_gets_typed_errors(server_factory):
    server = server_factory()
    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(server.bind)
    try:
        for message in ([b"{oops"], [b"one", b"two"], [b'{"id": 3, "type": "hello", "v": 9}'], [b"x" * (2 << 20)]):
            sock.send_multipart(message)
            assert sock.poll(3000), f"no reply to {message[0][:20]!r}"
            reply = p.REPLY_ADAPTER.validate_json(sock.recv())
            assert isinstance(reply, p.ErrorReply) and reply.code in ("bad_request", "unsupported_version")
        # …and the server still works.
        sock.send(p.Hello(id=4).model_dump_json().encode())
        assert sock.poll(3000) and p.REPLY_ADAPTER.validate_json(sock.recv()).type == "hello_reply"
    finally:
        sock.close()


def test_a_server_gone_silent_raises_a_transport_error_after_bounded_retries():
    import threading

    ctx = zmq.Context()
    router = ctx.socket(zmq.ROUTER)
    port = router.bind_to_random_port("tcp://127.0.0.1")
    seen = []

    def answer_the_hello_only():
        while router.poll(3000):
            identity, raw = router.recv_multipart()
            seen.append(raw)
            if len(seen) == 1:
                hello = p.HelloReply(id=p.REQUEST_ADAPTER.validate_json(raw).id, server_version="0", client_id="c", scene="test",
                                     scene_description="", classes=[], scene_cameras=[], entities=[],
                                     publish_endpoint="tcp://127.0.0.1:9", mode="on_demand", real_time_factor=1.0)
                router.send_multipart([identity, hello.model_dump_json().encode()])

    thread = threading.Thread(target=answer_the_hello_only)
    thread.start()
    c = Client(f"tcp://127.0.0.1:{port}", timeout_s=0.2, retries=2, context=ctx, goodbye_on_close=False)
    try:
        with pytest.raises(TransportError, match=f"no reply from tcp://127.0.0.1:{port} to list_cameras after 3 tries of 0.2 s: check"):
            c.list_cameras()
        assert c.reconnects == 2  # bounded: two retries, then the error
    finally:
        c.close()
        thread.join()
        router.close(linger=0)
        ctx.term()
    assert len(seen) == 4  # the hello, then the request three times


def test_status_reports_requested_and_delivered_fps(server_factory):
    server = server_factory()
    with _client(server) as c:
        c.create_camera("ten", width_px=16, height_px=16, fps=10)
        time.sleep(1.2)
        (stats,) = [s for s in c.status().cameras if s.name == "ten"]
        assert stats.requested_fps == 10 and stats.frames_sent >= 8
        assert 5 < stats.delivered_fps < 15


def test_a_server_that_cannot_start_leaves_nothing_open():
    import threading

    import scenes
    from mss_server.server import Server
    from tests.fakes import FakeRenderer

    before = {t.name for t in threading.enumerate()}
    taken = zmq.Context.instance().socket(zmq.PUB)
    taken.bind("tcp://127.0.0.1:*")
    port = int(taken.getsockopt_string(zmq.LAST_ENDPOINT).rpartition(":")[2])
    try:
        with pytest.raises(zmq.ZMQError):  # control binds, the frame port is taken: the constructor fails…
            Server(scenes.load("test"), FakeRenderer(), "tcp://127.0.0.1:*", publish=f"tcp://127.0.0.1:{port}")
    finally:
        taken.close(linger=0)
    assert {t.name for t in threading.enumerate()} <= before  # …and returns (no hang in term()), no thread left
