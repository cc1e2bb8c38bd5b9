"""Exposure of every scene camera: mean luminance and clipped-pixel fraction of the RGB pass.

    .venv/bin/python -m benchmarks.exposure [--scenes eps_full,city_day] [--quality cycles_fast]
                                            [--width 160 --height 120] [--views FILE.png]

Luminance is Rec. 709 luma of the 8-bit sRGB output (0–255); a pixel is clipped when any
channel is ≥ 254. Issue 13 asks for ≤ 2 % clipped pixels in every scene camera by day; the
scenes' ``Lighting.exposure_ev`` sets the Cycles/EEVEE exposure (AgX view transform).
Prints a Markdown table; ``--views`` writes a contact sheet of the views.
"""

from __future__ import annotations

import argparse

import numpy as np

import scenes
from benchmarks import tables
from benchmarks.machine import describe
from mss_server.cameras import scene_camera_view
from mss_server.render_job import through_sensor
from mss_server.renderer import PRESETS, RenderPass
from mss_server.world import state_at_once

CLIP_LEVEL = 254
DAY_CLIP_LIMIT = 0.02


def luminance_stats(rgb: np.ndarray) -> tuple[float, float]:
    """(mean Rec. 709 luma, fraction of pixels with a channel at or above CLIP_LEVEL) of an
    H×W×3 uint8 RGB image."""
    x = rgb.astype(np.float64)
    luma = 0.2126 * x[..., 0] + 0.7152 * x[..., 1] + 0.0722 * x[..., 2]
    return float(luma.mean()), float((rgb >= CLIP_LEVEL).any(axis=-1).mean())


def measure(scene_names: list[str], quality: str, width_px: int, height_px: int):
    from mss_server.blender import BlenderRenderer  # only when measuring

    rows, views = [], []
    with BlenderRenderer() as renderer:
        for name in scene_names:
            spec = scenes.load(name)
            state = state_at_once(spec)
            renderer.load_scene(spec)
            renderer.set_world_state(state)
            for cam in spec.cameras:
                view = scene_camera_view(spec, cam, state, width_px, height_px)
                rgb = through_sensor(cam, renderer.render(view, frozenset({RenderPass.RGB}), PRESETS[quality]).rgb, state)
                mean, clipped = luminance_stats(rgb)
                night = spec.lighting.night
                rows.append({"scene": name, "camera": cam.name, "exposure_ev": spec.lighting.exposure_ev, "mean_luma": mean,
                             "clipped_pct": 100 * clipped,
                             "ok": "night" if night else ("yes" if clipped <= DAY_CLIP_LIMIT else "NO")})
                views.append((f"{name}/{cam.name}", rgb))
    return rows, views


COLUMNS = [("scene", "scene", ""), ("camera", "camera", ""), ("exposure (EV)", "exposure_ev", ".1f"),
           ("mean luma (0–255)", "mean_luma", ".0f"), ("clipped (%)", "clipped_pct", ".2f"), ("≤ 2 % by day", "ok", "")]


def contact_sheet(views, columns: int = 4) -> np.ndarray:
    import cv2

    h, w = views[0][1].shape[:2]
    tiles = []
    for label, rgb in views:
        tile = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR).copy()
        cv2.putText(tile, label, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 255), 1)
        tiles.append(tile)
    tiles += [np.zeros_like(tiles[0])] * (-len(tiles) % columns)
    return np.vstack([np.hstack(tiles[i:i + columns]) for i in range(0, len(tiles), columns)])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", default="eps_lite,eps_full,city_day,city_night")
    parser.add_argument("--quality", default="cycles_fast", choices=sorted(PRESETS))
    parser.add_argument("--width", type=int, default=160)
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--views", help="write a contact sheet of the views to this PNG")
    args = parser.parse_args()
    rows, views = measure(args.scenes.split(","), args.quality, args.width, args.height)
    print(f"Machine: {describe('bpy')}. {args.quality}, {args.width}×{args.height}, the world at t = 0.\n")
    print(tables.markdown(rows, COLUMNS))
    if args.views:
        import cv2

        cv2.imwrite(args.views, contact_sheet(views))


if __name__ == "__main__":
    main()
