"""The README's demo: connect to a running `mss serve`, create a camera of every type, take
frames continuously and on demand, and say what came back and at what fps. Any scene: the
demo's cameras stand where the scene's own cameras do and ride its first vehicle with a
front mount.

    mss serve --scene city_day &         # in one shell
    python examples/demo_client.py       # in another (or: bash bootstrap.sh demo)
"""

import argparse
import time
from pathlib import Path

import numpy as np

from mss_client.client import Client
from mss_client.errors import ConnectionFailed
from mss_client.images import write_pass
from mss_client.semantics import CLASSES

parser = argparse.ArgumentParser()
parser.add_argument("--connect", default="tcp://127.0.0.1:5555")
parser.add_argument("--out", default="out/demo")
parser.add_argument("--seconds", type=float, default=4.0, help="length of the continuous part")
args = parser.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)


def connect(endpoint: str, wait_s: float = 300.0) -> Client:
    """The server once it answers: it loads its scene first (the city: tens of seconds, more on
    a fresh machine, which makes the textures on the first load)."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            return Client(endpoint, name="demo", timeout_s=30.0)
        except ConnectionFailed:
            if time.monotonic() > deadline:
                raise
            print("waiting for the server to load its scene …", flush=True)


with connect(args.connect) as mss:
    print(f"connected: scene {mss.server.scene!r} ({mss.server.scene_description}); protocol v{mss.server.protocol_version}")
    print(f"  scene cameras: {', '.join(mss.server.scene_cameras)}; entities: {', '.join(e.name for e in mss.server.entities)}")
    size = dict(width_px=320, height_px=240)
    # Where the scene's own fixed cameras stand (those not riding an entity).
    standing = [c for c in (mss.get_camera(n) for n in mss.server.scene_cameras) if c.parent is None]
    first, second = standing[0], standing[1 % len(standing)]
    pose = lambda c: dict(position_m=c.position_m, pan_deg=c.pan_deg, tilt_deg=c.tilt_deg, fov_deg=c.params.fov_deg)  # noqa: E731
    mss.create_camera("fixed_cam", type="fixed", fps=5, passes=["rgb", "semantic"], **pose(first), **size)
    mss.create_camera("mobile_cam", type="mobile", fps=5, encoding="jpeg", **pose(second), **size)
    mss.create_camera("ptz_cam", type="ptz", fps=5, **pose(first), **size)
    vehicle = next(e for e in mss.server.entities if "front" in e.mounts)
    mss.create_camera("bus_cam", parent=vehicle.name, mount="front", fov_deg=90, fps=5, passes=["rgb", "depth"], **size)
    cameras = ["fixed_cam", "mobile_cam", "ptz_cam", "bus_cam"]
    if "drone_down" in mss.server.scene_cameras:  # a scene camera, pre-installed on the drone
        mss.set_camera("drone_down", streaming=True, fps=2, **size)
        cameras.append("drone_down")
    print(f"  cameras at {first.name!r} and {second.name!r}; bus_cam rides {vehicle.name!r}")
    sub = mss.subscribe(*cameras)

    print(f"\ncontinuous mode for {args.seconds:g} s: moving the mobile camera, panning the PTZ head …")
    mss.rotate_camera("ptz_cam", pan_deg=first.pan_deg + 45, tilt_deg=first.tilt_deg + 10)  # the head turns there at its maximum speed
    counts, last = {c: 0 for c in cameras}, {}
    # The seconds count from the first frame: the first instant also sets Blender up (on a
    # 2-core machine a city instant of five cameras takes seconds).
    started, first_frame = time.monotonic(), None
    deadline = started + 120.0
    while time.monotonic() < deadline:
        frame = sub.recv(timeout_s=1.0)
        if frame is None:
            continue
        if first_frame is None:
            first_frame = time.monotonic()
            deadline = first_frame + args.seconds
            print(f"  first frame after {first_frame - started:.1f} s")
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
        last.update(frames)
        time.sleep(0.5)  # a slow algorithm loses nothing

    for name, frame in sorted(last.items()):
        for pass_name, image in frame.passes.items():
            write_pass(out / f"{name}_{pass_name}.png", pass_name, image)
    semantic = last["fixed_cam"]["semantic"]
    ids, n = np.unique(semantic, return_counts=True)
    print("\nfixed_cam sees: " + ", ".join(f"{CLASSES[i].name} {c / semantic.size:.0%}" for i, c in zip(ids, n)))
    print(f"bus_cam depth: nearest {np.min(last['bus_cam']['depth']):.2f} m")
    objects = last["fixed_cam"].objects
    seen = sorted((o for o in objects if o.box_px is not None), key=lambda o: -(o.box_px[2] - o.box_px[0]) * (o.box_px[3] - o.box_px[1]))
    print(f"fixed_cam ground truth (in the frame's header): {len(objects)} objects, {len(seen)} in view; the largest:")
    for o in seen[:12]:
        print(f"  {o.name:<22} id {o.instance_id:<5} {o.class_name:<9} box {list(o.box_px)}, {o.visible_fraction:.0%} visible, "
              f"{o.truncation:.0%} outside the image, 3-D centre ({o.center_m[0]:.1f}, {o.center_m[1]:.1f}, {o.center_m[2]:.1f}) m")
    print(f"wrote {len(list(out.iterdir()))} images to {out}/")
