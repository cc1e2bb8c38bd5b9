"""Cost of Workbench's shadows and cavity at 640×480 in eps_full and city_day, to pick the
defaults per preset (``mss_server.blender.engines.workbench_look``).

    .venv/bin/python -m benchmarks.workbench_look [--reps 5]

The fast preset (no anti-aliasing) must stay within the scene budget
(``benchmarks/scene_budget.py``: eps_full ≤ 60 ms, city_day ≤ 120 ms). Prints a Markdown table
of Blender's render call (medians after a warm-up).
"""

from __future__ import annotations

import argparse

import scenes
from benchmarks import tables
from benchmarks.machine import describe
from benchmarks.scene_budget import BUDGET_MS
from mss_server.cameras import scene_camera_view
from mss_server.renderer import RenderQuality
from mss_server.world import state_at_once

CASES = [("eps_full", "corner_sw"), ("city_day", "junction_1")]


def measure(reps: int = 5, quick: bool = False) -> list[dict]:
    from mss_server.blender import BlenderRenderer, engines

    looks = {
        "flat colours (no textures)": engines.WorkbenchLook(textures=False, planar_shadows=False),
        "plain, no planar shadows": engines.WorkbenchLook(planar_shadows=False),
        "plain": engines.WorkbenchLook(),
        "cavity screen": engines.WorkbenchLook(cavity="SCREEN"),
        "cavity world": engines.WorkbenchLook(cavity="WORLD"),
        "shadows": engines.WorkbenchLook(shadows=True),
        "shadows + cavity screen": engines.WorkbenchLook(shadows=True, cavity="SCREEN"),
    }
    rows = []
    with BlenderRenderer() as renderer:
        for name, camera in CASES:
            spec = scenes.load(name)
            state = state_at_once(spec)
            renderer.load_scene(spec)
            renderer.set_world_state(state)
            view = scene_camera_view(spec, spec.camera(camera), state, 640, 480)
            for samples in (1, 8):
                if samples > 1 and quick:
                    continue
                quality = RenderQuality(engine="workbench", samples=samples)
                renderer.bare_render_ms(view, quality)  # places the camera, warms up
                for look in looks.values():
                    engines.timed_rgb_render_ms(quality, look)  # warm-up
                times: dict[str, list[float]] = {label: [] for label in looks}
                for _ in range(reps):  # interleaved, so a change in the machine's load hits every look alike
                    for label, look in looks.items():
                        times[label].append(engines.timed_rgb_render_ms(quality, look))
                for label, look in looks.items():
                    ms = tables.median(times[label])
                    default = engines.workbench_look(samples) == look
                    rows.append({"scene": name, "camera": camera, "aa_samples": samples, "look": label, "ms": ms,
                                 "budget_ms": BUDGET_MS[name] if samples == 1 else None, "default": "default" if default else ""})
    return rows


COLUMNS = [("scene", "scene", ""), ("camera", "camera", ""), ("AA samples", "aa_samples", "d"), ("look", "look", ""),
           ("render (ms)", "ms", ".0f"), ("budget (ms)", "budget_ms", "d"), ("", "default", "")]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="only without anti-aliasing (the fast preset)")
    args = parser.parse_args()
    rows = measure(args.reps, args.quick)
    print(f"Machine: {describe('bpy')}. 640×480, Workbench RGB, medians of {args.reps} after a warm-up.\n")
    print(tables.markdown(rows, COLUMNS))


if __name__ == "__main__":
    main()
