"""A render worker process without Blender, for the pool tests: the real worker loop
(:class:`mss_server.workers.worker.Worker`) around a FakeRenderer.

    python -m tests.fake_worker ENDPOINT [--render-delay-s S] [--heartbeat-s S] [--liveness N]
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

from mss_server.workers.worker import Worker
from tests.fakes import FakeRenderer


class SlowFakeRenderer(FakeRenderer):
    """Takes ``delay_s`` per render, so a test can kill a worker in the middle of a tick."""

    def __init__(self, delay_s: float = 0.0) -> None:
        super().__init__()
        self.delay_s = delay_s

    def render(self, view, passes, quality):
        time.sleep(self.delay_s)
        return super().render(view, passes, quality)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("endpoint")
    parser.add_argument("--render-delay-s", type=float, default=0.0)
    parser.add_argument("--heartbeat-s", type=float, default=0.1)
    parser.add_argument("--liveness", type=int, default=3)
    args = parser.parse_args()
    worker = Worker(args.endpoint, lambda: SlowFakeRenderer(args.render_delay_s), heartbeat_s=args.heartbeat_s, liveness=args.liveness,
                    exit_on_goodbye=True)
    signal.signal(signal.SIGTERM, worker.stop)
    return worker.run()


if __name__ == "__main__":
    sys.exit(main())
