"""Error against run time: every engine and quality setting against a converged reference.

    .venv/bin/python -m benchmarks.quality_pareto [--quick] [--size 320x240] [--reference-spp 256]

The same frame (a scene camera, the world at t = 0) is rendered with Workbench (AA off, 8),
Cycles at 1–64 samples with and without OpenImageDenoise, and EEVEE; each is compared with a
Cycles render at many samples (the reference) by PSNR and SSIM (OpenCV's quality module),
and timed (median of Blender's own render call). Pareto-optimal rows are marked;
docs/benchmarks.md explains the presets chosen from it.
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

import scenes
from benchmarks import tables
from benchmarks.machine import describe
from mss_server.cameras import scene_camera_view
from mss_server.renderer import PRESETS, RenderPass, RenderQuality
from mss_server.world import state_at_once

RGB = frozenset({RenderPass.RGB})
SAMPLES = (1, 2, 4, 8, 16, 64)
CANDIDATES = [
    ("workbench, AA off", RenderQuality(engine="workbench", samples=1)),
    ("workbench, AA 8", RenderQuality(engine="workbench", samples=8)),
    *[(f"cycles {n} spp", RenderQuality(engine="cycles", samples=n)) for n in SAMPLES],
    *[(f"cycles {n} spp + denoise", RenderQuality(engine="cycles", samples=n, denoise=True)) for n in SAMPLES],
    ("eevee 1 sample", RenderQuality(engine="eevee", samples=1)),
    ("eevee 16 samples", RenderQuality(engine="eevee", samples=16)),
]
# The stiff case: the enclosed, lamp-lit hall, where every path bounces (~4× the city's cost
# per sample); fewer settings, a 128-spp reference and one timing each, so the full run stays
# within its time.
STIFF = ("eps_lite", "corner_sw")
STIFF_REFERENCE_SPP = 128
STIFF_CANDIDATES = [(k, q) for k, q in CANDIDATES if q.engine == "workbench" and q.samples == 1
                    or q.engine == "cycles" and (q.samples in (1, 4, 16) and q.denoise or q.samples == 4)]


def psnr_ssim(reference: np.ndarray, image: np.ndarray) -> tuple[float, float]:
    """PSNR (dB) over all channels, SSIM averaged over R, G, B (OpenCV's quality module)."""
    return float(cv2.PSNR(reference, image)), float(np.mean(cv2.quality.QualitySSIM_compute(reference, image)[0][:3]))


def pareto_front(rows: list[dict]) -> set[str]:
    """Settings that no other is both faster than and closer to the reference (by PSNR)."""
    return {r["setting"] for r in rows if not any(o["ms"] < r["ms"] and o["psnr_db"] > r["psnr_db"] for o in rows)}


def measure(quick: bool = False, scene: str = "city_day", camera: str = "junction_1", size: tuple[int, int] | None = None,
            reference_spp: int | None = None, candidates: list | None = None, repeats: int | None = None) -> dict:
    """Quick: 160×120, a 128-spp reference, up to 16 spp, no EEVEE (its first frame compiles
    shaders for ~35 s), one timing each. Full: 320×240 against 256 spp, the median of 2 (1 for
    EEVEE, which is measured at its preset's 16 samples only: 10+ s a frame on software GL)."""
    w, h = size or ((160, 120) if quick else (320, 240))
    reference_spp = reference_spp or (128 if quick else 256)
    # Cycles is deterministic: a candidate with the reference's samples would be the reference.
    from mss_server.blender import BlenderRenderer  # here, so the tables import without Blender

    candidates = [(k, q) for k, q in (candidates or CANDIDATES) if not (quick and (q.engine == "eevee" or q.samples > 16))
                  and not (q.engine == "eevee" and q.samples == 1) and not (q.engine == "cycles" and q.samples >= reference_spp)]
    spec = scenes.load(scene)
    state = state_at_once(spec)
    rows = []
    with BlenderRenderer() as renderer:
        renderer.load_scene(spec)
        renderer.set_world_state(state)
        view = scene_camera_view(spec, spec.camera(camera), state, w, h)
        reference = renderer.render(view, RGB, RenderQuality(engine="cycles", samples=reference_spp)).rgb
        for label, quality in candidates:
            image = renderer.render(view, RGB, quality).rgb  # also the warm-up
            reps = repeats or (1 if quick or quality.engine == "eevee" else 2)
            times = [renderer.bare_render_ms(view, quality)[0] for _ in range(reps)]
            psnr, ssim = psnr_ssim(reference, image)
            rows.append({"setting": label, "quality": quality.model_dump(), "ms": tables.median(times), "psnr_db": psnr, "ssim": ssim, "repeats": reps})
    front = pareto_front(rows)
    for r in rows:
        r["pareto"] = r["setting"] in front
        r["presets"] = [name for name, q in PRESETS.items() if q.model_dump() == r["quality"]]
    rows.sort(key=lambda r: r["ms"])
    return {"scene": scene, "camera": camera, "width_px": w, "height_px": h, "reference_spp": reference_spp, "rows": rows}


COLUMNS = [("setting", "setting", ""), ("preset", lambda r: ", ".join(r.get("presets", [])), ""), ("ms per frame", "ms", ".0f"),
           ("PSNR (dB)", "psnr_db", ".1f"), ("SSIM", "ssim", ".3f"), ("Pareto", lambda r: "●" if r["pareto"] else "", "")]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--scene", default="city_day")
    parser.add_argument("--camera", default="junction_1")
    parser.add_argument("--size", help="WxH (default 320x240, quick 160x120)")
    parser.add_argument("--reference-spp", type=int)
    args = parser.parse_args()
    size = tuple(map(int, args.size.split("x"))) if args.size else None
    result = measure(args.quick, args.scene, args.camera, size, args.reference_spp)
    print(f"Machine: {describe('bpy')}. Scene `{result['scene']}`, camera `{result['camera']}`, "
          f"{result['width_px']}×{result['height_px']}; reference: Cycles {result['reference_spp']} spp.\n")
    print(tables.markdown(result["rows"], COLUMNS))


if __name__ == "__main__":
    main()
