"""Do detectors trained on real photographs believe our people? OpenCV's HOG people detector
and Haar cascades on MSS renders, beside the same detectors on real photographs.

    .venv/bin/python -m benchmarks.people [--quick] [--faces-only | --learned] [--json out.json]

- **HOG** (``cv2.HOGDescriptor_getDefaultPeopleDetector``, trained on INRIA pedestrians) runs on
  whole frames of every scene camera of eps_full and city_day at 640×480, and of four
  eye-level views of random walkers (5–9 m away: the scene cameras see few people ≥ 96 px
  tall), at several instants. Eligible people are ≥ 96 px tall, ≥ 80 % visible and untruncated; a detection
  matches a person when its IoU with the person's box framed as HOG frames people (the tight
  box grown to 128/96 of its height, width half the height) is ≥ 0.5; detections on people
  who are not eligible are ignored, the rest are false positives. Reported: recall at the
  lowest score threshold whose precision is ≥ 0.8.
- **Haar full body** (``haarcascade_fullbody.xml``) on crops of the same people (box + 25 %),
  and **Haar frontal face** (``haarcascade_frontalface_default.xml``) on close-ups: random
  identities facing the camera (±20°) 240–320 px tall on a floor under the sun, their crops
  enlarged ×2 (their faces are ~20 px, below the cascade's 24 px window).
- **A learned detector** (``--learned``): MediaPipe's BlazePose (a person detector and pose
  network trained on photographs, shipped inside the ``mediapipe`` 0.10.14 wheel) on a square
  crop (1.3 × the height) of every well-visible person ≥ 60 px tall (≥ 80 % visible,
  untruncated), enlarged to 256 px; a person is found when the pose's landmarks centre in
  their box. Scene cameras and two walker views per instant, the preview and standard
  presets side by side, and the photographs below through the same call. And MediaPipe's
  BlazeFace (short range) on the close-ups' heads by skin tone, beside LFW's faces at the
  same ~20 px. Install it beside the server's
  OpenCV without its dependencies (it asks for the windowed ``opencv-contrib-python``):
  ``pip install --no-deps mediapipe==0.10.14 absl-py attrs flatbuffers "protobuf<5"``.
- **Real photographs** that a package ships (scikit-image's ``camera``, a standing man, and
  ``astronaut``; and its ``lfw_subset`` faces from Labeled Faces in the Wild), through the
  same detectors and thresholds.

Engines: Workbench (the served default, the ``standard`` preset: FXAA) and ``cycles_fast``.
Figures depend on the render, not on the machine; the run time does.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import cv2
import numpy as np

import scenes
from mss_client import geometry
from mss_server.cameras import scene_camera_view
from mss_server.ground_truth import GroundTruth
from mss_server.renderer import PRESETS, CameraView, RenderPass, RenderQuality
from mss_server.world import EntityState, World, WorldState
from scenes.spec import Lighting, Plane, SceneObject, SceneSpec

MIN_HEIGHT_PX = 96
LEARNED_MIN_HEIGHT_PX = 60  # "well visible": as small as a surveillance view's people get
MIN_VISIBLE = 0.8
MIN_PRECISION = 0.8
FACE_MIN_HEIGHT_PX = 200
FACE_UPSCALE = 2.0  # faces of people 200–300 px tall are ~20 px: enlarged ×2 (real faces too)


def _hog() -> cv2.HOGDescriptor:
    hog = cv2.HOGDescriptor()
    hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
    return hog


def hog_detect(hog, rgb: np.ndarray) -> list[tuple[tuple[float, float, float, float], float]]:
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    boxes, weights = hog.detectMultiScale(bgr, hitThreshold=-0.5, winStride=(4, 4), padding=(8, 8), scale=1.05)
    return [((float(x), float(y), float(x + w), float(y + h)), float(s)) for (x, y, w, h), s in zip(boxes, np.ravel(weights))]


def hog_frame(box) -> tuple[float, float, float, float]:
    """A tight person box framed as HOG's training windows frame people (96 of 128 px tall)."""
    x0, y0, x1, y1 = box
    h = (y1 - y0) * 128 / 96
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return cx - h / 4, cy - h / 2, cx + h / 4, cy + h / 2


def iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def recall_at_precision(frames: list[tuple[list, list, list]], min_precision: float = MIN_PRECISION) -> dict:
    """frames: (detections [(box, score)], eligible boxes, ignored boxes). Greedy matching per
    frame by score; the recall at the lowest threshold with precision ≥ min_precision."""
    scored = []  # (score, is_true_positive)  — ignored detections dropped
    n_gt = sum(len(e) for _, e, _ in frames)
    for dets, eligible, ignored in frames:
        taken = set()
        for box, score in sorted(dets, key=lambda d: -d[1]):
            best, k = max(((iou(box, hog_frame(g)), k) for k, g in enumerate(eligible) if k not in taken), default=(0.0, -1))
            if best >= 0.5:
                taken.add(k)
                scored.append((score, True))
            elif any(iou(box, hog_frame(g)) >= 0.5 for g in ignored):
                continue
            else:
                scored.append((score, False))
    scored.sort(key=lambda s: -s[0])
    tp = fp = 0
    best = {"recall": 0.0, "precision": None, "threshold": None}
    for score, true in scored:
        tp, fp = tp + true, fp + (not true)
        precision = tp / (tp + fp)
        if precision >= min_precision and n_gt and tp / n_gt >= best["recall"]:
            best = {"recall": tp / n_gt, "precision": precision, "threshold": score}
    best["eligible"] = n_gt
    return best


def _cascade(name: str) -> cv2.CascadeClassifier:
    c = cv2.CascadeClassifier(cv2.data.haarcascades + name)
    if c.empty():
        raise RuntimeError(f"OpenCV ships no {name}")
    return c


def haar_hit(cascade, rgb: np.ndarray, box, min_size_px: int, region=None, upscale: float = 1.0) -> bool:
    """Does the cascade fire on the crop around ``box`` (with its detection's centre in
    ``region``, in image pixels, when given)? ``upscale`` enlarges the crop first (bicubic):
    the frontal-face cascade's smallest window is 24 px, larger than the face of a person
    200 px tall."""
    x0, y0, x1, y1 = box
    H, W = rgb.shape[:2]
    pad_x, pad_y = 0.25 * (x1 - x0), 0.25 * (y1 - y0) * 0.5
    cx0, cy0 = int(max(0, x0 - pad_x)), int(max(0, y0 - pad_y))
    cx1, cy1 = int(min(W, x1 + pad_x)), int(min(H, y1 + pad_y))
    crop = cv2.cvtColor(np.ascontiguousarray(rgb[cy0:cy1, cx0:cx1]), cv2.COLOR_RGB2GRAY)
    if upscale != 1.0:
        crop = cv2.resize(crop, None, fx=upscale, fy=upscale, interpolation=cv2.INTER_CUBIC)
    found = cascade.detectMultiScale(crop, scaleFactor=1.05, minNeighbors=3, minSize=(min_size_px, min_size_px))
    if len(found) == 0:
        return False
    found = np.asarray(found, dtype=float) / upscale
    if region is None:
        return True
    rx0, ry0, rx1, ry1 = region
    for fx, fy, fw, fh in found:
        u, v = cx0 + fx + fw / 2, cy0 + fy + fh / 2
        if rx0 <= u <= rx1 and ry0 <= v <= ry1:
            return True
    return False


def walker_views(state: WorldState, count: int, width_px: int, height_px: int, seed: int) -> list[CameraView]:
    """Eye-level cameras 5–9 m in front of random walkers (within ±60° of their heading),
    where people are as large as a detector expects them; the scene around them as it is."""
    rng = np.random.default_rng(seed)
    walkers = sorted(n for n, e in state.entities.items() if e.class_name == "person")
    views = []
    for k, name in enumerate(rng.choice(walkers, size=min(count, len(walkers)), replace=False) if walkers else []):
        e = state.entities[name]
        heading = math.atan2(e.world_from_entity[1, 0], e.world_from_entity[0, 0]) + math.radians(rng.uniform(-60, 60))
        d = rng.uniform(5.0, 9.0)
        foot = e.world_from_entity[:3, 3]
        eye = foot + np.array([d * math.cos(heading), d * math.sin(heading), 1.6])
        views.append(CameraView(name=f"walker_view_{k}", width_px=width_px, height_px=height_px, fov_deg=60.0,
                                world_from_camera=geometry.look_at(eye_m=eye, target_m=foot + np.array([0.0, 0.0, 0.9]))))
    return views


