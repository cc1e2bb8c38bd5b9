"""World step cost against the number of agents, the hall (JuPedSim) against the city (SUMO).

    .venv/bin/python -m benchmarks.world_step [--quick]

Three views of the same cost: one SUMO step (0.1 s) for cities of growing size, one JuPedSim
step (0.01 s) for a growing crowd in the full hall, and what the server pays per rendered
instant — ``World.state_at`` advancing 1/30 s — for each scene as shipped, and for the
scenarios' densest worlds (docs/scenarios.md): the full hall with 400 people and the city with
600 motor vehicles and 300 pedestrians (in the shipped 4 × 4 grid, where they jam, and in a
7 × 7 grid), warm-ups as the scenes have them (30 s hall, 60 s city).
"""

from __future__ import annotations

import argparse
import sys
import time

import scenes
from benchmarks import crowd_step_study, tables, traffic_step_study
from benchmarks.machine import describe
from mss_server.world import World

SCENES = ["eps_lite", "eps_full", "city_day", "city_night"]


def scene_rows(frames: int) -> list[dict]:
    """ms per World.state_at at 30 fps, after a second of warm-up, for each scene."""
    rows = []
    for name in SCENES:
        spec = scenes.load(name)
        world = World(spec)
        try:
            for k in range(30):
                state = world.state_at(k, k / 30)
            t0 = time.perf_counter()
            for k in range(30, 30 + frames):
                state = world.state_at(k, k / 30)
            ms = (time.perf_counter() - t0) * 1e3 / frames
        finally:
            world.close()
        rows.append({"scene": name, "entities": len(state.entities), "ms_per_state_at": ms, "frames": frames})
    return rows


DENSE = [
    ("eps_full, 400 people", dict(scene="eps_full", seed=1, population=dict(people=400))),
    ("city 4×4, 600 vehicles + 300 pedestrians", dict(scene="city", seed=1, population=dict(vehicles=600, cyclists=0, pedestrians=300))),
    ("city 7×7, 600 vehicles + 300 pedestrians", dict(scene="city", seed=1, city_grid=7, population=dict(vehicles=600, cyclists=0, pedestrians=300))),
]


def dense_rows(seconds: float) -> list[dict]:
    """World.state_at at 30 fps over ``seconds`` of simulation, bookkeeping included (events
    aside), for the densest scenarios: simulated seconds per wall second."""
    from scenes import scenario as sc

    rows = []
    for label, fields in DENSE:
        spec = sc.build(sc.Scenario.model_validate(fields))
        t0 = time.perf_counter()
        world = World(spec)
        build_s = time.perf_counter() - t0
        frames = round(seconds * 30)
        try:
            state = world.state_at(0, 0.0)
            t0 = time.perf_counter()
            for k in range(1, frames + 1):
                state = world.state_at(k, k / 30)
            wall = time.perf_counter() - t0
        finally:
            world.close()
        rows.append({"world": label, "entities": len(state.entities), "build_s": build_s, "ms_per_state_at": wall * 1e3 / frames,
                     "sim_s_per_wall_s": seconds / wall})
        print(f"{label}: {rows[-1]}", file=sys.stderr, flush=True)  # long runs: each row as it is measured
    return rows


def measure(quick: bool = False) -> dict:
    return {
        "city": traffic_step_study.cost_rows(10.0 if quick else 30.0, quick),
        "hall": crowd_step_study.cost_rows([100, 300] if quick else [50, 100, 200, 500, 1000], 30 if quick else 200),
        "scenes": scene_rows(30 if quick else 150),
        "dense": dense_rows(5.0 if quick else 30.0),
    }


CITY_COLUMNS = [("city", "city", ""), ("vehicles present", "vehicles", "d"), ("persons", "persons", "d"),
                ("ms per SUMO step (0.1 s)", "ms_per_step", ".2f"), ("ms per state_at (30 fps)", "ms_per_state_at", ".2f"),
                ("simulated s per wall s", "sim_s_per_wall_s", ".0f")]
HALL_COLUMNS = [("people", "agents", "d"), ("JuPedSim ms per step (0.01 s)", "jupedsim_ms_per_step", ".2f"),
                ("with our bookkeeping (ms)", "ms_per_step", ".2f"), ("simulated s per wall s", "sim_s_per_wall_s", ".1f")]
DENSE_COLUMNS = [("world", "world", ""), ("entities", "entities", "d"), ("start incl. warm-up (s)", "build_s", ".1f"),
                 ("ms per World.state_at (1/30 s on)", "ms_per_state_at", ".2f"), ("simulated s per wall s", "sim_s_per_wall_s", ".2f")]
SCENE_COLUMNS = [("scene", "scene", ""), ("entities", "entities", "d"), ("ms per World.state_at (1/30 s on)", "ms_per_state_at", ".2f")]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--dense-only", action="store_true", help="only the scenarios' densest worlds")
    args = parser.parse_args()
    if args.dense_only:
        print(f"Machine: {describe('eclipse-sumo', 'libsumo', 'jupedsim')}.\n")
        print(tables.markdown(dense_rows(5.0 if args.quick else 30.0), DENSE_COLUMNS))
        return
    result = measure(args.quick)
    print(f"Machine: {describe('eclipse-sumo', 'libsumo', 'jupedsim')}.\n")
    for key, columns in (("city", CITY_COLUMNS), ("hall", HALL_COLUMNS), ("scenes", SCENE_COLUMNS), ("dense", DENSE_COLUMNS)):
        print(tables.markdown(result[key], columns) + "\n")


if __name__ == "__main__":
    main()
