"""One picture per shipped scenario for docs/scenarios.md: the world a few seconds into its
first anomaly, from a camera 14 m behind and 8 m above the entity that does it (the hall: from
the scene's south-west corner), Workbench, 320×240.

    .venv/bin/python -m benchmarks.scenario_images [--out docs/images/scenarios]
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


def shot(name: str, path: Path) -> tuple[np.ndarray, str]:
    from mss_server.blender import BlenderRenderer  # bpy only when rendering (tests import every module)

    s = sc.load_scenario(path)
    spec = sc.build(s)
    first = min((e.start_s for e in s.events), default=0.0)
    at_s = first + 4.0
    world, detector = World(spec), EventDetector()
    try:
        state = None
        for k in range(0, int(at_s * 10) + 1):  # 10 Hz, so the detector sees the anomaly start
            state = world.state_at(k, k / 10)
            detector.update(state)
    finally:
        world.close()
    odd = sorted(n for n, e in state.entities.items() if e.anomaly)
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
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, path in sc.shipped().items():
        rgb, caption = shot(name, path)
        cv2.imwrite(str(out / f"{name}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        print(f"{out / name}.png: {caption}", flush=True)


if __name__ == "__main__":
    main()