def scene_frames(renderer, name: str, quality: RenderQuality, instants_s, width_px=640, height_px=480, walker_views_per_instant=4,
                 min_height_px: int = MIN_HEIGHT_PX):
    """(rgb, eligible boxes, ignored boxes) for every scene camera, and a few eye-level views
    of walkers (:func:`walker_views`), at every instant; eligible people are at least
    ``min_height_px`` tall."""
    spec = scenes.load(name)
    world = World(spec)
    gt = GroundTruth(spec)
    renderer.load_scene(spec)
    out = []
    try:
        for t in instants_s:
            state = world.state_at(0, t)
            renderer.set_world_state(state)
            views = [scene_camera_view(spec, cam, state, width_px, height_px) for cam in spec.cameras if cam.parent is None]
            views += walker_views(state, walker_views_per_instant, width_px, height_px, seed=int(t * 10))
            for view in views:
                r = renderer.render(view, frozenset({RenderPass.RGB, RenderPass.INSTANCE}), quality)
                truths = [o for o in gt.objects(view, state, r.instance, r.coarse_ids) if o.class_name == "person" and o.box_px]
                eligible = [o.box_px for o in truths if o.box_px[3] - o.box_px[1] >= min_height_px and o.visible_fraction >= MIN_VISIBLE and o.truncation == 0]
                ignored = [o.box_px for o in truths if o.box_px not in eligible]
                out.append((r.rgb, eligible, ignored))
    finally:
        world.close()
    return out


def sheet_spec() -> SceneSpec:
    return SceneSpec(name="people_sheet", description="identities on a floor",
                     objects=[SceneObject(name="floor", shape=Plane(size_m=(400.0, 400.0)), class_name="sidewalk", color_rgb=(150, 150, 148))],
                     lighting=Lighting(sun_elevation_deg=50.0, sun_azimuth_deg=200.0), background_class="sky")


