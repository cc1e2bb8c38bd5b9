"""The renderer `mss serve` uses: Blender in this process (``--workers 0``, no
``--worker-bind``), or a :class:`WorkerPool` fed by local worker processes (``--workers N``)
and any ``mss worker --connect`` from other machines. With a pool this process never loads
Blender."""

from __future__ import annotations

import logging
import time

from mss_server.renderer import Renderer
from mss_server.workers.pool import WorkerPool
from scenes.spec import SceneSpec

log = logging.getLogger(__name__)


def default_worker_endpoint(bind: str) -> str:
    """tcp://host:N → tcp://host:N+2 (N+1 is the frames); ipc://path → ipc://path.workers."""
    if bind.startswith("tcp://"):
        host, _, port = bind[6:].rpartition(":")
        return f"tcp://{host}:{'*' if port == '*' else int(port) + 2}"
    return bind + ".workers"


def serve_renderer(spec: SceneSpec, control_bind: str, workers: int = 0, worker_bind: str | None = None,
                   heartbeat_s: float = 1.0, liveness: int = 5, start_timeout_s: float = 300.0, verbose: bool = False,
                   device: str = "cpu") -> Renderer:
    """A loaded renderer. With a pool: the local workers are started and waited for (up to
    ``start_timeout_s``; a RuntimeError if none came); remote workers may join at any time.
    ``device``: where Blender renders ("gpu": a RuntimeError where there is none)."""
    if workers < 0:
        raise ValueError(f"--workers {workers}: give 0 (render in this process) or more")
    if workers == 0 and worker_bind is None:
        from mss_server.blender import BlenderRenderer  # bpy is loaded here only

        renderer = BlenderRenderer(device=device)
        renderer.load_scene(spec)
        return renderer
    pool = WorkerPool(worker_bind or default_worker_endpoint(control_bind), heartbeat_s=heartbeat_s, liveness=liveness)
    try:
        pool.load_scene(spec)
        if workers:
            pool.spawn(workers, heartbeat_s=heartbeat_s, liveness=liveness, verbose=verbose, device=device)
            deadline = time.monotonic() + start_timeout_s
            while not pool.wait_for_workers(workers, 0.5) and time.monotonic() < deadline:
                if pool.local.quick_deaths >= 2 * workers and not any(w.ready for w in pool.workers()):
                    raise RuntimeError("the render workers exit as soon as they start (their errors are above)")
            if not pool.wait_for_workers(workers, 0):
                ready = sum(w.ready for w in pool.workers())
                if ready == 0:
                    raise RuntimeError(f"no render worker became ready in {start_timeout_s:g} s (see the workers' errors above)")
                log.warning("%d of %d render workers ready after %.0f s; the others join when they are", ready, workers, start_timeout_s)
    except BaseException:
        pool.close()
        raise
    return pool


def describe_workers(renderer: Renderer) -> str | None:
    """The banner line for a pool (None for Blender in this process)."""
    if not isinstance(renderer, WorkerPool):
        return None
    ready = [w for w in renderer.workers() if w.ready]
    pids = ", ".join(str(w.pid) for w in ready) or "none yet"
    return f"render workers on {renderer.endpoint}: {len(ready)} ready (pids {pids})"
