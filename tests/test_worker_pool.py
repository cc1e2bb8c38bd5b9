"""The worker pool over real loopback sockets, with fake workers: the real worker loop around
a FakeRenderer, in threads (or processes, where a test kills one)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zmq

import scenes
from mss_client.client import Client
from mss_server.renderer import CameraView, RenderError, RenderPass, RenderQuality
from mss_server.server import Server
from mss_server.service import ServiceSettings
from mss_server.workers import WorkerPool, wire
from mss_server.workers.serve import default_worker_endpoint
from mss_server.workers.worker import Worker
from mss_server.world import EntityState, World, WorldState
from tests.fakes import FakeRenderer

HEARTBEAT_S = 0.1
LIVENESS = 50  # 5 s: no worker expires under a loaded machine's pauses; the expiry tests make their own pools
PASSES = frozenset({RenderPass.RGB, RenderPass.INSTANCE, RenderPass.DEPTH})
QUALITY = RenderQuality()
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _wait(predicate, timeout_s: float = 10.0, what: str = "condition") -> None:
    """Poll until ``predicate()``; the timeout only bounds a hang (no speed is asserted)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def _views(n: int, size=(32, 24)) -> list[CameraView]:
    poses = [np.eye(4) for _ in range(n)]
    for k, pose in enumerate(poses):
        pose[:3, 3] = (k, -10.0, 2.0)
    return [CameraView(f"c{k}", size[0], size[1], 60.0, pose) for k, pose in enumerate(poses)]


def _jobs(views):
    return [(v, PASSES, QUALITY) for v in views]


class ThreadWorker:
    """A worker in a thread of this process; ``renderers`` keeps what it rendered with."""

    def __init__(self, endpoint: str, renderer_factory=FakeRenderer, **kw) -> None:
        self.renderers: list[FakeRenderer] = []

        def make():
            r = renderer_factory()
            self.renderers.append(r)
            return r

        self.worker = Worker(endpoint, make, heartbeat_s=HEARTBEAT_S, liveness=LIVENESS, **kw)
        self.thread = threading.Thread(target=self.worker.run, daemon=True)
        self.thread.start()

    @property
    def renderer(self) -> FakeRenderer:
        _wait(lambda: self.renderers, what="the worker's renderer")
        return self.renderers[0]

    def stop(self) -> None:
        self.worker.stop()
        self.thread.join(timeout=10)
        assert not self.thread.is_alive()


@pytest.fixture
def pool_factory():
    made: list = []

    def make(bind="tcp://127.0.0.1:*", **kw):
        kw.setdefault("heartbeat_s", HEARTBEAT_S)
        kw.setdefault("liveness", LIVENESS)
        pool = WorkerPool(bind, **kw)
        pool.load_scene(scenes.load("test"))
        made.append(pool)
        return pool

    yield make
    for pool in made:
        pool.close()


@pytest.fixture
def workers():
    started: list[ThreadWorker] = []

    def start(endpoint, **kw) -> ThreadWorker:
        w = ThreadWorker(endpoint, **kw)
        started.append(w)
        return w

    yield start
    for w in started:
        w.stop()


def _state(sim_time_s: float = 1.25, tick: int = 7) -> WorldState:
    world = World(scenes.load("test"))
    try:
        return world.state_at(tick, sim_time_s)
    finally:
        world.close()


class _Call:
    """A call running in a thread (a tick the test interferes with while it renders)."""

    def __init__(self, fn, *args) -> None:
        self._out: list = []
        self._thread = threading.Thread(target=lambda: self._out.append(self._capture(fn, *args)), daemon=True)
        self._thread.start()

    @staticmethod
    def _capture(fn, *args):
        try:
            return fn(*args), None
        except BaseException as exc:  # handed to result()
            return None, exc

    def result(self, timeout_s: float = 60.0):
        self._thread.join(timeout_s)
        assert not self._thread.is_alive(), "the call did not return"
        value, exc = self._out[0]
        if exc is not None:
            raise exc
        return value


def _in_thread(fn, *args) -> _Call:
    return _Call(fn, *args)


