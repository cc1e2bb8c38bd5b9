"""Blender's own render call against our full path (render + readback), per quality preset and size.

    .venv/bin/python -m benchmarks.render_paths [--quick]

Prints Markdown tables (``mss bench --only render`` puts the same figures in the JSON and
docs/benchmarks.md). Both paths are measured in the same process on the same scene and
camera, alternating, so the ratio is robust to machine noise.
"""

from __future__ import annotations

import argparse
import time

import scenes
from benchmarks import tables
from benchmarks.machine import describe
from mss_server.cameras import scene_camera_view
from mss_server.renderer import LABEL_PASSES, PRESETS, RenderPass, RenderQuality
from mss_server.world import state_at_once

SIZES = [(320, 240), (640, 480), (1280, 720), (1920, 1080)]
QUICK_SIZES = SIZES[:2]
# Repeats per preset (the slow ones fewer), and the sizes each runs at: EEVEE on software GL
# takes 10–20 s a frame whatever the size, so the full run measures it at the two ends only.
REPEATS = {"preview": 9, "workbench": 5, "cycles_fast": 3, "cycles": 2, "eevee": 1}
EEVEE_SIZES = [(320, 240), (1920, 1080)]
RGB = frozenset({RenderPass.RGB})
LABEL_SETS = {"instance + semantic": frozenset({RenderPass.INSTANCE, RenderPass.SEMANTIC}), "instance + semantic + depth": LABEL_PASSES}


def machine() -> str:
    return describe("bpy")


def _timed_ms(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return (time.perf_counter() - t0) * 1e3


def plan(quick: bool) -> list[tuple[str, RenderQuality, int, list[tuple[int, int]]]]:
    """(preset, quality, repeats, sizes) to measure."""
    if quick:  # Workbench at two sizes, Cycles' fast preset at QVGA, no EEVEE (its shaders compile for ~35 s)
        return [("preview", PRESETS["preview"], 5, QUICK_SIZES), ("workbench", PRESETS["workbench"], 3, QUICK_SIZES),
                ("cycles_fast", PRESETS["cycles_fast"], 2, QUICK_SIZES[:1])]
    return [(name, q, REPEATS[name], EEVEE_SIZES if q.engine == "eevee" else SIZES) for name, q in PRESETS.items()]


def engines(r: BlenderRenderer, spec, state, cam, quick: bool) -> list[dict]:
    rows = []
    for preset, quality, reps, sizes in plan(quick):
        for w, h in sizes:
            view = scene_camera_view(spec, cam, state, w, h)
            r.render(view, RGB, quality)  # warm-up: shaders, scene upload
            bare, ours = [], []
            for _ in range(reps):
                bare.append(r.bare_render_ms(view, quality)[0])
                ours.append(_timed_ms(lambda: r.render(view, RGB, quality)))
            b, o = tables.median(bare), tables.median(ours)
            rows.append({"preset": preset, "quality": quality.model_dump(), "width_px": w, "height_px": h, "repeats": reps,
                         "bare_ms": b, "ours_ms": o, "ratio": o / b, "bare_all_ms": bare, "ours_all_ms": ours})
    return rows


def labels(r: BlenderRenderer, spec, state, cam, sizes, reps: int) -> list[dict]:
    rows = []
    for label, passes in LABEL_SETS.items():
        for w, h in sizes:
            view = scene_camera_view(spec, cam, state, w, h)
            r.render(view, passes, RenderQuality())
            outs = [r.render(view, passes, RenderQuality()).timings_ms for _ in range(reps)]
            rows.append({"passes": label, "width_px": w, "height_px": h,
                         "render_ms": tables.median([o["label_render"] for o in outs]),
                         "readback_ms": tables.median([o["label_readback"] for o in outs])})
    return rows


def readback_formats(r: BlenderRenderer, spec, state, cam, sizes, reps: int) -> list[dict]:
    """What each way of getting the pixels back costs: Blender's write on top of the bare
    render, plus our read into an RGB numpy array."""
    import cv2

    def read_cv(p):
        return cv2.cvtColor(cv2.imread(p, cv2.IMREAD_UNCHANGED), cv2.COLOR_BGR2RGB)

    from mss_server.blender import readback

    readers = {"TARGA_RAW": readback.read_tga_rgb, "BMP": read_cv, "PNG": read_cv}
    quality = RenderQuality(engine="workbench", samples=1)
    rows = []
    for w, h in sizes:
        view = scene_camera_view(spec, cam, state, w, h)
        for fmt, reader in readers.items():
            r.bare_render_ms(view, quality, fmt)
            write, read = [], []
            for _ in range(reps):
                bare = r.bare_render_ms(view, quality)[0]
                with_file, path = r.bare_render_ms(view, quality, fmt)
                write.append(with_file - bare)
                read.append(_timed_ms(lambda: reader(path)))
            wm, rm = tables.median(write), tables.median(read)
            rows.append({"format": fmt, "width_px": w, "height_px": h, "write_ms": wm, "read_ms": rm, "total_ms": wm + rm})
    return rows


def measure(quick: bool = False) -> dict:
    from mss_server.blender import BlenderRenderer  # here, so the tables import without Blender

    spec = scenes.load("test")
    cam = spec.camera("corner")
    sizes = QUICK_SIZES if quick else SIZES
    with BlenderRenderer() as r:
        r.load_scene(spec)
        state = state_at_once(spec)
        r.set_world_state(state)
        return {
            "scene": "test", "camera": "corner", "objects": len(spec.objects),
            "engines": engines(r, spec, state, cam, quick),
            "labels": labels(r, spec, state, cam, sizes, 5 if quick else 9),
            "readback": readback_formats(r, spec, state, cam, sizes if quick else [(640, 480), (1920, 1080)], 5 if quick else 9),
        }


ENGINE_COLUMNS = [("preset", "preset", ""), ("quality", lambda r: quality_label(r["quality"]), ""), ("size", tables.size, ""),
                  ("Blender render call (ms)", "bare_ms", ".1f"), ("our render + readback (ms)", "ours_ms", ".1f"), ("ratio", "ratio", ".2f")]
LABEL_COLUMNS = [("label pass", "passes", ""), ("size", tables.size, ""), ("render (ms)", "render_ms", ".1f"), ("readback (ms)", "readback_ms", ".2f")]
READBACK_COLUMNS = [("file format", "format", ""), ("size", tables.size, ""), ("write (ms, over the bare render)", "write_ms", ".1f"),
                    ("read to numpy (ms)", "read_ms", ".2f"), ("total readback (ms)", "total_ms", ".1f")]


def quality_label(q: dict) -> str:
    if q["engine"] == "workbench":
        return "Workbench, AA off" if q["samples"] == 1 else f"Workbench, AA {q['samples']}"
    if q["engine"] == "cycles":
        return f"Cycles {q['samples']} spp" + (" + denoise" if q.get("denoise") else "")
    return f"EEVEE {q['samples']} sample{'s' if q['samples'] > 1 else ''}"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="two sizes, Workbench and Cycles' fast preset only")
    args = parser.parse_args()
    result = measure(args.quick)
    print(f"Machine: {machine()}. Scene `test` ({result['objects']} objects), camera `corner`.\n")
    for rows, columns in ((result["engines"], ENGINE_COLUMNS), (result["labels"], LABEL_COLUMNS), (result["readback"], READBACK_COLUMNS)):
        print(tables.markdown(rows, columns) + "\n")


if __name__ == "__main__":
    main()
