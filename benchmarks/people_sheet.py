"""A contact sheet of random identities, front, side and back, rendered by Blender.

    .venv/bin/python -m benchmarks.people_sheet --out docs/images/people.png [--count 48] [--engine cycles]

Each identity stands (mid-stride) on a grey floor under the sun and sky; each tile is a
camera aimed at them. Identities are drawn from one master seed, as a scene's walkers are.
"""

from __future__ import annotations

import argparse
import math

import cv2
import numpy as np

from benchmarks.people import sheet_spec
from mss_client import geometry
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import EntityState, WorldState
from scenes import people
from scenes.people import gait


SPACING_M = 4.0


def identities(count: int, seed: int = 2026) -> list[int]:
    return [people.identity_for(seed, f"person.{k}") for k in range(count)]


def state_for(ids: list[int], yaw_deg: float, phase: float = 0.9, speed_mps: float = 1.3) -> WorldState:
    entities = {}
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    for k, identity in enumerate(ids):
        model = people.person_model(identity)
        who = model.identity
        pose = np.eye(4)
        pose[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        pose[:3, 3] = (0.0, k * SPACING_M, 0.0)
        joints = gait.walk(phase, speed_mps, model.legs, pull_suitcase="suitcase" in who.accessories)
        entities[f"p{k}"] = EntityState(f"p{k}", 100 + k, "person", pose, np.zeros(3), template=people.template_name(identity), joints=joints)
    return WorldState(tick=0, sim_time_s=0.0, entities=entities)


def render_sheet(ids: list[int], quality: RenderQuality, tile_w: int = 96, tile_h: int = 160, columns: int = 6) -> np.ndarray:
    from mss_server.blender import BlenderRenderer

    tiles = {}
    with BlenderRenderer() as renderer:
        renderer.load_scene(sheet_spec())
        for view_name, yaw in (("front", 0.0), ("side", 90.0), ("back", 180.0)):
            renderer.set_world_state(state_for(ids, yaw))
            for k, identity in enumerate(ids):
                h = people.identity(identity).height_m
                eye = np.array([4.2, k * SPACING_M, 1.1])
                view = CameraView(name="sheet", width_px=tile_w, height_px=tile_h, fov_deg=17.0,
                                  world_from_camera=geometry.look_at(eye_m=eye, target_m=[0.0, k * SPACING_M, 0.5 * h + 0.05]))
                tiles[(k, view_name)] = renderer.render(view, frozenset({RenderPass.RGB}), quality).rgb
    rows = []
    for start in range(0, len(ids), columns):
        group = ids[start:start + columns]
        row = [np.hstack([tiles[(start + i, v)] for v in ("front", "side", "back")]) for i in range(len(group))]
        while len(row) < columns:
            row.append(np.zeros_like(row[0]))
        rows.append(np.hstack([np.pad(r, ((2, 2), (2, 2), (0, 0)), constant_values=255) for r in row]))
    return np.vstack(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--count", type=int, default=48)
    parser.add_argument("--engine", default="cycles", choices=("workbench", "cycles", "eevee"))
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--columns", type=int, default=6)
    args = parser.parse_args()
    quality = RenderQuality(engine=args.engine, samples=args.samples, denoise=args.engine == "cycles")
    image = render_sheet(identities(args.count), quality, columns=args.columns)
    cv2.imwrite(args.out, cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    print(f"wrote {args.out}: {image.shape[1]}×{image.shape[0]} px, {args.count} identities")


if __name__ == "__main__":
    main()
