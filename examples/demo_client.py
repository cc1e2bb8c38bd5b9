"""The README's demo: connect to a running `mss serve`, create a camera of every type, take
frames continuously and on demand, and say what came back and at what fps.

    mss serve --scene test &             # in one shell
    python examples/demo_client.py       # in another (or: bash bootstrap.sh demo)
"""

import argparse
import time
from pathlib import Path

import numpy as np

from mss_client.client import Client
from mss_client.images import write_pass
from mss_client.semantics import CLASSES

parser = argparse.ArgumentParser()
parser.add_argument("--connect", default="tcp://127.0.0.1:5555")
parser.add_argument("--out", default="out/demo")
parser.add_argument("--seconds", type=float, default=4.0, help="length of the continuous part")
args = parser.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

with Client(args.connect, name="demo", timeout_s=30.0) as mss:  # the first call waits for Blender to load
    print(f"connected: scene {mss.server.scene!r} ({mss.server.scene_description}); protocol v{mss.server.protocol_version}")
    print(f"  scene cameras: {', '.join(mss.server.scene_cameras)}; entities: {', '.join(e.name for e in mss.server.entities)}")
    size = dict(width_px=320, height_px=240)
    mss.create_camera("fixed_cam", type="fixed", position_m=(-24, -18, 7), look_at_m=(0, 2, 2), fps=5, passes=["rgb", "semantic"], **size)
    mss.create_camera("mobile_cam", type="mobile", position_m=(18, 10, 3), look_at_m=(0, 0, 1), fps=5, encoding="jpeg", **size)
    mss.create_camera("ptz_cam", type="ptz", position_m=(0, -8.5, 6), pan_deg=90, tilt_deg=-20, fps=5, **size)
    mss.create_camera("bus_cam", parent="bus", mount="front", fov_deg=90, fps=5, passes=["rgb", "depth"], **size)
    mss.set_camera("drone_down", streaming=True, fps=2, **size)  # a scene camera, pre-installed on the drone
    cameras = ["fixed_cam", "mobile_cam", "ptz_cam", "bus_cam", "drone_down"]
    sub = mss.subscribe(*cameras)

    print(f"\ncontinuous mode for {args.seconds:g} s: moving the mobile camera, panning the PTZ head …")
    mss.rotate_camera("ptz_cam", pan_deg=45, tilt_deg=-10)  # the head turns there at its maximum speed
    counts, last = {c: 0 for c in cameras}, {}
    deadline = time.monotonic() + args.seconds
    while time.monotonic() < deadline:
        frame = sub.recv(timeout_s=1.0)
        if frame is None:
            continue
        counts[frame.header.camera] += 1
        last[frame.header.camera] = frame
        if frame.header.camera == "mobile_cam":
            mss.move_camera("mobile_cam", (-0.3, 0, 0), relative=True)
    stats = {s.name: s for s in mss.status().cameras}
    print(f"{'camera':<12} {'frames':>6} {'requested':>9} {'delivered':>9} {'dropped':>7}")
    for name in cameras:
        s = stats[name]
        print(f"{name:<12} {counts[name]:>6} {s.requested_fps:>9g} {s.delivered_fps:>9.1f} {s.dropped:>7}")
    head = mss.get_camera("ptz_cam")
    print(f"PTZ head now at pan {head.pan_deg:.1f}° tilt {head.tilt_deg:.1f}° (target {head.target_pan_deg:g}°, {head.target_tilt_deg:g}°)")

    print("\nframe on demand: the world waits for us")
    mss.set_mode("on_demand")
    for i in range(3):
        frames = mss.next_frames(sub)
        h = next(iter(frames.values())).header
        print(f"  tick {h.tick} t={h.sim_time_s:.3f} s: {', '.join(f'{n}#{f.header.seq}' for n, f in sorted(frames.items()))}")
        time.sleep(0.5)  # a slow algorithm loses nothing
    last.update(frames)

    for name, frame in sorted(last.items()):
        for pass_name, image in frame.passes.items():
            write_pass(out / f"{name}_{pass_name}.png", pass_name, image)
    semantic = last["fixed_cam"]["semantic"]
    ids, n = np.unique(semantic, return_counts=True)
    print("\nfixed_cam sees: " + ", ".join(f"{CLASSES[i].name} {c / semantic.size:.0%}" for i, c in zip(ids, n)))
    print(f"bus_cam depth: nearest {np.min(last['bus_cam']['depth']):.2f} m")
    print("fixed_cam ground truth (in the frame's header):")
    for o in last["fixed_cam"].objects:
        box = "hidden" if o.box_px is None else f"box {list(o.box_px)}"
        print(f"  {o.name:<7} id {o.instance_id:<8} {o.class_name:<9} {box}, {o.visible_fraction:.0%} visible, "
              f"{o.truncation:.0%} outside the image, 3-D centre ({o.center_m[0]:.1f}, {o.center_m[1]:.1f}, {o.center_m[2]:.1f}) m")
    print(f"wrote {len(list(out.iterdir()))} images to {out}/")
