"""Render workers with Blender: two worker processes render disjoint shares of each tick and
their frames equal one worker's (and this process's own renderer's), bit for bit; a killed
worker's cameras go to the other; `mss serve --workers N` leaves no process behind."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import scenes
from mss_client import geometry
from mss_client.client import Client
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.workers import WorkerPool
from mss_server.world import World
from tests.ports import free_port_run

pytestmark = pytest.mark.blender

PASSES = frozenset(RenderPass)
QUALITY = RenderQuality()
N_CAMERAS = 5


def _views() -> list[CameraView]:
    out = []
    for k in range(N_CAMERAS):
        a = 2 * math.pi * k / N_CAMERAS
        out.append(CameraView(f"cam{k}", 32, 24, 60.0, geometry.look_at([22 * math.cos(a), 22 * math.sin(a), 6], [0, 0, 1])))
    return out


def _states(ticks=(1, 2, 3)):
    world = World(scenes.load("test"))
    try:
        return [world.state_at(t, 0.4 * t) for t in ticks]
    finally:
        world.close()


def _wait(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.fixture
def pool_of():
    made = []

    def make(n: int) -> WorkerPool:
        # 10 s of liveness: a Blender worker on a loaded machine is not expired; these tests
        # are not about expiry (a killed local worker is reported by its supervisor at once).
        pool = WorkerPool(heartbeat_s=0.5, liveness=20)
        made.append(pool)
        pool.load_scene(scenes.load("test"))
        pool.spawn(n, heartbeat_s=0.5, liveness=20)
        assert pool.wait_for_workers(n, 120), "workers did not start"
        return pool

    yield make
    for pool in made:
        pool.close()


def _render_ticks(pool, states, views):
    frames, owners = {}, []
    for state in states:
        pool.set_world_state(state)
        outs = pool.render_many([(v, PASSES, QUALITY) for v in views])
        owners.append(dict(pool.last_rendered_by))
        for v, out in zip(views, outs):
            assert not isinstance(out, Exception), out
            frames[(v.name, state.tick)] = out
    return frames, owners


def _assert_same(a, b):
    for key in a:
        for p in PASSES:
            x, y = getattr(a[key], p.value), getattr(b[key], p.value)
            assert x.dtype == y.dtype and x.shape == y.shape
            assert np.array_equal(x, y), f"{key} {p.value} differs"


def test_two_workers_render_disjoint_shares_and_the_same_frames_as_one(pool_of, renderer):
    states, views = _states(), _views()
    one = pool_of(1)
    single, _ = _render_ticks(one, states, views)
    one.close()
    two = pool_of(2)
    double, owners = _render_ticks(two, states, views)
    for tick_owners in owners:  # every camera rendered once, by one worker; both workers busy
        assert set(tick_owners) == {v.name for v in views}
        assert len(set(tick_owners.values())) == 2
    shares = [set(w.cameras) for w in two.workers()]
    assert shares[0].isdisjoint(shares[1]) and shares[0] | shares[1] == {v.name for v in views}
    _assert_same(single, double)
    # And what this process's own renderer draws for the same state and views.
    renderer.load_scene(scenes.load("test"))
    for state in states:
        renderer.set_world_state(state)
        for v in views:
            ref = renderer.render(v, PASSES, QUALITY)
            for p in PASSES:
                assert np.array_equal(getattr(ref, p.value), getattr(double[(v.name, state.tick)], p.value)), (v.name, p.value)
    assert any(double[(v.name, 3)].rgb.std() > 5 for v in views)  # not blank frames agreeing


def test_a_killed_worker_s_cameras_are_rendered_by_the_other(pool_of):
    states, views = _states((1, 2, 3, 4)), _views()
    pool = pool_of(2)
    before, owners = _render_ticks(pool, states[:1], views)
    victim_id = next(iter(owners[0].values()))
    victim = next(w for w in pool.workers() if w.id == victim_id)
    survivor = next(w for w in pool.workers() if w.id != victim_id)
    os.kill(victim.pid, signal.SIGKILL)
    after, owners = _render_ticks(pool, states[1:2], views)
    assert owners[0] == {v.name: survivor.id for v in views}
    assert all(after[(v.name, 2)].rgb.std() > 0 for v in views)
    # The supervisor starts a new worker; the cameras spread over both again.
    assert pool.wait_for_workers(2, 120)
    _, owners = _render_ticks(pool, states[2:3], views)
    assert len(set(owners[0].values())) == 2 and survivor.id in owners[0].values()


def test_mss_worker_joins_a_pool_and_leaves_it_cleanly():
    pool = WorkerPool(heartbeat_s=0.5, liveness=100)  # 50 s: only its goodbye can make the pool forget it sooner
    proc = None
    try:
        pool.load_scene(scenes.load("test"))
        proc = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "worker", "--connect", pool.endpoint, "--heartbeat", "0.5"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        assert pool.wait_for_workers(1, 120)
        assert [w.pid for w in pool.workers()] == [proc.pid]
        frames, _ = _render_ticks(pool, _states((1,)), _views())
        assert len(frames) == N_CAMERAS
        proc.send_signal(signal.SIGTERM)  # it says goodbye: the pool forgets it at once
        assert proc.wait(timeout=30) == 0
        _wait(lambda: not pool.workers(), 30, "the pool to forget the worker")
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        pool.close()


# -- mss serve --workers ---------------------------------------------------------------------------
def _children(pid: int) -> list[int]:
    """Child processes of every thread of ``pid`` (a restarted worker is the supervisor thread's)."""
    kids = []
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{task}/children") as f:
                kids += [int(x) for x in f.read().split()]
        except FileNotFoundError:  # a thread that just ended
            pass
    return sorted(kids)


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")  # a zombie has ended
    except FileNotFoundError:
        return True


def _where(pid: int) -> str:
    """A live process's state, parent and each thread's kernel wait channel."""
    try:
        with open(f"/proc/{pid}/status") as f:
            status = dict(line.split(":", 1) for line in f if ":" in line)
        waits = []
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/wchan") as f:
                waits.append(f.read())
        return f"pid {pid} {status['State'].strip()} ppid {status['PPid'].strip()} waiting in {waits}"
    except OSError as exc:
        return f"pid {pid}: {exc}"


def test_serve_with_workers_survives_a_killed_worker_and_leaves_no_orphans():
    port = free_port_run(3)
    endpoint = f"tcp://127.0.0.1:{port}"
    proc = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", endpoint, "--workers", "2",
                             "--mode", "on_demand"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        banner = proc.stdout.readline()
        assert f"render workers on tcp://127.0.0.1:{port + 2}: 2 ready" in banner, banner
        workers = _children(proc.pid)
        assert len(workers) == 2
        with Client(endpoint, timeout_s=60) as c:
            names = [v.name for v in _views()]
            for k, name in enumerate(names):
                c.create_camera(name, type="fixed", position_m=(-20 + 3 * k, -12, 5), look_at_m=(0, 0, 1), width_px=32, height_px=24,
                                fps=10, passes=["rgb", "instance"])
            assert len(c.request_frame().frames) == len(names)
            os.kill(workers[0], signal.SIGKILL)
            for _ in range(2):  # the tick right after the kill, and the next: no camera missing
                done = c.request_frame()
                assert sorted(f.camera for f in done.frames) == sorted(names)
            assert all(s.dropped == 0 for s in c.status().cameras if s.name in names)
        _wait(lambda: len([p for p in _children(proc.pid) if not _gone(p)]) == 2, 60, "the killed worker's replacement")
        workers = _children(proc.pid)
        # The server dies without a word: the kernel ends its workers (no orphans).
        proc.kill()
        proc.wait(timeout=10)
        try:
            _wait(lambda: all(_gone(p) for p in workers), 30, "the workers to end with the server")
        except AssertionError as exc:  # say where the survivors are stuck
            raise AssertionError(f"{exc}: {[_where(p) for p in workers if not _gone(p)]}") from None
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)


def test_serve_with_workers_stops_cleanly_with_its_workers():
    port = free_port_run(3)
    proc = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", f"tcp://127.0.0.1:{port}",
                             "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert "2 ready" in proc.stdout.readline()
        assert "Ctrl-C stops" in proc.stdout.readline()  # serving, its signal handlers installed
        workers = _children(proc.pid)
        assert len(workers) == 2
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0 and "stopped" in out
        try:
            _wait(lambda: all(_gone(p) for p in workers), 30, "the workers to end with the server")
        except AssertionError as exc:  # say where the survivors are stuck
            raise AssertionError(f"{exc}: {[_where(p) for p in workers if not _gone(p)]}") from None
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)
