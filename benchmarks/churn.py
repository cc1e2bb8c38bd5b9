"""Camera churn: create a camera, render a frame every N cycles, delete it, many times;
resident memory along the way and Blender data blocks before and after.

    .venv/bin/python -m benchmarks.churn [--cycles 5000] [--render-every 1] [--warmup 600]
        [--passes rgb,semantic,depth] [--size 16x16] [--ground-truth] [--every 250] [--seconds S]
        [--malloc-trim]

Memory is sampled every ``--every`` cycles so the warm-up can be read off the curve: growth is
reported from the sample at ``--warmup`` cycles (the point after which the allocator's pools and
Blender's bounded caches are full) to the end. ``--seconds`` stops early (the cycles run are
reported), for a shared machine. ``--malloc-trim`` also samples after giving the C heap's free
pages back (what `mss serve` does every 30 s): memory in use, apart from what the allocator
keeps after frees.
"""

from __future__ import annotations

import argparse
import gc
import time

import scenes
from benchmarks.machine import describe
from mss_client import protocol as p
from mss_server.publisher import Publisher
from mss_server.server import release_free_memory
from mss_server.service import Service, ServiceSettings


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024


def _size(text: str) -> tuple[int, int]:
    width, _, height = text.partition("x")
    return int(width), int(height)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cycles", type=int, default=5000)
    parser.add_argument("--render-every", type=int, default=1, help="request a frame every N cycles (0: never)")
    parser.add_argument("--warmup", type=int, default=600, help="cycles before the reference sample")
    parser.add_argument("--every", type=int, default=250, help="sample memory every N cycles")
    parser.add_argument("--passes", default="rgb")
    parser.add_argument("--size", type=_size, default=(16, 16), help="WIDTHxHEIGHT in pixels")
    parser.add_argument("--ground-truth", action="store_true", help="per-object ground truth (instance pass)")
    parser.add_argument("--seconds", type=float, default=None, help="stop after this long")
    parser.add_argument("--malloc-trim", action="store_true",
                        help="at each sample also give the heap's free pages back (release_free_memory, as mss serve does "
                             "every 30 s) and sample again")
    args = parser.parse_args(argv)
    if args.cycles < 1 or args.render_every < 0 or args.warmup < 0 or args.every < 1:
        parser.error("--cycles and --every must be ≥ 1, --render-every and --warmup ≥ 0")
    from mss_server.blender import BlenderRenderer  # here: the module imports without Blender

    renderer = BlenderRenderer()
    spec = scenes.load("test")
    renderer.load_scene(spec)
    svc = Service(spec, renderer, Publisher(None, None, threaded=False), ServiceSettings(mode="on_demand"), 0.0)
    ids = iter(range(1, 10**9))
    width_px, height_px = args.size
    passes = args.passes.split(",")

    def call(request):
        return svc.handle("churn", request.model_copy(update={"id": next(ids)}).model_dump_json().encode(), 0.0)

    def cycle(k: int) -> None:
        call(p.CreateCamera(id=0, camera=p.CameraSpec(name=f"c{k}", width_px=width_px, height_px=height_px, fps=30,
                                                      passes=passes, ground_truth=args.ground_truth)))
        if args.render_every and k % args.render_every == 0:
            call(p.RequestFrame(id=0))
        call(p.DeleteCamera(id=0, name=f"c{k}"))

    trim_ms: list[float] = []

    def sample() -> tuple[float, float | None]:
        gc.collect()
        rss = rss_mib()
        if not args.malloc_trim:
            return rss, None
        t0 = time.perf_counter()
        release_free_memory()
        trim_ms.append((time.perf_counter() - t0) * 1e3)
        return rss, rss_mib()

    first = sample()
    start = first[0], renderer.blender_data_blocks()
    samples: list[tuple[int, float, float | None]] = [(0, *first)]
    t0 = time.monotonic()
    done = 0
    for k in range(args.cycles):
        cycle(k)
        done = k + 1
        if done % args.every == 0 or done == args.warmup:
            samples.append((done, *sample()))
        if args.seconds is not None and time.monotonic() - t0 > args.seconds:
            break
    if samples[-1][0] != done:
        samples.append((done, *sample()))
    end = samples[-1][1], renderer.blender_data_blocks()
    elapsed_s = time.monotonic() - t0
    renders = sum(1 for k in range(done) if args.render_every and k % args.render_every == 0)
    print(f"Machine: {describe('bpy')}. {done} cycles of create camera → "
          f"{'render one frame (' + f'{width_px}×{height_px}, {args.passes}' + ('' if not args.ground_truth else ', ground truth') + ')' if args.render_every else 'no render'}"
          f"{'' if args.render_every in (0, 1) else f' every {args.render_every} cycles'} → delete"
          f" ({renders} frames, {elapsed_s:.0f} s).\n")
    print("| cycles | resident memory (MiB) |" + (" after malloc_trim (MiB) |" if args.malloc_trim else ""))
    print("|---:|---:|" + ("---:|" if args.malloc_trim else ""))
    for k, rss, trimmed in samples:
        print(f"| {k} | {rss:.1f} |" + (f" {trimmed:.1f} |" if trimmed is not None else ""))
    print("\n| | Blender objects | cameras | meshes | materials |")
    print("|---|---:|---:|---:|---:|")
    for label, (_, blocks) in (("start", start), ("end", end)):
        print(f"| {label} | {blocks['objects']} | {blocks['cameras']} | {blocks['meshes']} | {blocks['materials']} |")
    warm = next((s for s in samples if s[0] >= args.warmup), samples[-1])
    print(f"\nChange in resident memory from cycle 0: {100 * (end[0] - start[0]) / start[0]:+.2f} %; "
          f"from the warm point (cycle {warm[0]}, {warm[1]:.1f} MiB) to the end (cycle {done}): "
          f"{100 * (end[0] - warm[1]) / warm[1]:+.2f} %")
    if args.malloc_trim:
        print(f"After malloc_trim, from the warm point ({warm[2]:.1f} MiB) to the end ({samples[-1][2]:.1f} MiB): "
              f"{100 * (samples[-1][2] - warm[2]) / warm[2]:+.2f} %; a trim took {sorted(trim_ms)[len(trim_ms) // 2]:.1f} ms "
              f"(median; max {max(trim_ms):.1f} ms)")
    renderer.close()


if __name__ == "__main__":
    main()
