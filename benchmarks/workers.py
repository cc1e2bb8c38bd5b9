"""Aggregate delivered fps with render workers: 0 (Blender in the server process), 1 and 2
worker processes, for 10 and 30 cameras.

    .venv/bin/python -m benchmarks.workers [--seconds 4] [--repeat 2] [--sizes 320x240,640x480]

A real server (``Server`` on loopback, continuous mode, Workbench without AA, RGB raw, scene
`test`) runs in this process; its renderer is this process's Blender (0 workers) or a
WorkerPool with N local worker processes. A client in its own process creates N cameras on a
ring, each asking for 30 fps, subscribes to all and counts the frames it receives. Beside the
fps, the CPU time each process used per second of the run (from /proc): where the cores went.
Beside them, the machine's own ceiling at that moment: 1 and 2 independent Blender processes
(no server) rendering the same cameras in a loop at the same time. Everything is interleaved
and repeated, so drift in the machine's load biases none.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import threading
import time

import numpy as np

import scenes
from benchmarks.machine import describe
from benchmarks.server_fps import KeepOpen
from mss_client import geometry
from mss_client.client import Client
from mss_server.renderer import RenderQuality
from mss_server.server import Server
from mss_server.service import ServiceSettings
from mss_server.workers import WorkerPool

QUALITY = RenderQuality(engine="workbench", samples=1)
_TICKS_PER_S = os.sysconf("SC_CLK_TCK")
STATIC = "2s"  # the 2-worker pool with stealing off: each worker renders exactly its own cameras


def ring(n: int) -> list[np.ndarray]:
    return [geometry.look_at([30 * math.cos(2 * math.pi * k / n), 30 * math.sin(2 * math.pi * k / n), 8], [0, 0, 1]) for k in range(n)]


def run_client(endpoint: str, n: int, w: int, h: int, seconds: float) -> dict:
    """The measuring client (its own process, as a user's would be). Frames of a tick arrive
    in a burst, so the rate is taken between the first arrivals of whole ticks — at least
    ``seconds`` and at least 3 tick starts (at most 120 s), not over a window that cuts bursts."""
    with Client(endpoint, timeout_s=60) as c:
        names = [f"c{k}" for k in range(n)]
        for name, T in zip(names, ring(n)):
            pan, tilt, _ = geometry.pan_tilt_roll_from_rotation(T[:3, :3])
            c.create_camera(name, type="mobile", position_m=tuple(T[:3, 3]), pan_deg=pan, tilt_deg=tilt, width_px=w, height_px=h, fps=30)
        sub = c.subscribe(*names)
        time.sleep(1.0)  # warm-up: subscriptions propagate, every worker has made its cameras
        while sub.recv(0.001) is not None:
            pass
        print(json.dumps({"start": True}), flush=True)  # the server side starts its CPU clocks
        arrivals: list[tuple[float, int]] = []  # (time, tick) per frame
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120:
            frame = sub.recv(0.2)
            if frame is not None:
                arrivals.append((time.monotonic(), frame.header.tick))
            starts = sorted({tick for _, tick in arrivals})
            if time.monotonic() - t0 >= seconds and len(starts) >= 3:
                break
        first_at = {}
        for t, tick in arrivals:
            first_at.setdefault(tick, t)
        ticks = sorted(first_at)
        if len(ticks) < 2:
            return {"fps": 0.0, "ticks": len(ticks), "elapsed_s": time.monotonic() - t0}
        # Ticks after the first whole one (the first seen may have started before the window).
        counted = [tick for _, tick in arrivals if ticks[1] <= tick < ticks[-1]]
        span = first_at[ticks[-1]] - first_at[ticks[1]]
        if not counted or span <= 0:
            counted, span = [tick for _, tick in arrivals if tick < ticks[-1]], first_at[ticks[-1]] - first_at[ticks[0]]
        return {"fps": len(counted) / span, "ticks": len(ticks), "elapsed_s": time.monotonic() - t0}


def run_alone(n: int, w: int, h: int, seconds: float) -> None:
    """``--alone``: this process's own Blender renders ``n`` cameras in a loop (our full
    render + readback path, no server), from when it reads "go" on stdin. The passes the
    server renders for such a camera: RGB, and the instance pass for its ground truth."""
    from mss_server.blender import BlenderRenderer
    from mss_server.renderer import CameraView, RenderPass
    from mss_server.world import state_at_once

    PASSES = frozenset({RenderPass.RGB, RenderPass.INSTANCE})
    spec = scenes.load("test")
    views = [CameraView(f"a{k}", w, h, 60.0, T) for k, T in enumerate(ring(n))]
    with BlenderRenderer() as renderer:
        renderer.load_scene(spec)
        renderer.set_world_state(state_at_once(spec))
        for v in views:
            renderer.render(v, PASSES, QUALITY)
        print("ready", flush=True)
        sys.stdin.readline()
        frames, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for v in views:
                renderer.render(v, PASSES, QUALITY)
                frames += 1
        print(json.dumps({"fps": frames / (time.perf_counter() - t0)}), flush=True)


def alone_fps(k: int, n: int, w: int, h: int, seconds: float) -> float:
    """The machine's own ceiling for k processes: k independent Blender processes, no server,
    sharing the n cameras, rendering at the same time; their summed fps."""
    share = [n // k + (i < n % k) for i in range(k)]
    procs = [subprocess.Popen([sys.executable, "-m", "benchmarks.workers", "--alone", str(m), str(w), str(h), str(seconds)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True) for m in share]
    try:
        for proc in procs:
            if proc.stdout.readline().strip() != "ready":
                raise RuntimeError("a Blender process did not start")
        for proc in procs:
            proc.stdin.write("go\n")
            proc.stdin.flush()
        return sum(json.loads(proc.stdout.readline())["fps"] for proc in procs)
    finally:
        for proc in procs:
            proc.kill()
            proc.wait(timeout=10)


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (all its threads)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS_PER_S


def measure(spec, renderer, worker_pids: list[int], n: int, w: int, h: int, seconds: float) -> dict:
    server = Server(spec, KeepOpen(renderer), "tcp://127.0.0.1:*", settings=ServiceSettings(quality=QUALITY))
    result: dict = {}

    def drive():
        proc = subprocess.Popen([sys.executable, "-m", "benchmarks.workers", "--client", server.bind, str(n), str(w), str(h), str(seconds)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            started = json.loads(proc.stdout.readline() or "{}")
            if started.get("start"):
                pids = {"server": os.getpid(), "client": proc.pid, **{f"worker{k}": p for k, p in enumerate(worker_pids)}}
                before, t0 = {k: cpu_s(p) for k, p in pids.items()}, time.monotonic()
                line = proc.stdout.readline()
                elapsed = time.monotonic() - t0
                result["cpu"] = {k: (cpu_s(p) - before[k]) / elapsed for k, p in pids.items()}
                result.update(json.loads(line))
            out, err = proc.communicate(timeout=60)
            if proc.returncode != 0 or "fps" not in result:
                result["error"] = err[-2000:]
        finally:
            server.stop()

    thread = threading.Thread(target=drive)
    thread.start()
    server.serve_forever()  # bpy (0 workers) stays on the main thread
    thread.join()
    if "error" in result:
        raise RuntimeError(result["error"])
    return result


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--client":
        endpoint, n, w, h, seconds = sys.argv[2], *map(int, sys.argv[3:6]), float(sys.argv[6])
        print(json.dumps(run_client(endpoint, n, w, h, seconds)), flush=True)
        return
    if len(sys.argv) > 1 and sys.argv[1] == "--alone":
        run_alone(*map(int, sys.argv[2:5]), float(sys.argv[5]))
        return
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--sizes", default="320x240,640x480")
    parser.add_argument("--cameras", default="10,30")
    parser.add_argument("--workers", default="0,1,2", help="worker counts (0: Blender in the server process)")
    parser.add_argument("--no-static", action="store_true", help="skip 2 workers without work stealing")
    parser.add_argument("--no-alone", action="store_true", help="skip the independent Blender processes (the machine's ceiling)")
    args = parser.parse_args()
    sizes = [tuple(int(x) for x in s.split("x")) for s in args.sizes.split(",")]
    counts = [int(x) for x in args.cameras.split(",")]
    worker_counts = [int(x) for x in args.workers.split(",")]
    configs = worker_counts + ([STATIC] if 2 in worker_counts and not args.no_static else [])
    spec = scenes.load("test")
    renderers = {}
    for k in worker_counts:
        if k == 0:
            from mss_server.blender import BlenderRenderer

            r = BlenderRenderer()
            r.load_scene(spec)
        else:
            r = WorkerPool()
            r.load_scene(spec)
            r.spawn(k)
            if not r.wait_for_workers(k, 300):
                raise RuntimeError(f"{k} workers did not start")
        renderers[k] = r
    print(f"Machine: {describe('bpy', 'pyzmq')}. Load average at start: {os.getloadavg()[0]:.2f}.\n")
    print("Scene `test`, Workbench without AA, RGB raw (and the instance pass rendered for the frames' ground truth, "
          "the cameras' default), every camera asking for 30 fps, continuous mode; "
          f"{args.seconds:g} s per run, {args.repeat} runs per row (worker counts interleaved), mean (min–max).\n")
    print("| cameras | size | renderer | delivered (frames/s) | CPU used (cores: all; server / client / workers) | frames per CPU-second | load average |")
    print("|---:|---|---|---:|---|---:|---:|")
    rows = []
    for w, h in sizes:
        for n in counts:
            runs: dict = {k: [] for k in configs}
            alone: dict[int, list[float]] = {k: [] for k in (1, 2)}
            for _ in range(args.repeat):
                for k in configs:
                    r = renderers[k if k != STATIC else 2]
                    if k in (2, STATIC):
                        r.steal = k == 2
                    pids = [info.pid for info in r.workers()] if k else []
                    runs[k].append(measure(spec, r, pids, n, w, h, args.seconds))
                if not args.no_alone:
                    for k in alone:
                        alone[k].append(alone_fps(k, n, w, h, args.seconds))
            load = os.getloadavg()[0]
            if not args.no_alone:
                for k, fps in alone.items():
                    print(f"| {n} | {w}×{h} | {k} Blender process{'es' if k > 1 else ''} alone (no server) | "
                          f"{statistics.mean(fps):.1f} ({min(fps):.1f}–{max(fps):.1f}) | | | {load:.1f} |", flush=True)
            for k in configs:
                fps = [r["fps"] for r in runs[k]]
                cpu = {name: statistics.mean(r["cpu"][name] for r in runs[k]) for name in runs[k][0]["cpu"]}
                total = sum(cpu.values())
                parts = f"{cpu['server']:.2f} / {cpu['client']:.2f}" + "".join(f" / {v:.2f}" for name, v in cpu.items() if name.startswith("worker"))
                label = "2 workers, static shares (no stealing)" if k == STATIC else f"{k} worker{'s' if k != 1 else ''}" if k else "in-process"
                print(f"| {n} | {w}×{h} | {label} | {statistics.mean(fps):.1f} ({min(fps):.1f}–{max(fps):.1f}) | {total:.2f}; {parts} "
                      f"| {statistics.mean(fps) / total:.1f} | {load:.1f} |", flush=True)
            rows.append({"cameras": n, "size": [w, h], "load_average": load, "alone": alone,
                         "runs": {k: [{"fps": r["fps"], "cpu": r["cpu"]} for r in v] for k, v in runs.items()}})
    print()
    for row in rows:  # the ratio 2 workers / 1 worker, in delivered fps and in frames per CPU-second
        fps = {k: statistics.mean(r["fps"] for r in v) for k, v in row["runs"].items()}
        eff = {k: statistics.mean(r["fps"] / sum(r["cpu"].values()) for r in v) for k, v in row["runs"].items()}
        if 1 in fps and 2 in fps:
            static = f" ({fps[STATIC] / fps[1]:.2f} without stealing)" if STATIC in fps else ""
            ceiling = (f"; 2 Blender processes alone / 1 alone = {statistics.mean(row['alone'][2]) / statistics.mean(row['alone'][1]):.2f}"
                       if row["alone"][1] else "")
            print(f"{row['cameras']} cameras {row['size'][0]}×{row['size'][1]}: 2 workers / 1 worker = {fps[2] / fps[1]:.2f}{static} in fps, "
                  f"{eff[2] / eff[1]:.2f} in frames per CPU-second{ceiling}")
    for r in renderers.values():
        r.close()
    print("\n" + json.dumps(rows))


if __name__ == "__main__":
    main()
