"""Worker processes on this machine (``mss serve --workers N``), supervised: one that exits is
reported to the pool at once (its cameras move without waiting for the heartbeat timeout)
and started again, with a backoff when it keeps failing. They end with the server: told
goodbye, then SIGTERM, then SIGKILL; and each asks the kernel to SIGKILL it if the server
dies without a word (see :func:`mss_server.workers.worker.die_with_parent`).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import threading
import time
from typing import Callable

log = logging.getLogger(__name__)

_GRACE_S = 5.0
_QUICK_DEATH_S = 10.0  # a worker that dies sooner after its start than this is failing
_BACKOFF_MAX_S = 30.0


class LocalWorkers:
    def __init__(self, endpoint: str, n: int, on_exit: Callable[[int], None], heartbeat_s: float = 1.0, liveness: int = 5,
                 restart: bool = True, verbose: bool = False, command: list[str] | None = None, device: str = "cpu") -> None:
        """``command``: the worker command line (tests); by default ``mss worker`` for ``endpoint``."""
        self.command = command or [sys.executable, "-m", "mss_client.cli", *(["-v"] if verbose else []), "worker", "--connect", endpoint,
                                   "--exit-on-goodbye", "--parent-pid", str(os.getpid()), "--heartbeat", str(heartbeat_s),
                                   "--liveness", str(liveness), "--device", device]
        self.on_exit = on_exit
        self.restart = restart
        self.restarts = 0
        self.quick_deaths = 0  # exits within _QUICK_DEATH_S of a start: a worker that cannot start
        self.started_pids: list[int] = []
        self._closing = threading.Event()
        self._lock = threading.Lock()
        self._slots: list[dict] = [self._start({"backoff_s": 1.0}) for _ in range(n)]
        self._thread = threading.Thread(target=self._supervise, name="mss-local-workers", daemon=True)
        self._thread.start()

    def _start(self, slot: dict) -> dict:
        # Its own session: a Ctrl-C in the terminal reaches the server, which ends the workers
        # in order (the supervisor would otherwise restart workers that a Ctrl-C stopped).
        slot["proc"] = subprocess.Popen(self.command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, start_new_session=True)
        slot["started_s"] = time.monotonic()
        self.started_pids.append(slot["proc"].pid)
        slot["restart_at_s"] = None
        log.info("started render worker pid %d", slot["proc"].pid)
        return slot

    def pids(self) -> list[int]:
        """The running workers' process ids."""
        with self._lock:
            return [s["proc"].pid for s in self._slots if s["proc"].poll() is None]

    def _supervise(self) -> None:
        while not self._closing.wait(0.2):
            now = time.monotonic()
            with self._lock:
                for slot in self._slots:
                    proc = slot["proc"]
                    if slot["restart_at_s"] is None and proc.poll() is not None:
                        log.warning("render worker pid %d exited with %s", proc.pid, proc.returncode)
                        self.on_exit(proc.pid)
                        quick = now - slot["started_s"] < _QUICK_DEATH_S
                        self.quick_deaths += quick
                        slot["backoff_s"] = min(slot["backoff_s"] * 2, _BACKOFF_MAX_S) if quick else 1.0
                        slot["restart_at_s"] = now + slot["backoff_s"] if self.restart else float("inf")
                    if slot["restart_at_s"] is not None and now >= slot["restart_at_s"] and not self._closing.is_set():
                        self._start(slot)
                        self.restarts += 1

    def close(self) -> None:
        """End every worker: they were told goodbye; SIGTERM after a grace, SIGKILL after another."""
        self._closing.set()
        self._thread.join(timeout=5)
        procs = [s["proc"] for s in self._slots]
        deadline = time.monotonic() + _GRACE_S
        for signal_name in ("terminate", "kill"):
            for proc in procs:
                try:
                    proc.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            alive = [p for p in procs if p.poll() is None]
            if not alive:
                return
            for proc in alive:
                log.warning("render worker pid %d did not stop: %s", proc.pid, signal_name)
                getattr(proc, signal_name)()
            deadline = time.monotonic() + _GRACE_S
        for proc in procs:
            proc.wait(timeout=_GRACE_S)