# -- the wire -------------------------------------------------------------------------------------
def test_world_state_and_views_cross_the_wire_bit_exact():
    state = _state()
    state.entities["extra"] = EntityState("extra", 99, "person", np.random.default_rng(1).normal(size=(4, 4)), np.array([0.1, 1 / 3, -2e-9]),
                                          template="person", joints={"knee_l": 0.123456789012345})
    meta, buffers = wire.encode_state(state)
    header, frames = wire.parse(wire.message("render", buffers, batch=1, state=meta, jobs=[]))
    back = wire.decode_state(header["state"], frames)
    assert (back.tick, back.sim_time_s, back.signals) == (state.tick, state.sim_time_s, state.signals)
    assert back.entities.keys() == state.entities.keys() and len(state.entities) > 1
    for name, e in state.entities.items():
        b = back.entities[name]
        assert np.array_equal(b.world_from_entity, e.world_from_entity) and np.array_equal(b.velocity_mps, e.velocity_mps)
        assert (b.instance_id, b.class_name, b.template, b.joints) == (e.instance_id, e.class_name, e.template, e.joints)
    view = CameraView("v", 64, 48, 47.123456789, np.linalg.qr(np.random.default_rng(2).normal(size=(4, 4)))[0], near_m=0.1)
    again = wire.decode_view(wire.encode_view(view))
    assert np.array_equal(again.world_from_camera, view.world_from_camera) and again.fov_deg == view.fov_deg and again.near_m == 0.1


def test_malformed_worker_messages_are_typed_errors():
    with pytest.raises(wire.WireError, match="not JSON"):
        wire.parse([b"\xff"])
    with pytest.raises(wire.WireError, match="wire version"):
        wire.parse([b'{"v": 99, "type": "hello"}'])
    meta, buffers = wire.encode_state(_state())
    with pytest.raises(wire.WireError, match="does not hold"):
        wire.decode_state(meta, [buffers[0][:1], buffers[1]])


def test_worker_endpoint_is_the_control_port_plus_two():
    assert default_worker_endpoint("tcp://127.0.0.1:5555") == "tcp://127.0.0.1:5557"
    assert default_worker_endpoint("tcp://*:*") == "tcp://*:*"
    assert default_worker_endpoint("ipc:///tmp/mss") == "ipc:///tmp/mss.workers"


# -- assignment -----------------------------------------------------------------------------------
def test_two_workers_render_disjoint_complete_shares_of_one_world_state(pool_factory, workers):
    pool = pool_factory()
    a, b = workers(pool.endpoint), workers(pool.endpoint)
    assert pool.wait_for_workers(2, 10)
    state = _state()
    pool.set_world_state(state)
    views = _views(7)
    outs = pool.render_many(_jobs(views))
    assert all(not isinstance(o, Exception) for o in outs)
    # Complete and disjoint: every camera on exactly one worker, shares within one camera.
    shares = {w.id: set(w.cameras) for w in pool.workers()}
    assert set().union(*shares.values()) == {v.name for v in views} and sum(map(len, shares.values())) == len(views)
    assert sorted(map(len, shares.values())) == [3, 4]
    rendered = {w: {v.name for v, _, _ in r.calls} for w, r in ((a, a.renderer), (b, b.renderer))}
    assert rendered[a].isdisjoint(rendered[b]) and rendered[a] | rendered[b] == {v.name for v in views}
    # Each worker drew the same world state, the one the server holds, bit for bit.
    for r in (a.renderer, b.renderer):
        seen = r.calls[0][2]
        assert seen.tick == state.tick and seen.sim_time_s == state.sim_time_s
        for name, e in state.entities.items():
            assert np.array_equal(seen.entities[name].world_from_entity, e.world_from_entity)
    # The frames are what one renderer gives for the same views and state.
    single = FakeRenderer()
    single.set_world_state(state)
    for view, out in zip(views, outs):
        ref = single.render(view, PASSES, QUALITY)
        assert out.view is view
        for p in PASSES:
            got, want = getattr(out, p.value), getattr(ref, p.value)
            assert got.dtype == want.dtype and np.array_equal(got, want)


