"""One picture per shipped scenario for docs/scenarios.md: the world a few seconds into its
first anomaly, from a camera 14 m behind and 8 m above the entity that does it (the hall: from
the scene's south-west corner), Workbench, 320×240.

    .venv/bin/python -m benchmarks.scenario_images [--out docs/images/scenarios]
    .venv/bin/python -m benchmarks.scenario_images --event night_rain:wrong_way:5 --event empty_sunday:illegal_u_turn:5

``--event SCENARIO:TYPE:SECONDS`` shoots the entity doing that anomaly SECONDS after it starts
(its start as it happened: an anomaly waits for an entity that fits) as SCENARIO_TYPE.png.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from mss_client import geometry
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import World
from mss_server.world.events import EventDetector
from scenes import scenario as sc

WIDTH_PX, HEIGHT_PX = 320, 240
WAIT_S = 120.0


def shot(name: str, path: Path, event: str | None = None, after_s: float = 4.0) -> tuple[np.ndarray, str]:
    from mss_server.blender import BlenderRenderer  # bpy only when rendering (tests import every module)

    s = sc.load_scenario(path)
    spec = sc.build(s)
    first = min((e.start_s for e in s.events if event in (None, e.type)), default=0.0)
    at_s = first + after_s
    world, detector = World(spec), EventDetector()
    try:
        state, k, started_s = None, 0, None
        waiting = event is not None  # for an entity that fits, up to WAIT_S
        while k <= (first + WAIT_S if waiting else at_s) * 10 + 1e-9:  # 10 Hz, so the detector sees the anomaly start
            state = world.state_at(k, k / 10)
            detector.update(state)
            if event is not None and started_s is None and any(e.anomaly == event for e in state.entities.values()):
                started_s = k / 10
                at_s, waiting = started_s + after_s, False  # it started when an entity fitted
            k += 1
    finally:
        world.close()
    odd = sorted(n for n, e in state.entities.items() if e.anomaly and event in (None, e.anomaly))
    if odd and spec.traffic is not None:
        e = state.entities[odd[0]]
        pose = e.world_from_entity
        ahead = pose[:3, 0]
        target = pose[:3, 3] + [0, 0, 1.0]
        eye = target - 14.0 * ahead + [0, 0, 8.0]
        caption = f"{odd[0]}: {e.anomaly}"
    else:
        cam = spec.cameras[0]
        eye, target = np.array(cam.position_m), np.array(cam.look_at_m)
        caption = ", ".join(f"{n}: {state.entities[n].anomaly}" for n in odd) or "no anomaly"
    view = CameraView(name=name, width_px=WIDTH_PX, height_px=HEIGHT_PX, fov_deg=70.0,
                      world_from_camera=geometry.look_at(eye_m=eye, target_m=target))
    with BlenderRenderer() as renderer:
        renderer.load_scene(spec)
        renderer.set_world_state(state)
        out = renderer.render(view, frozenset({RenderPass.RGB}), RenderQuality(engine="workbench", samples=8))
    return out.rgb, f"{name} at {at_s:.0f} s — {caption}"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="docs/images/scenarios")
    parser.add_argument("--event", action="append", default=[], metavar="SCENARIO:TYPE:SECONDS")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for spec in args.event:
        name, kind, after = spec.split(":")
        rgb, caption = shot(name, sc.shipped()[name], kind, float(after))
        cv2.imwrite(str(out / f"{name}_{kind}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        print(f"{out / name}_{kind}.png: {caption}", flush=True)
    if args.event:
        return
    for name, path in sc.shipped().items():
        rgb, caption = shot(name, path)
        cv2.imwrite(str(out / f"{name}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        print(f"{out / name}.png: {caption}", flush=True)


if __name__ == "__main__":
    main()
