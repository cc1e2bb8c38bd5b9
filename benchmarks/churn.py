"""Camera churn: create, render once and delete cameras N times; resident memory and Blender
data blocks before and after.

    .venv/bin/python -m benchmarks.churn [--cycles 5000]
"""

from __future__ import annotations

import argparse
import gc

import scenes
from benchmarks.machine import describe
from mss_client import protocol as p
from mss_server.publisher import Publisher
from mss_server.service import Service, ServiceSettings


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cycles", type=int, default=5000)
    args = parser.parse_args()
    from mss_server.blender import BlenderRenderer  # here: the module imports without Blender

    renderer = BlenderRenderer()
    spec = scenes.load("test")
    renderer.load_scene(spec)
    svc = Service(spec, renderer, Publisher(None, None, threaded=False), ServiceSettings(mode="on_demand"), 0.0)
    ids = iter(range(1, 10**9))

    def call(request):
        return svc.handle("churn", request.model_copy(update={"id": next(ids)}).model_dump_json().encode(), 0.0)

    def cycle(k: int) -> None:
        call(p.CreateCamera(id=0, camera=p.CameraSpec(name=f"c{k}", width_px=16, height_px=16, fps=30)))
        call(p.RequestFrame(id=0))
        call(p.DeleteCamera(id=0, name=f"c{k}"))

    for k in range(200):  # warm-up: caches, allocator pools
        cycle(k)
    gc.collect()
    before = rss_mib(), renderer.blender_data_blocks()
    for k in range(200, 200 + args.cycles):
        cycle(k)
    gc.collect()
    after = rss_mib(), renderer.blender_data_blocks()
    print(f"Machine: {describe('bpy')}. {args.cycles} cycles of create camera → render one frame (16×16, RGB) → delete.\n")
    print("| | resident memory (MiB) | Blender objects | cameras | meshes | materials |")
    print("|---|---:|---:|---:|---:|---:|")
    for label, (rss, blocks) in (("before", before), ("after", after)):
        print(f"| {label} | {rss:.1f} | {blocks['objects']} | {blocks['cameras']} | {blocks['meshes']} | {blocks['materials']} |")
    print(f"\nChange in resident memory: {100 * (after[0] - before[0]) / before[0]:+.2f} %")
    renderer.close()


if __name__ == "__main__":
    main()
