"""Reliability over real loopback sockets with the fake renderer: faults, slow subscribers,
render failures, CURVE, load, shutdown. (Restart after SIGKILL and the signals of a real
`mss serve` process are in tests/blender/test_serve_cli.py.)"""

import inspect
import subprocess
import sys
import textwrap
import threading
import time

import pytest
import zmq
import zmq.auth

import scenes
from benchmarks.load import run_load
from mss_client import protocol as p
from mss_client.cli import access_policy, build_parser
from mss_client.cli import main as cli_main
from mss_client.client import Client
from mss_client.errors import NotOwner, ShuttingDown, TransportError
from mss_client.security import configure_client, generate_keys, load_key_pair, load_public_key
from mss_server.access import client_id_of
from mss_server.publisher import Publisher
from mss_server.server import Server, default_publish_endpoint
from mss_server.service import Service, ServiceSettings
from tests.fakes import FakeRenderer


def _wait_for(predicate, what: str, timeout_s: float = 20.0):
    """Poll until ``predicate()`` is truthy; the timeout only bounds a failing test."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if value := predicate():
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def _stats(client, name):
    return next(s for s in client.status().cameras if s.name == name)


# -- access --------------------------------------------------------------------------------


def test_the_default_bind_is_loopback():
    args = build_parser().parse_args(["serve"])
    assert args.bind.startswith("tcp://127.0.0.1:")
    assert default_publish_endpoint(args.bind).startswith("tcp://127.0.0.1:")
    assert (args.curve_server_key, args.curve_clients, args.allow_foreign_control) == (None, None, False)
    assert inspect.signature(Client).parameters["endpoint"].default == "tcp://127.0.0.1:5555"


def test_serve_flags_give_the_access_policy():
    args = build_parser().parse_args(["serve", "--allow-foreign-control", "--max-cameras", "3", "--max-pixel-rate", "2.5"])
    policy = access_policy(args)
    assert (policy.allow_foreign_control, policy.max_cameras, policy.max_pixel_rate) == (True, 3, 2.5e6)
    defaults = access_policy(build_parser().parse_args(["serve"]))
    assert (defaults.allow_foreign_control, defaults.max_cameras, defaults.max_pixel_rate) == (False, 32, 8 * 1920 * 1080 * 30)


@pytest.mark.parametrize("argv, flag, why", [
    (["serve", "--max-cameras", "-1"], "--max-cameras", "-1 is below 0"),
    (["serve", "--max-cameras", "two"], "--max-cameras", "not a whole number"),
    (["serve", "--max-pixel-rate", "0"], "--max-pixel-rate", "above 0"),
    (["serve", "--lease-timeout", "-3"], "--lease-timeout", "above 0"),
    (["serve", "--lease-timeout", "inf"], "--lease-timeout", "finite"),
    (["serve", "--real-time-factor", "0"], "--real-time-factor", "above 0"),
    (["serve", "--record-step", "nan"], "--record-step", "finite"),
    (["serve", "--samples", "0"], "--samples", "below 1"),
    (["serve", "--workers", "-2"], "--workers", "below 0"),
    (["serve", "--bind", "tcp://127.0.0.1:99999"], "--bind", "not in 1…65535"),
    (["serve", "--bind", "127.0.0.1:5555"], "--bind", "not an endpoint"),
    (["serve", "--publish", "tcp://:5556"], "--publish", "needs a host and a port"),
    (["serve", "--worker-bind", "tcp://127.0.0.1:0"], "--worker-bind", "not in 1…65535"),
    (["worker", "--heartbeat", "0"], "--heartbeat", "above 0"),
    (["worker", "--liveness", "0"], "--liveness", "below 1"),
    (["worker", "--connect", "tcp://h:70000"], "--connect", "not in 1…65535"),
    (["cameras", "--timeout", "0"], "--timeout", "above 0"),
    (["cameras", "--timeout", "-1"], "--timeout", "above 0"),
    (["snapshot", "--camera", "c", "--out", "x.png", "--timeout", "-1"], "--timeout", "above 0"),
    (["snapshot", "--camera", "c", "--out", "x.png", "--connect", "tcp://h:99999"], "--connect", "not in 1…65535"),
    (["record", "--cameras", "c", "--frames", "0", "--out", "d"], "--frames", "below 1"),
    (["record", "--cameras", "c", "--frames", "3", "--out", "d", "--timeout", "0"], "--timeout", "above 0"),
    (["record", "--cameras", "c", "--frames", "3", "--out", "d", "--reid", "--reid-min-visibility", "1.5"], "--reid-min-visibility", "not in 0 … 1"),
    (["record", "--cameras", "c", "--frames", "3", "--out", "d", "--reid", "--reid-min-visibility", "nan"], "--reid-min-visibility", "finite"),
    (["control", "--timeout", "-5"], "--timeout", "above 0"),
    (["insert", "--fps", "0"], "--fps", "above 0"),
    (["render", "--out", "o", "--samples", "-1"], "--samples", "below 1"),
])
def test_invalid_flags_are_refused_with_a_clear_error(argv, flag, why, capsys):
    with pytest.raises(SystemExit) as stopped:
        build_parser().parse_args(argv)
    err = capsys.readouterr().err
    assert stopped.value.code == 2 and f"argument {flag}" in err and why in err, err


def test_valid_flags_still_parse():
    args = build_parser().parse_args(["serve", "--max-cameras", "0", "--lease-timeout", "0.5", "--bind", "tcp://*:6000",
                                      "--publish", "ipc:///tmp/mss.pub", "--worker-bind", "tcp://[::1]:6002"])
    assert (args.max_cameras, args.lease_timeout, args.bind, args.worker_bind) == (0, 0.5, "tcp://*:6000", "tcp://[::1]:6002")
    assert build_parser().parse_args(["cameras", "--timeout", "0.25"]).timeout == 0.25


def test_mss_keys_writes_key_pairs_and_never_overwrites(tmp_path, capsys):
    assert cli_main(["keys", "--out", str(tmp_path), "--names", "server,alice"]) == 0
    assert sorted(f.name for f in tmp_path.iterdir()) == ["alice.key", "alice.key_secret", "server.key", "server.key_secret"]
    assert (tmp_path / "alice.key_secret").stat().st_mode & 0o077 == 0  # the secret is its owner's only
    public, secret = zmq.auth.load_certificate(str(tmp_path / "alice.key_secret"))
    assert len(public) == len(secret) == 40
    assert cli_main(["keys", "--out", str(tmp_path), "--names", "alice"]) == 2
    assert "exists already" in capsys.readouterr().err


def test_ownership_over_the_wire(serve):
    server = serve()
    with Client(server.bind, timeout_s=3.0) as alice, Client(server.bind, timeout_s=3.0) as bob:
        alice.create_camera("a_cam", type="mobile", width_px=16, height_px=16)
        with pytest.raises(NotOwner) as caught:
            bob.move_camera("a_cam", (1, 2, 3))
        assert alice.server.client_id in caught.value.message
        assert bob.get_camera("a_cam").position_m == (0, 0, 0)


# -- CURVE ---------------------------------------------------------------------------------


@pytest.fixture
def keys(tmp_path):
    generate_keys(tmp_path / "server", ["server"])
    generate_keys(tmp_path / "clients", ["alice"])  # the folder the server admits
    generate_keys(tmp_path / "others", ["mallory"])  # a valid key pair the server does not know
    return tmp_path


def test_curve_admits_known_clients_only(serve, keys):
    server = serve(curve=(str(keys / "server" / "server.key_secret"), str(keys / "clients")))
    server_key = keys / "server" / "server.key"
    with Client(server.bind, timeout_s=3.0, curve_server_public_key=str(server_key),
                curve_client_keys=str(keys / "clients" / "alice.key_secret")) as alice:
        alice.create_camera("enc", width_px=32, height_px=24, fps=20)
        sub = alice.subscribe("enc")  # the frame socket is CURVE too
        frame = _wait_for(lambda: sub.recv(0.2), "an encrypted frame")
        assert frame["rgb"].shape == (24, 32, 3)
        # A plaintext subscriber on the frame socket gets nothing.
        plain_sub = zmq.Context.instance().socket(zmq.SUB)
        plain_sub.setsockopt(zmq.LINGER, 0)
        plain_sub.setsockopt(zmq.SUBSCRIBE, b"")
        plain_sub.connect(alice.publish_endpoint)
        try:
            assert not plain_sub.poll(1000)
        finally:
            plain_sub.close()
    # The command-line clients take the keys too.
    assert cli_main(["cameras", "--connect", server.bind, "--curve-server-public-key", str(server_key),
                     "--curve-client-keys", str(keys / "clients" / "alice.key_secret")]) == 0
    with pytest.raises(TransportError):  # an unknown key: the handshake is refused, no answer comes
        Client(server.bind, timeout_s=0.5, retries=1, curve_server_public_key=str(server_key),
               curve_client_keys=str(keys / "others" / "mallory.key_secret"))
    with pytest.raises(TransportError):  # plaintext against a CURVE server
        Client(server.bind, timeout_s=0.5, retries=1)


def test_a_client_needs_both_curve_keys():
    with pytest.raises(ValueError, match="both"):
        Client("tcp://127.0.0.1:1", curve_server_public_key=b"x" * 40)


# -- faults ----------------------------------------------------------------------------------

_STREAMING_CLIENT = textwrap.dedent("""
    import sys
    from mss_client.client import Client
    c = Client(sys.argv[1], timeout_s=5.0)
    sub = c.subscribe("shared")
    while True:
        if sub.recv(5.0) is not None:
            print("frame", flush=True)
