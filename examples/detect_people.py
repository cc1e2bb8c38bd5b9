"""The seed's workflow (§2.2): run a people detector on the hall's frames and score it
against the exact ground truth that comes with every frame.

    mss serve --scene eps_lite &
    python examples/detect_people.py --frames 20 --out out/detect

OpenCV's HOG + linear SVM people detector (Dalal & Triggs) runs on each RGB frame; its boxes
are matched one-to-one to the ground-truth person boxes (greedy by IoU ≥ 0.5). Like the
Caltech benchmark's "reasonable" subset, people the detector cannot be expected to find are
ignored rather than counted as misses: boxes shorter than 64 px (it sees people down to about
that size once the image is upscaled ×2) or less than half in sight (occluded or cut off by
the image border). Detections
matching an ignored person count neither way.
"""

import argparse
from pathlib import Path

import cv2
import numpy as np

from mss_client.client import Client

parser = argparse.ArgumentParser()
parser.add_argument("--connect", default="tcp://127.0.0.1:5555")
parser.add_argument("--camera", default="entrance_ptz", help="a scene camera of the hall (mss cameras lists them)")
parser.add_argument("--frames", type=int, default=20)
parser.add_argument("--size", default="640x480")
parser.add_argument("--min-height-px", type=float, default=64.0, help="people shorter than this are not scored")
parser.add_argument("--out", default="out/detect")
args = parser.parse_args()
width, height = (int(v) for v in args.size.split("x"))
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

hog = cv2.HOGDescriptor()
hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())


def iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def detect(rgb: np.ndarray) -> list[tuple[float, float, float, float]]:
    # Upscale ×2 so that people down to 64 px tall reach the detector's 128 px window.
    big = cv2.resize(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), None, fx=2.0, fy=2.0, interpolation=cv2.INTER_LINEAR)
    rects, _weights = hog.detectMultiScale(big, winStride=(8, 8), padding=(8, 8), scale=1.05)
    # The detector's 64×128 window frames a person 96 px tall with margins around: shrink its
    # boxes to the person (12.5 % off the top and bottom, 20 % off each side) before scoring.
    return [((x + 0.2 * w) / 2, (y + 0.125 * h) / 2, (x + 0.8 * w) / 2, (y + 0.875 * h) / 2) for x, y, w, h in rects]


with Client(args.connect, name="people detector", timeout_s=60.0) as mss:
    mode_before = mss.status().mode
    mss.set_mode("on_demand")
    cam = mss.camera(args.camera)
    before = cam.params
    cam.set(width_px=width, height_px=height, passes=["rgb"], ground_truth=True, streaming=True, fps=2)
    tp = fp = fn = people_seen = 0
    try:
        for frame in cam.frames(limit=args.frames):
            truth = [o for o in frame.objects if o.class_name == "person" and o.box_px is not None]
            people_seen += len(truth)
            scored = [o for o in truth if o.box_px[3] - o.box_px[1] >= args.min_height_px
                      and o.visible_fraction * (1.0 - o.truncation) >= 0.5]  # at least half of them in sight
            detections = detect(frame["rgb"])
            matched_truth, matched_ignored = set(), 0
            for d in detections:  # greedy one-to-one matching, best overlap first
                best = max(((iou(d, o.box_px), o.instance_id, o in scored) for o in truth if o.instance_id not in matched_truth),
                           default=(0.0, None, False))
                if best[0] >= 0.5:
                    matched_truth.add(best[1])
                    if best[2]:
                        tp += 1
                    else:
                        matched_ignored += 1  # found someone we do not score: neither hit nor false alarm
                else:
                    fp += 1
            fn += sum(o.instance_id not in matched_truth for o in scored)
            canvas = cv2.cvtColor(frame["rgb"], cv2.COLOR_RGB2BGR)
            for o in truth:
                x0, y0, x1, y1 = o.box_px
                cv2.rectangle(canvas, (x0, y0), (x1 - 1, y1 - 1), (0, 255, 0) if o in scored else (0, 128, 0), 1)
            for x0, y0, x1, y1 in detections:
                cv2.rectangle(canvas, (int(x0), int(y0)), (int(x1), int(y1)), (0, 0, 255), 2)
            cv2.imwrite(str(out / f"{frame.header.seq:04d}.png"), canvas)
            print(f"frame {frame.header.seq} t={frame.header.sim_time_s:.1f} s: {len(truth)} people visible "
                  f"({len(scored)} scored), {len(detections)} detections")
    finally:
        cam.set(**{k: getattr(before, k) for k in ("width_px", "height_px", "passes", "ground_truth", "streaming", "fps")})
        mss.set_mode(mode_before)

precision = tp / (tp + fp) if tp + fp else float("nan")
recall = tp / (tp + fn) if tp + fn else float("nan")
print(f"people seen {people_seen}; scored: TP {tp} FP {fp} FN {fn}; precision {precision:.2f} recall {recall:.2f}")
print(f"boxes drawn in {out}/ (green: ground truth, red: HOG)")
