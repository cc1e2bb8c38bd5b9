"""WorkerPool: a Renderer whose renders happen in worker processes (the server side).

The server keeps the world, the cameras and the protocol; each tick the service hands the
pool every due camera at once (:meth:`WorkerPool.render_many`). Each worker gets its cameras
of the tick two at a time (credit-based flow); its first message of the tick carries the
tick's world state. Frames of one tick, whichever worker drew them, show the same world state.

Reliability is the ZeroMQ guide's Paranoid Pirate (ch. 4): workers are DEALERs that connect
to this ROUTER, say hello, load the scene they are sent, say ready and heartbeat; the pool
heartbeats back. A worker silent for ``liveness`` heartbeats, one that says goodbye, or a
local process that exited is gone: its cameras move to the others, and the jobs it held for
the tick in flight are sent again to another worker, so no camera loses that frame. When no
ready worker is left, the tick's outstanding jobs wait: a worker that joins (a restarted local
process, a lost one heartbeating again) within ``no_worker_timeout_s`` of the last one's loss
gets them. Only after that are they failed (the service counts them as dropped); later ticks
then fail at once until a worker is ready again, so the server stays responsive meanwhile.
A lost worker that heartbeats again is sent the scene; holding it already, it is ready again
after one round trip.

Cameras are sticky: a camera of :meth:`WorkerPool.render_many` has an owner, which keeps its
Blender camera object, and moves only when workers join or leave, balanced by pixels rendered
per frame. The guide's
load-balancing broker (any idle worker takes the next job) applies only at the end of a tick:
a worker done with its own cameras takes the unsent ones of the worker with the most left.
A one-off view (:meth:`WorkerPool.render`, e.g. the map of ``get_map``) is rendered by a
worker but never becomes a camera of the pool: no owner, no load, and the worker drops it after.

One I/O thread owns the ROUTER (sockets are not thread-safe); the caller's thread only queues
commands and waits for a batch to complete.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
import time
from dataclasses import dataclass, field

import zmq

from mss_server.renderer import CameraView, LABEL_PASSES, RenderError, RenderOutput, RenderPass, RenderQuality
from mss_server.workers import wire
from mss_server.world import WorldState
from scenes.spec import SceneSpec

log = logging.getLogger(__name__)

Job = tuple[CameraView, frozenset[RenderPass], RenderQuality]
_CREDIT = 2  # jobs outstanding per worker


@dataclass
class WorkerInfo:
    """What the pool knows of one worker (a snapshot, for status and tests)."""

    id: str  # the socket identity, hex
    pid: int
    host: str
    ready: bool
    cameras: list[str]


@dataclass
class _Worker:
    identity: bytes
    pid: int = 0
    host: str = ""
    ready: bool = False
    last_seen_s: float = 0.0
    next_beat_s: float = 0.0
    cameras: set[str] = field(default_factory=set)
    pending: set[str] = field(default_factory=set)  # cameras of the batch in flight sent to it, not answered
    queue: list[str] = field(default_factory=list)  # its cameras of the batch in flight not sent yet
    state_batch: int | None = None  # the batch whose world state it has
    holds: set[str] = field(default_factory=set)  # cameras it has a Blender camera for
    progress_s: float = 0.0  # when it was last sent jobs or last answered one

    @property
    def id(self) -> str:
        return self.identity.hex()


@dataclass
class _Batch:
    id: int
    state: WorldState
    jobs: list[Job]
    results: list
    index: dict[str, int]  # camera → job index
    open: set[str]  # cameras not answered yet
    unsent: set[str]  # cameras waiting for a worker
    one_off: bool = False  # views that are no camera of the pool (the map): not assigned, dropped after
    done: threading.Event = field(default_factory=threading.Event)
    rendered_by: dict[str, str] = field(default_factory=dict)  # camera → worker id


class WorkerPool:
    def __init__(self, bind: str = "tcp://127.0.0.1:*", heartbeat_s: float = 1.0, liveness: int = 5,
                 no_worker_timeout_s: float = 5.0, render_timeout_s: float = 300.0, steal: bool = True) -> None:
        """``render_timeout_s``: a worker that heartbeats but answers none of its jobs for this
        long (a hung Blender) is dropped like a dead one and its jobs go elsewhere. ``steal``:
        a worker done with its own cameras of a tick takes cameras not yet sent to another."""
        self.render_timeout_s = render_timeout_s
        self.steal = steal
        self.heartbeat_s = heartbeat_s
        self.liveness = liveness
        self.no_worker_timeout_s = no_worker_timeout_s
        self.context = zmq.Context()
        router = self.context.socket(zmq.ROUTER)
        router.setsockopt(zmq.LINGER, 0)
        router.setsockopt(zmq.ROUTER_MANDATORY, 0)  # a vanished worker's messages are dropped, not errors
        router.bind(bind)
        self.endpoint = router.getsockopt_string(zmq.LAST_ENDPOINT)
        self._router = router  # handed to the I/O thread: only it touches the socket from here on
        self._wake_address = f"inproc://mss-pool-wake-{id(self)}"
        self._wake_recv = self.context.socket(zmq.PAIR)
        self._wake_recv.bind(self._wake_address)
        self._wake = self.context.socket(zmq.PAIR)
        self._wake.setsockopt(zmq.LINGER, 0)
        self._wake.connect(self._wake_address)
        self._wake_lock = threading.Lock()
        self._commands: queue.Queue = queue.Queue()
        self._batch_ids = itertools.count(1)
        self._state: WorldState | None = None
        self._scene: list | None = None  # the "scene" message for workers
        self._digest: str | None = None
        self._workers: dict[bytes, _Worker] = {}
        self._assigned: dict[str, bytes] = {}  # camera → worker identity (sticky)
        self._cost: dict[str, int] = {}  # camera → pixels rendered per frame (its load)
        self._batch: _Batch | None = None
        self._no_ready_since_s: float | None = time.monotonic()  # since when no worker is ready (None: one is)
        self._changed = threading.Condition()
        self._snapshot: list[WorkerInfo] = []
        self.local = None  # LocalWorkers, when this pool spawned its own (mss serve --workers N)
        self.last_rendered_by: dict[str, str] = {}  # camera → worker id, of the last batch
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="mss-worker-pool", daemon=True)
        self._thread.start()

    # -- the Renderer protocol (called from the server's thread) ---------------------------------
    def load_scene(self, spec: SceneSpec) -> None:
        """Every worker, present and future, loads ``spec`` (sent whole, as JSON)."""
        self._command("scene", spec.model_dump_json(), wire.spec_digest(spec))

    def set_world_state(self, state: WorldState) -> None:
        self._state = state  # sent with the next batch

    def render(self, view: CameraView, passes: frozenset[RenderPass], quality: RenderQuality) -> RenderOutput:
        """A one-off view (the service renders its cameras with :meth:`render_many`; this is
        the map): rendered by its owner if it is a camera of the pool, else by the lightest
        worker, which drops it after; it never becomes an assignment."""
        result = self.render_many([(view, passes, quality)], one_off=True)[0]
        if isinstance(result, Exception):
            raise result
        return result

    def render_many(self, jobs: list[Job], one_off: bool = False) -> list[RenderOutput | Exception]:
        """Render every job at the current world state, each on its camera's worker; one
        result per job, in order: the output, or the exception that says why there is none.
        ``one_off``: the views are no cameras of the pool (see :meth:`render`)."""
        if not jobs:
            return []
        if self._closed:
            raise RenderError("the worker pool is closed")
        if self._state is None:
            raise RenderError("no world state: call set_world_state first")
        names = [view.name for view, _, _ in jobs]
        if len(set(names)) != len(names):
            raise RenderError("a batch renders each camera once")
        batch = _Batch(id=next(self._batch_ids), state=self._state, jobs=list(jobs), results=[None] * len(jobs),
                       index={n: k for k, n in enumerate(names)}, open=set(names), unsent=set(names), one_off=one_off)
        self._command("batch", batch)
        while not batch.done.wait(1.0):
            if not self._thread.is_alive():
                raise RenderError("the worker pool's I/O thread has stopped")
        self.last_rendered_by = dict(batch.rendered_by)
        return batch.results

    def drop_camera(self, name: str) -> None:
        self._command("drop", name)

    def close(self) -> None:
        """Tell every worker goodbye, stop the I/O thread, end local worker processes."""
        if self._closed:
            return
        self._closed = True
        self._command("close")
        self._thread.join(timeout=10)
        if self.local is not None:
            self.local.close()
        self._wake.close(linger=0)
        self._wake_recv.close(linger=0)
        self.context.term()

    # -- for the server and tests ------------------------------------------------------------
    def spawn(self, n: int, **kwargs) -> None:
        """Start ``n`` worker processes on this machine, connected to this pool and ended with it."""
        from mss_server.workers.local import LocalWorkers

        kwargs.setdefault("heartbeat_s", self.heartbeat_s)
        kwargs.setdefault("liveness", self.liveness)
        self.local = LocalWorkers(self.endpoint, n, on_exit=self.process_exited, **kwargs)

    def process_exited(self, pid: int) -> None:
        """A local worker process ended: its cameras move now, not after the heartbeat timeout."""
        self._command("exited", pid)

    def workers(self) -> list[WorkerInfo]:
        with self._changed:
            return list(self._snapshot)

    def wait_for_workers(self, n: int, timeout_s: float) -> bool:
        """Wait until ``n`` workers are ready (True) or ``timeout_s`` passed (False)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while sum(w.ready for w in self._snapshot) < n:
                left = deadline - time.monotonic()
                if left <= 0 or self._closed:
                    return False
                self._changed.wait(left)
        return True

    def assignment(self) -> dict[str, str]:
        """camera → worker id, as it stands."""
        return {c: w.id for w in self.workers() for c in w.cameras}

    def _command(self, *command) -> None:
        self._commands.put(command)
        with self._wake_lock:
            if not self._closed or command[0] == "close":
                self._wake.send(b"", zmq.NOBLOCK)

    # -- the I/O thread ----------------------------------------------------------------------
    def _run(self) -> None:
        poller = zmq.Poller()
        poller.register(self._router, zmq.POLLIN)
        poller.register(self._wake_recv, zmq.POLLIN)
        try:
            while True:
                events = dict(poller.poll(self.heartbeat_s * 1000 / 4))
                if events.get(self._wake_recv):
                    while self._wake_recv.poll(0):
                        self._wake_recv.recv()
                if self._drain_commands():
                    return
                if events.get(self._router):
                    for _ in range(1000):
                        try:
                            frames = self._router.recv_multipart(zmq.NOBLOCK, copy=False)
                        except zmq.Again:
                            break
                        try:
                            self._on_message(frames[0].bytes, frames[1:])
                        except Exception:  # a worker's odd message must not stop the pool
                            log.exception("handling a message from worker %s failed", frames[0].bytes.hex())
                self._housekeeping(time.monotonic())
        except Exception:  # a bug of ours: never leave a caller waiting on a batch forever
            log.exception("the worker pool's I/O thread failed")
            if self._batch is not None:
                self._fail_open(self._batch, "the worker pool failed")
            raise
        finally:
            for w in self._workers.values():
                self._send(w, wire.message("goodbye", reason="the server is stopping"))
            self._router.close(linger=200)  # the goodbyes may leave
            with self._changed:
                self._changed.notify_all()

    def _drain_commands(self) -> bool:
        while True:
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return False
            kind = command[0]
            if kind == "close":
                if self._batch is not None:
                    self._fail_open(self._batch, "the worker pool is closing")
                return True
            if kind == "scene":
                # The pool's heartbeat goes with it: the worker adopts it (one setting, both sides).
                self._scene = wire.message("scene", spec=command[1], digest=command[2], heartbeat_s=self.heartbeat_s, liveness=self.liveness)
                self._digest = command[2]
                self._assigned.clear()
                for w in self._workers.values():
                    w.ready, w.cameras = False, set()
                    self._send(w, self._scene)
                self._readiness_changed(time.monotonic())
                self._publish()
            elif kind == "batch":
                self._batch = command[1]
                self._dispatch(self._batch, time.monotonic())
            elif kind == "drop":
                self._cost.pop(command[1], None)
                self._assigned.pop(command[1], None)
                for w in self._workers.values():  # its owner, and any that rendered it for another
                    if command[1] in w.cameras or command[1] in w.holds:
                        w.cameras.discard(command[1])
                        w.holds.discard(command[1])
                        self._send(w, wire.message("drop", camera=command[1]))
                self._publish()
            elif kind == "exited":
                for w in [w for w in self._workers.values() if w.pid == command[1]]:
                    self._lose(w, f"its process {w.pid} exited")

    def _send(self, worker: _Worker, frames: list) -> None:
        self._router.send_multipart([worker.identity, *frames], copy=False)

    def _on_message(self, identity: bytes, frames: list) -> None:
        now = time.monotonic()
        try:
            header, buffers = wire.parse(frames)
        except wire.WireError as exc:
            log.warning("worker %s sent a malformed message: %s", identity.hex(), exc)
            self._router.send_multipart([identity, *wire.message("goodbye", fatal=True, reason=str(exc))])
            return
        kind = header["type"]
        worker = self._workers.get(identity)
        if worker is None or kind == "hello":
            if worker is not None:  # hello again on the same identity: start it afresh
                self._lose(worker, "it said hello again")
            worker = self._workers[identity] = _Worker(identity, pid=int(header.get("pid", 0)), host=str(header.get("host", "")),
                                                       next_beat_s=now + self.heartbeat_s)
            log.info("worker %s (pid %d on %s) joined", worker.id, worker.pid, worker.host)
            if self._scene is not None:
                self._send(worker, self._scene)
            if kind not in ("hello", "heartbeat"):  # a worker of an earlier server: it starts over
                worker.last_seen_s = now
                return
        worker.last_seen_s = now
        if kind == "ready":
            if header.get("digest") != self._digest:
                if self._scene is not None:  # it loaded an older scene: the current one again
                    self._send(worker, self._scene)
                return
            worker.ready = True
            self._readiness_changed(now)
            log.info("worker %s ready (%d ready)", worker.id, sum(w.ready for w in self._workers.values()))
            self._rebalance()
            if self._batch is not None and self._batch.unsent:
                self._dispatch(self._batch, now)
            elif self._batch is not None:  # it can help with the tick in flight at once
                self._feed(self._batch, worker, now)
            self._publish()
        elif kind in ("result", "failed"):
            self._on_result(worker, header, buffers)
        elif kind == "goodbye":
            self._lose(worker, "it said goodbye")

    def _on_result(self, worker: _Worker, header: dict, buffers: list) -> None:
        batch, camera = self._batch, header.get("camera")
        if batch is None or header.get("batch") != batch.id or camera not in worker.pending:
            return  # a late answer for a batch finished or re-sent elsewhere
        worker.pending.discard(camera)
        worker.progress_s = time.monotonic()
        k = batch.index[camera]
        if header["type"] == "failed":
            batch.results[k] = RenderError(f"worker {worker.id} (pid {worker.pid}): {header.get('error')}")
        else:
            try:
                batch.results[k] = wire.decode_result(header, buffers, batch.jobs[k][0])
            except (wire.WireError, KeyError, ValueError, TypeError) as exc:
                batch.results[k] = RenderError(f"worker {worker.id} sent an unreadable result for {camera}: {exc}")
        batch.rendered_by[camera] = worker.id
        if batch.one_off and camera not in worker.cameras:  # not its camera: no Blender camera kept for it
            self._send(worker, wire.message("drop", camera=camera))
        else:
            worker.holds.add(camera)
        batch.open.discard(camera)
        if not batch.open:
            self._finish(batch)
        else:
            self._feed(batch, worker, time.monotonic())

    def _finish(self, batch: _Batch) -> None:
        self._batch = None
        batch.done.set()

    def _fail_open(self, batch: _Batch, why: str) -> None:
        for camera in batch.open:
            batch.results[batch.index[camera]] = RenderError(f"camera {camera} not rendered: {why}")
        batch.open.clear()
        batch.unsent.clear()
        self._finish(batch)

    # -- assignment --------------------------------------------------------------------------
    def _ready(self) -> list[_Worker]:
        return [w for w in self._workers.values() if w.ready]

    def _load(self, worker: _Worker) -> int:
        return sum(self._cost.get(c, 1) for c in worker.cameras)

    def _readiness_changed(self, now: float) -> None:
        """Keep ``_no_ready_since_s``: when the last ready worker went (the grace of
        ``no_worker_timeout_s`` runs from then), None while one is ready."""
        if any(w.ready for w in self._workers.values()):
            self._no_ready_since_s = None
        elif self._no_ready_since_s is None:
            self._no_ready_since_s = now

    def _dispatch(self, batch: _Batch, now: float) -> None:
        """Queue the unsent cameras of ``batch`` on their owners (a camera without one goes to
        the lightest ready worker) and start every ready worker on its queue. With no ready
        worker the cameras wait (housekeeping calls this again) until ``no_worker_timeout_s``
        after the last one went; then they fail."""
        ready = self._ready()
        if not ready:
            self._readiness_changed(now)
            if now - self._no_ready_since_s >= self.no_worker_timeout_s:
                self._fail_open(batch, f"no render worker {'ready' if self._workers else 'connected'} for {self.no_worker_timeout_s:g} s")
            return
        for camera in sorted(batch.unsent, key=batch.index.__getitem__):
            view, passes, quality = batch.jobs[batch.index[camera]]
            owner = self._workers.get(self._assigned.get(camera, b""))
            if batch.one_off:  # its owner if it is a camera of ours (it holds it), else the lightest; no assignment
                if owner is None or not owner.ready:
                    owner = min(ready, key=lambda w: (self._load(w), w.identity))
                owner.queue.append(camera)
                continue
            self._cost[camera] = view.width_px * view.height_px * ((RenderPass.RGB in passes) + bool(passes & LABEL_PASSES))
            if owner is None or not owner.ready:
                owner = min(ready, key=lambda w: (self._load(w), w.identity))
                self._assigned[camera] = owner.identity
                owner.cameras.add(camera)
            owner.queue.append(camera)
        batch.unsent.clear()
        for steal in (False, True):  # each its own first: none takes a camera from one not fed yet
            for w in ready:
                self._feed(batch, w, now, steal)
        self._publish()

    def _feed(self, batch: _Batch, worker: _Worker, now: float, steal: bool = True) -> None:
        """Keep ``_CREDIT`` jobs outstanding at ``worker`` (credit-based flow, ZeroMQ guide ch. 7):
        one rendering, the next already there. Its own cameras first; then, with ``steal``,
        the last unsent camera of the worker with the most left (the load-balancing broker of
        ch. 3, at the end of a tick only: a slow or descheduled worker does not hold the tick)."""
        while len(worker.pending) < _CREDIT:
            if worker.queue:
                camera = worker.queue.pop(0)
            else:
                others = [w for w in self._ready() if w is not worker and w.queue]
                if not (self.steal and steal) or not others:
                    return
                camera = max(others, key=lambda w: (len(w.queue), w.identity)).queue.pop()
            state = batch.state if worker.state_batch != batch.id else None  # once per worker and tick
            worker.state_batch = batch.id
            worker.pending.add(camera)
            worker.progress_s = now
            self._send(worker, wire.render_message(batch.id, [batch.jobs[batch.index[camera]]], state))

    def _rebalance(self) -> None:
        """Give cameras without a worker to the lightest; then move cameras from the heaviest to
        the lightest worker while that narrows the gap (a moved camera's old worker drops its
        Blender camera)."""
        ready = self._ready()
        for camera in [c for c, i in self._assigned.items() if i not in self._workers or not self._workers[i].ready]:
            del self._assigned[camera]
        if not ready:
            return
        for camera in sorted(c for c in self._cost if c not in self._assigned):  # a lost worker's cameras
            light = min(ready, key=lambda w: (self._load(w), w.identity))
            light.cameras.add(camera)
            self._assigned[camera] = light.identity
        for _ in range(len(self._assigned) + 1):
            heavy = max(ready, key=self._load)
            light = min(ready, key=self._load)
            gap = self._load(heavy) - self._load(light)
            movable = [c for c in heavy.cameras if self._cost.get(c, 1) < gap]
            if not movable:
                break
            camera = min(movable, key=lambda c: (abs(self._cost.get(c, 1) - gap / 2), c))
            heavy.cameras.discard(camera)
            light.cameras.add(camera)
            self._assigned[camera] = light.identity
            heavy.holds.discard(camera)
            self._send(heavy, wire.message("drop", camera=camera))
            log.info("camera %s moves from worker %s to %s", camera, heavy.id, light.id)

    def _lose(self, worker: _Worker, why: str) -> None:
        """A worker is gone: its cameras go to the others, its jobs of the tick are re-sent."""
        self._workers.pop(worker.identity, None)
        log.warning("worker %s (pid %d) left: %s; %d camera(s) move", worker.id, worker.pid, why, len(worker.cameras))
        for camera in worker.cameras:
            self._assigned.pop(camera, None)
        batch = self._batch
        if batch is not None and (worker.pending or worker.queue):
            batch.unsent |= (worker.pending | set(worker.queue)) & batch.open
            worker.pending.clear()
            worker.queue.clear()
        self._readiness_changed(time.monotonic())  # the last ready one gone: the grace for the tick in flight starts now
        self._rebalance()
        if batch is not None and batch.unsent:
            self._dispatch(batch, time.monotonic())
        self._publish()

    # -- time --------------------------------------------------------------------------------
    def _housekeeping(self, now: float) -> None:
        for w in list(self._workers.values()):
            if now - w.last_seen_s > self.heartbeat_s * self.liveness:
                self._lose(w, f"silent for {now - w.last_seen_s:.1f} s")
            elif w.pending and now - w.progress_s > self.render_timeout_s:
                self._send(w, wire.message("goodbye", reason=f"no result for {self.render_timeout_s:g} s"))
                self._lose(w, f"alive but no result for {now - w.progress_s:.1f} s (a hung render?)")
            elif now >= w.next_beat_s:
                self._send(w, wire.message("heartbeat"))
                w.next_beat_s = now + self.heartbeat_s
        batch = self._batch
        if batch is not None and batch.unsent:
            self._dispatch(batch, now)

    def _publish(self) -> None:
        snapshot = [WorkerInfo(w.id, w.pid, w.host, w.ready, sorted(w.cameras)) for w in self._workers.values()]
        with self._changed:
            self._snapshot = snapshot
            self._changed.notify_all()
