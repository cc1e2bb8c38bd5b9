"""Figures for docs/scale_out.md ("Datasets on Ray"): ``python -m mss_server.distributed.bench``.

1. ``mss record --ray`` throughput on this machine: 1 actor with every CPU against N
   single-core actors, Workbench (preview) and ``cycles_fast``, and the same recording with
   no Ray at all (one :class:`Session` rendering every frame in this process).
2. The per-task overhead (world replay from t = 0, blank frames, encoding) from the run log.
3. For the live pool: the round trip of one camera-frame's buffers through a Ray actor call
   and through a ZeroMQ DEALER/ROUTER pair on loopback (what ``mss serve --workers`` uses).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

RIG = """
[defaults]
width_px = {w}
height_px = {h}
fps = 5
type = "fixed"
{cameras}
"""
CAMERA = """
[[camera]]
name = "c{i}"
position_m = [{x:.3f}, {y:.3f}, 5]
look_at_m = [0, 0, 1]
"""


def _rig(path: Path, cameras: int, w: int, h: int) -> Path:
    ring = "".join(CAMERA.format(i=i, x=14 * np.cos(2 * np.pi * i / cameras), y=14 * np.sin(2 * np.pi * i / cameras)) for i in range(cameras))
    path.write_text(RIG.format(w=w, h=h, cameras=ring))
    return path


def _no_ray(world: str, rig: Path, frames: int, quality) -> float:
    """Every frame rendered in this process by one Session (no Ray, no sockets): frames/s."""
    from mss_client.rig import load_rig
    from mss_server.blender import BlenderRenderer
    from mss_server.distributed.ray_record import RecordJob, Session
    import scenes

    spec = scenes.load("test")
    job = RecordJob(scene="test", world_path=world, rig=load_rig(rig), frames=frames, passes=["rgb", "semantic", "instance", "depth"],
                    quality=quality)
    with BlenderRenderer() as renderer:
        renderer.load_scene(spec)
        session = Session(spec, job, renderer)
        session.wanted = lambda camera: True
        session.sink.wanted = session.renderer.wanted = session.wanted
        t0 = time.perf_counter()
        while not session.done():
            session.step()
        elapsed = time.perf_counter() - t0
        session.close()
    return len(session.sink.frames) / elapsed


def throughput(args) -> list[dict]:
    import ray

    from mss_server.distributed.ray_record import WORLD_FILE, record_on_ray
    from mss_server.renderer import PRESETS

    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="mss-ray-bench-"))
    rig = _rig(tmp / "rig.toml", args.cameras, args.width, args.height)
    ray.init(num_cpus=os.cpu_count(), include_dashboard=False, logging_level="WARNING", log_to_driver=False)
    try:
        for preset in args.presets:
            quality = PRESETS[preset]
            frames = args.frames if preset == "preview" else args.cycles_frames
            world = tmp / f"world-{preset}.jsonl.gz"
            for actors_per_node in [1, os.cpu_count()]:
                for rep in range(args.repeat):
                    out = tmp / f"{preset}-{actors_per_node}-{rep}"
                    t0 = time.perf_counter()
                    record_on_ray(out, frames, "test", rig=rig, quality=quality, actors_per_node=actors_per_node,
                                  replay_world=str(world) if world.exists() else None, progress=None)
                    wall = time.perf_counter() - t0
                    if not world.exists():
                        shutil.copy(out / WORLD_FILE, world)
                    run = json.loads((out / "dataset.json").read_text())["runs"][-1]["ray"]
                    nodes = run["nodes"].values()
                    total = sum(n["frames"] for n in nodes)
                    busy = sum(n["busy_s"] for n in nodes)
                    render = sum(n["render_s"] for n in nodes)
                    tasks = sum(n["tasks"] for n in nodes)
                    rows.append({"preset": preset, "actors": actors_per_node, "frames": total, "wall_s": round(wall, 2),
                                 "frames_per_s": round(total / wall, 3), "render_ms_per_frame": round(1000 * render / total, 1),
                                 "overhead_ms_per_task": round(1000 * (busy - render) / tasks, 1), "tasks": tasks,
                                 "frames_per_task": total / tasks})
                    print(json.dumps(rows[-1]), flush=True)
                    shutil.rmtree(out)
    finally:
        ray.shutdown()
    for preset in args.presets:
        quality = PRESETS[preset]
        frames = args.frames if preset == "preview" else args.cycles_frames
        for rep in range(args.repeat):
            fps = _no_ray(str(tmp / f"world-{preset}.jsonl.gz"), rig, frames, quality)
            rows.append({"preset": preset, "actors": "no Ray (1 process)", "frames_per_s": round(fps, 3)})
            print(json.dumps(rows[-1]), flush=True)
    shutil.rmtree(tmp)
    return rows


class _Echo:
    def echo(self, buffers):
        return buffers


def round_trips(args) -> list[dict]:
    """Median round trip of one frame's buffers (RGB uint8 + instance uint32)."""
    import ray
    import zmq

    rows = []
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
    actor = ray.remote(_Echo).remote()
    ray.get(actor.echo.remote([]))
    ctx = zmq.Context()
    router, dealer = ctx.socket(zmq.ROUTER), ctx.socket(zmq.DEALER)
    port = router.bind_to_random_port("tcp://127.0.0.1")
    dealer.connect(f"tcp://127.0.0.1:{port}")

    def worker():  # the DEALER side answers each job with its buffers, as a render worker does
        dealer.send(b"hello")
        while True:
            parts = dealer.recv_multipart(copy=False)
            if len(parts) == 1:
                return
            dealer.send_multipart(parts, copy=False)

    thread = threading.Thread(target=worker, daemon=True)
    thread.start()
    ident = router.recv_multipart()[0]
    for w, h in [(320, 240), (640, 480), (1920, 1080)]:
        buffers = [np.random.randint(0, 255, (h, w, 3), np.uint8), np.random.randint(0, 2**20, (h, w), np.uint32)]
        ray_ms, zmq_ms = [], []
        for _ in range(args.calls):
            t0 = time.perf_counter()
            got = ray.get(actor.echo.remote(buffers))
            ray_ms.append(1000 * (time.perf_counter() - t0))
            assert got[0].shape == buffers[0].shape
            t0 = time.perf_counter()
            router.send_multipart([ident, b"job", *[memoryview(b) for b in buffers]], copy=False)
            parts = router.recv_multipart(copy=False)
            assert len(parts) == 4
            zmq_ms.append(1000 * (time.perf_counter() - t0))
        mb = sum(b.nbytes for b in buffers) / 1e6
        rows.append({"size": f"{w}x{h}", "MB": round(mb, 2), "ray_ms": round(statistics.median(ray_ms), 2),
                     "zmq_ms": round(statistics.median(zmq_ms), 2)})
        print(json.dumps(rows[-1]), flush=True)
    router.send_multipart([ident, b"x"])
    thread.join(timeout=5)
    ctx.destroy(linger=0)
    noop = []
    for _ in range(args.calls):
        t0 = time.perf_counter()
        ray.get(actor.echo.remote([]))
        noop.append(1000 * (time.perf_counter() - t0))
    rows.append({"size": "empty call", "ray_ms": round(statistics.median(noop), 2)})
    print(json.dumps(rows[-1]), flush=True)
    ray.shutdown()
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cameras", type=int, default=4)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--frames", type=int, default=20, help="frames per camera, Workbench")
    ap.add_argument("--cycles-frames", type=int, default=6, help="frames per camera, cycles_fast")
    ap.add_argument("--presets", default="preview,cycles_fast")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--calls", type=int, default=30)
    ap.add_argument("--only", choices=["throughput", "round_trips"])
    args = ap.parse_args()
    args.presets = args.presets.split(",")
    print(f"load average at start: {os.getloadavg()[0]:.2f}, CPUs: {os.cpu_count()}", flush=True)
    if args.only != "round_trips":
        throughput(args)
    if args.only != "throughput":
        round_trips(args)
    print(f"load average at end: {os.getloadavg()[0]:.2f}", flush=True)


if __name__ == "__main__":
    main()
