"""How the SUMO step changes the city's trajectories, and what each step costs.

    .venv/bin/python -m benchmarks.traffic_step_study [--quick]

The same scenario (same seed, same demand: vehicle k has the same route and speed factor
whatever the step) runs at each step; the finest is the reference. Every 0.5 s the centre
of each vehicle present in both runs is compared with the reference. The runs start
empty (no warm-up) so both begin from the same state and the error grows from zero.

Trajectories of a car-following model do not converge smoothly with the step: a vehicle
that reaches a stop line one step later may catch the red light, a lane change or an
insertion may happen a step apart, and from then on the two runs are different traffic.
The errors below therefore mix discretisation error (small) with such divergences
(metres to tens of metres). Three scenarios separate them:

* city — the default spec as configured (drivers dawdle at random, sigma 0.5; SUMO draws
  that noise from its own generator, so it differs between steps by construction);
* city, perfect drivers — the same with sigma 0: only the step and discrete events differ;
* one lane, no lights — one lane per direction, priority junctions, no people, sigma 0:
  the closest a city gets to pure car following.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from mss_server.world.traffic import Traffic, build_network
from scenes.traffic_spec import TrafficSpec, VehicleClassSpec

STEPS_S = [1 / 240, 1 / 120, 1 / 60, 1 / 30, 1 / 10, 0.2, 0.5]
SAMPLE_S = 0.5


def _perfect(spec: TrafficSpec) -> TrafficSpec:
    return spec.model_copy(update={"vehicles": [v.model_copy(update={"imperfection": 0.0}) for v in spec.vehicles]})


def scenarios() -> dict[str, TrafficSpec]:
    city = TrafficSpec(warmup_s=0)
    one_lane = TrafficSpec(
        grid_x=5, grid_y=2, lanes_per_direction=1, traffic_lights=False, sidewalk_width_m=0, crossings=False,
        pedestrians=0, warmup_s=0,
        vehicles=[VehicleClassSpec(name="car", class_name="car", template="car", count=20, imperfection=0.0)],
    )
    return {"city": city, "city, perfect drivers": _perfect(city), "one lane, no lights": one_lane}


def run(spec: TrafficSpec, horizon_s: float) -> tuple[list[dict[str, np.ndarray]], float, float]:
    """Vehicle centres every SAMPLE_S over the horizon, the wall time, SUMO's real step."""
    net = build_network(spec)
    start = time.perf_counter()
    with Traffic(spec, net) as traffic:
        samples = []
        for k in range(int(round(horizon_s / SAMPLE_S)) + 1):
            state = traffic.state_at(k * SAMPLE_S)
            samples.append({v.id: v.position_m[:2].copy() for v in state.vehicles})
        return samples, time.perf_counter() - start, traffic.step_s


def errors(samples, reference, until_s: float) -> tuple[float, float, float]:
    """Mean and max position error (m) and the share of reference vehicles matched."""
    errs, matched, total = [], 0, 0
    for k, (ours, ref) in enumerate(zip(samples, reference)):
        if k * SAMPLE_S > until_s:
            break
        both = ours.keys() & ref.keys()
        errs += [float(np.linalg.norm(ours[v] - ref[v])) for v in both]
        matched, total = matched + len(both), total + len(ref)
    if not errs:
        return float("nan"), float("nan"), 0.0
    return float(np.mean(errs)), float(np.max(errs)), matched / max(total, 1)


def step_table(name: str, spec: TrafficSpec, horizon_s: float, steps: list[float]) -> str:
    runs = {dt: run(spec.model_copy(update={"step_s": dt}), horizon_s) for dt in steps}
    reference = runs[steps[0]][0]
    short = min(10.0, horizon_s)
    lines = [
        f"### {name} ({spec.vehicle_count} vehicles, {spec.pedestrians} persons, {horizon_s:g} s, reference step {runs[steps[0]][2]:.3f} s)",
        "",
        f"| step asked (s) | SUMO step (s) | wall (s) | × real time | matched | mean err 0–{short:g} s (m) | max err 0–{short:g} s (m) | mean err 0–{horizon_s:g} s (m) | max err 0–{horizon_s:g} s (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for dt, (samples, wall, real_dt) in runs.items():
        m_short, x_short, _ = errors(samples, reference, short)
        m_all, x_all, share = errors(samples, reference, horizon_s)
        lines.append(
            f"| {dt:.4f} | {real_dt:.3f} | {wall:.2f} | {horizon_s / wall:.0f} | {share:.0%} "
            f"| {m_short:.3f} | {x_short:.3f} | {m_all:.3f} | {x_all:.3f} |"
        )
    return "\n".join(lines)


def city_cases(quick: bool = False) -> dict[str, TrafficSpec]:
    """Cities of growing size: the default 4×4 grid, then bigger grids with more vehicles."""
    cases = {"4×4 grid (the city's)": TrafficSpec(warmup_s=30)}
    scale = [(6, 5, 100)] if quick else [(6, 5, 100), (8, 12, 200)]
    for grid, factor, pedestrians in scale:
        cases[f"{grid}×{grid} grid, {factor}× the vehicles"] = TrafficSpec(
            grid_x=grid, grid_y=grid, pedestrians=pedestrians, warmup_s=30,
            vehicles=[v.model_copy(update={"count": v.count * factor}) for v in TrafficSpec().vehicles],
        )
    return cases


def step_cost(spec: TrafficSpec, seconds: float) -> dict:
    """Wall cost of one SUMO step and of one state read (30 fps) at the default step, after the warm-up."""
    with Traffic(spec, build_network(spec)) as traffic:
        start = time.perf_counter()
        traffic.advance_to(seconds)
        step_ms = (time.perf_counter() - start) * 1000 / (seconds / traffic.step_s)
        start, n = time.perf_counter(), 0
        for k in range(1, 31):  # 30 fps over a second: mostly new steps, some in between
            state = traffic.state_at(seconds + k / 30)
            n += 1
        read_ms = (time.perf_counter() - start) * 1000 / n
        return {"vehicles": len(state.vehicles), "persons": len(state.persons), "agents": len(state.vehicles) + len(state.persons),
                "step_s": traffic.step_s, "ms_per_step": step_ms, "ms_per_state_at": read_ms,
                "sim_s_per_wall_s": traffic.step_s * 1000 / step_ms}


def cost_rows(seconds: float, quick: bool = False) -> list[dict]:
    return [{"city": name, **step_cost(spec, seconds)} for name, spec in city_cases(quick).items()]


def cost_table(seconds: float) -> str:
    """Wall cost of one SUMO step and of one state read, at the default step."""
    lines = [
        "| city | vehicles present | persons | ms per SUMO step (0.1 s) | ms per state_at | × real time |",
        "|---|---|---|---|---|---|",
    ]
    for r in cost_rows(seconds):
        lines.append(f"| {r['city']} | {r['vehicles']} | {r['persons']} | {r['ms_per_step']:.2f} | {r['ms_per_state_at']:.2f} | {r['sim_s_per_wall_s']:.0f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 20 s horizon and fewer steps")
    args = parser.parse_args()
    horizon = 20.0 if args.quick else 60.0
    steps = [1 / 120, 1 / 30, 1 / 10, 0.5] if args.quick else STEPS_S
    print(f"## Traffic step study — {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}\n")
    for name, spec in scenarios().items():
        print(step_table(name, spec, horizon, steps) + "\n")
    print("### World step cost\n")
    print(cost_table(10.0 if args.quick else 30.0))


if __name__ == "__main__":
    main()
