"""Delivered fps of the whole server against Blender's own render loop, same cameras, same run.

    .venv/bin/python -m benchmarks.server_fps [--quick] [--seconds 3]

For each camera count and size: (1) Blender's bare render call in a loop over the cameras
(the ceiling), (2) a real server on loopback in continuous mode, every camera asking for
30 fps, and a client process subscribed to all of them counting the frames it receives.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import threading
import time

import numpy as np

import scenes
from benchmarks.render_paths import machine  # one machine line for all results
from mss_client import geometry
from mss_client.client import Client
from mss_server.blender import BlenderRenderer
from mss_server.renderer import CameraView, RenderQuality
from mss_server.server import Server
from mss_server.service import ServiceSettings

QUALITY = RenderQuality(engine="workbench", samples=1)


def ring_poses(n: int) -> list[np.ndarray]:
    """n cameras on a circle around the scene, looking at its centre."""
    return [geometry.look_at([30 * math.cos(2 * math.pi * k / n), 30 * math.sin(2 * math.pi * k / n), 8], [0, 0, 1]) for k in range(n)]


def bare_loop_fps(renderer: BlenderRenderer, n: int, w: int, h: int, seconds: float) -> float:
    views = [CameraView(name=f"b{k}", width_px=w, height_px=h, fov_deg=60, world_from_camera=T) for k, T in enumerate(ring_poses(n))]
    for v in views:
        renderer.bare_render_ms(v, QUALITY)
    frames, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for v in views:
            renderer.bare_render_ms(v, QUALITY)
            frames += 1
    return frames / (time.perf_counter() - t0)


def run_client(endpoint: str, n: int, w: int, h: int, seconds: float) -> dict:
    """The measuring client (run in its own process, as a user's would be)."""
    with Client(endpoint, timeout_s=30) as c:
        names = [f"c{k}" for k in range(n)]
        for name, T in zip(names, ring_poses(n)):
            pan, tilt, _ = geometry.pan_tilt_roll_from_rotation(T[:3, :3])
            c.create_camera(name, type="mobile", position_m=tuple(T[:3, 3]), pan_deg=pan, tilt_deg=tilt, width_px=w, height_px=h, fps=30)
        sub = c.subscribe(*names)
        time.sleep(0.5)  # warm-up: subscriptions propagate, shaders compile
        while sub.recv(0.001) is not None:  # drain what the warm-up left queued
            pass
        dropped0 = sum(s.dropped for s in c.status().cameras)
        count, t0 = 0, time.monotonic()
        while time.monotonic() - t0 < seconds:
            if sub.recv(0.2) is not None:
                count += 1
        elapsed = time.monotonic() - t0
        dropped = sum(s.dropped for s in c.status().cameras) - dropped0
        return {"fps": count / elapsed, "dropped": dropped}


def server_fps(spec, renderer: BlenderRenderer, n: int, w: int, h: int, seconds: float) -> tuple[float, float, int]:
    server = Server(spec, _Keep(renderer), "tcp://127.0.0.1:*", settings=ServiceSettings(quality=QUALITY))
    result = {}

    def drive():
        proc = subprocess.run([sys.executable, "-m", "benchmarks.server_fps", "--client", server.bind, str(n), str(w), str(h), str(seconds)],
                              capture_output=True, text=True)
        result.update(json.loads(proc.stdout.strip().splitlines()[-1]) if proc.returncode == 0 else {"error": proc.stderr})
        server.stop()

    thread = threading.Thread(target=drive)
    thread.start()
    server.serve_forever()  # bpy stays on the main thread
    thread.join()
    if "error" in result:
        raise RuntimeError(result["error"])
    return result["fps"], result["fps"] / n, result["dropped"]


class _Keep:
    """Passes everything to the renderer but does not close it when a server stops."""

    def __init__(self, renderer):
        self._r = renderer

    def __getattr__(self, name):
        return getattr(self._r, name)

    def close(self):
        pass


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--client":
        endpoint, n, w, h, seconds = sys.argv[2], *map(int, sys.argv[3:6]), float(sys.argv[6])
        print(json.dumps(run_client(endpoint, n, w, h, seconds)))
        return
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args()
    counts = [1, 5] if args.quick else [1, 2, 5, 10, 30]
    sizes = [(320, 240)] if args.quick else [(320, 240), (640, 480)]
    spec = scenes.load("test")
    renderer = BlenderRenderer()
    renderer.load_scene(spec)
    print(f"Machine: {machine()}. Scene `test`, Workbench without AA, RGB only, raw encoding, every camera asking for 30 fps.\n")
    print("| cameras | size | requested (frames/s) | Blender loop (frames/s) | server delivered (frames/s) | per camera (fps) | delivered / Blender loop | skipped instants |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    for w, h in sizes:
        for n in counts:
            # The Blender loop before and after the server run, averaged: the machine's drift
            # over the run then biases neither side.
            before = bare_loop_fps(renderer, n, w, h, args.seconds / 2)
            total, per_camera, dropped = server_fps(spec, renderer, n, w, h, args.seconds)
            bare = (before + bare_loop_fps(renderer, n, w, h, args.seconds / 2)) / 2
            print(f"| {n} | {w}×{h} | {30 * n} | {bare:.1f} | {total:.1f} | {per_camera:.1f} | {total / bare:.2f} | {dropped} |", flush=True)
    renderer.close()


if __name__ == "__main__":
    main()
