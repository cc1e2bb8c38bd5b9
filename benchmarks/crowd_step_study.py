"""JuPedSim's step size against trajectory error and run time; the cost of one step.

    .venv/bin/python -m benchmarks.crowd_step_study [--quick] [--seconds 30]

The same crowd (the full EPS hall, 120 people, seed 0, no warm-up so every run starts from
the same placement and the same people with the same plans) is run at each step size; the
finest is the reference. Every 0.5 s each person present in both runs is compared: the
position error is the distance between the two runs' positions of that person.

Crowd models are chaotic at decision points: when two people reach a door or a pillar
together, a tiny difference decides who goes first, and from then on their paths differ by
metres although both are right. So the error is shown against the horizon as well — early
it measures the integration error, later mostly these forks — together with the share of
people more than 1 m off.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.machine import describe
from mss_server.world.crowd import Crowd
from scenes.crowd_spec import eps_hall_crowd, largest_step_s

SAMPLE_EVERY_S = 0.5


def machine() -> str:
    return describe("jupedsim")


def trajectories(step_s: float, seconds: float) -> tuple[dict[float, dict[str, np.ndarray]], float]:
    """Everyone's position every SAMPLE_EVERY_S, and the wall-clock seconds it took."""
    spec = eps_hall_crowd(True, seed=0).model_copy(update={"warmup_s": 0.0, "step_s": step_s})
    t0 = time.perf_counter()
    crowd = Crowd(spec)
    samples = {}
    for k in range(1, int(round(seconds / SAMPLE_EVERY_S)) + 1):
        t = k * SAMPLE_EVERY_S
        samples[t] = {s.id: s.position_m[:2] for s in crowd.state_at(t)}
    return samples, time.perf_counter() - t0


def errors(run: dict, ref: dict, until_s: float) -> np.ndarray:
    out = []
    for t, people in run.items():
        if t > until_s + 1e-9:
            continue
        both = people.keys() & ref[t].keys()
        out.extend(float(np.linalg.norm(people[p] - ref[t][p])) for p in both)
    return np.array(out)


def step_table(steps: list[float], seconds: float) -> None:
    runs = {dt: trajectories(dt, seconds) for dt in steps}
    ref_dt = min(steps)
    ref = runs[ref_dt][0]
    horizons = sorted({h for h in (1.0, 2.0, 5.0, 10.0, 20.0, seconds) if h <= seconds})
    print(f"### Trajectory error against step_s = {ref_dt} s (full EPS hall, 120 people, {seconds:g} s, sampled every {SAMPLE_EVERY_S} s)\n")
    print("mean err ≤h: mean over the samples up to h seconds; median, p95 and >1 m off: over all samples.\n")
    print("| step_s | wall s | × real time | " + " | ".join(f"mean err ≤{h:g} s (m)" for h in horizons) + " | median err (m) | p95 err (m) | >1 m off |")
    print("|---:|---:|---:|" + "---:|" * len(horizons) + "---:|---:|---:|")
    for dt in steps:
        samples, wall = runs[dt]
        means = [errors(samples, ref, h).mean() for h in horizons]
        all_err = errors(samples, ref, seconds)
        print(
            f"| {dt:g} | {wall:.1f} | {seconds / wall:.1f} | "
            + " | ".join(f"{m:.3f}" for m in means)
            + f" | {np.median(all_err):.4f} | {np.percentile(all_err, 95):.3f} | {100 * np.mean(all_err > 1.0):.1f} % |"
        )
    print()


def step_cost(agents: int, step_s: float, steps: int) -> tuple[float, float]:
    """(ms per step of JuPedSim alone, ms per step with our bookkeeping) in the full hall."""
    spec = eps_hall_crowd(True, seed=0).model_copy(update={"agents": agents, "warmup_s": 3.0, "step_s": step_s})
    crowd = Crowd(spec)
    sim = crowd._sim
    inner = sim.iterate
    spent = [0.0]

    def timed(count: int = 1) -> None:
        t = time.perf_counter()
        inner(count)
        spent[0] += time.perf_counter() - t

    sim.iterate = timed  # count JuPedSim's share of each step
    t0 = time.perf_counter()
    crowd.advance_to(steps * step_s)
    total = time.perf_counter() - t0
    return 1e3 * spent[0] / steps, 1e3 * total / steps


def cost_rows(counts: list[int], steps: int, step_s: float = 0.01) -> list[dict]:
    rows = []
    for n in counts:
        jps_ms, total_ms = step_cost(n, step_s, steps)
        rows.append({"agents": n, "step_s": step_s, "steps": steps, "jupedsim_ms_per_step": jps_ms, "ms_per_step": total_ms,
                     "sim_s_per_wall_s": step_s * 1000 / total_ms})
    return rows


def cost_table(counts: list[int], steps: int) -> None:
    print(f"### Cost of one step (full EPS hall, step_s = 0.01 s, after a 3 s warm-up, mean of {steps} steps)\n")
    print("| people | JuPedSim ms/step | with bookkeeping ms/step | simulated s per wall s |")
    print("|---:|---:|---:|---:|")
    for r in cost_rows(counts, steps):
        print(f"| {r['agents']} | {r['jupedsim_ms_per_step']:.2f} | {r['ms_per_step']:.2f} | {r['sim_s_per_wall_s']:.1f} |")
    print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs, fewer steps")
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    args = ap.parse_args()
    seconds = 10.0 if args.quick else args.seconds
    largest = largest_step_s(1.34, 0.26, 0.2)
    steps = [0.0025, 0.005, 0.01, 0.02, 0.05, round(largest - 5e-5, 4)]
    print(f"Machine: {machine()}\n")
    step_table(steps, seconds)
    cost_table([100, 1000], 50 if args.quick else 300)


if __name__ == "__main__":
    main()