def test_cameras_stay_on_their_worker_and_rebalance_when_one_joins(pool_factory, workers):
    pool = pool_factory(steal=False)  # who renders what is then exactly the assignment
    first = workers(pool.endpoint)
    assert pool.wait_for_workers(1, 10)
    pool.set_world_state(_state())
    views = _views(6)
    pool.render_many(_jobs(views))
    assert set(pool.last_rendered_by.values()) == {pool.workers()[0].id}
    second = workers(pool.endpoint)
    assert pool.wait_for_workers(2, 10)
    shares = {w.id: set(w.cameras) for w in pool.workers()}
    assert sorted(map(len, shares.values())) == [3, 3]
    moved = shares[[i for i in shares if i != pool.last_rendered_by["c0"]][0]]
    # The first worker forgets the cameras that moved (its Blender cameras go).
    _wait(lambda: set(first.renderer.dropped) == moved, what="drops on the first worker")
    pool.set_world_state(_state(1.5, 8))
    pool.render_many(_jobs(views))
    assert {v.name for v, _, _ in second.renderer.calls} == moved
    # Sticky: a third tick keeps every camera where it was.
    before = pool.assignment()
    pool.render_many(_jobs(views))
    assert pool.assignment() == before == pool.last_rendered_by


def test_an_idle_worker_takes_cameras_not_yet_sent_to_a_slow_one(pool_factory, workers):
    from tests.fake_worker import BlockingFakeRenderer

    release = threading.Event()
    pool = pool_factory()
    fast = workers(pool.endpoint)
    slow = workers(pool.endpoint, renderer_factory=lambda: BlockingFakeRenderer(release))
    try:
        assert pool.wait_for_workers(2, 10)
        pool.set_world_state(_state())
        views = _views(6)
        tick = _in_thread(pool.render_many, _jobs(views))
        # The slow one holds its first camera until released: the fast one renders its own
        # three, then the slow one's third (not sent to it yet), and then has nothing to take.
        _wait(lambda: len(fast.renderer.calls) == 4 and slow.renderer.started.is_set(), what="the fast worker to take the third")
    finally:
        release.set()
    outs = tick.result()
    assert all(not isinstance(o, Exception) for o in outs)
    shares = {w.id: set(w.cameras) for w in pool.workers()}
    assert sorted(map(len, shares.values())) == [3, 3]  # the assignment stays as it was
    # The slow one had 2 of its 3 cameras in hand (the credit); the fast one took the third.
    slow_id = next(i for i, cams in shares.items() if {v.name for v, _, _ in slow.renderer.calls} <= cams)
    by_slow = [c for c, w in pool.last_rendered_by.items() if w == slow_id]
    assert len(by_slow) == 2 and len(fast.renderer.calls) == 4
    assert {v.name for v, _, _ in fast.renderer.calls}.isdisjoint(v.name for v, _, _ in slow.renderer.calls)


def test_a_deleted_camera_is_dropped_by_its_worker(pool_factory, workers):
    pool = pool_factory()
    w = workers(pool.endpoint)
    assert pool.wait_for_workers(1, 10)
    pool.set_world_state(_state())
    pool.render_many(_jobs(_views(2)))
    pool.drop_camera("c1")
    _wait(lambda: w.renderer.dropped == ["c1"], what="the drop")
    assert "c1" not in pool.assignment()


def test_a_failing_camera_fails_alone(pool_factory, workers):
    pool = pool_factory()
    workers(pool.endpoint, renderer_factory=lambda: FakeRenderer(fail_for={"c1"}))
    assert pool.wait_for_workers(1, 10)
    pool.set_world_state(_state())
    outs = pool.render_many(_jobs(_views(3)))
    assert isinstance(outs[1], RenderError) and "fake failure for c1" in str(outs[1])
    assert outs[0].rgb is not None and outs[2].rgb is not None
    with pytest.raises(RenderError, match="fake failure"):
        pool.render(_views(2)[1], PASSES, QUALITY)


def test_without_workers_the_jobs_fail_with_a_clear_error(pool_factory):
    pool = pool_factory(no_worker_timeout_s=0.2)
    pool.set_world_state(_state())
    outs = pool.render_many(_jobs(_views(2)))
    assert all(isinstance(o, RenderError) and "no render worker connected for 0.2 s" in str(o) for o in outs)


