"""A multi-camera recorder on the public API: every frame of every camera, same instants.

    mss serve --scene test &
    python examples/record_cameras.py --frames 20 --out out/recording

On demand, so nothing is lost even when writing is slow. Writes <camera>/<seq>_<pass>.png
and one JSON line of metadata per frame (tick, time, K, pose). `mss record` does the same
with dataset formats (MOT, COCO, AI City); this is the short version to build on.
"""

import argparse
import json
from pathlib import Path

from mss_client.client import Client
from mss_client.images import write_pass

parser = argparse.ArgumentParser()
parser.add_argument("--connect", default="tcp://127.0.0.1:5555")
parser.add_argument("--frames", type=int, default=20, help="instants to record")
parser.add_argument("--size", default="160x120")
parser.add_argument("--out", default="out/recording")
args = parser.parse_args()
width, height = (int(v) for v in args.size.split("x"))
out = Path(args.out)

RIG = {  # name: (position, look-at); all at the same fps so every instant has all cameras
    "north": ((0, 20, 8), (0, 0, 1)),
    "south": ((0, -20, 8), (0, 0, 1)),
    "east": ((25, 0, 6), (0, 0, 1)),
}

with Client(args.connect, name="recorder", timeout_s=30.0) as mss:
    mode_before = mss.status().mode
    mss.set_mode("on_demand")
    cams = [mss.create_camera(name, type="fixed", position_m=pos, look_at_m=target, width_px=width, height_px=height,
                              fps=10, passes=["rgb", "semantic", "depth"]) for name, (pos, target) in RIG.items()]
    try:
        sub = mss.subscribe(*RIG)
        logs = {}
        for name in RIG:
            (out / name).mkdir(parents=True, exist_ok=True)
            logs[name] = open(out / name / "frames.jsonl", "w")
        for _ in range(args.frames):
            frames = mss.next_frames(sub)
            ticks = {f.header.tick for f in frames.values()}
            assert len(ticks) == 1, f"cameras of one instant disagree on the tick: {ticks}"
            for name, frame in frames.items():
                for pass_name, image in frame.passes.items():
                    write_pass(out / name / f"{frame.header.seq:06d}_{pass_name}.png", pass_name, image)
                h = frame.header
                logs[name].write(json.dumps({"seq": h.seq, "tick": h.tick, "sim_time_s": h.sim_time_s,
                                             "K": h.K, "world_from_camera": h.world_from_camera}) + "\n")
        for log in logs.values():
            log.close()
        counts = {name: sum(1 for _ in open(out / name / "frames.jsonl")) for name in RIG}
        print(f"recorded {args.frames} instants: " + ", ".join(f"{n} {c} frames" for n, c in counts.items()) + f" in {out}/")
    finally:
        for cam in cams:
            cam.close()
        mss.set_mode(mode_before)
