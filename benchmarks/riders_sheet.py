"""A contact sheet of the city's two-wheelers and their riders (docs/images/riders.png).

    .venv/bin/python -m benchmarks.riders_sheet --out docs/images/riders.png [--engine cycles]

Riders seen from ahead and to the left of their vehicle at three instants of city_day, a
motorbike and two bicycles each, 320×240 tiles, three across.
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

import scenes
from mss_client import geometry
from mss_server.renderer import PRESETS, CameraView, RenderPass
from mss_server.world import World


def sheet(engine: str = "workbench", instants_s=(30.0, 45.0, 60.0), per_instant: int = 3) -> np.ndarray:
    from mss_server.blender import BlenderRenderer

    quality = PRESETS["standard"] if engine == "workbench" else PRESETS["cycles_fast"]
    spec = scenes.load("city_day")
    world = World(spec)
    rows = []
    try:
        with BlenderRenderer() as renderer:
            renderer.load_scene(spec)
            for k, t in enumerate(instants_s):
                state = world.state_at(k, t)
                renderer.set_world_state(state)
                riders = sorted((e for n, e in state.entities.items() if n.endswith(".rider")), key=lambda e: e.name)
                motos = [e for e in riders if "motorbike" in e.name]
                bikes = [e for e in riders if "bicycle" in e.name]
                tiles = []
                for e in (motos[k:k + 1] + bikes[2 * k:2 * k + 2])[:per_instant]:
                    M = e.world_from_entity
                    at = M[:3, 3] + [0.0, 0.0, 0.4]
                    eye = M[:3, 3] + 3.5 * M[:3, 0] + 2.5 * M[:3, 1] + [0.0, 0.0, 0.6]  # ahead, to the left
                    view = CameraView(name="rider", width_px=320, height_px=240, fov_deg=45.0,
                                      world_from_camera=geometry.look_at(eye_m=eye, target_m=at))
                    tiles.append(renderer.render(view, frozenset({RenderPass.RGB}), quality).rgb)
                tiles += [np.zeros((240, 320, 3), np.uint8)] * (per_instant - len(tiles))
                rows.append(np.hstack(tiles))
    finally:
        world.close()
    return np.vstack(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--engine", choices=["workbench", "cycles"], default="workbench")
    args = parser.parse_args()
    cv2.imwrite(args.out, cv2.cvtColor(sheet(args.engine), cv2.COLOR_RGB2BGR))


if __name__ == "__main__":
    main()