def test_the_map_is_rendered_by_a_worker_but_never_becomes_one_of_its_cameras(pool_factory, workers):
    from mss_server.map_render import MAP_VIEW_NAME

    pool = pool_factory(steal=False)
    ws = [workers(pool.endpoint) for _ in range(2)]
    assert pool.wait_for_workers(2, 10)
    server = Server(scenes.load("test"), pool, "tcp://127.0.0.1:*", settings=ServiceSettings(mode="on_demand"))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        with Client(server.bind, timeout_s=30) as c:
            names = ["u0", "u1"]
            for k, name in enumerate(names):
                c.create_camera(name, type="fixed", position_m=(k, -10, 3), look_at_m=(0, 0, 0), width_px=32, height_px=24, fps=10,
                                passes=["rgb"])
            c.request_frame()
            before = pool.assignment()
            assert sorted(before) == names and len(set(before.values())) == 2
            for k in (1, 2):  # a map far larger than the cameras: as a camera it would outweigh both
                m = c.get_map(width_px=256)
                assert m.passes["rgb"].shape[1] == 256
                assert any(v.name == MAP_VIEW_NAME for w in ws for v, _, _ in w.renderer.calls)  # a worker drew it
                # Whoever drew it forgets it; the pool's cameras, their owners and status are unchanged.
                _wait(lambda: sum(w.renderer.dropped.count(MAP_VIEW_NAME) for w in ws) == k, what="the map's drop")
                assert pool.assignment() == before
                assert sorted(n for w in c.status().workers for n in w.cameras) == names
            # A third worker joins: the balance is over the two cameras only (one moves; no "<map>" load).
            workers(pool.endpoint)
            assert pool.wait_for_workers(3, 10)
            assert sorted(pool.assignment()) == names
            assert sorted(len(w.cameras) for w in pool.workers()) == [0, 1, 1]
    finally:
        server.stop()
        thread.join(timeout=10)


# -- failures -------------------------------------------------------------------------------------
def _fake_worker_process(endpoint: str, hang_if: str | None = None) -> subprocess.Popen:
    """A worker process; while the file ``hang_if`` exists its renders hang (tests/fake_worker.py)."""
    return subprocess.Popen([sys.executable, "-m", "tests.fake_worker", endpoint, *(["--hang-if", hang_if] if hang_if else []),
                             "--heartbeat-s", str(HEARTBEAT_S), "--liveness", str(LIVENESS)], cwd=ROOT)


def _kill_when_rendering(pool: WorkerPool, proc: subprocess.Popen, hang_file) -> None:
    """Once ``proc`` is stuck in a render of the tick (its marker file), SIGKILL it and tell
    the pool, as the local supervisor does (no waiting for heartbeats to lapse)."""
    _wait(lambda: os.path.exists(f"{hang_file}.rendering"), 30, "the worker to start rendering")
    proc.kill()
    proc.wait(timeout=10)
    pool.process_exited(proc.pid)


def _stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=10)


def test_a_worker_killed_mid_tick_loses_no_frame(pool_factory, tmp_path):
    pool = pool_factory()
    hang = tmp_path / "hang"
    victim = _fake_worker_process(pool.endpoint, hang_if=str(hang))
    procs = [victim]
    try:
        assert pool.wait_for_workers(1, 30)
        procs.append(_fake_worker_process(pool.endpoint))
        assert pool.wait_for_workers(2, 30)
        pool.set_world_state(_state())
        views = _views(6)
        pool.render_many(_jobs(views))  # assigns 3 + 3
        victim_id = next(w.id for w in pool.workers() if w.pid == victim.pid)
        survivor_id = next(w.id for w in pool.workers() if w.id != victim_id)
        assert sorted(pool.assignment().values()).count(victim_id) == 3
        pool.set_world_state(_state(1.5, 8))
        hang.touch()  # the victim's next render never ends: it is killed in the middle of the tick
        tick = _in_thread(pool.render_many, _jobs(views))
        _kill_when_rendering(pool, victim, hang)
        outs = tick.result()
        assert all(not isinstance(o, Exception) for o in outs), outs
        assert all(o.rgb[0, 0, 1] == 8 for o in outs)  # every frame of the tick shows tick 8's state
        # The victim answered nothing of this tick: the survivor rendered every camera.
        assert pool.last_rendered_by == {v.name: survivor_id for v in views}
        assert pool.assignment() == {v.name: survivor_id for v in views}
        assert [w.id for w in pool.workers()] == [survivor_id]
    finally:
        _stop(procs)


