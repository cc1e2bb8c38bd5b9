"""A recorded dataset on disk: images of every pass per camera and the ground-truth files
built from the frames' headers. Pure file work: no sockets (``mss record`` feeds it).

Layout (docs/datasets.md)::

    DIR/dataset.json                    what was recorded: scene, cameras, passes, runs
    DIR/<camera>/<pass>/<frame+1:06d>.png rgb, semantic (palette), instance (R·65536+G·256+B),
                                        depth (uint16 mm PNG, or float32 m EXR)
    DIR/<camera>/frames.jsonl           one line per frame: its index, header, polygons
    DIR/<camera>/gt/gt.txt              MOT-Challenge ground truth
    DIR/<camera>/seqinfo.ini            MOT-Challenge sequence description
    DIR/coco.json                       COCO instances (bbox, area, polygons)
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
import os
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
# MOT-Challenge class ids (MOT17/MOT20) where one fits; the others are above MOT's 1…12, so
# MOT tools ignore them (the exact class is in coco.json and frames.jsonl).
MOT_CLASS = {"person": 1, "car": 3, "bus_truck": 3}
MOT_OTHER_CLASS = 13


class DatasetError(ValueError):
    """A folder that holds another recording than the one asked for."""


def image_stem(index: int) -> str:
    """Images are numbered from 1, like MOT-Challenge frames: frame index 0 is 000001.png, the
    frame that gt.txt calls 1 (MOT tools open ``<imDir>/<frame:06d><imExt>``)."""
    return f"{index + 1:06d}"


def _image_path(root: Path, camera: str, pass_name: str, index: int, depth_format: str) -> Path:
    suffix = ".exr" if pass_name == "depth" and depth_format == "exr" else ".png"
    return root / camera / pass_name / f"{image_stem(index)}{suffix}"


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


def polygons(mask: np.ndarray) -> list[list[float]]:
    """COCO polygons (x0, y0, x1, y1, …, in COCO's continuous pixel coordinates) of a binary
    mask's outer contours, from OpenCV; contours of fewer than 3 points become their pixels' squares."""
    import cv2

    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = []
    for c in contours:
        pts = c.reshape(-1, 2).astype(float)
        if len(pts) < 3:  # a line or a dot: its pixels' outline
            x0, y0 = pts.min(axis=0)
            x1, y1 = pts.max(axis=0) + 1
            out.append([x0, y0, x1, y0, x1, y1, x0, y1])
        else:
            # findContours walks pixel centres; COCO's pixel (u, v) covers u … u + 1: centre at u + 0.5.
            out.append((pts + 0.5).ravel().round(2).tolist())
    return out


class DatasetWriter:
    """Writes frames into ``root``; continues a recording already there (same cameras and
    passes) from its next frame."""

    def __init__(self, root: str | Path, cameras: list[str], passes: list[str], depth_format: str = "png",
                 scene: str = "", fps: dict[str, float] | None = None) -> None:
        self.root = Path(root)
        self.cameras = list(cameras)
        self.passes = list(passes)
        self.depth_format = depth_format
        bad = [x for x in self.passes if x not in PASSES]
        if bad:
            raise DatasetError(f"unknown passes {bad}; passes: {', '.join(PASSES)}")
        self.root.mkdir(parents=True, exist_ok=True)
        manifest_path = self.root / DATASET_FILE
        if manifest_path.is_file():
            manifest = json.loads(manifest_path.read_text())
            mine = {"scene": scene, "cameras": self.cameras, "passes": self.passes, "depth_format": depth_format}
            theirs = {k: manifest.get(k) for k in mine}
            if scene == "":
                mine["scene"] = theirs["scene"]
            if theirs != mine:
                raise DatasetError(f"{self.root} holds another recording ({theirs}); this one is {mine}: use another --out")
            self.manifest = manifest
        else:
            self.manifest = {"format": "mss-dataset", "version": 1, "scene": scene, "cameras": self.cameras, "passes": self.passes,
                             "depth_format": depth_format, "fps": fps or {}, "runs": []}
        self.frames: dict[str, int] = {}
        for cam in self.cameras:
            for pass_name in self.passes:
                (self.root / cam / pass_name).mkdir(parents=True, exist_ok=True)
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
        h = frame.header
        if h.camera not in self.frames:
            raise DatasetError(f"camera {h.camera!r} is not in this recording ({', '.join(self.cameras)})")
        missing = [x for x in self.passes if x not in frame.passes]
        if missing:
            raise DatasetError(f"frame {h.camera}#{h.seq} lacks the passes {missing}")
        index = self.frames[h.camera]
        for pass_name in self.passes:
            write_pass(_image_path(self.root, h.camera, pass_name, index, self.depth_format), pass_name, frame[pass_name])
        segmentation = {}
        if "instance" in frame.passes:
            instance = frame["instance"]
            for obj in h.objects:
                if obj.box_px is not None:
                    x0, y0, x1, y1 = obj.box_px
                    crop = polygons(instance[y0:y1, x0:x1] == obj.instance_id)  # the box only: fast on large images
                    segmentation[str(obj.instance_id)] = [[v + (x0 if i % 2 == 0 else y0) for i, v in enumerate(poly)] for poly in crop]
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


# -- ground truth from frames.jsonl --------------------------------------------------------


def load_frames(root: Path) -> dict[str, list[dict]]:
    manifest = json.loads((Path(root) / DATASET_FILE).read_text())
    return {cam: _read_frames(Path(root) / cam / FRAMES_FILE) for cam in manifest["cameras"]}


def mot_lines(records: list[dict]) -> list[str]:
    """MOT-Challenge gt.txt: ``frame, id, bb_left, bb_top, bb_width, bb_height, conf, class,
    visibility``; frames and pixels 1-based. The box is the object's full extent (the amodal
    box, MOT's convention: it may reach past the image), visibility the fraction seen."""
    out = []
    for r in records:
        for o in r["header"]["objects"]:
            x0, y0, x1, y1 = o["amodal_box_px"]
            # amodal boxes are continuous (pixel u covers u - 0.5 … u + 0.5): pixel u is MOT's u + 1.
            left, top = x0 + 0.5 + 1, y0 + 0.5 + 1
            visibility = o["visible_fraction"] * (1.0 - o["truncation"])
            cls = MOT_CLASS.get(o["class_name"], MOT_OTHER_CLASS)
            out.append(f"{r['frame'] + 1},{o['instance_id']},{left:.2f},{top:.2f},{x1 - x0:.2f},{y1 - y0:.2f},1,{cls},{visibility:.4f}")
    out.sort(key=lambda line: tuple(int(x) for x in line.split(",")[:2]))
    return out


def _seqinfo(camera: str, records: list[dict], fps: float | None) -> str:
    h = records[0]["header"] if records else {"width_px": 0, "height_px": 0}
    return ("[Sequence]\n" f"name={camera}\n" "imDir=rgb\n" f"frameRate={fps or 0:g}\n" f"seqLength={len(records)}\n"
            f"imWidth={h['width_px']}\n" f"imHeight={h['height_px']}\n" "imExt=.png\n")


def coco(frames: dict[str, list[dict]]) -> dict:
    images, annotations = [], []
    for cam, records in frames.items():
        for r in records:
            h = r["header"]
            image_id = len(images) + 1
            images.append({"id": image_id, "file_name": f"{cam}/rgb/{image_stem(r['frame'])}.png", "width": h["width_px"],
                           "height": h["height_px"], "camera": cam, "frame": r["frame"], "tick": h["tick"], "sim_time_s": h["sim_time_s"]})
            for o in h["objects"]:
                if o["box_px"] is None:
                    continue
                x0, y0, x1, y1 = o["box_px"]
                ann = {"id": len(annotations) + 1, "image_id": image_id, "category_id": o["class_id"],
                       "bbox": [x0, y0, x1 - x0, y1 - y0], "area": o["visible_px"], "iscrowd": 0,
                       "track_id": o["instance_id"], "entity": o["name"], "visible_fraction": o["visible_fraction"],
                       "truncation": o["truncation"], "amodal_bbox": _xywh(o["amodal_box_px"])}
                segmentation = r.get("segmentation", {}).get(str(o["instance_id"]))
                if segmentation:
                    ann["segmentation"] = segmentation
                annotations.append(ann)
    categories = [{"id": c.id, "name": c.name, "supercategory": c.name} for c in CLASSES]
    return {"info": {"description": "MSS recording", "version": "1"}, "images": images, "annotations": annotations, "categories": categories}


def _xywh(box) -> list[float]:
    x0, y0, x1, y1 = box
    return [x0 + 0.5, y0 + 0.5, x1 - x0, y1 - y0]  # to COCO's continuous frame (pixel u covers u … u + 1)


def calibration(frames: dict[str, list[dict]]) -> dict:
    cams = {}
    for number, (cam, records) in enumerate(frames.items(), 1):
        if not records:
            continue
        first = records[0]["header"]
        moving = any(r["header"]["world_from_camera"] != first["world_from_camera"] or r["header"]["K"] != first["K"] for r in records)
        entry = {"camera_id": number, "width_px": first["width_px"], "height_px": first["height_px"], "K": first["K"],
                 "dist_coeffs": first.get("dist_coeffs", [0.0] * 5), "world_from_camera": first["world_from_camera"], "moving": moving}
        if moving:
            entry["frames"] = [{"frame": r["frame"], "tick": r["header"]["tick"], "sim_time_s": r["header"]["sim_time_s"],
                                "K": r["header"]["K"], "world_from_camera": r["header"]["world_from_camera"]} for r in records]
        cams[cam] = entry
    return {"convention": "world_from_camera: 4×4, camera x right, y down, z forward (OpenCV); world x east, y north, z up, metres; "
                          "K in pixels with pixel (u, v) centred at integer coordinates; dist_coeffs OpenCV (k1, k2, p1, p2, k3)",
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
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def build_ground_truth(root: str | Path) -> dict:
    """(Re)write gt.txt and seqinfo.ini per camera, coco.json, calibration.json, mtmc_gt.txt
    and events.json from the frames.jsonl files; returns how many of each were written."""
    root = Path(root)
    manifest = json.loads((root / DATASET_FILE).read_text())
    frames = load_frames(root)
    for cam, records in frames.items():
        (root / cam / "gt").mkdir(parents=True, exist_ok=True)
        lines = mot_lines(records)
        _write_text(root / cam / "gt" / "gt.txt", "".join(line + "\n" for line in lines))
        _write_text(root / cam / "seqinfo.ini", _seqinfo(cam, records, manifest.get("fps", {}).get(cam)))
    c = coco(frames)
    _write_text(root / "coco.json", json.dumps(c))
    _write_text(root / "calibration.json", json.dumps(calibration(frames), indent=1))
    mtmc = mtmc_lines(frames)
    _write_text(root / "mtmc_gt.txt", "".join(line + "\n" for line in mtmc))
    ev = events(frames, root)
    _write_text(root / "events.json", json.dumps(ev, indent=1))
    return {"frames": {cam: len(r) for cam, r in frames.items()}, "coco_annotations": len(c["annotations"]), "mtmc_lines": len(mtmc),
            "world_events": len(ev["world_events"]), "view_events": len(ev["view_events"]), "handovers": len(ev["handovers"])}
