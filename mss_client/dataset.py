"""A recorded dataset on disk: images of every pass per camera and the ground-truth files
built from the frames' headers, in the layouts the field's tools read as they are
(TrackEval / py-motmetrics, pycocotools, KITTI, Market-1501 loaders). Pure file work: no
sockets (``mss record`` feeds it).

Layout (docs/datasets.md)::

    DIR/dataset.json                    what was recorded: scene, cameras, passes, depth encoding, runs
    DIR/<camera>/img1/<frame+1:06d>.png RGB (MOT's image folder)
    DIR/<camera>/<pass>/<frame+1:06d>.* semantic (palette), instance (R·65536+G·256+B),
                                        depth (float32 m EXR, or uint16 PNG at dataset.json's scale)
    DIR/<camera>/frames.jsonl           one line per frame: its index, header, instance masks (COCO RLE)
    DIR/<camera>/gt/gt.txt              MOT-Challenge ground truth: tight boxes, conf 0 = ignore
    DIR/<camera>/gt/gt_amodal.txt       the same with the amodal (full-extent) boxes
    DIR/<camera>/seqinfo.ini            MOT-Challenge sequence description (imDir=img1)
    DIR/seqmaps/MSS-all.txt             TrackEval's list of sequences (every camera)
    DIR/coco.json                       COCO instances (bbox, area, RLE masks, keypoints)
    DIR/attributes.json                 per identity: its attributes (when the headers carry them)
    DIR/kitti/label_02/<camera>.txt     KITTI tracking labels (3-D boxes in the camera frame)
    DIR/kitti/calib/<camera>.txt        KITTI calibration (P2)
    DIR/reid/                           Market-1501 person crops (``mss record --reid``)
    DIR/calibration.json                per camera K, distortion, pose (per frame if it moves)
    DIR/mtmc_gt.txt                     AI City Challenge MTMC ground truth, all cameras
    DIR/world_events.jsonl              per tick stepped: the world events since the last one
    DIR/events.json                     world events, per-camera enter/leave, hand-overs

A frame is on disk once its line is in ``frames.jsonl``: images are written first, the line
last, so an interrupted recording leaves at most images that the next run overwrites.
Every ground-truth file is rebuilt from the ``frames.jsonl`` files by :func:`build_ground_truth`.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
from pathlib import Path

import numpy as np

from mss_client.decoding import Frame
from mss_client.images import write_pass
from mss_client.semantics import CLASSES

log = logging.getLogger(__name__)

DATASET_FILE = "dataset.json"
FRAMES_FILE = "frames.jsonl"
WORLD_EVENTS_FILE = "world_events.jsonl"  # per recorded tick: its world events (also of ticks no camera here rendered)
PASSES = ("rgb", "semantic", "instance", "depth")
# Each pass's folder under DIR/<camera>/: RGB in MOT-Challenge's image folder.
PASS_FOLDER = {"rgb": "img1", "semantic": "semantic", "instance": "instance", "depth": "depth"}
DEPTH_FORMATS = ("exr", "png")
# uint16 depth PNGs: metres per unit. 1/32 m covers 0 … 2047.97 m, past the cameras' default
# far plane (2000 m); 0 = no surface, 65535 = at or beyond the last step.
DEFAULT_DEPTH_SCALE_M = 1 / 32
# MOT-Challenge class ids (TrackEval's MotChallenge2DBox): person → pedestrian, road vehicles →
# car; aircraft → non_mot_vehicle. TrackEval evaluates the pedestrian class.
MOT_CLASS = {"person": 1, "car": 3, "bus_truck": 3, "aircraft": 6}
MOT_OTHER_CLASS = 6
# gt.txt marks an object "ignore" (conf 0) when less of it than this is seen:
# visibility = visible_fraction × (1 − truncation). A fully hidden object always has conf 0.
MOT_MIN_VISIBILITY = 0.1
SEQMAP_FILE = "seqmaps/MSS-all.txt"
# KITTI object types of our classes.
KITTI_TYPE = {"person": "Pedestrian", "car": "Car", "bus_truck": "Truck", "aircraft": "Misc"}
# COCO's person keypoints (the order of ObjectTruth.keypoints_px) and its skeleton (1-based pairs).
COCO_KEYPOINTS = ["nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder", "left_elbow",
                  "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
                  "right_ankle"]
COCO_SKELETON = [[16, 14], [14, 12], [17, 15], [15, 13], [12, 13], [6, 12], [7, 13], [6, 7], [6, 8], [7, 9], [8, 10], [9, 11],
                 [2, 3], [1, 2], [1, 3], [2, 4], [3, 5], [4, 6], [5, 7]]
# Market-1501 export (mss record --reid): the crops a person needs to be kept.
REID_MIN_HEIGHT_PX = 32
REID_MIN_VISIBILITY = 0.5


class DatasetError(ValueError):
    """A folder that holds another recording than the one asked for, or a bad option."""


def image_stem(index: int) -> str:
    """Images are numbered from 1, like MOT-Challenge frames: frame index 0 is 000001.png, the
    frame that gt.txt calls 1 (MOT tools open ``<imDir>/<frame:06d><imExt>``)."""
    return f"{index + 1:06d}"


def image_path(root: Path, camera: str, pass_name: str, index: int, depth_format: str = "exr") -> Path:
    """Where a pass of frame ``index`` (0-based) of ``camera`` is."""
    suffix = ".exr" if pass_name == "depth" and depth_format == "exr" else ".png"
    return Path(root) / camera / PASS_FOLDER[pass_name] / f"{image_stem(index)}{suffix}"


def depth_to_png(depth_m: np.ndarray, scale_m: float) -> np.ndarray:
    """uint16 depth at ``scale_m`` metres per unit: 0 = no surface, 65535 = at or beyond 65535 × scale."""
    units = np.where(np.isfinite(depth_m), np.round(np.asarray(depth_m, np.float64) / scale_m), 0.0)
    return np.clip(units, 0, 65535).astype(np.uint16)


def depth_from_png(units: np.ndarray, scale_m: float) -> np.ndarray:
    """Metres (float32, inf where no surface) from a depth PNG written at ``scale_m``."""
    depth = units.astype(np.float32) * np.float32(scale_m)
    depth[units == 0] = np.inf
    return depth


def _read_frames(path: Path, repair: bool = False) -> list[dict]:
    """The complete lines of a frames.jsonl; with ``repair`` a torn last line is cut off."""
    if not path.is_file():
        return []
    data = path.read_bytes()
    records, good = [], 0
    for line in data.split(b"\n"):
        if not line.strip():
            good += len(line) + 1
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            break
        if record.get("frame") != len(records):
            break  # only a run of frames 0, 1, 2, … counts
        records.append(record)
        good += len(line) + 1
    if repair and good < len(data):
        log.warning("%s: dropping a torn last line (an interrupted recording)", path)
        with open(path, "r+b") as f:
            f.truncate(min(good, len(data)))
    return records


def rle(instance: np.ndarray, instance_id: int, box_px: tuple[int, int, int, int]) -> dict:
    """The mask ``instance == instance_id`` as COCO's uncompressed RLE: ``{"size": [h, w],
    "counts": [...]}``, run lengths over the pixels in column-major order starting with a run
    of zeros — what ``pycocotools.mask.frPyObjects`` (and so ``COCO.annToMask``) decodes
    exactly. Only the columns of ``box_px`` (the mask's tight box) are scanned."""
    H, W = instance.shape
    x0, y0, x1, y1 = box_px
    columns = np.zeros((x1 - x0, H), bool)  # the box's columns, each top to bottom
    columns[:, y0:y1] = (instance[y0:y1, x0:x1] == instance_id).T
    flat = columns.ravel()
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    runs = np.diff(np.concatenate([[0], change, [flat.size]])).tolist()
    if flat[0]:
        runs.insert(0, 0)
    runs[0] += x0 * H  # the columns left of the box
    tail = (W - x1) * H
    if tail:
        if flat[-1]:
            runs.append(tail)
        else:
            runs[-1] += tail
    return {"size": [H, W], "counts": runs}


def _depth_manifest(depth_format: str, depth_scale_m: float) -> dict:
    if depth_format == "exr":
        return {"format": "exr", "dtype": "float32", "unit": "m", "no_surface": "inf",
                "along": "the optical axis (z in the camera frame)"}
    return {"format": "png", "dtype": "uint16", "scale_m": depth_scale_m, "max_m": 65535 * depth_scale_m,
            "no_surface": 0, "saturated": 65535, "along": "the optical axis (z in the camera frame)",
            "metres": "value × scale_m"}


class DatasetWriter:
    """Writes frames into ``root``; continues a recording already there (same cameras and
    passes) from its next frame. ``depth_format`` "exr" (float32 metres, the default) or
    "png" (uint16 at ``depth_scale_m`` metres per unit); ``reid`` (a dict of
    :func:`export_reid`'s options, or True for its defaults) adds the Market-1501 export."""

    def __init__(self, root: str | Path, cameras: list[str], passes: list[str], depth_format: str = "exr",
                 scene: str = "", fps: dict[str, float] | None = None, depth_scale_m: float = DEFAULT_DEPTH_SCALE_M,
                 reid: dict | bool | None = None) -> None:
        self.root = Path(root)
        self.cameras = list(cameras)
        self.passes = list(passes)
        self.depth_format = depth_format
        self.depth_scale_m = float(depth_scale_m)
        bad = [x for x in self.passes if x not in PASSES]
        if bad:
            raise DatasetError(f"unknown passes {bad}; passes: {', '.join(PASSES)}")
        if depth_format not in DEPTH_FORMATS:
            raise DatasetError(f"depth_format {depth_format!r}: use one of {', '.join(DEPTH_FORMATS)}")
        if not self.depth_scale_m > 0:
            raise DatasetError(f"depth_scale_m must be positive, got {depth_scale_m}")
        if reid and "rgb" not in self.passes:
            raise DatasetError("the ReID export crops the RGB images: record the rgb pass too")
        reid_options = ({} if reid is True else dict(reid)) if reid else None
        if reid_options is not None:
            reid_options = {**_reid_defaults(), **reid_options}
        self.root.mkdir(parents=True, exist_ok=True)
        manifest_path = self.root / DATASET_FILE
        depth = _depth_manifest(depth_format, self.depth_scale_m)
        if manifest_path.is_file():
            manifest = json.loads(manifest_path.read_text())
            mine = {"scene": scene, "cameras": self.cameras, "passes": self.passes, "depth_format": depth_format,
                    "depth": depth}
            theirs = {k: manifest.get(k) for k in mine}
            if scene == "":
                mine["scene"] = theirs["scene"]
            if theirs != mine:
                raise DatasetError(f"{self.root} holds another recording ({theirs}); this one is {mine}: use another --out")
            self.manifest = manifest
        else:
            self.manifest = {"format": "mss-dataset", "version": 2, "scene": scene, "cameras": self.cameras, "passes": self.passes,
                             "depth_format": depth_format, "depth": depth, "fps": fps or {}, "runs": [],
                             "conventions": CONVENTIONS}
        if reid_options is not None:
            self.manifest["reid"] = reid_options
        self.frames: dict[str, int] = {}
        for cam in self.cameras:
            for pass_name in self.passes:
                (self.root / cam / PASS_FOLDER[pass_name]).mkdir(parents=True, exist_ok=True)
            self.frames[cam] = len(_read_frames(self.root / cam / FRAMES_FILE, repair=True))
        self.manifest["runs"].append({"first_frames": dict(self.frames)})
        self._save_manifest()

    @property
    def resumed(self) -> bool:
        return any(self.frames.values())

    def _save_manifest(self) -> None:
        tmp = self.root / (DATASET_FILE + ".tmp")
        tmp.write_text(json.dumps(self.manifest, indent=1))
        os.replace(tmp, self.root / DATASET_FILE)

    def add(self, frame: Frame) -> int:
        """Write one frame of one camera; returns its index in that camera."""
        import cv2

        h = frame.header
        if h.camera not in self.frames:
            raise DatasetError(f"camera {h.camera!r} is not in this recording ({', '.join(self.cameras)})")
        missing = [x for x in self.passes if x not in frame.passes]
        if missing:
            raise DatasetError(f"frame {h.camera}#{h.seq} lacks the passes {missing}")
        index = self.frames[h.camera]
        for pass_name in self.passes:
            path = image_path(self.root, h.camera, pass_name, index, self.depth_format)
            if pass_name == "depth" and self.depth_format == "png":
                if not cv2.imwrite(str(path), depth_to_png(frame["depth"], self.depth_scale_m)):
                    raise OSError(f"could not write {path}")
            else:
                write_pass(path, pass_name, frame[pass_name])
        segmentation = {}
        if "instance" in frame.passes:
            instance = frame["instance"]
            for obj in h.objects:
                if obj.box_px is not None:
                    segmentation[str(obj.instance_id)] = rle(instance, obj.instance_id, obj.box_px)
        record = {"frame": index, "header": h.model_dump(mode="json"), "segmentation": segmentation}
        with open(self.root / h.camera / FRAMES_FILE, "a", encoding="utf-8") as f:
            f.write(json.dumps(record, separators=(",", ":")) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.frames[h.camera] = index + 1
        return index

    def add_world_events(self, tick: int, sim_time_s: float, events: list) -> None:
        """The world events of one stepped instant (``FrameDone.events``): they reach the
        dataset even when none of its cameras rendered that tick."""
        if not events:
            return
        line = {"tick": tick, "sim_time_s": sim_time_s, "events": [e if isinstance(e, dict) else e.model_dump(mode="json") for e in events]}
        with open(self.root / WORLD_EVENTS_FILE, "a", encoding="utf-8") as f:
            f.write(json.dumps(line, separators=(",", ":")) + "\n")

    def finish(self) -> dict:
        """Rebuild every ground-truth file from the frames on disk; returns their counts."""
        self.manifest["runs"][-1]["last_frames"] = dict(self.frames)
        self._save_manifest()
        return build_ground_truth(self.root)


CONVENTIONS = {
    "frames": "frames.jsonl 'frame', coco.json images' 'frame' and KITTI's frame are 0-based; image files, gt.txt, "
              "mtmc_gt.txt and ReID file names count from 1 (frame 0 is 000001)",
    "pixels": "headers (ObjectTruth): OpenCV pixel frame, pixel (u, v) centred at integers; coco.json: pixel (u, v) covers "
              "u … u+1; gt.txt: 1-based, the top-left pixel is (1, 1); KITTI: 0-based pixel indices",
    "instance_ids": "the entities' ids, the same in every camera, file and run; 0 in the instance images = no object (sky); "
                    "ids that no header lists are static scenery (each static object or merged mesh has its own)",
}


# -- ground truth from frames.jsonl --------------------------------------------------------


def load_frames(root: Path) -> dict[str, list[dict]]:
    manifest = json.loads((Path(root) / DATASET_FILE).read_text())
    return {cam: _read_frames(Path(root) / cam / FRAMES_FILE) for cam in manifest["cameras"]}


def visibility(o: dict) -> float:
    """The fraction of an object seen: ``visible_fraction × (1 − truncation)``."""
    return o["visible_fraction"] * (1.0 - o["truncation"])


def _clip_box(box, width_px: int, height_px: int) -> tuple[float, float, float, float]:
    """A continuous box (pixel u covers u - 0.5 … u + 0.5) cut to the image."""
    x0, y0, x1, y1 = box
    return max(x0, -0.5), max(y0, -0.5), min(x1, width_px - 0.5), min(y1, height_px - 0.5)


def mot_lines(records: list[dict], amodal: bool = False, min_visibility: float = MOT_MIN_VISIBILITY) -> list[str]:
    """MOT-Challenge gt.txt: ``frame, id, bb_left, bb_top, bb_width, bb_height, conf, class,
    visibility``; frames and pixels 1-based (the top-left pixel is (1, 1)). The box is the
    tight box of the object's visible pixels (its instance mask); with ``amodal`` its full
    extent (the projected 3-D box, MOT17's convention, which may reach past the image). An
    object with ``visibility`` below ``min_visibility`` — also one fully hidden, listed with
    its amodal box cut to the image — has conf 0: MOT tools ignore it."""
    out = []
    for r in records:
        h = r["header"]
        for o in h["objects"]:
            seen = visibility(o) if o["box_px"] is not None else 0.0
            if amodal or o["box_px"] is None:
                x0, y0, x1, y1 = o["amodal_box_px"] if amodal else _clip_box(o["amodal_box_px"], h["width_px"], h["height_px"])
                # continuous (pixel u covers u - 0.5 … u + 0.5): pixel u is MOT's u + 1.
                left, top, width, height = x0 + 0.5 + 1, y0 + 0.5 + 1, x1 - x0, y1 - y0
            else:
                x0, y0, x1, y1 = o["box_px"]  # pixel indices, maxima exclusive
                left, top, width, height = x0 + 1, y0 + 1, x1 - x0, y1 - y0
            conf = 1 if o["box_px"] is not None and seen >= min_visibility else 0
            cls = MOT_CLASS.get(o["class_name"], MOT_OTHER_CLASS)
            out.append(f"{r['frame'] + 1},{o['instance_id']},{left:.2f},{top:.2f},{width:.2f},{height:.2f},{conf},{cls},{seen:.4f}")
    out.sort(key=lambda line: tuple(int(x) for x in line.split(",")[:2]))
    return out


def _seqinfo(camera: str, records: list[dict], fps: float | None) -> str:
    h = records[0]["header"] if records else {"width_px": 0, "height_px": 0}
    return ("[Sequence]\n" f"name={camera}\n" f"imDir={PASS_FOLDER['rgb']}\n" f"frameRate={fps or 0:g}\n" f"seqLength={len(records)}\n"
            f"imWidth={h['width_px']}\n" f"imHeight={h['height_px']}\n" "imExt=.png\n")


def _coco_keypoints(o: dict) -> tuple[list[float], int] | None:
    """COCO ``keypoints`` (x, y, v per joint; x, y in COCO's continuous frame, 0, 0 when not
    labelled) and ``num_keypoints`` of an object whose header carries ``keypoints_px``."""
    points = o.get("keypoints_px")
    if not points:
        return None
    flat, labelled = [], 0
    for u, v, vis in points:
        vis = int(vis)
        if vis > 0:
            flat += [round(float(u) + 0.5, 2), round(float(v) + 0.5, 2), vis]
            labelled += 1
        else:
            flat += [0, 0, 0]
    return flat, labelled


def coco(frames: dict[str, list[dict]]) -> dict:
    """COCO instances: an annotation per object with visible pixels (``iscrowd`` 0, its exact
    mask as RLE, ``area`` its pixel count, ``bbox`` its tight box), person keypoints when the
    headers carry them; ``categories`` are the classes annotated (an object listed only
    while fully hidden adds none), with the semantic class ids as category ids."""
    images, annotations = [], []
    annotated: set[int] = set()
    with_keypoints = False
    for cam, records in frames.items():
        for r in records:
            h = r["header"]
            image_id = len(images) + 1
            images.append({"id": image_id, "file_name": f"{cam}/{PASS_FOLDER['rgb']}/{image_stem(r['frame'])}.png", "width": h["width_px"],
                           "height": h["height_px"], "camera": cam, "frame": r["frame"], "frame_number": r["frame"] + 1,
                           "tick": h["tick"], "sim_time_s": h["sim_time_s"]})
            for o in h["objects"]:
                if o["box_px"] is None:
                    continue
                annotated.add(o["class_id"])
                x0, y0, x1, y1 = o["box_px"]
                ann = {"id": len(annotations) + 1, "image_id": image_id, "category_id": o["class_id"],
                       "bbox": [x0, y0, x1 - x0, y1 - y0], "area": o["visible_px"], "iscrowd": 0,
                       "track_id": o["instance_id"], "entity": o["name"], "visible_fraction": o["visible_fraction"],
                       "truncation": o["truncation"], "visibility": visibility(o), "amodal_bbox": _xywh(o["amodal_box_px"])}
                segmentation = r.get("segmentation", {}).get(str(o["instance_id"]))
                if segmentation:
                    ann["segmentation"] = segmentation
                keypoints = _coco_keypoints(o)
                if keypoints is not None:
                    ann["keypoints"], ann["num_keypoints"] = keypoints
                    with_keypoints = True
                annotations.append(ann)
    categories = []
    for c in CLASSES:
        if c.id in annotated:
            category = {"id": c.id, "name": c.name, "supercategory": c.name}
            if c.name == "person" and with_keypoints:
                category.update(keypoints=COCO_KEYPOINTS, skeleton=COCO_SKELETON)
            categories.append(category)
    return {"info": {"description": "MSS recording", "version": "2"}, "images": images, "annotations": annotations,
            "categories": categories}


def _xywh(box) -> list[float]:
    x0, y0, x1, y1 = box
    return [x0 + 0.5, y0 + 0.5, x1 - x0, y1 - y0]  # to COCO's continuous frame (pixel u covers u … u + 1)


def attributes(frames: dict[str, list[dict]]) -> dict:
    """Per identity (instance id), its ``attributes`` as the first header listing it gave them."""
    out: dict[str, dict] = {}
    for records in frames.values():
        for r in records:
            for o in r["header"]["objects"]:
                if o.get("attributes") and str(o["instance_id"]) not in out:
                    out[str(o["instance_id"])] = {"entity": o["name"], "class_name": o["class_name"], "attributes": o["attributes"]}
    return dict(sorted(out.items(), key=lambda kv: int(kv[0])))


def _wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def kitti_lines(records: list[dict]) -> list[str]:
    """KITTI tracking labels: ``frame track_id type truncated occluded alpha left top right
    bottom height width length x y z rotation_y``. Frames 0-based; the tight box as 0-based
    pixel indices of its first and last pixel; the 3-D box in the camera frame (x right, y
    down, z forward; ``x y z`` its bottom centre, ``rotation_y`` about the camera's y axis, 0
    when the object's length points along x); ``occluded`` 0 (visible_fraction ≥ 0.9), 1 (≥
    0.5), 2 (less). Objects with visible pixels only."""
    out = []
    for r in records:
        h = r["header"]
        T = np.asarray(h["world_from_camera"], float)
        R_wc, C = T[:3, :3], T[:3, 3]
        for o in h["objects"]:
            if o["box_px"] is None:
                continue
            x0, y0, x1, y1 = o["box_px"]
            length, width, height = o["size_m"]
            foot = (np.asarray(o["foot_m"], float) - C) @ R_wc
            yaw = math.radians(o["yaw_deg"])
            heading = np.array([math.cos(yaw), math.sin(yaw), 0.0]) @ R_wc  # the length axis, camera frame
            rotation_y = math.atan2(-heading[2], heading[0])
            alpha = _wrap_angle(rotation_y - math.atan2(foot[0], foot[2]))
            vf = o["visible_fraction"]
            occluded = 0 if vf >= 0.9 else 1 if vf >= 0.5 else 2
            out.append(f"{r['frame']} {o['instance_id']} {KITTI_TYPE.get(o['class_name'], 'Misc')} {o['truncation']:.4f} {occluded} "
                       f"{alpha:.4f} {x0:.2f} {y0:.2f} {x1 - 1:.2f} {y1 - 1:.2f} {height:.4f} {width:.4f} {length:.4f} "
                       f"{foot[0]:.4f} {foot[1]:.4f} {foot[2]:.4f} {rotation_y:.4f}")
    return out


def _kitti_calib(records: list[dict]) -> str:
    K = np.asarray(records[0]["header"]["K"], float) if records else np.eye(3)
    P = np.hstack([K, np.zeros((3, 1))])
    eye = " ".join(f"{v:.12e}" for v in np.eye(3).ravel())
    lines = [f"P{i}: " + " ".join(f"{v:.12e}" for v in P.ravel()) for i in range(4)]
    return "\n".join(lines + [f"R_rect {eye}", "Tr_velo_cam " + " ".join(f"{v:.12e}" for v in np.eye(4)[:3].ravel()),
                              "Tr_imu_velo " + " ".join(f"{v:.12e}" for v in np.eye(4)[:3].ravel())]) + "\n"


def _reid_defaults() -> dict:
    return {"min_height_px": REID_MIN_HEIGHT_PX, "min_visibility": REID_MIN_VISIBILITY}


def reid_file_name(pid: int, camera_number: int, frame: int, sequence: int = 1) -> str:
    """Market-1501's ``PID_cCsS_FFFFFF_00.jpg`` (frame counted from 1, like the images)."""
    return f"{pid:04d}_c{camera_number}s{sequence}_{frame + 1:06d}_00.jpg"


def export_reid(root: str | Path, frames: dict[str, list[dict]], min_height_px: int = REID_MIN_HEIGHT_PX,
                min_visibility: float = REID_MIN_VISIBILITY) -> dict:
    """Person crops (the tight box of the visible pixels, from ``img1``) in the Market-1501
    layout under ``root/reid``: identities (instance ids) sorted, every other one to
    ``bounding_box_train``, the rest to the test split, where an identity seen by two or
    more cameras gets one ``query`` crop per camera (its first) and every other crop goes to
    ``bounding_box_test``. A crop is kept when its box is at least ``min_height_px`` tall
    and its visibility at least ``min_visibility``. Camera ``C`` is the camera's number in
    calibration.json. Returns the crop counts per folder."""
    import cv2

    root = Path(root)
    out = root / "reid"
    if out.exists():
        shutil.rmtree(out)
    crops: dict[int, list[tuple[int, str, dict, tuple]]] = {}
    numbers = {}
    for number, (cam, records) in enumerate(frames.items(), 1):
        numbers[cam] = number
        for r in records:
            for o in r["header"]["objects"]:
                box = o["box_px"]
                if o["class_name"] != "person" or box is None or box[3] - box[1] < min_height_px or visibility(o) < min_visibility:
                    continue
                crops.setdefault(o["instance_id"], []).append((number, cam, r, tuple(box)))
    ids = sorted(crops)
    train, test = ids[0::2], ids[1::2]
    folders = {name: out / name for name in ("bounding_box_train", "query", "bounding_box_test")}
    for folder in folders.values():
        folder.mkdir(parents=True, exist_ok=True)
    counts = dict.fromkeys(folders, 0)
    images: dict[Path, np.ndarray] = {}

    def write(folder: str, pid: int, number: int, cam: str, r: dict, box: tuple) -> None:
        path = image_path(root, cam, "rgb", r["frame"])
        if path not in images:
            images.clear()  # one image at a time: the crops of a frame come together
            images[path] = cv2.imread(str(path))
            if images[path] is None:
                raise DatasetError(f"cannot read {path} for the ReID export")
        x0, y0, x1, y1 = box
        target = folders[folder] / reid_file_name(pid, number, r["frame"])
        if not cv2.imwrite(str(target), images[path][y0:y1, x0:x1], [cv2.IMWRITE_JPEG_QUALITY, 95]):
            raise OSError(f"could not write {target}")
        counts[folder] += 1

    queries = []
    for pid in ids:
        items = sorted(crops[pid], key=lambda c: (c[0], c[2]["frame"]))
        if pid in train:
            for number, cam, r, box in items:
                write("bounding_box_train", pid, number, cam, r, box)
            continue
        in_cameras = {c[0] for c in items}
        first = set()
        for number, cam, r, box in items:
            if len(in_cameras) >= 2 and number not in first:
                first.add(number)
                queries.append(pid)
                write("query", pid, number, cam, r, box)
            else:
                write("bounding_box_test", pid, number, cam, r, box)
    summary = {"layout": "Market-1501", "file_name": "PID_cCsS_FFFFFF_00.jpg: PID the instance id, C the camera number, S 1, "
               "FFFFFF the frame counted from 1", "cameras": numbers, "train_ids": train, "test_ids": test,
               "query_ids": sorted(set(queries)), "min_height_px": min_height_px, "min_visibility": min_visibility, "crops": counts}
    (out / "identities.json").write_text(json.dumps(summary, indent=1))
    return counts


def calibration(frames: dict[str, list[dict]]) -> dict:
    cams = {}
    for number, (cam, records) in enumerate(frames.items(), 1):
        if not records:
            continue
        first = records[0]["header"]
        moving = any(r["header"]["world_from_camera"] != first["world_from_camera"] or r["header"]["K"] != first["K"] for r in records)
        entry = {"camera_id": number, "width_px": first["width_px"], "height_px": first["height_px"], "K": first["K"],
                 "dist_coeffs": first.get("dist_coeffs", [0.0] * 5), "lens_model": first.get("lens_model", "pinhole"),
                 "world_from_camera": first["world_from_camera"], "moving": moving}
        if first.get("readout_s") is not None:  # a rolling shutter: rows read over this time, the middle one at the frame's instant
            entry["readout_s"] = first["readout_s"]
        if first.get("far_m") is not None:  # the clipping planes: depth and ground truth end there
            entry["near_m"], entry["far_m"] = first["near_m"], first["far_m"]
        if moving:
            entry["frames"] = [{"frame": r["frame"], "tick": r["header"]["tick"], "sim_time_s": r["header"]["sim_time_s"],
                                "K": r["header"]["K"], "world_from_camera": r["header"]["world_from_camera"]} for r in records]
        cams[cam] = entry
    return {"convention": "world_from_camera: 4×4, camera x right, y down, z forward (OpenCV); world x east, y north, z up, metres; "
                          "K in pixels with pixel (u, v) centred at integer coordinates; dist_coeffs as OpenCV reads them for lens_model: "
                          "pinhole and brown_conrady (k1, k2, p1, p2, k3[, k4, k5, k6]) with cv2.undistort / cv2.projectPoints, "
                          "fisheye (k1, k2, k3, k4) with cv2.fisheye.undistortImage / cv2.fisheye.projectPoints (docs/sensor.md)",
            "cameras": cams}


def mtmc_lines(frames: dict[str, list[dict]]) -> list[str]:
    """AI City Challenge MTMC: ``camera_id obj_id frame_id xmin ymin width height xworld yworld``
    (camera ids as in calibration.json, frames 1-based, the visible box in pixels, the
    object's ground point in world metres instead of GPS)."""
    out = []
    for number, (cam, records) in enumerate(frames.items(), 1):
        for r in records:
            for o in r["header"]["objects"]:
                if o["box_px"] is None:
                    continue
                x0, y0, x1, y1 = o["box_px"]
                fx, fy = o["foot_m"][0], o["foot_m"][1]
                out.append((number, o["instance_id"], r["frame"] + 1, f"{number} {o['instance_id']} {r['frame'] + 1} {x0} {y0} {x1 - x0} {y1 - y0} {fx:.3f} {fy:.3f}"))
    return [line for *_key, line in sorted(out)]


def _world_event_lines(root: Path | None) -> list[dict]:
    path = root / WORLD_EVENTS_FILE if root is not None else None
    if path is None or not path.is_file():
        return []
    lines = []
    for text in path.read_text(encoding="utf-8").splitlines():
        try:
            lines.append(json.loads(text))
        except json.JSONDecodeError:
            continue  # a line torn by an interrupted run; later runs appended after it
    return lines


def events(frames: dict[str, list[dict]], root: Path | None = None) -> dict:
    """World events (each once, though every camera's frames carry them, and with those of
    ``world_events.jsonl`` under ``root``), per-camera
    ``enter_view``/``leave_view`` (an object's visible box appears / disappears between two
    consecutive frames of the camera) and hand-overs between cameras."""
    world, seen = [], set()
    delivered = [(line["tick"], line["events"]) for line in _world_event_lines(root)]
    delivered += [(r["header"]["tick"], r["header"].get("events", [])) for records in frames.values() for r in records]
    for tick, evs in delivered:
        for e in evs:
            key = (e["type"], e["sim_time_s"], e["entity"], e.get("other"))
            if key not in seen:
                seen.add(key)
                world.append({**e, "tick": tick})
    world.sort(key=lambda e: (e["sim_time_s"], e["type"], e["entity"]))
    view = []
    for cam, records in frames.items():
        before: dict[int, str] = {}
        for k, r in enumerate(records):
            h = r["header"]
            now = {o["instance_id"]: o["name"] for o in h["objects"] if o["box_px"] is not None}
            if k > 0:
                for iid in sorted(now.keys() - before.keys()):
                    view.append({"type": "enter_view", "camera": cam, "frame": r["frame"], "tick": h["tick"], "sim_time_s": h["sim_time_s"],
                                 "instance_id": iid, "entity": now[iid]})
                for iid in sorted(before.keys() - now.keys()):
                    view.append({"type": "leave_view", "camera": cam, "frame": r["frame"], "tick": h["tick"], "sim_time_s": h["sim_time_s"],
                                 "instance_id": iid, "entity": before[iid]})
            before = now
    view.sort(key=lambda e: (e["sim_time_s"], e["type"] != "leave_view", e["camera"], e["instance_id"]))
    return {"world_events": world, "view_events": view, "handovers": handovers(frames, view)}


def handovers(frames: dict[str, list[dict]], view: list[dict]) -> list[dict]:
    """An object entering camera B's view after it was seen by camera A: from A to B —
    ``overlap`` when A still sees it, else ``gap_s`` since it left A."""
    first_seen: dict[tuple[str, int], float] = {}
    for cam, records in frames.items():
        if records:
            h = records[0]["header"]
            for o in h["objects"]:
                if o["box_px"] is not None:
                    first_seen[(cam, o["instance_id"])] = h["sim_time_s"]
    watching: dict[int, set[str]] = {}
    for (cam, iid) in first_seen:
        watching.setdefault(iid, set()).add(cam)
    last_left: dict[int, tuple[str, float]] = {}
    out = []
    for e in view:
        iid, cam = e["instance_id"], e["camera"]
        cams = watching.setdefault(iid, set())
        if e["type"] == "leave_view":
            cams.discard(cam)
            last_left[iid] = (cam, e["sim_time_s"])
            continue
        others = sorted(cams - {cam})
        if others:
            for src in others:
                out.append({"instance_id": iid, "entity": e["entity"], "from_camera": src, "to_camera": cam, "tick": e["tick"],
                            "sim_time_s": e["sim_time_s"], "overlap": True, "gap_s": 0.0})
        elif iid in last_left and last_left[iid][0] != cam:
            src, t_left = last_left[iid]
            out.append({"instance_id": iid, "entity": e["entity"], "from_camera": src, "to_camera": cam, "tick": e["tick"],
                        "sim_time_s": e["sim_time_s"], "overlap": False, "gap_s": e["sim_time_s"] - t_left})
        cams.add(cam)
    return out


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def build_ground_truth(root: str | Path) -> dict:
    """(Re)write gt.txt, gt_amodal.txt and seqinfo.ini per camera, the seqmap, coco.json,
    KITTI labels, attributes.json, calibration.json, mtmc_gt.txt, events.json and (when the
    recording asked for it) the ReID export from the frames.jsonl files; returns how many of
    each were written."""
    root = Path(root)
    manifest = json.loads((root / DATASET_FILE).read_text())
    frames = load_frames(root)
    for cam, records in frames.items():
        _write_text(root / cam / "gt" / "gt.txt", "".join(line + "\n" for line in mot_lines(records)))
        _write_text(root / cam / "gt" / "gt_amodal.txt", "".join(line + "\n" for line in mot_lines(records, amodal=True)))
        _write_text(root / cam / "seqinfo.ini", _seqinfo(cam, records, manifest.get("fps", {}).get(cam)))
        _write_text(root / "kitti" / "label_02" / f"{cam}.txt", "".join(line + "\n" for line in kitti_lines(records)))
        _write_text(root / "kitti" / "calib" / f"{cam}.txt", _kitti_calib(records))
    _write_text(root / SEQMAP_FILE, "name\n" + "".join(f"{cam}\n" for cam in frames))
    _write_text(root / "kitti" / "evaluate_tracking.seqmap", "".join(f"{cam} empty 000000 {len(r):06d}\n" for cam, r in frames.items()))
    c = coco(frames)
    _write_text(root / "coco.json", json.dumps(c))
    attrs = attributes(frames)
    if attrs:
        _write_text(root / "attributes.json", json.dumps(attrs, indent=1))
    _write_text(root / "calibration.json", json.dumps(calibration(frames), indent=1))
    mtmc = mtmc_lines(frames)
    _write_text(root / "mtmc_gt.txt", "".join(line + "\n" for line in mtmc))
    ev = events(frames, root)
    _write_text(root / "events.json", json.dumps(ev, indent=1))
    counts = {"frames": {cam: len(r) for cam, r in frames.items()}, "coco_annotations": len(c["annotations"]), "mtmc_lines": len(mtmc),
              "world_events": len(ev["world_events"]), "view_events": len(ev["view_events"]), "handovers": len(ev["handovers"]),
              "identities_with_attributes": len(attrs)}
    if manifest.get("reid"):
        counts["reid"] = export_reid(root, frames, **manifest["reid"])
    return counts
