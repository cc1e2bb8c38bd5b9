"""Encoding cost per frame (raw, JPEG, PNG) on rendered frames, as the server encodes them.

    .venv/bin/python -m benchmarks.encoding [--quick]
"""

from __future__ import annotations

import argparse
import time

import scenes
from benchmarks import tables
from benchmarks.machine import describe
from mss_client.protocol import CameraParams
from mss_server.cameras import scene_camera_view
from mss_server.frames import encode_pass
from mss_server.renderer import PRESETS, RenderPass
from mss_server.world import state_at_once

ENCODINGS = {
    "raw": CameraParams(encoding="raw"),
    "jpeg q90": CameraParams(encoding="jpeg", jpeg_quality=90),
    "png level 1": CameraParams(encoding="png", png_level=1),
    "png level 3": CameraParams(encoding="png", png_level=3),
}
SCENE, CAMERA, PRESET = "city_day", "junction_1", "cycles_fast"  # a realistic, textured frame


def measure(quick: bool = False) -> dict:
    from mss_server.blender import BlenderRenderer  # here, so the tables import without Blender

    sizes = [(320, 240), (640, 480)] if quick else [(320, 240), (640, 480), (1280, 720), (1920, 1080)]
    reps = 7 if quick else 15
    spec = scenes.load(SCENE)
    state = state_at_once(spec)
    rows = []
    with BlenderRenderer() as renderer:
        renderer.load_scene(spec)
        renderer.set_world_state(state)
        for w, h in sizes:
            view = scene_camera_view(spec, spec.camera(CAMERA), state, w, h)
            rgb = renderer.render(view, frozenset({RenderPass.RGB}), PRESETS[PRESET]).rgb
            for encoding, params in ENCODINGS.items():
                encode_pass(RenderPass.RGB, rgb, params)  # warm-up (OpenCV's first call loads its codec)
                times, size = [], 0
                for _ in range(reps):
                    t0 = time.perf_counter()
                    _, data = encode_pass(RenderPass.RGB, rgb, params)
                    times.append((time.perf_counter() - t0) * 1e3)
                    size = len(data)
                rows.append({"width_px": w, "height_px": h, "encoding": encoding, "ms": tables.median(times), "bytes": size,
                             "vs_raw": size / rgb.nbytes, "repeats": reps})
    return {"scene": SCENE, "camera": CAMERA, "preset": PRESET, "rows": rows}


COLUMNS = [("size", tables.size, ""), ("encoding", "encoding", ""), ("ms per frame", "ms", ".2f"), ("bytes", "bytes", ","), ("vs raw", "vs_raw", ".2f")]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="QVGA and VGA only")
    args = parser.parse_args()
    result = measure(args.quick)
    print(f"Machine: {describe('bpy', 'opencv-contrib-python-headless')}. A rendered city frame ({PRESET}).\n")
    print(tables.markdown(result["rows"], COLUMNS))


if __name__ == "__main__":
    main()
