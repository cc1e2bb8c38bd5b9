"""A camera riding a bus: it moves with the bus, facing forward from its front mount.

    mss serve --scene test &
    python examples/bus_rider.py --frames 5

Prints the camera's world position frame by frame (from the frame's own pose) beside the
bus's ground-truth pose in the same frame: they move together.
"""

import argparse
from pathlib import Path

import numpy as np

from mss_client.client import Client
from mss_client.images import write_pass

parser = argparse.ArgumentParser()
parser.add_argument("--connect", default="tcp://127.0.0.1:5555")
parser.add_argument("--frames", type=int, default=5)
parser.add_argument("--bus", default="bus", help="the entity to ride (see the server's entities)")
parser.add_argument("--size", default="160x120")
parser.add_argument("--out", default="out/bus_rider")
args = parser.parse_args()
width, height = (int(v) for v in args.size.split("x"))
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

with Client(args.connect, name="bus rider", timeout_s=30.0) as mss:
    entity = next(e for e in mss.server.entities if e.name == args.bus)
    mode_before = mss.status().mode
    mss.set_mode("on_demand")
    rider = mss.create_camera("rider", parent=entity.name, mount=entity.mounts[0] if entity.mounts else None,
                              fov_deg=90, width_px=width, height_px=height, fps=5, passes=["rgb", "depth"])
    try:
        first = None
        for frame in rider.frames(limit=args.frames):
            camera_m = frame.world_from_camera[:3, 3]
            bus = next(e for e in frame.header.entities if e["name"] == entity.name)
            bus_m = np.asarray(bus["world_from_entity"])[:3, 3]
            first = camera_m if first is None else first
            print(f"t={frame.header.sim_time_s:5.2f} s camera at ({camera_m[0]:7.2f}, {camera_m[1]:7.2f}, {camera_m[2]:5.2f}) m, "
                  f"{np.linalg.norm(camera_m[:2] - bus_m[:2]):.2f} m from the bus centre; nearest surface "
                  f"{float(np.min(frame['depth'])):.1f} m")
            write_pass(out / f"rider_{frame.header.seq:03d}.png", "rgb", frame["rgb"])
        print(f"the camera travelled {np.linalg.norm(camera_m - first):.2f} m with the bus")
    finally:
        rider.close()
        mss.set_mode(mode_before)
