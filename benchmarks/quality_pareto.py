"""Error against run time: every engine and quality setting against a converged reference.

    .venv/bin/python -m benchmarks.quality_pareto [--size 320x240] [--reference-spp 256]

The same frame (a scene camera, the world at t = 0) is rendered with Workbench (AA off, 8),
Cycles at 1–64 samples with and without OpenImageDenoise, and EEVEE; each is compared with a
Cycles render at many samples (the reference) by PSNR and SSIM (OpenCV's quality module),
and timed (median of Blender's own render call). Prints a Markdown table, Pareto-optimal
rows marked; docs/benchmarks.md explains the presets chosen from it.
"""

from __future__ import annotations

import argparse
import statistics

import cv2
import numpy as np

import scenes
from benchmarks.machine import describe
from mss_server.blender import BlenderRenderer
from mss_server.cameras import scene_camera_view
from mss_server.renderer import RenderPass, RenderQuality
from mss_server.world import state_at_once

RGB = frozenset({RenderPass.RGB})
CANDIDATES = [
    ("workbench, AA off", RenderQuality(engine="workbench", samples=1)),
    ("workbench, AA 8", RenderQuality(engine="workbench", samples=8)),
    *[(f"cycles {n} spp", RenderQuality(engine="cycles", samples=n)) for n in (1, 2, 4, 8, 16, 64)],
    *[(f"cycles {n} spp + denoise", RenderQuality(engine="cycles", samples=n, denoise=True)) for n in (1, 2, 4, 8, 16, 64)],
    ("eevee 1 sample", RenderQuality(engine="eevee", samples=1)),
    ("eevee 16 samples", RenderQuality(engine="eevee", samples=16)),
]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scene", default="city_day")
    parser.add_argument("--camera", default="junction_1")
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--reference-spp", type=int, default=256)
    args = parser.parse_args()
    w, h = map(int, args.size.split("x"))
    spec = scenes.load(args.scene)
    state = state_at_once(spec)
    renderer = BlenderRenderer()
    renderer.load_scene(spec)
    renderer.set_world_state(state)
    view = scene_camera_view(spec, spec.camera(args.camera), state, w, h)
    reference = renderer.render(view, RGB, RenderQuality(engine="cycles", samples=args.reference_spp)).rgb
    rows = []
    for label, quality in CANDIDATES:
        image = renderer.render(view, RGB, quality).rgb  # also the warm-up
        reps = 3 if quality.engine != "eevee" else 2
        ms = statistics.median(renderer.bare_render_ms(view, quality)[0] for _ in range(reps))
        psnr = cv2.PSNR(reference, image)
        ssim = float(np.mean(cv2.quality.QualitySSIM_compute(reference, image)[0][:3]))
        rows.append((label, ms, psnr, ssim))
        print(f"  {label}: {ms:.0f} ms, PSNR {psnr:.1f} dB, SSIM {ssim:.3f}", flush=True)
    renderer.close()
    # Pareto: no other row is both faster and closer (by PSNR).
    pareto = {r[0] for r in rows if not any(o[1] < r[1] and o[2] > r[2] for o in rows)}
    print(f"\nMachine: {describe('bpy')}. Scene `{args.scene}`, camera `{args.camera}`, {w}×{h}; "
          f"reference: Cycles {args.reference_spp} spp.\n")
    print("| setting | ms per frame | PSNR (dB) | SSIM | Pareto |")
    print("|---|---:|---:|---:|:---:|")
    for label, ms, psnr, ssim in sorted(rows, key=lambda r: r[1]):
        print(f"| {label} | {ms:.0f} | {psnr:.1f} | {ssim:.3f} | {'●' if label in pareto else ''} |")


if __name__ == "__main__":
    main()
