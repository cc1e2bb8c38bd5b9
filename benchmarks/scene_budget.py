"""Render budget of each scene: Blender's render time for one of its cameras at 640×480.

    .venv/bin/python -m benchmarks.scene_budget [--cycles]

Budget (issue 13): a hall frame ≤ 60 ms and a city frame ≤ 120 ms with Workbench (the fast
preset, no anti-aliasing), Cycles ≤ 20× that. Prints a Markdown table.
"""

from __future__ import annotations

import argparse

import scenes
from benchmarks import tables
from benchmarks.machine import describe
from mss_server.cameras import scene_camera_view
from mss_server.renderer import RenderPass, RenderQuality
from mss_server.world import state_at_once

CASES = [("eps_lite", "corner_sw", 60), ("eps_full", "corner_sw", 60), ("city_day", "junction_1", 120), ("city_night", "overview", 120)]
BUDGET_MS = {name: budget for name, _, budget in CASES}
CYCLES = {"cycles_4spp_ms": RenderQuality(engine="cycles", samples=4), "cycles_1spp_denoise_ms": RenderQuality(engine="cycles", samples=1, denoise=True)}


def measure(cycles: bool = False, reps: int = 5) -> dict:
    from mss_server.blender import BlenderRenderer  # here, so the tables import without Blender

    rows = []
    with BlenderRenderer() as renderer:
        for name, camera, budget in CASES:
            spec = scenes.load(name)
            state = state_at_once(spec)
            renderer.load_scene(spec)
            renderer.set_world_state(state)
            view = scene_camera_view(spec, spec.camera(camera), state, 640, 480)
            quality = RenderQuality(engine="workbench", samples=1)
            renderer.bare_render_ms(view, quality)
            row = {"scene": name, "camera": camera, "objects": renderer.visible_mesh_objects(), "budget_ms": budget,
                   "workbench_ms": tables.median([renderer.bare_render_ms(view, quality)[0] for _ in range(reps)]),
                   "labels_ms": tables.median([renderer.render(view, frozenset({RenderPass.SEMANTIC}), quality).timings_ms["label_render"]
                                               for _ in range(reps)])}
            if cycles:
                for key, cq in CYCLES.items():
                    renderer.bare_render_ms(view, cq)
                    row[key] = tables.median([renderer.bare_render_ms(view, cq)[0] for _ in range(3)])
                row["cycles_budget_ms"] = 20 * budget
            rows.append(row)
    return {"width_px": 640, "height_px": 480, "repeats": reps, "cycles": cycles, "rows": rows}


COLUMNS = [("scene", "scene", ""), ("camera", "camera", ""), ("objects", "objects", "d"), ("Workbench RGB (ms)", "workbench_ms", ".0f"),
           ("label pass (ms)", "labels_ms", ".0f"), ("budget (ms)", "budget_ms", "d")]
CYCLES_COLUMNS = [("Cycles 4 spp (ms)", "cycles_4spp_ms", ".0f"), ("Cycles 1 spp + denoise (ms)", "cycles_1spp_denoise_ms", ".0f"),
                  ("Cycles budget (ms)", "cycles_budget_ms", "d")]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cycles", action="store_true", help="also Cycles at 4 samples (slow)")
    args = parser.parse_args()
    result = measure(args.cycles)
    print(f"Machine: {describe('bpy')}. 640×480, medians of 5 after a warm-up.\n")
    print(tables.markdown(result["rows"], COLUMNS + (CYCLES_COLUMNS if args.cycles else [])))


if __name__ == "__main__":
    main()