def test_the_only_worker_killed_mid_tick_its_replacement_renders_the_tick(pool_factory, tmp_path):
    pool = pool_factory(no_worker_timeout_s=60)  # only bounds the test: the replacement comes well before
    hang = tmp_path / "hang"
    procs = [_fake_worker_process(pool.endpoint, hang_if=str(hang))]
    try:
        assert pool.wait_for_workers(1, 30)
        pool.set_world_state(_state())
        views = _views(3)
        pool.render_many(_jobs(views))
        pool.set_world_state(_state(1.5, 8))
        hang.touch()
        tick = _in_thread(pool.render_many, _jobs(views))
        _kill_when_rendering(pool, procs[0], hang)
        _wait(lambda: not pool.workers(), what="the pool to lose its only worker")
        hang.unlink()
        procs.append(_fake_worker_process(pool.endpoint))  # as LocalWorkers restarts one (--workers 1)
        outs = tick.result()
        assert all(not isinstance(o, Exception) for o in outs), outs
        assert all(o.rgb[0, 0, 1] == 8 for o in outs)  # the tick's own world state, sent again to the newcomer
        newcomer = next(w.id for w in pool.workers() if w.pid == procs[1].pid)
        assert pool.last_rendered_by == {v.name: newcomer for v in views}
        assert pool.assignment() == {v.name: newcomer for v in views}
    finally:
        _stop(procs)


def test_with_no_worker_back_in_time_the_tick_s_frames_fail_and_count_as_dropped(pool_factory, tmp_path):
    pool = pool_factory(no_worker_timeout_s=0.5)
    hang = tmp_path / "hang"
    proc = _fake_worker_process(pool.endpoint, hang_if=str(hang))
    server = Server(scenes.load("test"), pool, "tcp://127.0.0.1:*", settings=ServiceSettings(mode="on_demand"))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        assert pool.wait_for_workers(1, 30)
        with Client(server.bind, timeout_s=60) as c:
            names = ["u0", "u1"]
            for k, name in enumerate(names):
                c.create_camera(name, type="fixed", position_m=(k, -10, 3), look_at_m=(0, 0, 0), width_px=32, height_px=24, fps=10,
                                passes=["rgb"])
            assert sorted(f.camera for f in c.request_frame().frames) == names
            hang.touch()
            killer = _in_thread(_kill_when_rendering, pool, proc, hang)
            done = c.request_frame()  # returns once the pool gave up on its jobs
            killer.result()
            assert done.frames == []
            stats = {s.name: s for s in c.status().cameras}
            for name in names:
                assert stats[name].dropped == 1 and stats[name].render_errors == 1
                assert "no render worker connected" in stats[name].last_error
            # Later ticks fail at once while no worker is back (the server keeps answering).
            assert c.request_frame().frames == []
            assert all(s.dropped == 2 for s in c.status().cameras if s.name in names)
    finally:
        server.stop()
        thread.join(timeout=10)
        _stop([proc])