def closeup_frames(renderer, quality: RenderQuality, count: int, seed: int = 99, facing_deg: float = 180.0):
    """Random identities facing the camera (``facing_deg`` 180; 0: their backs to it), 240–320
    px tall, on the sheet floor under the sun."""
    try:
        from scenes import people
        from scenes.people import gait
    except ImportError:  # before the people issue: the box person template
        people = None
    rng = np.random.default_rng(seed)
    spec = sheet_spec()
    if people is None:
        from scenes.templates import person

        spec = spec.model_copy(update={"templates": [person()]})
    renderer.load_scene(spec)
    frames = []
    for k in range(count):
        yaw = math.radians(facing_deg + rng.uniform(-20, 20))
        pose = np.eye(4)
        pose[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
        if people is not None:
            identity = people.identity_for(seed, f"closeup.{k}")
            model = people.person_model(identity)
            template, joints, height = people.template_name(identity), gait.walk(rng.uniform(0, 6.3), 1.2, model.legs), model.height_m
        else:
            template, joints, height = "person", {}, 1.66
        entity = EntityState("p", 5, "person", pose, np.zeros(3), template=template, joints=joints)
        state = WorldState(tick=k, sim_time_s=0.0, entities={"p": entity})
        renderer.set_world_state(state)
        tall_px = rng.uniform(240, 320)
        fov = 2 * math.degrees(math.atan(480 / tall_px * height / 2 / 4.0)) * 640 / 480
        view = CameraView(name="close", width_px=640, height_px=480, fov_deg=min(fov, 120.0),
                          world_from_camera=geometry.look_at(eye_m=[-4.0, 0.0, 0.55 * height + 0.3], target_m=[0.0, 0.0, 0.55 * height]))
        r = renderer.render(view, frozenset({RenderPass.RGB, RenderPass.INSTANCE}), quality)
        ys, xs = np.nonzero(r.instance == 5)
        if len(ys):
            frames.append((r.rgb, (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1),
                           identity if people is not None else None))
    return frames


MEDIAPIPE_INSTALL = ('benchmarks.people --learned needs MediaPipe 0.10.14 (it ships BlazePose\'s weights): '
                     'pip install --no-deps mediapipe==0.10.14 absl-py attrs flatbuffers "protobuf<5"')


def _mediapipe():
    try:
        import mediapipe as mp
    except ImportError as exc:
        raise SystemExit(f"{MEDIAPIPE_INSTALL} ({exc})") from None
    return mp


def blazepose():
    return _mediapipe().solutions.pose.Pose(static_image_mode=True, model_complexity=1, min_detection_confidence=0.5)


def _square(rgb: np.ndarray, cx: float, cy: float, side: float) -> tuple[int, int, int, int]:
    """(X0, Y0, X1, Y1): a square of ``side`` pixels around (cx, cy), clipped to the image."""
    H, W = rgb.shape[:2]
    return (int(max(0, cx - side / 2)), int(max(0, cy - side / 2)),
            int(min(W, cx + side / 2)), int(min(H, cy + side / 2)))


def person_crop(rgb: np.ndarray, box, out_px: int = 256) -> tuple[np.ndarray, tuple[int, int, float]]:
    """A square 1.3 × the box's height around its centre (clipped to the image), enlarged to
    ``out_px`` tall; and (x0, y0, scale) to map the crop's pixels back."""
    x0, y0, x1, y1 = box
    X0, Y0, X1, Y1 = _square(rgb, (x0 + x1) / 2, (y0 + y1) / 2, 1.3 * (y1 - y0))
    scale = out_px / (Y1 - Y0)
    crop = cv2.resize(np.ascontiguousarray(rgb[Y0:Y1, X0:X1]), None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
    return crop, (X0, Y0, scale)


def blazepose_found(pose, rgb: np.ndarray, box) -> bool:
    """Does BlazePose find a person in the crop around ``box`` whose landmarks centre in it?"""
    crop, (X0, Y0, scale) = person_crop(rgb, box)
    found = pose.process(crop).pose_landmarks
    if found is None:
        return False
    h, w = crop.shape[:2]
    u = X0 + np.mean([p.x for p in found.landmark]) * w / scale
    v = Y0 + np.mean([p.y for p in found.landmark]) * h / scale
    return box[0] <= u <= box[2] and box[1] <= v <= box[3]


def learned_rows(renderer, instants_s, scenes_=("eps_full", "city_day"), presets=("preview", "standard")) -> list[dict]:
    """BlazePose's find rate on the scene cameras' well-visible people per scene and preset."""
    pose = blazepose()
    rows = []
    for scene in scenes_:
        for preset in presets:
            t0 = time.perf_counter()
            frames = scene_frames(renderer, scene, PRESETS[preset], instants_s, walker_views_per_instant=2,
                                  min_height_px=LEARNED_MIN_HEIGHT_PX)
            people = [(rgb, b) for rgb, e, _ in frames for b in e]
            found = [blazepose_found(pose, rgb, b) for rgb, b in people]
            tall = [f for (_, b), f in zip(people, found) if b[3] - b[1] >= 100]
            rows.append({"scene": scene, "preset": preset, "frames": len(frames), "people": len(people),
                         "blazepose_found": float(np.mean(found)) if found else None,
                         "people_100px_up": len(tall), "blazepose_found_100px_up": float(np.mean(tall)) if tall else None,
                         "seconds": round(time.perf_counter() - t0, 1)})
            print(rows[-1], flush=True)
    return rows


# On our close-ups' heads seen from behind (the control) BlazeFace scores 0.64 at the 90th
# percentile, facing the camera 0.79 at the 10th.
BLAZEFACE_MIN_SCORE = 0.7


def blazeface():
    # A low cut of its own: blazeface_found applies BLAZEFACE_MIN_SCORE to the reported score.
    return _mediapipe().solutions.face_detection.FaceDetection(model_selection=0, min_detection_confidence=0.1)


def blazeface_found(detector, gray_or_rgb: np.ndarray) -> bool:
    img = gray_or_rgb if gray_or_rgb.ndim == 3 else cv2.cvtColor(gray_or_rgb, cv2.COLOR_GRAY2RGB)
    found = detector.process(np.ascontiguousarray(img)).detections or []
    return any(d.score[0] >= BLAZEFACE_MIN_SCORE for d in found)  # the reported score, not mediapipe's own cut


def head_crop(rgb: np.ndarray, box, out_px: int = 128) -> np.ndarray:
    """A square around the head (the top fifth of a standing person's box), enlarged to
    ``out_px``: BlazeFace's short-range model wants the face to fill a good part of the image."""
    x0, y0, x1, y1 = box
    X0, Y0, X1, Y1 = _square(rgb, (x0 + x1) / 2, y0 + 0.1 * (y1 - y0), 0.28 * (y1 - y0))
    return cv2.resize(np.ascontiguousarray(rgb[Y0:Y1, X0:X1]), (out_px, out_px), interpolation=cv2.INTER_CUBIC)


def blazeface_row(renderer, count: int) -> dict:
    """BlazeFace on the close-ups' heads (:func:`closeup_frames`, as served: ``standard``), by
    skin tone (the three darkest of ``SKIN_RGB`` against the four lighter); the same heads
    from behind as a control (a "face" there is a false one); and LFW's real faces shrunk to
    the close-ups' ~20 px and enlarged the same way."""
    from scenes.people.identity import SKIN_RGB, identity as attributes
    from skimage import data

    detector = blazeface()
    found = {"lighter": [], "darker": []}
    for rgb, box, ident in closeup_frames(renderer, PRESETS["standard"], count):
        if box[3] - box[1] < FACE_MIN_HEIGHT_PX:
            continue
        tone = SKIN_RGB.index(attributes(ident).skin_rgb) if ident is not None else 0
        found["darker" if tone >= len(SKIN_RGB) - 3 else "lighter"].append(blazeface_found(detector, head_crop(rgb, box)))
    backs = [blazeface_found(detector, head_crop(rgb, box))
             for rgb, box, _ in closeup_frames(renderer, PRESETS["standard"], max(10, count // 2), facing_deg=0.0)
             if box[3] - box[1] >= FACE_MIN_HEIGHT_PX]
    real = []
    for face in data.lfw_subset()[:100]:
        small = cv2.resize((face * 255).astype(np.uint8), (20, 20), interpolation=cv2.INTER_AREA)
        padded = cv2.copyMakeBorder(small, 8, 8, 8, 8, cv2.BORDER_REPLICATE)
        real.append(blazeface_found(detector, cv2.resize(padded, (128, 128), interpolation=cv2.INTER_CUBIC)))
    return {"scene": "closeups", "detector": "blazeface",
            **{f"{k}_faces": len(v) for k, v in found.items()},
            **{f"{k}_found": float(np.mean(v)) if v else None for k, v in found.items()},
            "backs": len(backs), "backs_found_false": float(np.mean(backs)) if backs else None,
            "lfw_20px_found": float(np.mean(real))}


def blazepose_on_photos() -> dict:
    """The same call on the photographs scikit-image ships (the whole image as the crop)."""
    from skimage import data

    pose = blazepose()
    found = {}
    for name, img in (("camera", cv2.cvtColor(data.camera(), cv2.COLOR_GRAY2RGB)), ("astronaut", data.astronaut())):
        found[f"{name}_blazepose_found"] = pose.process(img).pose_landmarks is not None
    return found


def real_photos() -> dict:
    from skimage import data

    hog = _hog()
    face = _cascade("haarcascade_frontalface_default.xml")
    body = _cascade("haarcascade_fullbody.xml")
    camera = cv2.cvtColor(data.camera(), cv2.COLOR_GRAY2RGB)
    astronaut = data.astronaut()
    dets = hog_detect(hog, camera)
    faces = data.lfw_subset()[:100]  # the first 100 are faces
    hits = {100: 0, 20: 0}  # faces 100 px wide, and 20 px (the close-ups' faces) enlarged ×2 as theirs are
    for f in faces:
        for size in hits:
            img = cv2.resize((f * 255).astype(np.uint8), (size, size), interpolation=cv2.INTER_AREA if size < 25 else cv2.INTER_CUBIC)
            pad = size // 3
            img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
            if size < 25:
                img = cv2.resize(img, None, fx=FACE_UPSCALE, fy=FACE_UPSCALE, interpolation=cv2.INTER_CUBIC)
            hits[size] += len(face.detectMultiScale(img, scaleFactor=1.05, minNeighbors=3, minSize=(16, 16))) > 0
    gray_astro = cv2.cvtColor(astronaut, cv2.COLOR_RGB2GRAY)
    return {
        "camera_hog_best_score": max((s for _, s in dets), default=None),
        "camera_hog_found": bool(dets),
        "camera_haar_fullbody_found": len(body.detectMultiScale(cv2.cvtColor(camera, cv2.COLOR_RGB2GRAY), 1.05, 3)) > 0,
        "astronaut_face_found": len(face.detectMultiScale(gray_astro, 1.05, 3, minSize=(40, 40))) > 0,
        "lfw_face_hit_rate_100px": hits[100] / len(faces),
        "lfw_face_hit_rate_20px_x2": hits[20] / len(faces),
    }


def measure(quick: bool = False, engines: tuple[str, ...] | None = None, closeups: int | None = None) -> dict:
    from mss_server.blender import BlenderRenderer

    hog = _hog()
    body = _cascade("haarcascade_fullbody.xml")
    face = _cascade("haarcascade_frontalface_default.xml")
    instants = (20.0, 35.0) if quick else (20.0, 30.0, 40.0, 50.0, 60.0)
    qualities = {"workbench": PRESETS["standard"], "cycles_fast": PRESETS["cycles_fast"]}  # what mss serve renders by default
    if engines is None:
        engines = ("workbench",) if quick else tuple(qualities)
    qualities = {k: qualities[k] for k in engines}
    rows = []
    with BlenderRenderer() as renderer:
        for qname, quality in qualities.items():
            for scene in ("eps_full", "city_day"):
                t0 = time.perf_counter()
                frames = scene_frames(renderer, scene, quality, instants)
                dets = [(hog_detect(hog, rgb), e, i) for rgb, e, i in frames]
                hog_result = recall_at_precision(dets)
                crops = [(rgb, b) for rgb, e, _ in frames for b in e]
                body_hits = [haar_hit(body, rgb, b, 24) for rgb, b in crops]
                rows.append({"scene": scene, "engine": qname, "frames": len(frames), "eligible": hog_result["eligible"],
                             "hog_recall": hog_result["recall"], "hog_precision": hog_result["precision"],
                             "haar_fullbody_hit_rate": float(np.mean(body_hits)) if body_hits else None,
                             "seconds": round(time.perf_counter() - t0, 1)})
                print(rows[-1], flush=True)
            rows.append(closeup_row(renderer, qname, quality, closeups or (12 if quick else 40), hog, face))
            print(rows[-1], flush=True)
    return {"rows": rows, "real_photos": real_photos()}


def closeup_row(renderer, engine: str, quality: RenderQuality, count: int, hog=None, face=None) -> dict:
    """HOG recall and the frontal-face cascade's hit rate on ``count`` close-ups (:func:`closeup_frames`)."""
    hog = hog or _hog()
    face = face or _cascade("haarcascade_frontalface_default.xml")
    close = closeup_frames(renderer, quality, count)
    face_hits = []
    for rgb, (x0, y0, x1, y1), _ in close:
        if y1 - y0 >= FACE_MIN_HEIGHT_PX:
            head = (x0, y0, x1, y0 + 0.2 * (y1 - y0))
            face_hits.append(haar_hit(face, rgb, (x0, y0, x1, y1), 16, region=head, upscale=FACE_UPSCALE))
    hog_close = recall_at_precision([(hog_detect(hog, rgb), [b], []) for rgb, b, _ in close])
    return {"scene": "closeups", "engine": engine, "frames": len(close), "eligible": len(close),
            "hog_recall": hog_close["recall"], "hog_precision": hog_close["precision"],
            "faces": len(face_hits), "faces_found": int(sum(face_hits)),
            "haar_face_hit_rate": float(np.mean(face_hits)) if face_hits else None}


def measure_faces(count: int, engines: tuple[str, ...] = ("workbench",)) -> dict:
    """Only the close-ups (seconds instead of minutes) and the real faces beside them."""
    from mss_server.blender import BlenderRenderer

    qualities = {"workbench": PRESETS["standard"], "cycles_fast": PRESETS["cycles_fast"]}  # what mss serve renders by default
    with BlenderRenderer() as renderer:
        rows = [closeup_row(renderer, q, qualities[q], count) for q in engines]
    return {"rows": rows, "real_photos": real_photos()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="Workbench only, fewer instants and close-ups")
    parser.add_argument("--engines", help="comma-separated: workbench,cycles_fast (default: both; --quick: workbench)")
    parser.add_argument("--closeups", type=int, help="how many close-ups (default 12 with --quick, else 40)")
    parser.add_argument("--faces-only", action="store_true", help="only the close-ups (faces, HOG) and the real faces")
    parser.add_argument("--learned", action="store_true", help="only the learned detector (BlazePose) on the scene cameras' people, preview beside standard")
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args()
    engines = tuple(args.engines.split(",")) if args.engines else None
    if args.learned:
        from mss_server.blender import BlenderRenderer

        with BlenderRenderer() as renderer:
            rows = learned_rows(renderer, (20.0, 35.0) if args.quick else (20.0, 35.0, 50.0))
            rows.append(blazeface_row(renderer, args.closeups or (24 if args.quick else 80)))
            print(rows[-1], flush=True)
        result = {"rows": rows, "real_photos": blazepose_on_photos()}
    elif args.faces_only:
        result = measure_faces(args.closeups or (12 if args.quick else 40), engines or ("workbench",))
    else:
        result = measure(args.quick, engines, args.closeups)
    print(json.dumps(result, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
