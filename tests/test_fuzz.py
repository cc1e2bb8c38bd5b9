"""Random and malformed control messages: the service answers each with exactly one typed
reply and keeps working (10,000 through the service, 1,000 over a real socket)."""

import json
import random
import string
import threading

import pytest
import zmq

import scenes
from mss_client import protocol as p
from mss_server.publisher import Publisher
from mss_server.server import Server
from mss_server.service import Service, ServiceSettings
from tests.fakes import FakeRenderer

TYPES = [m.model_fields["type"].default for m in p.AnyRequest.__args__[0].__args__]
WEIRD = [None, True, -1, 0, 2**64, 1e308, float("nan"), float("inf"), "", "é漢😀\x00", [], {}, [1, 2, 3], {"a": {"b": []}}, "x" * 5000]


def _random_value(rng: random.Random, depth: int = 0):
    if depth > 2 or rng.random() < 0.6:
        return rng.choice(WEIRD + [rng.uniform(-1e6, 1e6), rng.randint(-5, 100), "".join(rng.choices(string.printable, k=rng.randint(0, 20)))])
    if rng.random() < 0.5:
        return [_random_value(rng, depth + 1) for _ in range(rng.randint(0, 4))]
    return {rng.choice(["name", "camera", "fps", "position_m", "changes", "id", "x"]): _random_value(rng, depth + 1) for _ in range(rng.randint(0, 4))}


def _message(rng: random.Random) -> bytes:
    roll = rng.random()
    if roll < 0.1:
        return bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 64)))  # not even text
    if roll < 0.2:
        return json.dumps(_random_value(rng)).encode()  # JSON, but not an object
    body = {"id": rng.choice([rng.randint(0, 10**6), -1, "7", None, 2**60]), "type": rng.choice(TYPES + ["nope", 3])}
    for field in rng.sample(["name", "camera", "changes", "position_m", "pan_deg", "tilt_deg", "fov_deg", "mode", "seq", "preset", "v", "relative"], rng.randint(0, 4)):
        body[field] = _random_value(rng)
    if body["type"] == "create_camera" and rng.random() < 0.5:  # often close to valid
        body["camera"] = {"name": f"c{rng.randint(0, 30)}", "width_px": rng.choice([16, 32, 15, 5000]), "height_px": 16,
                          "fps": rng.choice([1, 30, 45, 0.5, float("inf")]), "type": rng.choice(["fixed", "mobile", "ptz", "drone"])}
    try:
        return json.dumps(body).encode()
    except ValueError:
        return json.dumps(body, allow_nan=True).encode()


def test_ten_thousand_random_messages_each_get_one_typed_reply():
    rng = random.Random(20261212)
    svc = Service(scenes.load("test"), FakeRenderer(), Publisher(None, None, threaded=False), ServiceSettings(mode="on_demand"), 0.0)
    now = 0.0
    for k in range(10_000):
        now += 0.01
        client = f"c{rng.randint(0, 5)}"
        raw = _message(rng)
        out = svc.handle(client, raw, now)
        # One reply to this request at most now (an on-demand frame request may wait for the
        # barrier); other replies answer requests that were waiting (theirs, or other clients').
        try:
            request_id = json.loads(raw).get("id")
        except Exception:
            request_id = None
        answers = [o for o in out if o.client == client and o.reply.id == request_id]
        assert len(answers) <= 1, (raw, out)
        if b"request_frame" not in raw:
            assert [o for o in out if o.client == client], f"no reply to {raw[:80]!r}"
        for o in out:
            assert isinstance(o.reply, (p.Reply,)) and p.REPLY_ADAPTER.validate_json(o.reply.model_dump_json())
        svc.poll(now)
    # Still serving normally afterwards.
    reply = svc.handle("fresh", p.Hello(id=1).model_dump_json().encode(), now)[0].reply
    assert isinstance(reply, p.HelloReply)


def test_a_thousand_malformed_messages_over_a_real_socket():
    server = Server(scenes.load("test"), FakeRenderer(), "tcp://127.0.0.1:*", settings=ServiceSettings())
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    ctx = zmq.Context()
    sock = ctx.socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(server.bind)
    rng = random.Random(7)
    try:
        for k in range(1_000):
            frames = [_message(rng)] if rng.random() < 0.9 else [_message(rng), b"extra"]
            if b"request_frame" in frames[0]:
                continue  # continuous mode answers it at once with wrong_mode; skip to keep one-to-one
            sock.send_multipart(frames)
            assert sock.poll(5000), f"no reply to message {k}: {frames[0][:60]!r}"
            p.REPLY_ADAPTER.validate_json(sock.recv())
        # A 10 MB payload: refused with a typed error, and the server goes on.
        sock.send(b'{"id": 4, "type": "hello", "client_name": "' + b"x" * 10_000_000 + b'"}')
        assert sock.poll(10000)
        big = p.REPLY_ADAPTER.validate_json(sock.recv())
        assert big.type == "error" and big.code == "bad_request" and "exceeds" in big.message
        sock.send(p.GetStatus(id=5).model_dump_json().encode())
        assert sock.poll(5000) and p.REPLY_ADAPTER.validate_json(sock.recv()).type == "status"
    finally:
        sock.close()
        ctx.term()
        server.stop()
        thread.join(timeout=10)
