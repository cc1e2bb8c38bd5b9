"""Frame on demand with a deliberately slow algorithm: the world waits, no frame is lost.

    mss serve --scene test &
    python examples/slow_algorithm.py --frames 10 --work-s 0.5

Each step asks the server for the next instant, then spends ``--work-s`` seconds "thinking"
(here: a slow edge detector). In continuous mode a 2 fps algorithm on a 10 fps camera would
see one frame in five; on demand it sees every one, in order.
"""

import argparse
import time

import cv2

from mss_client.client import Client

parser = argparse.ArgumentParser()
parser.add_argument("--connect", default="tcp://127.0.0.1:5555")
parser.add_argument("--frames", type=int, default=10)
parser.add_argument("--work-s", type=float, default=0.5, help="seconds the 'algorithm' takes per frame")
parser.add_argument("--size", default="320x240")
args = parser.parse_args()
width, height = (int(v) for v in args.size.split("x"))

with Client(args.connect, name="slow algorithm", timeout_s=30.0) as mss:
    mode_before = mss.status().mode
    cam = mss.create_camera("slow_cam", type="fixed", position_m=(-20, -12, 5), look_at_m=(0, 0, 1),
                            width_px=width, height_px=height, fps=10)
    mss.set_mode("on_demand")
    try:
        seqs, ticks = [], []
        for frame in cam.frames(limit=args.frames):
            started = time.monotonic()
            edges = cv2.Canny(cv2.cvtColor(frame["rgb"], cv2.COLOR_RGB2GRAY), 50, 150)
            time.sleep(max(0.0, args.work_s - (time.monotonic() - started)))  # the slow part
            seqs.append(frame.header.seq)
            ticks.append(frame.header.tick)
            print(f"frame seq {frame.header.seq} t={frame.header.sim_time_s:.2f} s: {int((edges > 0).sum())} edge pixels")
        lost = (seqs[-1] - seqs[0] + 1) - len(seqs)
        print(f"processed {len(seqs)} frames at {1 / args.work_s:.1f} frames/s of work; lost {lost}; "
              f"simulation time advanced {len(seqs) / cam.fps:.1f} s in 1/{cam.fps:g} s steps")
    finally:
        cam.close()
        mss.set_mode(mode_before)
