"""Render workers: Blender processes that each render a share of the cameras of every tick.

:class:`~mss_server.workers.pool.WorkerPool` is the server's side (a Renderer with a batch
call); :mod:`mss_server.workers.worker` is the worker process; :mod:`.wire` their messages;
:mod:`.local` the worker processes ``mss serve --workers N`` starts and supervises.
Nothing here imports bpy: a worker loads :mod:`mss_server.blender` when it starts.
"""

from mss_server.workers.pool import WorkerInfo, WorkerPool

__all__ = ["WorkerInfo", "WorkerPool"]