def test_a_worker_dropped_for_silence_rejoins_on_its_next_heartbeat(pool_factory):
    """The pool expires a worker that went quiet (a loaded machine) while it held the only
    jobs of the tick; when it heartbeats again it gets the scene, is ready at once (it holds
    it) and renders the tick's jobs, which waited for it."""
    pool = pool_factory(liveness=3, no_worker_timeout_s=60)  # 0.3 s of silence expires it
    ctx = zmq.Context()
    sock = ctx.socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(pool.endpoint)

    def expect(kind: str):
        while True:
            assert sock.poll(30_000), f"no {kind} from the pool"
            header, buffers = wire.parse(sock.recv_multipart())
            if header["type"] == kind:
                return header, buffers

    try:
        sock.send_multipart(wire.message("hello", pid=3, host="quiet"))
        scene, _ = expect("scene")
        sock.send_multipart(wire.message("ready", digest=scene["digest"]))
        assert pool.wait_for_workers(1, 10)
        pool.set_world_state(_state(1.5, 8))
        views = _views(1)
        tick = _in_thread(pool.render_many, _jobs(views))
        job, _ = expect("render")  # ... and then silence
        _wait(lambda: not pool.workers(), what="the pool to expire the quiet worker")
        sock.send_multipart(wire.message("heartbeat"))
        again, _ = expect("scene")  # the pool takes it back: the scene, which it holds already
        assert again["digest"] == scene["digest"]
        sock.send_multipart(wire.message("ready", digest=scene["digest"]))
        header, buffers = expect("render")
        assert header["jobs"][0]["view"]["name"] == "c0" and "state" in header  # the same job, the tick's state with it
        renderer = FakeRenderer()
        renderer.set_world_state(wire.decode_state(header["state"], buffers))
        ((view, passes, quality),) = wire.decode_jobs(header)
        sock.send_multipart(wire.result_message(header["batch"], renderer.render(view, passes, quality)), copy=False)
        (out,) = tick.result()
        assert not isinstance(out, Exception), out
        assert out.rgb[0, 0, 1] == 8 and job["batch"] == header["batch"]
    finally:
        sock.close()
        ctx.term()


def test_a_silent_worker_expires_and_its_cameras_move(pool_factory, workers):
    pool = pool_factory(liveness=10)  # 1 s of silence expires a worker (the live one heartbeats every 0.1 s)
    live = workers(pool.endpoint)
    ctx = zmq.Context()
    silent = ctx.socket(zmq.DEALER)
    silent.setsockopt(zmq.LINGER, 0)
    silent.connect(pool.endpoint)
    try:
        silent.send_multipart(wire.message("hello", pid=1, host="nowhere"))
        header, _ = wire.parse(silent.recv_multipart())
        assert header["type"] == "scene"
        silent.send_multipart(wire.message("ready", digest=header["digest"]))
        assert pool.wait_for_workers(2, 10)
        pool.set_world_state(_state())
        # The silent one takes its share and never answers: the pool expires it after
        # LIVENESS heartbeats and its cameras of this very tick go to the live worker.
        outs = pool.render_many(_jobs(_views(4)))
        assert all(not isinstance(o, Exception) for o in outs)
        assert [w.pid for w in pool.workers()] == [os.getpid()]  # the silent one (pid 1) is gone
        assert len({v.name for v, _, _ in live.renderer.calls}) == 4
    finally:
        silent.close()
        ctx.term()


def test_a_worker_that_heartbeats_but_never_answers_loses_its_jobs(pool_factory, workers):
    from tests.fake_worker import BlockingFakeRenderer

    never = threading.Event()  # set only at the end, so that the hung worker's thread can stop
    pool = pool_factory(render_timeout_s=3.0, steal=False)  # 3 s: far above a fake render, even on a loaded machine
    good = workers(pool.endpoint)
    try:
        assert pool.wait_for_workers(1, 10)
        pool.set_world_state(_state())
        pool.render_many(_jobs(_views(2)))  # both cameras on the good worker...
        good_id = pool.workers()[0].id
        hung = workers(pool.endpoint, renderer_factory=lambda: BlockingFakeRenderer(never))
        assert pool.wait_for_workers(2, 10)  # ...and one of them moves to the hung one
        outs = pool.render_many(_jobs(_views(2)))
        assert hung.renderer.started.is_set()  # it got its camera and never answered
        assert all(not isinstance(o, Exception) for o in outs)
        assert set(pool.last_rendered_by.values()) == {good_id}
        assert len({v.name for v, _, _ in good.renderer.calls}) == 2
    finally:
        never.set()


def test_a_worker_takes_the_pool_s_heartbeat(pool_factory):
    pool = pool_factory()
    worker = Worker(pool.endpoint, FakeRenderer, heartbeat_s=0.05, liveness=200)
    thread = threading.Thread(target=worker.run, daemon=True)
    thread.start()
    try:
        assert pool.wait_for_workers(1, 10)
        _wait(lambda: (worker.heartbeat_s, worker.liveness) == (HEARTBEAT_S, LIVENESS), what="the worker to adopt the pool's heartbeat")
    finally:
        worker.stop()
        thread.join(timeout=10)


