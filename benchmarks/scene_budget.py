"""Render budget of each scene: Blender's render time for one of its cameras at 640×480.

    .venv/bin/python -m benchmarks.scene_budget [--cycles] [--dense] [--compare]

Budget (issue 13): a hall frame ≤ 60 ms and a city frame ≤ 120 ms with Workbench (the fast
preset, no anti-aliasing), Cycles ≤ 20× that. Prints a Markdown table. ``--compare`` also
times each frame with every entity given to Blender at full detail (no frustum culling, no
level of detail: the code before both) and culled but with far people at full detail (no
PeoplePool.level_of_detail), interleaved with the normal call, so the three share the load.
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
# The people issue's densities: the full hall with 200 people, the city with 150 pedestrians,
# each seen after 30 s (when the hall has filled), budgets × 1.5.
DENSE_CASES = [("eps_full", "corner_sw", 90, 200), ("city_day", "junction_1", 180, 150)]


def dense_spec(name: str, people: int):
    """The scene with ``people`` walkers: the hall's crowd, or the city's pedestrians."""
    spec = scenes.load(name)
    if spec.crowd is not None:
        return spec.model_copy(update={"crowd": spec.crowd.model_copy(update={"agents": people})})
    return spec.model_copy(update={"traffic": spec.traffic.model_copy(update={"pedestrians": people})})
CYCLES = {"cycles_4spp_ms": RenderQuality(engine="cycles", samples=4), "cycles_1spp_denoise_ms": RenderQuality(engine="cycles", samples=1, denoise=True)}


def measure(cycles: bool = False, reps: int = 5, dense: bool = False, compare: bool = False, only: set[str] | None = None) -> dict:
    from mss_server.blender import BlenderRenderer  # here, so the tables import without Blender

    rows = []
    cases = [(n, c, b, None) for n, c, b in CASES] + (DENSE_CASES if dense else [])
    cases = [case for case in cases if only is None or case[0] in only]
    with BlenderRenderer() as renderer:
        for name, camera, budget, people in cases:
            spec = scenes.load(name) if people is None else dense_spec(name, people)
            state = state_at_once(spec) if people is None else state_at_once(spec, sim_time_s=30.0)
            renderer.load_scene(spec)
            renderer.set_world_state(state)
            view = scene_camera_view(spec, spec.camera(camera), state, 640, 480)
            quality = RenderQuality(engine="workbench", samples=1)
            renderer.bare_render_ms(view, quality)
            row = {"scene": name, "camera": camera, "people": sum(e.class_name == "person" for e in state.entities.values()), "objects": renderer.visible_mesh_objects(), "budget_ms": budget}
            if compare:  # every entity at full detail / culled / culled and far people coarse (the default)
                variants = {"full_detail_ms": (False, False), "culled_ms": (True, False), "workbench_ms": (True, True)}
                times = {k: [] for k in variants}
                for key, (on, lod) in variants.items():
                    renderer.set_culling(on, lod)
                    renderer.bare_render_ms(view, quality)
                for _ in range(reps):
                    for key, (on, lod) in variants.items():
                        renderer.set_culling(on, lod)
                        times[key].append(renderer.bare_render_ms(view, quality)[0])
                renderer.set_culling(True)
                row.update({key: tables.median(t) for key, t in times.items()})
            else:
                row["workbench_ms"] = tables.median([renderer.bare_render_ms(view, quality)[0] for _ in range(reps)])
            row["labels_ms"] = tables.median([renderer.render(view, frozenset({RenderPass.SEMANTIC}), quality).timings_ms["label_render"]
                                              for _ in range(reps)])
            if cycles:
                for key, cq in CYCLES.items():
                    renderer.bare_render_ms(view, cq)
                    row[key] = tables.median([renderer.bare_render_ms(view, cq)[0] for _ in range(3)])
                row["cycles_budget_ms"] = 20 * budget
            rows.append(row)
    return {"width_px": 640, "height_px": 480, "repeats": reps, "cycles": cycles, "compare": compare, "rows": rows}


COLUMNS = [("scene", "scene", ""), ("camera", "camera", ""), ("people", "people", "d"), ("objects", "objects", "d"), ("Workbench RGB (ms)", "workbench_ms", ".0f"),
           ("label pass (ms)", "labels_ms", ".0f"), ("budget (ms)", "budget_ms", "d")]
COMPARE_COLUMNS = [("every entity, full detail (ms)", "full_detail_ms", ".0f"), ("culled, far people at full detail (ms)", "culled_ms", ".0f")]
CYCLES_COLUMNS = [("Cycles 4 spp (ms)", "cycles_4spp_ms", ".0f"), ("Cycles 1 spp + denoise (ms)", "cycles_1spp_denoise_ms", ".0f"),
                  ("Cycles budget (ms)", "cycles_budget_ms", "d")]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cycles", action="store_true", help="also Cycles at 4 samples (slow)")
    parser.add_argument("--dense", action="store_true", help="also the hall with 200 people and the city with 150 pedestrians")
    parser.add_argument("--compare", action="store_true", help="also every entity drawn at full detail, interleaved")
    parser.add_argument("--only", help="comma-separated scene names (default: all)")
    args = parser.parse_args()
    result = measure(args.cycles, dense=args.dense, compare=args.compare, only=set(args.only.split(",")) if args.only else None)
    print(f"Machine: {describe('bpy')}. 640×480, medians of 5 after a warm-up.\n")
    print(tables.markdown(result["rows"], COLUMNS + (COMPARE_COLUMNS if args.compare else []) + (CYCLES_COLUMNS if args.cycles else [])))


if __name__ == "__main__":
    main()
