"""What people cost: the hall and the street rendered with no people, with the old box people
(the ``person`` template: seven boxes and a sphere) and with the procedural people, in one
Blender session, interleaved — so the ratios hold on a busy machine.

    .venv/bin/python -m benchmarks.people_cost [--reps 5] [--json out.json]

Rows: eps_full (corner_sw) with its 60 and with 200 people, city_day (junction_1) with 40 and
150 pedestrians, each at 30 s; Workbench without anti-aliasing at 640×480 (the scene-budget
setting). Also the per-tick cost of posing (world → Blender) and of ground truth.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from benchmarks.scene_budget import dense_spec
from mss_server.cameras import scene_camera_view
from mss_server.ground_truth import GroundTruth
from mss_server.renderer import RenderPass, RenderQuality
from mss_server.world import EntityState, World, WorldState

CASES = [("eps_full", "corner_sw", 60), ("eps_full", "corner_sw", 200), ("city_day", "junction_1", 40), ("city_day", "junction_1", 150)]


def _variant(state: WorldState, kind: str) -> WorldState:
    """The same world with its people removed, or drawn by the box template."""
    entities = {}
    for name, e in state.entities.items():
        if e.class_name != "person":
            entities[name] = e
        elif kind == "boxes":
            entities[name] = EntityState(e.name, e.instance_id, e.class_name, e.world_from_entity, e.velocity_mps, template="person")
        elif kind == "people":
            entities[name] = e
    return WorldState(tick=state.tick, sim_time_s=state.sim_time_s, entities=entities, signals=state.signals)


def measure(reps: int = 5) -> dict:
    from mss_server.blender import BlenderRenderer

    rows = []
    quality = RenderQuality(engine="workbench", samples=1)
    with BlenderRenderer() as renderer:
        for scene, camera, people in CASES:
            spec = dense_spec(scene, people)
            world = World(spec)
            try:
                state = world.state_at(0, 30.0)
                later = world.state_at(1, 30.1)
            finally:
                world.close()
            renderer.load_scene(spec)
            view = scene_camera_view(spec, spec.camera(camera), state, 640, 480)
            times = {k: [] for k in ("none", "boxes", "people")}
            for kind in times:  # build every variant's objects once before timing
                renderer.set_world_state(_variant(state, kind))
                renderer.bare_render_ms(view, quality)
            for _ in range(reps):
                for kind in times:
                    renderer.set_world_state(_variant(state, kind))
                    times[kind].append(renderer.bare_render_ms(view, quality)[0])
            renderer.set_world_state(state)
            t0 = time.perf_counter()
            renderer.set_world_state(later)  # every person re-posed
            pose_ms = (time.perf_counter() - t0) * 1e3
            labels = renderer.render(view, frozenset({RenderPass.INSTANCE}), quality)
            instance, coarse = labels.instance, labels.coarse_ids
            gt_ms = {}
            for kind in ("boxes", "people"):
                gt = GroundTruth(spec)
                s = _variant(later, kind)
                gt.objects(view, s, instance, coarse)
                t0 = time.perf_counter()
                gt.objects(view, WorldState(s.tick + 1, s.sim_time_s, s.entities, s.signals), instance, coarse)
                gt_ms[kind] = (time.perf_counter() - t0) * 1e3
            med = {k: statistics.median(v) for k, v in times.items()}
            row = {"scene": scene, "camera": camera, "people": sum(e.class_name == "person" for e in state.entities.values()),
                   "none_ms": med["none"], "boxes_ms": med["boxes"], "people_ms": med["people"],
                   "people_over_boxes": med["people"] / med["boxes"], "people_share": (med["people"] - med["none"]) / med["people"],
                   "pose_tick_ms": pose_ms, "gt_boxes_ms": gt_ms["boxes"], "gt_people_ms": gt_ms["people"]}
            rows.append(row)
            print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}), flush=True)
    return {"width_px": 640, "height_px": 480, "repeats": reps, "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--json")
    args = parser.parse_args()
    result = measure(args.reps)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
