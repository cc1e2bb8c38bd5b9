"""Render one view of the test scene with every pass and print what came back.

    .venv/bin/python examples/render_one_view.py [--engine cycles]
"""

import argparse

import numpy as np

import scenes
from mss_client import geometry
from mss_client.semantics import CLASSES
from mss_server.blender import BlenderRenderer
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import World

parser = argparse.ArgumentParser()
parser.add_argument("--engine", choices=["workbench", "cycles", "eevee"], default="workbench")
args = parser.parse_args()

spec = scenes.load("test")
with BlenderRenderer() as renderer:
    renderer.load_scene(spec)
    renderer.set_world_state(World(spec).state_at(0, 0.0))
    view = CameraView(name="example", width_px=320, height_px=240, fov_deg=60.0,
                      world_from_camera=geometry.look_at(eye_m=[-20, -15, 6], target_m=[0, 0, 1]))
    out = renderer.render(view, frozenset(RenderPass), RenderQuality(engine=args.engine, samples=4))

for name, image in out.passes().items():
    print(f"{name.value:>9}: {image.dtype} {image.shape}")
ids, counts = np.unique(out.semantic, return_counts=True)
print("classes in view:", ", ".join(f"{CLASSES[i].name} {c / out.semantic.size:.0%}" for i, c in zip(ids, counts)))
bus = spec.entity("bus")
bus_centre = World(spec).state_at(0, 0.0).entities["bus"].world_from_entity @ [0, 0, 1.8, 1]
uv, depth = geometry.project_points(view.K, view.world_from_camera, [bus_centre[:3]])
print(f"the bus centre projects to pixel ({uv[0, 0]:.1f}, {uv[0, 1]:.1f}) at {depth[0]:.2f} m; "
      f"instance id there: {out.instance[int(round(uv[0, 1])), int(round(uv[0, 0]))]} (bus is {bus.instance_id})")
print("timings:", {k: round(v, 1) for k, v in out.timings_ms.items()})
