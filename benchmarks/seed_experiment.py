"""The seed's experiment again: 2, 10 and 30 scene cameras at 640×480, half of them RGB and
half semantic, each asking for 30 fps; delivered fps per camera beside the original MSS's
30 / 27 / 11 (Unity, on a GPU), with per-object ground truth off and on.

    .venv/bin/python -m benchmarks.seed_experiment [--scenes eps_full,city_day] [--counts 2,10,30]
                                                   [--seconds 6] [--json FILE]

A real server (``Server`` on loopback, Workbench without AA, raw encoding) runs on this
process's main thread; a client in its own process creates the cameras at the scene cameras'
poses (the k-th copy of a pose turned 9°·k, as benchmarks/multiview.py) and counts what
arrives. Each case runs twice, interleaved: the renderer as it is (``render_many``: the
cameras of one instant and size in one multi-view call) and one camera at a time (the same
renderer with ``render_many`` hidden), so the ratio is from one run. Beside the delivered
(wall-clock) fps, frames per CPU-second of the server process (sampled over the client's
counting window): on a machine others load, the steadier figure (a quiet 2-core machine
delivers up to that, times the cores Blender keeps busy).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time

import numpy as np

import scenes
from benchmarks import tables
from benchmarks.machine import describe
from benchmarks.multiview import SIM_TIME_S, scene_views
from benchmarks.server_fps import KeepOpen, _count_frames
from mss_client import geometry
from mss_server.renderer import RenderQuality

QUALITY = RenderQuality(engine="workbench", samples=1)
SEED_FPS = {2: 30.0, 10: 27.0, 30: 11.0}  # the original MSS, 640×480 scene cameras
WIDTH_PX, HEIGHT_PX = 640, 480


class OneAtATime(KeepOpen):
    """The renderer without its batch method: the service then renders camera by camera."""

    def __getattr__(self, name):
        if name == "render_many":
            raise AttributeError(name)
        return super().__getattr__(name)


# -- the client side (its own process) ---------------------------------------------------------
def run_client(endpoint: str, plan: dict) -> dict:
    from mss_client.client import Client

    with Client(endpoint, timeout_s=60) as c:
        names = []
        for k, cam in enumerate(plan["cameras"]):
            name = f"s{k}"
            c.create_camera(name, type="mobile", position_m=tuple(cam["position_m"]), pan_deg=cam["pan_deg"], tilt_deg=cam["tilt_deg"],
                            fov_deg=cam["fov_deg"], width_px=WIDTH_PX, height_px=HEIGHT_PX, fps=30,
                            passes=["rgb"] if k % 2 == 0 else ["semantic"], ground_truth=plan["ground_truth"])
            names.append(name)
        out = _count_frames(c, names, plan["seconds"])  # its window_s: the server's perf_counter reads the same clock
        for name in names:
            c.delete_camera(name)
    return out


# -- the server side (this process, bpy's main thread) -----------------------------------------
def serve_once(spec, renderer, plan: dict) -> dict:
    from mss_server.server import Server
    from mss_server.service import ServiceSettings

    server = Server(spec, renderer, "tcp://127.0.0.1:*", settings=ServiceSettings(quality=QUALITY))
    result: dict = {}

    def drive():
        try:
            proc = subprocess.run([sys.executable, "-m", "benchmarks.seed_experiment", "--client", server.bind, json.dumps(plan)],
                                  capture_output=True, text=True)
            result.update(json.loads(proc.stdout.strip().splitlines()[-1]) if proc.returncode == 0 else {"error": proc.stderr[-4000:]})
        finally:
            server.stop()

    samples: list[tuple[float, float]] = []  # (monotonic s, this process's CPU s)
    stop = threading.Event()

    def sample():
        while not stop.wait(0.05):
            samples.append((time.perf_counter(), time.process_time()))

    sampler = threading.Thread(target=sample, daemon=True)
    thread = threading.Thread(target=drive)
    sampler.start()
    thread.start()
    server.serve_forever()
    thread.join()
    stop.set()
    sampler.join()
    if "error" in result:
        raise RuntimeError(f"the benchmark client failed:\n{result['error']}")
    t, c = np.array(samples).T
    t0, t1 = result["window_s"]
    result["server_cpu_s"] = float(np.interp(t1, t, c) - np.interp(t0, t, c))
    return result


def camera_poses(spec, state, n: int) -> list[dict]:
    poses = []
    for v in scene_views(spec, state, n, WIDTH_PX, HEIGHT_PX):
        pan, tilt, _ = geometry.pan_tilt_roll_from_rotation(v.world_from_camera[:3, :3])
        poses.append({"position_m": v.world_from_camera[:3, 3].tolist(), "pan_deg": pan, "tilt_deg": tilt, "fov_deg": v.fov_deg})
    return poses


def measure_scene(name: str, counts: list[int], seconds: float, truths: list[bool], repeats: int = 2) -> list[dict]:
    from mss_server.blender import BlenderRenderer
    from mss_server.world import state_at_once

    spec = scenes.load(name)
    state = state_at_once(spec, SIM_TIME_S)
    renderer = BlenderRenderer()
    rows = []
    try:
        renderer.load_scene(spec)
        for n in counts:
            poses = camera_poses(spec, state, n)
            for truth in truths:
                plan = {"cameras": poses, "ground_truth": truth, "seconds": seconds}
                got = {"one_at_a_time": [], "multi_view": []}
                for _ in range(repeats):  # A B A B …
                    got["one_at_a_time"].append(serve_once(spec, OneAtATime(renderer), plan))
                    got["multi_view"].append(serve_once(spec, KeepOpen(renderer), plan))
                row = {"scene": name, "cameras": n, "ground_truth": truth, "seed_fps": SEED_FPS.get(n)}
                for variant, runs in got.items():
                    per_camera = [sum(r["camera_fps"]) / n for r in runs]
                    row[f"{variant}_fps"] = tables.median(per_camera)
                    # frames per CPU-second of the server process: steady on a shared machine
                    row[f"{variant}_cpu_fps"] = tables.median([r["frames"] / r["server_cpu_s"] / n for r in runs])
                    row[f"{variant}_dropped"] = sum(r["dropped"] for r in runs)
                row["multi_view_over_one"] = row["multi_view_cpu_fps"] / row["one_at_a_time_cpu_fps"]
                rows.append(row)
                print(json.dumps(row), flush=True)
    finally:
        renderer.close()
    return rows


COLUMNS = [("scene", "scene", ""), ("cameras", "cameras", "d"), ("ground truth", lambda r: "on" if r["ground_truth"] else "off", ""),
           ("seed (Unity, GPU) fps/camera", "seed_fps", ".0f"), ("one at a time fps/camera", "one_at_a_time_fps", ".2f"),
           ("multi-view fps/camera", "multi_view_fps", ".2f"), ("one at a time, per CPU-s", "one_at_a_time_cpu_fps", ".2f"),
           ("multi-view, per CPU-s", "multi_view_cpu_fps", ".2f"), ("multi-view / one at a time (CPU)", "multi_view_over_one", ".2f")]


def main() -> None:
    if len(sys.argv) == 4 and sys.argv[1] == "--client":
        print(json.dumps(run_client(sys.argv[2], json.loads(sys.argv[3]))))
        return
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", default="eps_full,city_day")
    parser.add_argument("--counts", default="2,10,30")
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--truth", default="off,on", help="per-object ground truth: off, on or off,on")
    parser.add_argument("--repeats", type=int, default=2, help="A/B pairs per case")
    parser.add_argument("--json")
    args = parser.parse_args()
    truths = [t == "on" for t in args.truth.split(",")]
    rows = []
    for name in args.scenes.split(","):
        rows += measure_scene(name, [int(x) for x in args.counts.split(",")], args.seconds, truths, args.repeats)
    print(tables.markdown(rows, COLUMNS))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": describe("bpy"), "quality": QUALITY.model_dump(), "width_px": WIDTH_PX, "height_px": HEIGHT_PX,
                       "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
