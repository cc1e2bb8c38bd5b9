"""Encoding cost per frame (raw, JPEG, PNG) on rendered frames, as the server encodes them.

    .venv/bin/python -m benchmarks.encoding
"""

from __future__ import annotations

import statistics
import time

import scenes
from benchmarks.machine import describe
from mss_client.protocol import CameraParams
from mss_server.blender import BlenderRenderer
from mss_server.cameras import scene_camera_view
from mss_server.frames import encode_pass
from mss_server.renderer import RenderPass, RenderQuality
from mss_server.world import state_at_once


def main() -> None:
    spec = scenes.load("city_day")
    state = state_at_once(spec)
    renderer = BlenderRenderer()
    renderer.load_scene(spec)
    renderer.set_world_state(state)
    print(f"Machine: {describe('bpy', 'opencv-contrib-python-headless')}. A rendered city frame (Cycles 4 spp + denoise).\n")
    print("| size | encoding | ms per frame | bytes | vs raw |")
    print("|---|---|---:|---:|---:|")
    for w, h in ((640, 480), (1920, 1080)):
        view = scene_camera_view(spec, spec.camera("junction_1"), state, w, h)
        rgb = renderer.render(view, frozenset({RenderPass.RGB}), RenderQuality(engine="cycles", samples=4, denoise=True)).rgb
        for encoding, params in (("raw", CameraParams(encoding="raw")), ("jpeg q90", CameraParams(encoding="jpeg", jpeg_quality=90)),
                                 ("png level 1", CameraParams(encoding="png", png_level=1)), ("png level 3", CameraParams(encoding="png", png_level=3))):
            times, size = [], 0
            for _ in range(15):
                t0 = time.perf_counter()
                _, data = encode_pass(RenderPass.RGB, rgb, params)
                times.append((time.perf_counter() - t0) * 1e3)
                size = len(data)
            print(f"| {w}×{h} | {encoding} | {statistics.median(times):.2f} | {size:,} | {size / rgb.nbytes:.2f} |", flush=True)
    renderer.close()


if __name__ == "__main__":
    main()