""")


_TWO_WAITERS = textwrap.dedent("""
    import sys
    from mss_client.client import Client
    c = Client(sys.argv[1], timeout_s=5.0)
    c.request_frame(timeout_s=60.0)  # served with the test's client: joins the barrier
    print("asking", flush=True)
    c.request_frame(timeout_s=60.0)  # waits for the test's client
""")


def test_a_client_killed_with_its_request_waiting_does_not_block_the_barrier(serve):
    server = serve(mode="on_demand", lease_timeout_s=1.0)
    with Client(server.bind, timeout_s=5.0) as a:
        a.create_camera("cam", width_px=16, height_px=16, fps=10)
        a.request_frame()
        b = subprocess.Popen([sys.executable, "-c", _TWO_WAITERS, server.bind], stdout=subprocess.PIPE, text=True)
        try:
            _wait_for(lambda: a.status().on_demand_waiting == 1, "b's first request waiting for a")
            assert a.request_frame().tick == 2  # a and b served together; b asks again and waits
            assert b.stdout.readline().strip() == "asking"
            _wait_for(lambda: a.status().on_demand_waiting == 1, "b's second request waiting for a")
            b.kill()  # SIGKILL, its request waiting in the barrier
            b.wait(timeout=10)
            # A waiting request counts as asked: a's request completes the barrier at once…
            assert a.request_frame().tick == 3
            # …after which the dead b is a member that never asks again: a's next request waits
            # until b's lease (1 s of silence) runs out, then a goes on alone, held up no more.
            assert a.request_frame().tick == 4
            assert a.request_frame().tick == 5
            assert a.status().on_demand_waiting == 0
        finally:
            if b.poll() is None:
                b.kill()


def test_a_subscriber_killed_mid_stream_stalls_nothing(serve):
    server = serve()
    with Client(server.bind, timeout_s=5.0) as a:
        a.create_camera("shared", width_px=64, height_px=48, fps=20)
        b = subprocess.Popen([sys.executable, "-c", _STREAMING_CLIENT, server.bind], stdout=subprocess.PIPE, text=True)
        try:
            assert b.stdout.readline().strip() == "frame"
            b.kill()
            b.wait(timeout=10)
        finally:
            if b.poll() is None:
                b.kill()
        sent = _stats(a, "shared").frames_sent
        sub = a.subscribe("shared")
        seqs = {f.header.seq for _ in range(10) if (f := sub.recv(5.0)) is not None}
        assert len(seqs) == 10 and min(seqs) >= sent - 2
        assert _stats(a, "shared").frames_sent >= sent + 10


def test_a_subscriber_that_never_reads_does_not_stall_rendering(serve):
    server = serve()
    with Client(server.bind, timeout_s=5.0) as a:
        names = ["big0", "big1", "big2"]
        for name in names:  # raw 640×480 RGB: 0.9 MB a frame, the slow pipe fills after ~70 of them
            a.create_camera(name, width_px=640, height_px=480, fps=30)
        stuck = zmq.Context.instance().socket(zmq.SUB)
        stuck.setsockopt(zmq.LINGER, 0)
        stuck.setsockopt(zmq.RCVHWM, 1)
        stuck.setsockopt(zmq.RCVBUF, 64 * 1024)
        stuck.setsockopt(zmq.SUBSCRIBE, b"")
        stuck.connect(a.publish_endpoint)  # …and never reads
        try:
            good = a.subscribe("big0")
            start = {n: _stats(a, n).frames_sent for n in names}
            # Far more frames than the stuck subscriber's pipe holds (SNDHWM 64 + its HWM + TCP buffers).
            _wait_for(lambda: sum(_stats(a, n).frames_sent - start[n] for n in names) > 400, "400 more frames rendered", timeout_s=120)
            last = _stats(a, "big0").frames_sent
            frame = _wait_for(lambda: good.recv(1.0), "a recent frame on the good subscription")
            while (newer := good.recv(5.0)) is not None and newer.header.seq < last:
                frame = newer
            assert (newer or frame).header.seq >= last - 1  # the good subscriber is current
        finally:
            stuck.close()


def test_the_publishers_queue_is_bounded_and_its_drops_are_reported_per_camera():
    entered, release = threading.Event(), threading.Event()
    sink = Publisher(None, None, queue_size=4)
    encode = sink._publish

    def slow(*args):  # encoding that has stalled
        entered.set()
        release.wait(10)
        encode(*args)

    sink._publish = slow
    svc = Service(scenes.load("test"), FakeRenderer(), sink, ServiceSettings(mode="continuous"), 100.0)
    try:
        for name in ("a", "b"):
            svc.handle("c", p.CreateCamera(id=1 if name == "a" else 2, camera=p.CameraSpec(
                name=name, width_px=16, height_px=16, fps=10, streaming=name == "a")).model_dump_json().encode(), 100.0)
        svc.poll(100.0)  # renders a at t=0; the publisher thread takes it and stalls
        assert entered.wait(10)
        for k in range(1, 10):
            svc.poll(100.0 + k / 10)  # 9 more frames of a: 4 fit in the queue, 5 are dropped — at once
        status = svc.handle("c", p.GetStatus(id=3).model_dump_json().encode(), 101.0)[0].reply
        stats = {s.name: s for s in status.cameras}
        assert stats["a"].frames_sent == 10 and stats["a"].publish_dropped == 5 and stats["b"].publish_dropped == 0
    finally:
        release.set()
        sink.flush()
        sink.close()
    assert sink.buffer.seqs("a") == [0, 1, 2, 3, 4]  # the dropped ones never reached the buffer: seq gaps show them


def test_a_render_failure_is_reported_and_the_other_cameras_go_on(serve):
    server = serve(renderer=FakeRenderer(fail_for={"broken"}))
    with Client(server.bind, timeout_s=5.0) as a:
        sub = a.subscribe("fine")
        a.create_camera("broken", width_px=16, height_px=16, fps=10)
        a.create_camera("fine", width_px=16, height_px=16, fps=10)
        frames = [f for _ in range(5) if (f := sub.recv(5.0)) is not None]
        assert len(frames) == 5 and {f.header.camera for f in frames} == {"fine"}
        errors = [e for e in sub.events if e["type"] == "render_error"]
        assert errors and errors[0]["camera"] == "broken" and "fake failure for broken" in errors[0]["message"]
        broken, fine = _stats(a, "broken"), _stats(a, "fine")
        assert broken.render_errors >= 5 and broken.frames_sent == 0 and "fake failure for broken" in broken.last_error
        assert fine.render_errors == 0 and fine.last_error is None and fine.frames_sent >= 5


# -- load ------------------------------------------------------------------------------------


def test_eight_clients_at_once_get_every_reply_matched_while_others_are_killed(serve):
    server = serve()
    result = run_load(server.bind, clients=8, seconds=3.0, kill_every_s=0.5)  # and client processes killed meanwhile
    assert result["all_finished"] and result["clients_killed"] >= 1, result
    assert result["requests"] >= 8 * 5 and result["frames_received"] > 0, result
    assert (result["mismatches"], result["lost"], result["unexpected_errors"]) == (0, 0, 0), result["problems"]
    with Client(server.bind) as c:  # every client cleaned up after itself
        assert {cam.kind for cam in c.list_cameras()} == {"scene"}


# -- shutdown --------------------------------------------------------------------------------


def test_stopping_answers_waiting_clients_and_says_goodbye_to_subscribers(serve):
    server = serve(mode="on_demand")
    # Short timeouts: their goodbyes at the end go to a stopped server.
    with Client(server.bind, timeout_s=1.0, retries=0) as a, Client(server.bind, timeout_s=1.0, retries=0) as b:
        a.create_camera("cam", width_px=16, height_px=16, fps=10)
        sub = b.subscribe("cam")
        a.request_frame()  # a is in the barrier now; b's request will wait for a
        waiting = {}
        t = threading.Thread(target=lambda: waiting.update(error=_catch(lambda: b.request_frame(timeout_s=30))))
        t.start()
        _wait_for(lambda: a.status().on_demand_waiting == 1, "b waiting for a")
        server.stop()
        t.join(timeout=20)
        assert isinstance(waiting["error"], ShuttingDown)
        while sub.recv(2.0) is not None:  # frames already sent, then the goodbye
            pass
        assert sub.server_gone


def _catch(fn):
    try:
        fn()
    except Exception as exc:
        return exc
    return None


def _dealer(endpoint, identity, curve=None):
    sock = zmq.Context.instance().socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.IDENTITY, identity)
    if curve is not None:
        configure_client(sock, *curve)
    sock.connect(endpoint)
    return sock


def _ask(sock, request, timeout_ms=3000):
    """Send one request on a raw socket (no retries, no reconnect); its reply or None."""
    sock.send(request.model_dump_json().encode())
    if not sock.poll(timeout_ms):
        return None
    return p.REPLY_ADAPTER.validate_json(sock.recv_multipart()[0])


def test_a_stranger_with_a_live_clients_identity_cannot_cut_it_off(serve):
    # The owner is a plain DEALER that never reconnects (any client, not only ours): it must
    # keep getting every answer while a stranger connects with its very identity, and after.
    server = serve()
    identity = b"someone-else's-client"
    owner = _dealer(server.bind, identity)
    stranger = None
    try:
        hello = _ask(owner, p.Hello(id=1))
        assert _ask(owner, p.CreateCamera(id=2, camera=p.CameraSpec(name="mine", width_px=16, height_px=16))).type == "camera_created"
        shown = next(c for c in _ask(owner, p.ListCameras(id=3)).cameras if c.name == "mine").owner
        # What anyone may read names no identity to copy (a one-way digest).
        assert shown == hello.client_id == client_id_of(identity)
        assert identity.hex() not in shown and identity.decode() not in shown
        stranger = _dealer(server.bind, identity)
        time.sleep(0.3)  # its connection is up (and ignored: the identity is in use)
        assert _ask(stranger, p.DeleteCamera(id=1, name="mine"), 1000) is None
        stranger_again = _ask(stranger, p.DeleteCamera(id=2, name="mine"), 1000)
        assert stranger_again is None or stranger_again.code == "not_owner"
        for k in range(4):  # the owner is answered all along
            assert _ask(owner, p.GetCamera(id=10 + k, name="mine")).camera.owner == shown
        stranger.close()
        stranger = None
        time.sleep(0.2)
        assert _ask(owner, p.SetCamera(id=20, name="mine", changes=p.CameraChanges(fps=5))).camera.params.fps == 5
    finally:
        owner.close()
        if stranger is not None:
            stranger.close()


def test_lazy_pirate_reconnects_keep_the_client_id_and_need_no_handover(serve):
    server = serve()
    with Client(server.bind, timeout_s=3.0, retries=0) as client:  # retries=0: a lost reconnect would raise
        client.create_camera("mine", type="mobile", width_px=16, height_px=16)
        for _ in range(50):  # what a retry does: close, reconnect (same identity base, a new tag)
            client._socket.close(linger=0)
            client._socket = client._connect()
            assert client.move_camera("mine", (1, 0, 0), relative=True).owner == client.server.client_id
        assert client.get_camera("mine").position_m == (50, 0, 0)
        assert client._identity_base.hex() not in client.server.client_id


def test_with_curve_an_identity_is_not_usable_under_another_key(serve, keys):
    generate_keys(keys / "clients", ["bob"])
    server = serve(curve=(str(keys / "server" / "server.key_secret"), str(keys / "clients")))
    server_key = str(keys / "server" / "server.key")
    bob_curve = (load_public_key(server_key), load_key_pair(str(keys / "clients" / "bob.key_secret")))
    alice_key = load_public_key(str(keys / "clients" / "alice.key")).decode()
    with Client(server.bind, timeout_s=3.0, retries=0, curve_server_public_key=server_key,
                curve_client_keys=str(keys / "clients" / "alice.key_secret")) as alice:
        alice.create_camera("mine", width_px=16, height_px=16)
        owner = alice.get_camera("mine").owner
        assert owner == alice.server.client_id and owner.startswith(alice_key + ":")
        # bob is admitted, and connects under alice's live socket identity: ignored, and alice
        # (no retries allowed) is answered all along.
        live_identity = alice._identity_base + b"#0"
        forger = _dealer(server.bind, live_identity, bob_curve)
        try:
            time.sleep(0.3)
            assert _ask(forger, p.DeleteCamera(id=1, name="mine"), 1000) is None
            for _ in range(4):
                assert alice.get_camera("mine").owner == owner
        finally:
            forger.close()
        # alice's connection drops; bob takes the identity while it is free: he is still bob.
        alice._socket.close(linger=0)
        time.sleep(0.2)
        forger = _dealer(server.bind, live_identity, bob_curve)
        try:
            reply = _ask(forger, p.DeleteCamera(id=1, name="mine"))
            assert reply.code == "not_owner" and alice_key in reply.message
        finally:
            forger.close()
        alice._socket = alice._connect()  # as a retry would: alice goes on, her camera intact
        assert alice.get_camera("mine").owner == owner and alice.reconnects == 0


def test_replies_never_go_to_a_connection_that_last_spoke_under_another_key():
    from mss_server.service import Outgoing

    server = Server(scenes.load("test"), FakeRenderer(), "tcp://127.0.0.1:*", settings=ServiceSettings())
    sent = []

    class Recorder:
        def send_multipart(self, frames, copy=True):
            sent.append(frames[0])

    real, server.router = server.router, Recorder()
    try:
        identity = b"shared-identity#0"
        alice = server._client_id(identity, "A" * 40)
        server._send([Outgoing(alice, p.ErrorReply(id=1, code="internal", message="for alice"))])
        assert sent == [identity]
        mallory = server._client_id(identity, "M" * 40)  # the identity, now under another key
        assert mallory != alice
        server._send([Outgoing(alice, p.ErrorReply(id=2, code="internal", message="for alice only"))])
        assert sent == [identity]  # alice's answer is not sent to mallory's connection
        server._send([Outgoing(mallory, p.ErrorReply(id=3, code="not_owner", message="for mallory"))])
        assert sent == [identity, identity]
    finally:
        server.router = real
        server.close()


def test_a_request_that_arrives_as_the_server_stops_is_answered_shutting_down():
    server = Server(scenes.load("test"), FakeRenderer(), "tcp://127.0.0.1:*", settings=ServiceSettings())
    sock = zmq.Context.instance().socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(server.bind)
    try:
        sock.send(p.ListCameras(id=41).model_dump_json().encode())
        assert server.router.poll(5000)  # it is there, unread (the serving loop is not running)
        server.close()
        assert sock.poll(5000)
        reply = p.REPLY_ADAPTER.validate_json(sock.recv())
        assert (reply.id, reply.code) == (41, "shutting_down")
    finally:
        sock.close()


def test_mss_cameras_shows_render_errors(serve, capsys):
    server = serve(renderer=FakeRenderer(fail_for={"broken"}))
    with Client(server.bind, timeout_s=5.0) as a:
        a.create_camera("broken", width_px=16, height_px=16, fps=10)
        _wait_for(lambda: _stats(a, "broken").render_errors >= 2, "two render errors")
        assert cli_main(["cameras", "--connect", server.bind]) == 0
    out = capsys.readouterr().out
    row = next(line.split() for line in out.splitlines() if line.startswith("broken "))
    header = out.splitlines()[0].split()
    assert int(row[header.index("errors")]) >= 2 and "last render error: tick" in out and "fake failure for broken" in out


def test_a_curve_server_that_cannot_bind_leaves_no_thread_behind(serve, keys):
    first = serve()
    before = threading.active_count()
    with pytest.raises(zmq.ZMQError):
        Server(scenes.load("test"), FakeRenderer(), first.bind, settings=ServiceSettings(),
               curve=(str(keys / "server" / "server.key_secret"), str(keys / "clients")))
    assert threading.active_count() == before


# -- memory under camera churn (issue 18, finding 5) -------------------------------------------

def _names_held(obj, prefix: str, depth: int = 2, skip: tuple[str, ...] = ()) -> set[str]:
    """Every string key or member starting with ``prefix`` in ``obj``'s attributes (dicts,
    sets, lists, deques), ``depth`` objects deep, but for the attributes named in ``skip``:
    what a deleted camera could leave behind."""
    found: set[str] = set()
    for attr, value in vars(obj).items():
        if attr in skip:
            continue
        items = value.keys() if isinstance(value, dict) else value if isinstance(value, (set, frozenset, list, tuple)) else ()
        try:
            found |= {k for k in items if isinstance(k, str) and k.startswith(prefix)}
        except TypeError:
            pass
        if depth > 1 and hasattr(value, "__dict__") and not isinstance(value, (type, threading.Thread)):
            found |= _names_held(value, prefix, depth - 1)
    return found


def test_camera_churn_leaves_no_per_camera_state_behind():
    """Create, render, delete 300 uniquely named cameras (lens, sensor noise and auto exposure,
    ground truth, streaming through the threaded publisher): afterwards nothing in the service,
    the publisher, its frame buffer or the sensor stage is keyed by any of them, and the
    renderer was told to drop each camera and each of its lens source views."""
    from tests.test_service import Harness

    h = Harness()
    h.sink = h.svc.sink = Publisher(None, None, threaded=True)
    try:
        for k in range(300):
            name = f"churn_{k}"
            created = h.create(name=name, fps=10, passes=["rgb", "depth"], ground_truth=True, lens_model="brown_conrady",
                               dist_coeffs=[-0.28, 0.07, 0.0012, -0.0008, -0.006], fov_deg=60.0,
                               sensor=p.SensorModel(auto_exposure=True))
            assert isinstance(created, p.CameraCreated), created
            assert any(isinstance(r, p.FrameDone) for r in h.frame())
            assert isinstance(h.one("c1", p.DeleteCamera(id=0, name=name)), p.CameraDeleted)
            h.now += 0.1
        h.sink.flush()
        # (the fake renderer's own log of dropped cameras is checked below, not searched)
        assert _names_held(h.svc, "churn_", depth=3, skip=("renderer",)) == set() and _names_held(h.sink, "churn_", depth=3) == set()
        assert {n for n in h.renderer.dropped if n.startswith("churn_")} >= {f"churn_{k}" for k in range(300)}
        assert {n for n in h.renderer.dropped if n.startswith("churn_7~")}  # the lens camera's source views too
    finally:
        h.sink.close()


def test_the_server_gives_the_heaps_free_pages_back_while_it_serves(monkeypatch):
    import mss_server.server as server_mod

    if sys.platform.startswith("linux"):
        assert server_mod.release_free_memory() is True  # glibc's malloc_trim is found and called
    calls = []
    monkeypatch.setattr(server_mod, "RELEASE_MEMORY_EVERY_S", 0.05)
    monkeypatch.setattr(server_mod, "release_free_memory", lambda: calls.append(time.monotonic()) or True)
    srv = Server(scenes.load("test"), FakeRenderer(), "tcp://127.0.0.1:*", settings=ServiceSettings())
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    try:
        _wait_for(lambda: len(calls) >= 3, "three trims")
    finally:
        srv.stop()
        thread.join(timeout=10)
