"""A render worker: a process holding the scene in a renderer, rendering the cameras the
server's pool gives it, tick by tick (``mss worker --connect tcp://HOST:PORT``).

The ZeroMQ guide's Paranoid Pirate worker (ch. 4): a DEALER that says hello, heartbeats, and
when the server has been silent for ``liveness`` heartbeats closes its socket and reconnects
with a backoff (1 s doubling to 32 s). The renderer stays loaded across reconnects: a server
that comes back with the same scene gets the worker back at once.

Two threads. The I/O thread owns the DEALER: it heartbeats (also while a render runs — Blender
releases the GIL while it renders) and forwards the server's messages to the main thread over
an inproc pair. The main thread owns the renderer (bpy wants the main thread) and sends its
results back the same way.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import signal
import socket
import sys
import threading
import time
from typing import Callable

import zmq

from mss_server.renderer import Renderer, render_jobs
from mss_server.workers import wire
from scenes.spec import SceneSpec

log = logging.getLogger(__name__)

_BACKOFF_MAX_S = 32.0


class _Stopping(Exception):
    pass

_PR_SET_PDEATHSIG = 1
_ORPHAN_GRACE_S = 5  # a worker whose server is gone exits cleanly within this, or the kernel ends it


class Worker:
    """``make_renderer`` is called once, in :meth:`run` (the main thread)."""

    def __init__(self, endpoint: str, make_renderer: Callable[[], Renderer], heartbeat_s: float = 1.0, liveness: int = 5,
                 exit_on_goodbye: bool = False, parent_pid: int | None = None) -> None:
        self.endpoint = endpoint
        self.make_renderer = make_renderer
        self.heartbeat_s = heartbeat_s
        self.liveness = liveness
        self.exit_on_goodbye = exit_on_goodbye
        self.parent_pid = parent_pid
        self.context = zmq.Context()
        self._stop = threading.Event()
        self._pipe_address = f"inproc://mss-worker-{id(self)}"
        self.exit_code = 0
        self.cameras_rendered: set[str] = set()  # camera names the renderer holds now
        self._state_batch: int | None = None  # the batch whose world state the renderer shows

    def stop(self, *_signal_args) -> None:
        self._stop.set()

    # -- the main thread: rendering ------------------------------------------------------------
    def run(self) -> int:
        """Serve until stopped, told to go, or the parent process is gone. Returns an exit code."""
        pipe = self.context.socket(zmq.PAIR)
        pipe.setsockopt(zmq.LINGER, 0)
        pipe.setsockopt(zmq.SNDTIMEO, 500)  # see _to_io
        pipe.bind(self._pipe_address)
        try:
            sock = self._connect()  # here, so that a bad endpoint is an error of run(); the I/O thread owns it after
        except zmq.ZMQError:
            pipe.close(linger=0)
            self.context.term()
            raise
        io = threading.Thread(target=self._io, args=(sock,), name="mss-worker-io", daemon=True)
        io.start()
        renderer = self.make_renderer()
        spec: SceneSpec | None = None
        digest = None
        try:
            while not self._stop.is_set():
                if not pipe.poll(200):
                    continue
                header, buffers = wire.parse(pipe.recv_multipart(copy=False))
                kind = header["type"]
                if kind == "exit":
                    break
                if kind == "reconnected":  # a new identity: the server assigns cameras afresh
                    self._state_batch = None
                    for name in sorted(self.cameras_rendered):
                        renderer.drop_camera(name)
                    self.cameras_rendered.clear()
                elif kind == "scene":
                    if header["digest"] != digest:
                        spec = SceneSpec.model_validate_json(header["spec"])
                        if wire.spec_digest(spec) != header["digest"]:
                            log.error("the scene the server sent does not match its digest: different MSS versions?")
                        t0 = time.perf_counter()
                        renderer.load_scene(spec)
                        digest = header["digest"]
                        self.cameras_rendered.clear()
                        log.info("loaded scene %r in %.1f s", spec.name, time.perf_counter() - t0)
                    self._to_io(pipe, wire.message("ready", digest=digest, scene=spec.name))
                elif kind == "render":
                    self._render(renderer, pipe, header, buffers)
                elif kind == "drop":
                    renderer.drop_camera(header["camera"])
                    self.cameras_rendered.discard(header["camera"])
        except _Stopping:
            pass
        finally:
            self._stop.set()
            io.join(timeout=5)
            pipe.close(linger=0)
            renderer.close()
            self.context.term()
        return self.exit_code

    def _to_io(self, pipe, frames: list, copy: bool = True) -> None:
        """To the I/O thread; gives up when stopping (the I/O thread may be gone already, and a
        PAIR without its peer would block the send for ever)."""
        while True:
            try:
                pipe.send_multipart(frames, copy=copy)
                return
            except zmq.Again:
                if self._stop.is_set():
                    raise _Stopping from None

    def _render(self, renderer: Renderer, pipe, header: dict, buffers: list) -> None:
        batch = header["batch"]
        try:
            jobs = wire.decode_jobs(header)
            if "state" in header:  # the first cameras of a tick bring its world state
                renderer.set_world_state(wire.decode_state(header["state"], buffers))
                self._state_batch = batch
            elif batch != self._state_batch:
                raise wire.WireError(f"batch {batch} came without its world state")
        except Exception as exc:  # the whole message is unusable: say so for each camera
            log.exception("batch %d could not be set up", batch)
            for job in header.get("jobs", []):
                self._to_io(pipe, wire.message("failed", batch=batch, camera=job["view"]["name"], error=f"{type(exc).__name__}: {exc}"))
            return
        # The message's cameras together: one multi-view call per size where the renderer batches.
        try:
            outs = render_jobs(renderer, jobs)
        except Exception as exc:  # the batch call itself failed: every camera of it
            outs = [exc] * len(jobs)
        for (view, _, _), out in zip(jobs, outs):
            try:
                if isinstance(out, Exception):
                    raise out
                self.cameras_rendered.add(view.name)
                reply = wire.result_message(batch, out)
            except Exception as exc:  # one camera fails, the others go on
                log.error("render failed for camera %s (batch %d)", view.name, batch, exc_info=exc)
                reply = wire.message("failed", batch=batch, camera=view.name, error=f"{type(exc).__name__}: {exc}")
            self._to_io(pipe, reply, copy=False)

    # -- the I/O thread: the Paranoid Pirate's socket --------------------------------------------
    def _connect(self) -> zmq.Socket:
        sock = self.context.socket(zmq.DEALER)
        sock.setsockopt(zmq.LINGER, 0)
        try:
            sock.connect(self.endpoint)
        except zmq.ZMQError:
            sock.close()  # an open socket would keep the context from terminating
            raise
        return sock

    def _io(self, sock: zmq.Socket) -> None:
        pipe = self.context.socket(zmq.PAIR)
        pipe.setsockopt(zmq.LINGER, 0)
        pipe.connect(self._pipe_address)
        try:
            sock = self._pirate(sock, pipe)
        except Exception:  # a bug of ours: stop the worker rather than leave it deaf
            log.exception("the worker's I/O thread failed")
        finally:
            self._stop.set()
            try:
                pipe.send_multipart(wire.message("exit"), zmq.NOBLOCK)
            except zmq.ZMQError:
                pass
            sock.close(linger=100)  # let the goodbye out
            pipe.close(linger=0)

    def _pirate(self, sock: zmq.Socket, pipe: zmq.Socket) -> zmq.Socket:
        """Forward, heartbeat, reconnect; returns the socket in use when it stops."""
        held: dict | None = None  # the last ready: what the renderer holds, told on reconnect
        hello = {"pid": os.getpid(), "host": socket.gethostname()}
        sock.send_multipart(wire.message("hello", held=held, **hello))
        poller = zmq.Poller()
        poller.register(pipe, zmq.POLLIN)
        poller.register(sock, zmq.POLLIN)
        heard_s = next_beat_s = time.monotonic()
        backoff_s = 1.0
        while not self._stop.is_set():
            events = dict(poller.poll(self.heartbeat_s * 1000 / 4))
            now = time.monotonic()
            if events.get(sock):
                frames = sock.recv_multipart(copy=False)
                heard_s, backoff_s = now, 1.0
                try:
                    header, _ = wire.parse(frames)
                except wire.WireError as exc:
                    log.warning("ignoring a malformed message from the server: %s", exc)
                    continue
                if header["type"] == "goodbye":
                    log.info("the server said goodbye (%s)", header.get("reason", ""))
                    if header.get("fatal"):
                        log.error("the server refused this worker: %s", header.get("reason"))
                        self.exit_code = 2
                        break
                    if self.exit_on_goodbye:
                        break
                    heard_s = now - self.heartbeat_s * self.liveness  # reconnect now (with backoff)
                elif header["type"] != "heartbeat":
                    if header["type"] == "scene" and "heartbeat_s" in header:  # the server's pace
                        self.heartbeat_s, self.liveness = float(header["heartbeat_s"]), int(header["liveness"])
                    pipe.send_multipart(frames, copy=False)
            if events.get(pipe):
                frames = pipe.recv_multipart(copy=False)
                header, _ = wire.parse([frames[0]])
                if header["type"] == "ready":
                    held = {"digest": header["digest"], "scene": header["scene"]}
                sock.send_multipart(frames, copy=False)
                next_beat_s = now + self.heartbeat_s  # any message is a heartbeat
            if now >= next_beat_s:
                sock.send_multipart(wire.message("heartbeat"))
                next_beat_s = now + self.heartbeat_s
                if self.parent_pid is not None and os.getppid() != self.parent_pid:
                    log.warning("the server process %d is gone: stopping", self.parent_pid)
                    # SIGALRM's default action ends the process in the kernel: a teardown that
                    # hangs (Blender's, a ZeroMQ context) cannot leave an orphan behind.
                    signal.alarm(_ORPHAN_GRACE_S)
                    break
            if now - heard_s > self.heartbeat_s * self.liveness:
                log.warning("server silent for %.1f s: reconnecting in %.0f s", now - heard_s, backoff_s)
                poller.unregister(sock)
                sock.close(linger=0)
                sock = self._connect()  # a fresh identity; the pool starts it afresh
                if self._stop.wait(backoff_s):
                    return sock
                backoff_s = min(backoff_s * 2, _BACKOFF_MAX_S)
                poller.register(sock, zmq.POLLIN)
                pipe.send_multipart(wire.message("reconnected"))
                sock.send_multipart(wire.message("hello", held=held, **hello))
                heard_s = next_beat_s = time.monotonic()
        try:  # leaving on purpose: the pool moves our cameras now, not after the heartbeat timeout
            sock.send_multipart(wire.message("goodbye"), zmq.NOBLOCK)
        except zmq.ZMQError:
            pass
        return sock


def die_with_parent(parent_pid: int) -> None:
    """Linux: the kernel SIGKILLs this worker when the server dies, even by SIGKILL (no
    orphans). SIGKILL, not SIGTERM: a worker holds nothing worth saving, and a Python handler
    runs only when the main thread next runs Python, which a hung Blender or ZeroMQ call
    would put off for ever (an orphan seen once in CI). Strictly, the signal comes when the
    server's thread that started this process ends: the main thread, or for a restarted
    worker the supervisor thread, which lives as long as the server."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the heartbeat's getppid check remains
        pass
    if os.getppid() != parent_pid:  # it died before prctl took effect
        os.kill(os.getpid(), signal.SIGKILL)


def main(endpoint: str, heartbeat_s: float = 1.0, liveness: int = 5, exit_on_goodbye: bool = False, parent_pid: int | None = None,
         device: str = "cpu") -> int:
    """``mss worker``: a Blender renderer behind the worker loop (bpy is loaded here only)."""
    if parent_pid is not None:
        die_with_parent(parent_pid)
    from mss_server.blender import BlenderRenderer
    from mss_server.blender.devices import NoGpuError

    try:  # where there is no GPU for --device gpu, say so once instead of failing at every scene
        BlenderRenderer(device=device).close()
    except NoGpuError as exc:
        print(f"mss worker: {exc}", file=sys.stderr)
        return 2
    worker = Worker(endpoint, functools.partial(BlenderRenderer, device=device), heartbeat_s=heartbeat_s, liveness=liveness,
                    exit_on_goodbye=exit_on_goodbye, parent_pid=parent_pid)
    signal.signal(signal.SIGTERM, worker.stop)
    signal.signal(signal.SIGINT, worker.stop)
    try:
        return worker.run()
    except zmq.ZMQError as exc:  # e.g. a malformed --connect endpoint
        print(f"mss worker: cannot connect to {endpoint}: {exc}", file=sys.stderr)
        return 2
