"""Blender's own render call against our full path (render + readback), per engine and size.

    .venv/bin/python -m benchmarks.render_paths [--quick]

Prints Markdown tables for docs/benchmarks.md. Both paths are measured in the same process
on the same scene and camera, alternating, so the ratio is robust to machine noise.
"""

from __future__ import annotations

import argparse
import statistics
import time


import scenes
from benchmarks.machine import describe
from mss_server.blender import BlenderRenderer, readback
from mss_server.cameras import scene_camera_view
from mss_server.renderer import LABEL_PASSES, RenderPass, RenderQuality
from mss_server.world import state_at_once

SIZES = [(320, 240), (640, 480), (1280, 720), (1920, 1080)]
ENGINES = {
    "workbench (AA off)": (RenderQuality(engine="workbench", samples=1), 9),
    "workbench (AA 8)": (RenderQuality(engine="workbench", samples=8), 5),
    "cycles 4 spp": (RenderQuality(engine="cycles", samples=4), 3),
    "eevee 1 sample": (RenderQuality(engine="eevee", samples=1), 3),
}
RGB = frozenset({RenderPass.RGB})


def machine() -> str:
    return describe("bpy")


def median_ms(samples: list[float]) -> float:
    return statistics.median(samples)


def bench_engines(r: BlenderRenderer, spec, state, cam, sizes, engines) -> None:
    print("\n| engine | size | Blender render call (ms) | our render + readback (ms) | ratio |")
    print("|---|---|---:|---:|---:|")
    for label, (quality, reps) in engines.items():
        for w, h in sizes:
            view = scene_camera_view(spec, cam, state, w, h)
            r.render(view, RGB, quality)  # warm-up: shaders, scene upload
            bare, ours = [], []
            for _ in range(reps):
                bare.append(r.bare_render_ms(view, quality)[0])
                t0 = time.perf_counter()
                r.render(view, RGB, quality)
                ours.append((time.perf_counter() - t0) * 1e3)
            b, o = median_ms(bare), median_ms(ours)
            print(f"| {label} | {w}×{h} | {b:.1f} | {o:.1f} | {o / b:.2f} |", flush=True)


def bench_labels(r: BlenderRenderer, spec, state, cam, sizes) -> None:
    print("\n| label pass | size | render (ms) | readback (ms) |")
    print("|---|---|---:|---:|")
    for passes, label in ((frozenset({RenderPass.INSTANCE, RenderPass.SEMANTIC}), "instance + semantic"), (LABEL_PASSES, "instance + semantic + depth")):
        for w, h in sizes:
            view = scene_camera_view(spec, cam, state, w, h)
            r.render(view, passes, RenderQuality())
            outs = [r.render(view, passes, RenderQuality()).timings_ms for _ in range(9)]
            print(f"| {label} | {w}×{h} | {median_ms([o['label_render'] for o in outs]):.1f} | {median_ms([o['label_readback'] for o in outs]):.2f} |", flush=True)


def bench_readback(r: BlenderRenderer, spec, state, cam, sizes) -> None:
    """What each way of getting the pixels back costs: Blender's write on top of the bare
    render, plus our read into an RGB numpy array."""
    import cv2

    readers = {
        "TARGA_RAW": readback.read_tga_rgb,
        "BMP": lambda p: cv2.cvtColor(cv2.imread(p, cv2.IMREAD_UNCHANGED), cv2.COLOR_BGR2RGB),
        "PNG": lambda p: cv2.cvtColor(cv2.imread(p, cv2.IMREAD_UNCHANGED), cv2.COLOR_BGR2RGB),
    }
    quality = RenderQuality(engine="workbench", samples=1)
    print("\n| file format | size | write (ms, over the bare render) | read to numpy (ms) | total readback (ms) |")
    print("|---|---|---:|---:|---:|")

    for w, h in sizes:
        view = scene_camera_view(spec, cam, state, w, h)
        for fmt, reader in readers.items():
            r.bare_render_ms(view, quality, fmt)
            write, read = [], []
            for _ in range(9):
                bare = r.bare_render_ms(view, quality)[0]
                with_file, path = r.bare_render_ms(view, quality, fmt)
                write.append(with_file - bare)
                t0 = time.perf_counter()
                reader(path)
                read.append((time.perf_counter() - t0) * 1e3)
            wm, rm = median_ms(write), median_ms(read)
            print(f"| {fmt} | {w}×{h} | {wm:.1f} | {rm:.2f} | {wm + rm:.1f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="two sizes, Workbench only")
    args = parser.parse_args()
    spec = scenes.load("test")
    cam = spec.camera("corner")
    sizes = SIZES[:2] if args.quick else SIZES
    engines = {k: v for k, v in ENGINES.items() if k.startswith("workbench")} if args.quick else ENGINES
    with BlenderRenderer() as r:
        r.load_scene(spec)
        state = state_at_once(spec)
        r.set_world_state(state)
        print(f"Machine: {machine()}. Scene `test` ({len(spec.objects)} objects), camera `corner`.")
        bench_engines(r, spec, state, cam, sizes, engines)
        bench_labels(r, spec, state, cam, sizes)
        bench_readback(r, spec, state, cam, sizes[:2] if args.quick else [(640, 480), (1920, 1080)])


if __name__ == "__main__":
    main()