def test_a_misbehaving_worker_does_not_stop_the_pool(pool_factory, workers):
    pool = pool_factory()
    workers(pool.endpoint)
    ctx = zmq.Context()
    rogue = ctx.socket(zmq.DEALER)
    rogue.setsockopt(zmq.LINGER, 0)
    rogue.connect(pool.endpoint)
    try:
        rogue.send_multipart([b"\xff not json"])
        header, _ = wire.parse(rogue.recv_multipart())
        assert header["type"] == "goodbye" and header["fatal"]
        rogue.send_multipart(wire.message("hello", pid=2, host="rogue"))
        rogue.send_multipart(wire.message("result", batch=[1], camera={"x": 1}, arrays="no"))
        rogue.send_multipart(wire.message("ready", digest=None))
        assert pool.wait_for_workers(1, 10)
        pool.set_world_state(_state())
        outs = pool.render_many(_jobs(_views(3)))
        assert all(not isinstance(o, Exception) for o in outs)
    finally:
        rogue.close()
        ctx.term()


def test_a_worker_rejoins_a_restarted_server(pool_factory, workers):
    pool = pool_factory()
    endpoint = pool.endpoint
    w = workers(endpoint)  # not exit_on_goodbye: it waits for the server to come back
    assert pool.wait_for_workers(1, 10)
    pool.close()
    again = pool_factory(bind=endpoint)
    assert again.wait_for_workers(1, 20)  # reconnected with a backoff, the scene still loaded
    assert len(w.renderers) == 1
    again.set_world_state(_state())
    assert all(not isinstance(o, Exception) for o in again.render_many(_jobs(_views(2))))


# -- through the server ---------------------------------------------------------------------------
def test_a_server_on_a_pool_publishes_every_camera_of_each_tick(pool_factory, workers):
    pool = pool_factory()
    for _ in range(2):
        workers(pool.endpoint)
    assert pool.wait_for_workers(2, 10)
    server = Server(scenes.load("test"), pool, "tcp://127.0.0.1:*", settings=ServiceSettings(mode="on_demand"))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        with Client(server.bind, timeout_s=10) as c:
            names = [f"u{k}" for k in range(5)]
            for k, name in enumerate(names):
                c.create_camera(name, type="fixed", position_m=(k, -10, 3), look_at_m=(0, 0, 0), width_px=32, height_px=24, fps=10,
                                passes=["rgb", "instance"])
            sub = c.subscribe(*names)
            for _ in range(3):
                got = c.next_frames(sub)  # from the broadcast, or the buffers where it missed some (a young subscription)
                assert set(got) == set(names)
                assert {f.header.tick for f in got.values()} == {c.last_frame_done.tick}
                assert set(pool.last_rendered_by) == set(names) and len(set(pool.last_rendered_by.values())) == 2
            workers = c.status().workers  # who renders what, as a client sees it
            assert len(workers) == 2 and all(w.ready and w.pid == os.getpid() for w in workers)
            assert sorted(n for w in workers for n in w.cameras) == sorted(names)
    finally:
        server.stop()
        thread.join(timeout=10)


def test_a_bad_endpoint_is_an_error_of_run_not_a_hang():
    worker = Worker("tcp://no port here", FakeRenderer)
    with pytest.raises(zmq.ZMQError):
        worker.run()


def test_local_workers_are_restarted_and_reported_when_they_exit():
    from mss_server.workers.local import LocalWorkers

    exited: list[int] = []
    local = LocalWorkers("tcp://127.0.0.1:1", 2, on_exit=exited.append, command=[sys.executable, "-c", "raise SystemExit(3)"])
    try:
        _wait(lambda: local.restarts >= 2 and local.quick_deaths >= 4, 30, "restarts of the failing workers")
        assert set(local.started_pids[:2]) <= set(exited)  # each exit reported to the pool (its cameras move at once)
    finally:
        local.close()
    assert local.pids() == [] and len(local.started_pids) == 2 + local.restarts
