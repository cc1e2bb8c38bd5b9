"""World recording: file size per minute of simulation, and what recording and replay cost.

    .venv/bin/python -m benchmarks.world_recording [--seconds 60]

Each scene is stepped as a server records it: cameras at 10 fps (the rendered instants),
the 1/30 s grid between them. Size is the .jsonl.gz on disk; the costs are wall ms per
recorded state for live stepping with and without writing, and for reading the replay back.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import scenes
from benchmarks.machine import describe
from mss_server.world import World
from mss_server.world.recording import ReplayWorld, WorldTimeline

SCENES = ["eps_full", "city_day"]


def measure(name: str, seconds: float) -> dict:
    spec = scenes.load(name)
    instants = [k / 10 for k in range(int(seconds * 10) + 1)]
    plain = World(spec)
    t0 = time.perf_counter()
    for k in range(int(seconds * 30) + 1):
        plain.state_at(k, k / 30)
    plain_s = time.perf_counter() - t0
    plain.close()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "world.jsonl.gz"
        timeline = WorldTimeline(World(spec), path)
        t0 = time.perf_counter()
        for k, t in enumerate(instants):
            state = timeline.state_at(k, t)
        record_s = time.perf_counter() - t0
        states = timeline.writer.states_written
        timeline.close()
        size = path.stat().st_size
        replay = ReplayWorld(path, spec)
        t0 = time.perf_counter()
        for k in range(int(seconds * 30) + 1):
            replay.state_at(k, k / 30)
        replay_s = time.perf_counter() - t0
    return {"scene": name, "entities": len(state.entities), "seconds": seconds, "states": states, "bytes": size,
            "mb_per_min": size / 1e6 * 60 / seconds, "bytes_per_entity_state": size / states / max(1, len(state.entities)),
            "ms_per_state_live": plain_s * 1e3 / (seconds * 30 + 1), "ms_per_state_recording": record_s * 1e3 / states,
            "ms_per_state_replay": replay_s * 1e3 / (seconds * 30 + 1), "exact": replay.exact, "interpolated": replay.interpolated}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    print(describe())
    print("| scene | entities | MB per minute | bytes per entity-state | ms/state live | ms/state recording | ms/state replay |")
    print("|---|---|---|---|---|---|---|")
    for name in SCENES:
        r = measure(name, args.seconds)
        print(f"| {r['scene']} | {r['entities']} | {r['mb_per_min']:.2f} | {r['bytes_per_entity_state']:.0f} | "
              f"{r['ms_per_state_live']:.2f} | {r['ms_per_state_recording']:.2f} | {r['ms_per_state_replay']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
