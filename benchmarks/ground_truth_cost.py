"""What per-object ground truth costs a frame, and how well its silhouettes agree with Blender.

    .venv/bin/python -m benchmarks.ground_truth_cost [--quick]

Cost, per camera at 640×480 (Workbench preview RGB): a frame without ground truth renders the
RGB pass; with it the instance pass is rendered too (unless the client asked for it, or for
semantic or depth, which come from the same label render) and
:class:`~mss_server.ground_truth.GroundTruth` computes the objects. Medians of interleaved
repeats after a warm-up; the computation's CPU time too (numpy here is single-threaded, so
it is what the wall time would be on an idle machine).

Agreement: each entity template alone in an empty scene, seen from random poses (some cut by
the near plane): Blender's instance mask against the rasterised silhouette, pixel by pixel.
"""

from __future__ import annotations

import argparse
import math
import os
import time

from typing import TYPE_CHECKING

import numpy as np

import scenes
from benchmarks import tables
from benchmarks.render_paths import machine
from mss_client import geometry
from mss_server.cameras import scene_camera_view

if TYPE_CHECKING:
    from mss_server.blender import BlenderRenderer
from mss_server.ground_truth import GroundTruth
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import EntityState, WorldState, state_at_once
from scenes import templates
from scenes.spec import SceneEntity, SceneSpec

CASES = [("test", 2.0, ["corner", "street", "top"]), ("city_day", 60.0, ["junction_1", "street_level", "avenue", "overview"])]
RGB = frozenset({RenderPass.RGB})
RGB_AND_INSTANCE = frozenset({RenderPass.RGB, RenderPass.INSTANCE})


def _ms(fn) -> tuple[float, object]:
    t0 = time.perf_counter()
    value = fn()
    return (time.perf_counter() - t0) * 1e3, value


def cost(renderer: BlenderRenderer, reps: int) -> list[dict]:
    rows = []
    quality = RenderQuality(engine="workbench", samples=1)
    for scene, sim_time_s, cameras in CASES:
        spec = scenes.load(scene)
        state = state_at_once(spec, sim_time_s)
        renderer.load_scene(spec)
        renderer.set_world_state(state)
        gt = GroundTruth(spec)
        for name in cameras:
            view = scene_camera_view(spec, spec.camera(name), state, 640, 480)
            renderer.render(view, RGB_AND_INSTANCE, quality)  # warm-up
            plain, both, truth, truth_cpu = [], [], [], []
            for _ in range(reps):  # interleaved, so a change in the machine's load hits both alike
                plain.append(_ms(lambda: renderer.render(view, RGB, quality))[0])
                ms, out = _ms(lambda: renderer.render(view, RGB_AND_INSTANCE, quality))
                both.append(ms)
                gt._state_key = None  # the posed models are computed once per tick: count them in every frame
                cpu0 = time.process_time()
                ms, objects = _ms(lambda: gt.objects(view, state, out.instance, out.coarse_ids))
                truth_cpu.append((time.process_time() - cpu0) * 1e3)
                truth.append(ms)
            row = {"scene": scene, "camera": name, "entities": len(state.entities), "objects": len(objects),
                   "visible": sum(o.visible_px > 0 for o in objects), "rgb_ms": tables.median(plain),
                   "rgb_instance_ms": tables.median(both), "truth_ms": tables.median(truth), "truth_cpu_ms": tables.median(truth_cpu)}
            row["with_ms"] = row["rgb_instance_ms"] + row["truth_ms"]
            row["extra_pct"] = 100 * (row["with_ms"] / row["rgb_ms"] - 1)
            rows.append(row)
    return rows


def _alone(template) -> SceneSpec:
    t = template()
    return SceneSpec(name="alone", description=f"{t.name} alone", objects=[], templates=[t],
                     entities=[SceneEntity(name="it", class_name=t.class_name, template=t.name)])


