"""The whole server measured from a client: delivered fps against camera count and against
the fps setting, and the latency from the end of a render to the client.

    .venv/bin/python -m benchmarks.server_fps [--quick] [--seconds 3]

A real server (``Server`` on loopback, Workbench without AA, RGB only) runs on this process's
main thread (bpy's); a client in its own process, as a user's would be, runs a plan of
measurements against it and prints its results as JSON.

* cameras — N cameras each asking for 30 fps; beside it, in the same process and run,
  Blender's bare render loop over the same cameras (the ceiling), before and after.
* fps setting — N cameras at each fps setting: requested against delivered.
* latency — one camera at a low rate (so nothing queues), per encoding and size: the
  header's ``wall_time_s`` (taken when the render and readback end, before encoding) to the
  client's receipt of the message, and to the decoded frame.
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
from benchmarks import tables
from benchmarks.machine import describe
from mss_client import geometry
from mss_server.renderer import CameraView, RenderQuality

QUALITY = RenderQuality(engine="workbench", samples=1)
SCENE = "test"


def ring_poses(n: int) -> list[np.ndarray]:
    """n cameras on a circle around the scene, looking at its centre."""
    return [geometry.look_at([30 * math.cos(2 * math.pi * k / n), 30 * math.sin(2 * math.pi * k / n), 8], [0, 0, 1]) for k in range(n)]


def bare_loop_fps(renderer, n: int, w: int, h: int, seconds: float) -> float:
    views = [CameraView(name=f"b{k}", width_px=w, height_px=h, fov_deg=60, world_from_camera=T) for k, T in enumerate(ring_poses(n))]
    for v in views:
        renderer.bare_render_ms(v, QUALITY)
    frames, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for v in views:
            renderer.bare_render_ms(v, QUALITY)
            frames += 1
    return frames / (time.perf_counter() - t0)


# -- the client side (its own process) ---------------------------------------------------------
def _create(c, n: int, w: int, h: int, fps: float, ground_truth: bool = False, **params) -> list[str]:
    from mss_client import protocol as p

    if "ground_truth" in p.CameraParams.model_fields:
        # Per-object ground truth renders the instance pass too: a second render per frame.
        params["ground_truth"] = ground_truth
    names = [f"c{k}" for k in range(n)]
    for name, T in zip(names, ring_poses(n)):
        pan, tilt, _ = geometry.pan_tilt_roll_from_rotation(T[:3, :3])
        c.create_camera(name, type="mobile", position_m=tuple(T[:3, 3]), pan_deg=pan, tilt_deg=tilt, width_px=w, height_px=h, fps=fps, **params)
    return names


def _drain(sock) -> None:
    while sock.poll(0):
        sock.recv_multipart(copy=False)


def _sub_socket(c, names: list[str]):
    import zmq

    from mss_client import protocol as p

    sock = c.context.socket(zmq.SUB)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVHWM, 256)
    for name in names:
        sock.setsockopt(zmq.SUBSCRIBE, p.frame_topic(name))
    sock.connect(c.publish_endpoint)
    return sock


def _count_frames(c, names: list[str], seconds: float) -> dict:
    """Frames received from ``names`` over ``seconds`` (after a warm-up), each camera's rate
    from its first to its last frame, and the instants the server skipped meanwhile."""
    from mss_client import protocol as p

    sock = _sub_socket(c, names)
    time.sleep(0.5)  # warm-up: the subscription propagates, shaders compile
    _drain(sock)
    topics = {p.frame_topic(name): name for name in names}
    arrivals: dict[str, list[float]] = {name: [] for name in names}
    dropped0 = sum(s.dropped for s in c.status().cameras if s.name in names)
    t0 = time.monotonic()
    while (remaining := seconds - (time.monotonic() - t0)) > 0:
        if sock.poll(min(remaining, 0.2) * 1000):
            message = sock.recv_multipart(copy=False)
            arrivals[topics[message[0].bytes]].append(time.monotonic())
    elapsed = time.monotonic() - t0
    dropped = sum(s.dropped for s in c.status().cameras if s.name in names) - dropped0
    sock.close(linger=0)
    # A count over a window is off by up to one frame per camera (the window's phase); the
    # first-to-last interval is not, where a camera sent at least three frames.
    rates = [(len(t) - 1) / (t[-1] - t[0]) if len(t) >= 3 and t[-1] > t[0] else len(t) / elapsed for t in arrivals.values()]
    return {"frames": sum(len(t) for t in arrivals.values()), "seconds": elapsed, "dropped": dropped, "camera_fps": rates,
            "window_s": (t0, t0 + elapsed)}  # CLOCK_MONOTONIC, the same clock in every process


def _latency(c, name: str, frames: int) -> dict:
    from mss_client import protocol as p
    from mss_client.decoding import decode_frame

    sock = _sub_socket(c, [name])
    time.sleep(0.3)
    _drain(sock)
    to_receipt, to_decoded, nbytes = [], [], 0
    deadline = time.monotonic() + 60
    while len(to_receipt) < frames and time.monotonic() < deadline:
        if not sock.poll(1000):
            continue
        message = sock.recv_multipart(copy=False)
        received = time.time()
        header = p.FrameHeader.model_validate_json(message[1].bytes)
        decode_frame(header, [m.buffer for m in message[2:]])
        decoded = time.time()
        to_receipt.append((received - header.wall_time_s) * 1e3)
        to_decoded.append((decoded - header.wall_time_s) * 1e3)
        nbytes = sum(len(m.buffer) for m in message[2:])
    sock.close(linger=0)
    return {"to_receipt_ms": to_receipt, "to_decoded_ms": to_decoded, "bytes": nbytes}


def run_plan(endpoint: str, plan: list[dict]) -> list[dict]:
    """Run each measurement of ``plan`` in turn; each creates its cameras and deletes them."""
    from mss_client.client import Client

    results = []
    with Client(endpoint, timeout_s=30) as c:
        for item in plan:
            w, h = item["width_px"], item["height_px"]
            if item["kind"] == "count":
                names = _create(c, item["cameras"], w, h, item["fps"], item.get("ground_truth", False))
                out = _count_frames(c, names, item["seconds"])
            else:
                names = _create(c, 1, w, h, item["fps"], encoding=item["encoding"])
                out = _latency(c, names[0], item["frames"])
            for name in names:
                c.delete_camera(name)
            results.append({**item, **out})
    return results


# -- the server side (this process, bpy's main thread) -----------------------------------------
class KeepOpen:
    """Passes everything to the renderer but does not close it when a server stops."""

    def __init__(self, renderer):
        self._r = renderer

    def __getattr__(self, name):
        return getattr(self._r, name)

    def close(self):
        pass


def serve_plan(spec, renderer, plan: list[dict]) -> list[dict]:
    """A server on loopback for as long as a client process takes to run ``plan``."""
    from mss_server.server import Server
    from mss_server.service import ServiceSettings

    server = Server(spec, KeepOpen(renderer), "tcp://127.0.0.1:*", settings=ServiceSettings(quality=QUALITY))
    result: dict = {}

    def drive():
        try:
            proc = subprocess.run([sys.executable, "-m", "benchmarks.server_fps", "--client", server.bind, json.dumps(plan)],
                                  capture_output=True, text=True)
            result.update({"rows": json.loads(proc.stdout.strip().splitlines()[-1])} if proc.returncode == 0 else {"error": proc.stderr[-4000:]})
        finally:
            server.stop()

    thread = threading.Thread(target=drive)
    thread.start()
    server.serve_forever()  # bpy stays on the main thread
    thread.join()
    if "error" in result:
        raise RuntimeError(f"the benchmark client failed:\n{result['error']}")
    return result["rows"]


def _renderer():
    from mss_server.blender import BlenderRenderer

    spec = scenes.load(SCENE)
    renderer = BlenderRenderer()
    renderer.load_scene(spec)
    return spec, renderer


def cameras_sweep(quick: bool, seconds: float | None = None) -> dict:
    """Delivered fps against the number of cameras, each asking for 30 fps."""
    seconds = seconds or (2.0 if quick else 4.0)
    counts = [1, 5] if quick else [1, 2, 5, 10, 20, 30]
    sizes = [(320, 240)] if quick else [(320, 240), (640, 480)]
    # RGB only, as the seed measured; then a few counts with per-object ground truth on (the
    # protocol's default where it exists), which costs a label render per frame.
    cases = [(w, h, n, False) for w, h in sizes for n in counts] + [(320, 240, n, True) for n in ([1, 5] if quick else [1, 10])]
    spec, renderer = _renderer()
    rows = []
    try:
        for w, h, n, truth in cases:
            # The Blender loop before and after the server run, averaged: the machine's
            # drift over the run then biases neither side.
            before = bare_loop_fps(renderer, n, w, h, seconds / 2)
            [got] = serve_plan(spec, renderer, [{"kind": "count", "cameras": n, "fps": 30, "width_px": w, "height_px": h, "seconds": seconds,
                                                 "ground_truth": truth}])
            bare = (before + bare_loop_fps(renderer, n, w, h, seconds / 2)) / 2
            total = sum(got["camera_fps"])
            rows.append({"cameras": n, "width_px": w, "height_px": h, "ground_truth": truth, "fps_setting": 30, "requested_fps": 30 * n,
                         "bare_loop_fps": bare, "delivered_fps": total, "per_camera_fps": total / n, "delivered_over_bare": total / bare,
                         "dropped": got["dropped"]})
    finally:
        renderer.close()
    return {"scene": SCENE, "quality": QUALITY.model_dump(), "encoding": "raw", "seconds": seconds, "rows": rows}


def fps_setting_sweep(quick: bool, seconds: float | None = None) -> dict:
    """Requested against delivered fps for each fps setting, at a few camera counts (one
    server run; the client changes the cameras between measurements)."""
    seconds = seconds or (2.0 if quick else 4.0)
    settings = [1, 5, 30] if quick else [1, 2, 5, 10, 15, 20, 30]
    counts = [1, 4] if quick else [1, 4, 10]
    w, h = 320, 240
    spec, renderer = _renderer()
    try:
        capacity = {n: bare_loop_fps(renderer, n, w, h, seconds / 2) for n in counts}
        # At low rates a window holds few frames: at least 4 frame periods (3 when quick).
        plan = [{"kind": "count", "cameras": n, "fps": f, "width_px": w, "height_px": h, "seconds": max(seconds, (4 if quick else 6) / f)}
                for n in counts for f in settings]
        got = serve_plan(spec, renderer, plan)
    finally:
        renderer.close()
    rows = []
    for g in got:
        n, f = g["cameras"], g["fps"]
        per_camera = sum(g["camera_fps"]) / n
        rows.append({"cameras": n, "fps_setting": f, "width_px": w, "height_px": h, "requested_fps": f * n, "delivered_fps": per_camera * n,
                     "per_camera_fps": per_camera, "delivered_over_requested": per_camera / f, "bare_loop_fps": capacity[n],
                     "dropped": g["dropped"], "seconds": g["seconds"]})
    return {"scene": SCENE, "quality": QUALITY.model_dump(), "encoding": "raw", "rows": rows}


def latency_sweep(quick: bool) -> dict:
    """Render end → client, per encoding and size, one camera at a rate the server keeps up with."""
    sizes = [(320, 240), (640, 480)] if quick else [(320, 240), (640, 480), (1280, 720), (1920, 1080)]
    frames = 10 if quick else 20
    plan = [{"kind": "latency", "encoding": enc, "width_px": w, "height_px": h, "fps": 5 if w * h <= 640 * 480 else 2, "frames": frames}
            for w, h in sizes for enc in ("raw", "jpeg", "png")]
    spec, renderer = _renderer()
    try:
        got = serve_plan(spec, renderer, plan)
    finally:
        renderer.close()
    rows = []
    for g in got:
        rec, dec = g.pop("to_receipt_ms"), g.pop("to_decoded_ms")
        rows.append({**g, "samples": len(rec), "receipt_p50_ms": tables.percentile(rec, 50), "receipt_p95_ms": tables.percentile(rec, 95),
                     "decoded_p50_ms": tables.percentile(dec, 50), "decoded_p95_ms": tables.percentile(dec, 95),
                     "to_receipt_ms": rec, "to_decoded_ms": dec})
    return {"scene": SCENE, "quality": QUALITY.model_dump(), "rows": rows}


CAMERA_COLUMNS = [("cameras", "cameras", "d"), ("size", tables.size, ""), ("per-object truth", lambda r: "on" if r.get("ground_truth") else "off", ""), ("requested (frames/s)", "requested_fps", "g"),
                  ("Blender loop (frames/s)", "bare_loop_fps", ".1f"), ("server delivered (frames/s)", "delivered_fps", ".1f"),
                  ("per camera (fps)", "per_camera_fps", ".1f"), ("delivered / Blender loop", "delivered_over_bare", ".2f"),
                  ("skipped instants", "dropped", "d")]
SETTING_COLUMNS = [("cameras", "cameras", "d"), ("fps setting", "fps_setting", "g"), ("requested (frames/s)", "requested_fps", "g"),
                   ("delivered (frames/s)", "delivered_fps", ".1f"), ("per camera (fps)", "per_camera_fps", ".2f"),
                   ("delivered / requested", "delivered_over_requested", ".2f"), ("Blender loop (frames/s)", "bare_loop_fps", ".1f"),
                   ("skipped instants", "dropped", "d")]
LATENCY_COLUMNS = [("size", tables.size, ""), ("encoding", "encoding", ""), ("fps", "fps", "g"), ("bytes", "bytes", ","),
                   ("to receipt p50 (ms)", "receipt_p50_ms", ".1f"), ("p95 (ms)", "receipt_p95_ms", ".1f"),
                   ("to decoded p50 (ms)", "decoded_p50_ms", ".1f"), ("p95 (ms)", "decoded_p95_ms", ".1f"), ("frames", "samples", "d")]


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--client":
        print(json.dumps(run_plan(sys.argv[2], json.loads(sys.argv[3]))))
        return
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--seconds", type=float)
    args = parser.parse_args()
    print(f"Machine: {describe('bpy', 'pyzmq')}. Scene `{SCENE}`, Workbench without AA, RGB only.\n")
    print("Cameras, each asking for 30 fps (raw):\n\n" + tables.markdown(cameras_sweep(args.quick, args.seconds)["rows"], CAMERA_COLUMNS) + "\n")
    print("The fps setting (320×240, raw):\n\n" + tables.markdown(fps_setting_sweep(args.quick, args.seconds)["rows"], SETTING_COLUMNS) + "\n")
    print("Latency, render end → client:\n\n" + tables.markdown(latency_sweep(args.quick)["rows"], LATENCY_COLUMNS))


if __name__ == "__main__":
    main()
