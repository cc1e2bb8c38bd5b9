"""Render budget of each scene: Blender's render time for one of its cameras at 640×480.

    .venv/bin/python -m benchmarks.scene_budget [--cycles]

Budget (issue: scenes): a hall frame ≤ 50 ms and a city frame ≤ 100 ms with Workbench, ≤ 1 s
and ≤ 2 s with Cycles at 4 samples. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import statistics

import scenes
from benchmarks.render_paths import machine  # one machine line for all results
from mss_server.blender import BlenderRenderer
from mss_server.cameras import scene_camera_view
from mss_server.renderer import RenderPass, RenderQuality
from mss_server.world import state_at_once

CASES = [("eps_lite", "corner_sw", 50), ("eps_full", "corner_sw", 50), ("city_day", "junction_1", 100), ("city_night", "overview", 100)]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cycles", action="store_true", help="also Cycles at 4 samples (slow)")
    args = parser.parse_args()
    print(f"Machine: {machine()}. 640×480, medians of 5 after a warm-up.\n")
    print("| scene | camera | objects | Workbench RGB (ms) | label pass (ms) | budget (ms) |" + (" Cycles 4 spp (ms) | Cycles 1 spp + denoise (ms) | budget (ms) |" if args.cycles else ""))
    print("|---|---|---:|---:|---:|---:|" + ("---:|---:|---:|" if args.cycles else ""))
    renderer = BlenderRenderer()
    for name, camera, budget in CASES:
        spec = scenes.load(name)
        state = state_at_once(spec)
        renderer.load_scene(spec)
        renderer.set_world_state(state)
        objects = renderer.visible_mesh_objects()
        view = scene_camera_view(spec, spec.camera(camera), state, 640, 480)
        quality = RenderQuality(engine="workbench", samples=1)
        renderer.bare_render_ms(view, quality)
        rgb = statistics.median(renderer.bare_render_ms(view, quality)[0] for _ in range(5))
        labels = statistics.median(renderer.render(view, frozenset({RenderPass.SEMANTIC}), quality).timings_ms["label_render"] for _ in range(5))
        row = f"| {name} | {camera} | {objects} | {rgb:.0f} | {labels:.0f} | {budget} |"
        if args.cycles:
            for cq in (RenderQuality(engine="cycles", samples=4), RenderQuality(engine="cycles", samples=1, denoise=True)):
                renderer.bare_render_ms(view, cq)
                row += f" {statistics.median(renderer.bare_render_ms(view, cq)[0] for _ in range(3)):.0f} |"
            row += f" {20 * budget} |"
        print(row, flush=True)
    renderer.close()


if __name__ == "__main__":
    main()