def agreement(renderer: BlenderRenderer, views: int, sizes) -> list[dict]:
    rng = np.random.default_rng(0)
    rows = []
    for template in templates.ALL:
        spec = _alone(template)
        renderer.load_scene(spec)
        gt = GroundTruth(spec)
        model = gt.models[spec.entities[0].template]
        extent = float(np.linalg.norm(model.vertices.max(axis=0) - model.vertices.min(axis=0)))
        for width_px, height_px in sizes:
            total = xor = worst = 0
            near_cut = 0
            for k in range(views):
                joints = {"left_hip": 0.4, "right_hip": -0.4, "left_shoulder": -0.3, "right_shoulder": 0.3} if spec.templates[0].joints else {}
                yaw = rng.uniform(-math.pi, math.pi)
                c, s = math.cos(yaw), math.sin(yaw)
                pose = geometry.pose(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), (0.0, 0.0, 0.0))
                state = WorldState(tick=k, sim_time_s=0.0, entities={"it": EntityState("it", spec.entities[0].instance_id, spec.entities[0].class_name, pose, np.zeros(3), template=spec.entities[0].template, joints=joints)})
                renderer.set_world_state(state)
                # Every 4th view from inside the model's reach, so the near plane cuts it.
                distance = rng.uniform(0.3, 0.6) * extent if k % 4 == 3 else rng.uniform(1.2, 4.0) * extent
                direction = rng.normal(size=3)
                direction[2] = abs(direction[2]) + 0.2
                eye = direction / np.linalg.norm(direction) * distance + [0, 0, 1.0]
                target = rng.normal(size=3) * extent * 0.2 + [0, 0, 1.0]
                view = CameraView(name="v", width_px=width_px, height_px=height_px, fov_deg=float(rng.uniform(40, 90)),
                                  world_from_camera=geometry.look_at(eye, target))
                mask = renderer.render(view, frozenset({RenderPass.INSTANCE}), RenderQuality()).instance == spec.entities[0].instance_id
                silhouette = gt.silhouette(view, state, "it")
                near_cut += bool((((np.array(model.vertices, float) @ pose[:3, :3].T - eye) @ view.world_from_camera[:3, :3])[:, 2] < view.near_m).any())
                total += int(mask.sum())
                diff = int(np.count_nonzero(mask != silhouette))
                xor += diff
                worst = max(worst, diff / max(1, mask.sum()))
            rows.append({"template": spec.templates[0].name, "width_px": width_px, "height_px": height_px, "views": views,
                         "near_cut": near_cut, "mask_px": total, "xor_px": xor, "xor_pct": 100 * xor / max(1, total), "worst_pct": 100 * worst})
    return rows


COST_COLUMNS = [("scene", "scene", ""), ("camera", "camera", ""), ("entities", "entities", "d"), ("in view", "objects", "d"),
                ("visible", "visible", "d"), ("RGB only (ms)", "rgb_ms", ".1f"), ("RGB + instance (ms)", "rgb_instance_ms", ".1f"),
                ("ground truth (ms)", "truth_ms", ".1f"), ("its CPU time (ms)", "truth_cpu_ms", ".1f"), ("with ground truth (ms)", "with_ms", ".1f"), ("extra", lambda r: f"{r['extra_pct']:+.0f} %", "")]
AGREE_COLUMNS = [("template", "template", ""), ("size", tables.size, ""), ("views", "views", "d"), ("cut by near plane", "near_cut", "d"),
                 ("mask pixels", "mask_px", "d"), ("pixels that differ", "xor_px", "d"), ("differ (%)", "xor_pct", ".3f"),
                 ("worst view (%)", "worst_pct", ".2f")]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="fewer repeats and views")
    args = parser.parse_args()
    reps, views = (3, 8) if args.quick else (7, 40)
    load_before = os.getloadavg()[0]
    from mss_server.blender import BlenderRenderer  # here: the module imports without Blender

    with BlenderRenderer() as renderer:
        cost_rows = cost(renderer, reps)
        agree_rows = agreement(renderer, views, [(160, 120), (640, 480)])
    # Other work on the machine slows every figure; say how busy it was.
    print(f"Machine: {machine()}; load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after.\n")
    print(f"Ground truth cost per frame at 640×480, Workbench preview, medians of {reps} after a warm-up:\n")
    print(tables.markdown(cost_rows, COST_COLUMNS))
    print("\nSilhouette against Blender's instance mask, each template alone, random views:\n")
    print(tables.markdown(agree_rows, AGREE_COLUMNS))


if __name__ == "__main__":
    main()
