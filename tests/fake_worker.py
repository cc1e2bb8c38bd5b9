"""A render worker process without Blender, for the pool tests: the real worker loop
(:class:`mss_server.workers.worker.Worker`) around a FakeRenderer.

    python -m tests.fake_worker ENDPOINT [--render-delay-s S] [--hang-if PATH] [--heartbeat-s S] [--liveness N]

``--hang-if PATH``: while PATH exists, a render first creates ``PATH.rendering`` (the test's
marker that a render is under way) and then never returns, so a test can kill the worker in
the middle of a tick without guessing at timing.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time

from mss_server.workers.worker import Worker
from tests.fakes import FakeRenderer


class SlowFakeRenderer(FakeRenderer):
    """Takes ``delay_s`` per render."""

    def __init__(self, delay_s: float = 0.0) -> None:
        super().__init__()
        self.delay_s = delay_s

    def render(self, view, passes, quality):
        time.sleep(self.delay_s)
        return super().render(view, passes, quality)


class BlockingFakeRenderer(FakeRenderer):
    """Each render waits until the test sets ``release`` (never set: a hung Blender);
    ``started`` is set when a render is waiting."""

    def __init__(self, release: threading.Event) -> None:
        super().__init__()
        self.release = release
        self.started = threading.Event()

    def render(self, view, passes, quality):
        self.started.set()
        self.release.wait()
        return super().render(view, passes, quality)


class HangIfFileRenderer(FakeRenderer):
    """Renders normally; while ``path`` exists, marks ``path.rendering`` and hangs (see above)."""

    def __init__(self, path: str) -> None:
        super().__init__()
        self.path = path

    def render(self, view, passes, quality):
        if os.path.exists(self.path):
            with open(self.path + ".rendering", "w") as f:
                f.write(view.name)
            while True:  # until the test kills this process
                time.sleep(60)
        return super().render(view, passes, quality)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("endpoint")
    parser.add_argument("--render-delay-s", type=float, default=0.0)
    parser.add_argument("--hang-if", default=None)
    parser.add_argument("--heartbeat-s", type=float, default=0.1)
    parser.add_argument("--liveness", type=int, default=50)
    args = parser.parse_args()
    make = (lambda: HangIfFileRenderer(args.hang_if)) if args.hang_if else (lambda: SlowFakeRenderer(args.render_delay_s))
    worker = Worker(args.endpoint, make, heartbeat_s=args.heartbeat_s, liveness=args.liveness, exit_on_goodbye=True)
    signal.signal(signal.SIGTERM, worker.stop)
    return worker.run()


if __name__ == "__main__":
    sys.exit(main())
