"""Many cameras per render call (Blender's multi-view) against one call per camera, in the
real scenes, with and without the label pass that per-object ground truth needs; and the
per-instant path of the server profiled stage by stage.

    .venv/bin/python -m benchmarks.multiview [--scenes eps_full,city_day] [--counts 1,2,4,10,30]
                                             [--size 640x480] [--repeats 5] [--json FILE]

One process, one renderer; the variants of one camera count are measured interleaved
(A, B, C, … then again), so machine noise hits all of them alike: read the ratios. Cameras stand
at the scene cameras' poses (the k-th copy of a pose turned 9°·k about the vertical), Workbench
without anti-aliasing, the world at 2 s (people and traffic on their way).

Variants per instant (N cameras):
* bare — Blender's render call per camera, writing nothing (``bare_render_ms``): the ceiling
  that issue 19 compares delivered frames with;
* single — ``render`` per camera, RGB (file write and readback included);
* batch — ``render_many``: one multi-view call for the N cameras;
* single + gt / batch + gt — the same with the instance pass (ground truth on), and batch + gt
  adds the ground truth's own numpy (``GroundTruth.objects``).

Each variant is timed in wall time and in this process's CPU time (all threads); the fps and
ratios are per CPU-second, steadier on a shared machine (the JSON has the wall figures too).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

import scenes
from benchmarks import tables
from benchmarks.machine import describe
from mss_server.cameras import scene_camera_view
from mss_server.ground_truth import GroundTruth
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import World

QUALITY = RenderQuality(engine="workbench", samples=1)
RGB = frozenset({RenderPass.RGB})
RGB_GT = frozenset({RenderPass.RGB, RenderPass.INSTANCE})
SIM_TIME_S = 2.0


def scene_views(spec, state, n: int, w: int, h: int) -> list[CameraView]:
    """n views at the scene cameras' poses, round robin; repeats turned about world Z."""
    base = [scene_camera_view(spec, c, state, w, h) for c in spec.cameras]
    views = []
    for k in range(n):
        v = base[k % len(base)]
        turn = math.radians(9.0 * (k // len(base)))
        c, s = math.cos(turn), math.sin(turn)
        T = v.world_from_camera.copy()
        T[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ T[:3, :3]
        views.append(CameraView(name=f"c{k}", width_px=w, height_px=h, fov_deg=v.fov_deg, world_from_camera=T,
                                near_m=v.near_m, far_m=v.far_m, ortho_width_m=v.ortho_width_m))
    return views


def _ms(fn) -> tuple[float, float]:
    """(wall ms, CPU ms of this process, all its threads: Blender's and the software GL's).
    On a shared machine the CPU time is the steadier figure: other processes' load stretches
    the wall time, not the work done."""
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return (time.perf_counter() - t0) * 1e3, (time.process_time() - c0) * 1e3


def measure_scene(name: str, counts: list[int], w: int, h: int, repeats: int) -> dict:
    from mss_server.blender import BlenderRenderer

    spec = scenes.load(name)
    world = World(spec)
    renderer = BlenderRenderer()
    rows, profile = [], {}
    try:
        renderer.load_scene(spec)
        t0 = time.perf_counter()
        state = world.state_at(1, SIM_TIME_S)
        state_ms = (time.perf_counter() - t0) * 1e3
        renderer.set_world_state(state)
        gt = GroundTruth(spec)
        for n in counts:
            views = scene_views(spec, state, n, w, h)

            def batch_gt():
                outs = renderer.render_many([(v, RGB_GT, QUALITY) for v in views])
                for v, o in zip(views, outs):
                    gt.objects(v, state, o.instance, o.coarse_ids)

            variants = {
                "bare": lambda: [renderer.bare_render_ms(v, QUALITY) for v in views],
                "single": lambda: [renderer.render(v, RGB, QUALITY) for v in views],
                "batch": lambda: renderer.render_many([(v, RGB, QUALITY) for v in views]),
                "single_gt": lambda: [renderer.render(v, RGB_GT, QUALITY) for v in views],
                "batch_gt": batch_gt,
            }
            for fn in variants.values():  # warm: cameras made, views set up, caches filled
                fn()
            times = {k: [] for k in variants}
            cpu = {k: [] for k in variants}
            for _ in range(repeats if n < 30 else max(2, repeats // 2)):
                for k, fn in variants.items():
                    wall_ms, cpu_ms = _ms(fn)
                    times[k].append(wall_ms)
                    cpu[k].append(cpu_ms)
            wall = {k: tables.median(v) for k, v in times.items()}
            med = {k: tables.median(v) for k, v in cpu.items()}  # the ratios below are of CPU time
            row = {"scene": name, "cameras": n, "width_px": w, "height_px": h, **{f"{k}_wall_ms": m for k, m in wall.items()},
                   **{f"{k}_cpu_ms": m for k, m in med.items()}}
            # camera-frames per CPU-second of this process (on 2 cores a quiet machine's wall fps is up to 2× this)
            row |= {f"{k}_fps": n * 1e3 / m for k, m in med.items()}
            row |= {f"{k}_wall_fps": n * 1e3 / m for k, m in wall.items()}
            row["batch_over_bare"] = med["bare"] / med["batch"]
            row["batch_over_single"] = med["single"] / med["batch"]
            row["gt_cost_single"] = med["single_gt"] / med["single"]
            row["gt_cost_batch"] = med["batch_gt"] / med["batch"]
            rows.append(row)
            print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}), flush=True)
        profile = profile_instant(renderer, world, gt, spec, w, h, repeats)
        profile["state_at_first_ms"] = state_ms
    finally:
        renderer.close()
        world.close()
    return {"rows": rows, "profile": profile}


def profile_instant(renderer, world, gt, spec, w: int, h: int, repeats: int, n: int = 4) -> dict:
    """Where one instant's milliseconds go on the server's path (4 cameras, ground truth on):
    world step, posing Blender, the render calls, readback, ground truth, encoding (JPEG q90
    and raw, as the publisher thread does)."""
    import cv2

    stages: dict[str, list[float]] = {k: [] for k in ("world_state", "set_world_state", "rgb_render", "rgb_readback", "label_render",
                                                       "label_readback", "ground_truth", "jpeg_encode", "instant")}
    tick, t_s = 2, SIM_TIME_S
    c_start, t_start = time.process_time(), time.perf_counter()
    for _ in range(repeats + 1):
        tick += 1
        t_s += 1 / 15
        t0 = time.perf_counter()
        state = world.state_at(tick, t_s)
        t1 = time.perf_counter()
        renderer.set_world_state(state)
        t2 = time.perf_counter()
        views = scene_views(spec, state, n, w, h)
        outs = renderer.render_many([(v, RGB_GT, QUALITY) for v in views])
        t3 = time.perf_counter()
        for v, o in zip(views, outs):
            gt.objects(v, state, o.instance, o.coarse_ids)
        t4 = time.perf_counter()
        for o in outs:
            cv2.imencode(".jpg", o.rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])
        t5 = time.perf_counter()
        if tick == 3:
            continue  # warm
        stages["world_state"].append((t1 - t0) * 1e3)
        stages["set_world_state"].append((t2 - t1) * 1e3)
        for key in ("rgb_render", "rgb_readback", "label_render", "label_readback"):
            stages[key].append(sum(o.timings_ms.get(key, 0.0) for o in outs))
        stages["ground_truth"].append((t4 - t3) * 1e3)
        stages["jpeg_encode"].append((t5 - t4) * 1e3)
        stages["instant"].append((t5 - t0) * 1e3)
    cpu_share = (time.process_time() - c_start) / (time.perf_counter() - t_start)  # CPU-seconds per wall second
    return {"cameras": n, "width_px": w, "height_px": h, "cpu_per_wall": cpu_share, **{f"{k}_ms": tables.median(v) for k, v in stages.items()}}


COLUMNS = [
    ("scene", "scene", ""), ("cameras", "cameras", "d"),
    ("bare loop fps", "bare_fps", ".1f"), ("single fps", "single_fps", ".1f"), ("multi-view fps", "batch_fps", ".1f"),
    ("multi-view / bare", "batch_over_bare", ".2f"), ("multi-view / single", "batch_over_single", ".2f"),
    ("single + gt fps", "single_gt_fps", ".1f"), ("multi-view + gt fps", "batch_gt_fps", ".1f"),
    ("gt cost, single", "gt_cost_single", ".2f"), ("gt cost, multi-view", "gt_cost_batch", ".2f"),
]
PROFILE_COLUMNS = [("scene", "scene", "")] + [(k.removesuffix("_ms").replace("_", " ") + " ms", k, ".1f") for k in (
    "world_state_ms", "set_world_state_ms", "rgb_render_ms", "rgb_readback_ms", "label_render_ms", "label_readback_ms",
    "ground_truth_ms", "jpeg_encode_ms", "instant_ms")]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", default="eps_full,city_day")
    parser.add_argument("--counts", default="1,2,4,10,30")
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json")
    args = parser.parse_args()
    w, h = (int(x) for x in args.size.split("x"))
    counts = [int(x) for x in args.counts.split(",")]
    result = {"machine": describe("bpy"), "scenes": {}}
    for name in args.scenes.split(","):
        result["scenes"][name] = measure_scene(name, counts, w, h, args.repeats)
    rows = [r for s in result["scenes"].values() for r in s["rows"]]
    profiles = [{"scene": n, **s["profile"]} for n, s in result["scenes"].items()]
    print(tables.markdown(rows, COLUMNS))
    print()
    print(tables.markdown(profiles, PROFILE_COLUMNS))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
