"""Depth's error against distance and the near plane (issue 13: "check numerical stability on
stiff and extreme cases"): walls facing the camera at 10 m … 10 km, one camera per near plane,
far plane 20 km; prints each wall's relative depth error.

    .venv/bin/python -m benchmarks.depth_precision

Depth comes from the label pass's depth buffer for every engine (docs/datasets.md), so the
error is the buffer's: it grows with distance / near plane.
"""

from __future__ import annotations

import argparse

import numpy as np

from benchmarks import tables
from mss_client import geometry
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import WorldState
from scenes.spec import Box, SceneObject, SceneSpec

DISTANCES_M = (10.0, 100.0, 1000.0, 3000.0, 10000.0)
NEAR_M = (0.05, 0.5, 5.0)


def _spread_m(k: int, d: float) -> float:
    return (k - len(DISTANCES_M) // 2) * 0.16 * d  # each wall in its own column of the image


def measure() -> list[dict]:
    from mss_server.blender import BlenderRenderer

    walls = [SceneObject(name=f"wall_{k}", shape=Box(size_m=(0.1 * d, 0.01 * d, 0.1 * d)), position_m=(_spread_m(k, d), d + 0.005 * d, 0.0),
                         class_name="other") for k, d in enumerate(DISTANCES_M)]
    rows = []
    with BlenderRenderer() as renderer:
        renderer.load_scene(SceneSpec(name="depth_precision", description="walls at 10 m to 10 km", objects=walls))
        renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
        for near in NEAR_M:
            view = CameraView(name="c", width_px=320, height_px=48, fov_deg=60.0, near_m=near, far_m=20_000.0,
                              world_from_camera=geometry.look_at(eye_m=[0.0, 0.0, 0.0], target_m=[0.0, 1.0, 0.0]))
            out = renderer.render(view, frozenset({RenderPass.DEPTH}), RenderQuality(engine="workbench"))
            row = {"near_m": near}
            for k, d in enumerate(DISTANCES_M):
                (u, v), = geometry.project_points(view.K, view.world_from_camera, np.array([[_spread_m(k, d), d, 0.0]]))[0]
                row[d] = (float(out.depth[int(v), int(u)]) - d) / d
            rows.append(row)
    return rows


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    columns = [("near plane (m)", "near_m", "g")] + [(f"error at {d:g} m", d, "+.1e") for d in DISTANCES_M]
    print(tables.markdown(measure(), columns))


if __name__ == "__main__":
    main()
