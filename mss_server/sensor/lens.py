"""Lens distortion without Blender: render pinhole views, warp them through the lens.

A camera with a lens (``brown_conrady`` or ``fisheye``, OpenCV's models: see the lens notes
in :mod:`mss_client.geometry`) is rendered as one or more ideal pinhole *source* views and
warped with ``cv2.remap`` to the requested size and model:

* every output pixel's ray comes from inverting the lens (``geometry.lens_rays``: OpenCV's
  iterative undistortion polished by Newton steps, or the fisheye's θ_d(θ) inverted), so the
  output is exactly the lens's image of the pinhole renders;
* one wider pinhole view when every ray lies within 60° of the axis horizontally and
  vertically; otherwise (fisheye, very wide lenses) the faces of a cube around the camera
  (front, left, right, up, down: rays up to 125° off the axis; each ray is taken from the face
  it points at most directly);
* the source's focal length is chosen so that a source pixel is never larger than the output
  pixel it feeds (no detail lost), capped at ``MAX_SOURCE_SCALE`` times the output's pixels;
* RGB is bilinear; labels (semantic, instance) and depth are nearest neighbour, never blended.
  Depth keeps the pinhole convention (along the optical axis) for ``brown_conrady``; for
  ``fisheye`` it is the distance along the pixel's ray (the axis depth is zero at 90° off the
  axis and negative beyond).

Ground truth (:func:`lens_objects`): boxes and pixel counts from the warped instance map; the
unoccluded silhouette is each source view's silhouette warped the same way (an output pixel is
in it when its nearest source pixel is, the rule the instance labels follow); the amodal box is
the box around the projection of the 3-D box's edges through the lens. :func:`project_points`
projects world points through a camera's lens (for keypoints, 3-D boxes, anything else).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from mss_client import geometry
from mss_client.protocol import ObjectTruth
from mss_server import keypoints
from mss_server.renderer import CameraView, RenderOutput, RenderPass

MAX_SOURCE_SCALE = 4.0  # source pixels at most this many times the output's (all faces together)
_SINGLE_FACE_TAN = math.tan(math.radians(60.0))
_EDGE_SAMPLES = 33  # points per 3-D box edge for the amodal box through the lens
_BOX_EDGES = [(a, a | bit) for a in range(8) for bit in (1, 2, 4) if not a & bit]
# Cube faces: (their axis z, their y) in the camera frame; x = y × z keeps image x to the right.
_CUBE = {"front": ((0, 0, 1), (0, 1, 0)), "right": ((1, 0, 0), (0, 1, 0)), "left": ((-1, 0, 0), (0, 1, 0)),
         "down": ((0, 1, 0), (0, 0, -1)), "up": ((0, -1, 0), (0, 0, 1))}


@dataclass(frozen=True)
class LensView:
    """A camera view and its lens: what :func:`project_points` needs."""

    view: CameraView
    lens_model: str = "pinhole"
    dist_coeffs: tuple[float, ...] = ()

    @property
    def K(self) -> np.ndarray:
        return geometry.lens_intrinsics(self.view.width_px, self.view.height_px, self.view.fov_deg, self.lens_model)


def lens_view(view: CameraView, params) -> LensView:
    """The LensView of a camera's view, from its parameters (``lens_model``, ``dist_coeffs``)."""
    return LensView(view, params.lens_model, tuple(params.dist_coeffs))


def has_lens(params) -> bool:
    return params.lens_model != "pinhole"


def served_dist_coeffs(params) -> list[float]:
    """``dist_coeffs`` as the frame header serves them (what cv2 reads with ``lens_model``)."""
    return geometry.full_dist_coeffs(params.lens_model, params.dist_coeffs).tolist()


def project_points(view_lens: LensView | CameraView, points_world_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N×2) of world points (N×3) in the camera's distorted image, and which of them
    the lens images (``in_front``: in front of a pinhole/brown_conrady camera; within the
    fisheye's field; NaN pixels otherwise). A plain CameraView is an ideal pinhole."""
    if isinstance(view_lens, CameraView):
        view_lens = LensView(view_lens)
    T = view_lens.view.world_from_camera
    P = np.atleast_2d(np.asarray(points_world_m, dtype=float))
    cam = (P - T[:3, 3]) @ T[:3, :3]
    uv, ok = geometry.project_lens(view_lens.K, view_lens.lens_model, view_lens.dist_coeffs, cam)
    if view_lens.lens_model != "fisheye":
        ok &= cam[:, 2] >= view_lens.view.near_m
    uv[~ok] = np.nan
    return uv, ok


# -- the plan: source views and the maps from them -------------------------------------------------
@dataclass
class Face:
    """One pinhole source view and the output pixels it feeds."""

    name: str
    camera_from_face: np.ndarray  # 3×3
    width_px: int
    height_px: int
    fov_deg: float
    owned: np.ndarray  # flat indices of the output pixels taken from this face
    map_xy: np.ndarray  # len(owned)×2 float32 source coordinates of those pixels
    nearest: np.ndarray  # len(owned) flat source index of the nearest source pixel
    ray_face: np.ndarray  # len(owned)×3 the output pixels' rays in the face frame, z = 1
    depth_scale: np.ndarray  # len(owned): output depth = this × the source's depth
    weight: np.ndarray  # H_f×W_f: how many output pixels take each source pixel (nearest)
    counted: np.ndarray  # H_f×W_f bool: source pixels owned by this face (a cube face's own part)
    into_output: np.ndarray  # H_f×W_f bool: counted and their centres land inside the output image

    @property
    def K(self) -> np.ndarray:
        return geometry.intrinsics_from_fov(self.width_px, self.height_px, self.fov_deg)

    def __post_init__(self) -> None:
        n = len(self.map_xy)
        blocks = np.zeros((-(-n // 1024) * 1024, 2), np.float32)
        blocks[:n] = self.map_xy
        self.map_blocks = blocks.reshape(-1, 1024, 2)


@dataclass
class LensPlan:
    width_px: int
    height_px: int
    lens_model: str
    dist_coeffs: tuple[float, ...]
    K: np.ndarray
    faces: list[Face]
    single: bool  # one wide pinhole view (truncation then counts the silhouette beyond it too)

    def source_views(self, view: CameraView) -> list[CameraView]:
        views = []
        for face in self.faces:
            T = view.world_from_camera.copy()
            T[:3, :3] = view.world_from_camera[:3, :3] @ face.camera_from_face
            views.append(CameraView(name=f"{view.name}~{face.name}", width_px=face.width_px, height_px=face.height_px,
                                    fov_deg=face.fov_deg, world_from_camera=T, near_m=view.near_m, far_m=view.far_m))
        return views

    def warp(self, view: CameraView, outs: list[RenderOutput]) -> "LensOutput":
        """The camera's distorted passes from its source renders (one per face, in order)."""
        H, W = self.height_px, self.width_px
        result = LensOutput(view=view, plan=self, sources=list(outs))
        for out in outs:
            result.timings_ms.update({k: result.timings_ms.get(k, 0.0) + v for k, v in out.timings_ms.items()})
        for p in outs[0].passes():
            if p is RenderPass.RGB:
                canvas = np.zeros((H * W, 3), np.uint8)
                for face, out in zip(self.faces, outs):
                    if len(face.owned):
                        m = face.map_blocks  # the owned pixels' maps as rows of 1024 (cv2.remap's sizes stay under 2^15)
                        warped = cv2.remap(out.rgb, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
                        canvas[face.owned] = warped.reshape(-1, 3)[:len(face.owned)]
                result.rgb = canvas.reshape(H, W, 3)
            elif p is RenderPass.DEPTH:
                canvas = np.full(H * W, np.inf, np.float32)
                for face, out in zip(self.faces, outs):
                    canvas[face.owned] = out.depth.reshape(-1)[face.nearest] * face.depth_scale
                result.depth = canvas.reshape(H, W)
            else:
                src = getattr(outs[0], p.value)
                canvas = np.zeros(H * W, src.dtype)
                for face, out in zip(self.faces, outs):
                    canvas[face.owned] = getattr(out, p.value).reshape(-1)[face.nearest]
                setattr(result, p.value, canvas.reshape(H, W))
        return result


@dataclass
class LensOutput(RenderOutput):
    """A lens camera's passes, with the source renders they were warped from (ground truth uses them)."""

    plan: LensPlan | None = None
    sources: list[RenderOutput] | None = None


@lru_cache(maxsize=32)
def plan_for(width_px: int, height_px: int, fov_deg: float, lens_model: str, dist_coeffs: tuple[float, ...]) -> LensPlan:
    """The source views and maps of a lens (cached: cameras with equal lenses share one)."""
    problem = geometry.lens_problem(width_px, height_px, fov_deg, lens_model, dist_coeffs)
    if problem:
        raise ValueError(problem)
    W, H = width_px, height_px
    K = geometry.lens_intrinsics(W, H, fov_deg, lens_model)
    rays, ok = geometry.lens_rays(K, lens_model, dist_coeffs, geometry.pixel_grid(W, H))
    grid = rays.reshape(H, W, 3)
    # The smallest angle between neighbouring output pixels' rays: a source pixel no larger.
    with np.errstate(invalid="ignore"):
        du = np.arccos(np.clip(np.sum(grid[:, 1:] * grid[:, :-1], axis=2), -1, 1))
        dv = np.arccos(np.clip(np.sum(grid[1:] * grid[:-1], axis=2), -1, 1))
    step = float(np.nanmin([np.nanmin(du), np.nanmin(dv)]))
    r = rays[ok]
    single = lens_model != "fisheye" and bool(np.all(r[:, 2] > 0))
    if single:
        xy = r[:, :2] / r[:, 2:3]
        x_max, y_max = float(np.abs(xy[:, 0]).max()), float(np.abs(xy[:, 1]).max())
        single = x_max <= _SINGLE_FACE_TAN and y_max <= _SINGLE_FACE_TAN
    if single:
        # Normalised-plane step per output pixel (the pinhole's pixel is 1/f there).
        gx = np.where(ok.reshape(H, W), grid[..., 0] / grid[..., 2], np.nan)
        gy = np.where(ok.reshape(H, W), grid[..., 1] / grid[..., 2], np.nan)
        s = min(np.nanmin(np.hypot(np.diff(gx, axis=1), np.diff(gy, axis=1))), np.nanmin(np.hypot(np.diff(gx, axis=0), np.diff(gy, axis=0))))
        f = 1.0 / float(s)
        sizes = lambda f: (2 * math.ceil(f * x_max + 2), 2 * math.ceil(f * y_max + 2))  # noqa: E731
        ws, hs = sizes(f)
        if ws * hs > MAX_SOURCE_SCALE * W * H:
            f *= math.sqrt(MAX_SOURCE_SCALE * W * H / (ws * hs))
            ws, hs = sizes(f)
        layout = [("lens", np.eye(3), ws, hs, f)]
        owner = np.where(ok, 0, -1)
    else:
        axes = {name: np.array(z, float) for name, (z, _) in _CUBE.items()}
        dots = np.stack([rays @ axes[n] for n in _CUBE], axis=1)
        dots = np.where(np.isfinite(dots), dots, -np.inf)
        best = np.where(ok & (dots.max(axis=1) >= -rays[:, 2]), np.argmax(dots, axis=1), -1)  # -1: the back face's rays
        used = [k for k in range(len(_CUBE)) if np.any(best == k)]
        f = 1.0 / step
        n = 2 * math.ceil(f + 2)
        if n * n * len(used) > MAX_SOURCE_SCALE * W * H:
            f *= math.sqrt(MAX_SOURCE_SCALE * W * H / (n * n * len(used)))
            n = 2 * math.ceil(f + 2)
        layout = []
        for k, name in enumerate(_CUBE):
            z, y = (np.array(a, float) for a in _CUBE[name])
            layout.append((name, np.column_stack([np.cross(y, z), y, z]), n, n, f))
        owner = best
    faces = []
    for k, (name, R, ws, hs, f) in enumerate(layout):
        fov = math.degrees(2 * math.atan((ws / 2) / f))
        Kf = geometry.intrinsics_from_fov(ws, hs, fov)
        owned = np.nonzero(owner == k)[0]
        p = rays[owned] @ R  # in the face frame
        ray_face = p / p[:, 2:3]
        map_xy = (ray_face[:, :2] @ Kf[:2, :2].T + Kf[:2, 2]).astype(np.float32)
        ui = np.clip(np.rint(map_xy[:, 0]).astype(np.intp), 0, ws - 1)
        vi = np.clip(np.rint(map_xy[:, 1]).astype(np.intp), 0, hs - 1)
        nearest = vi * ws + ui
        if lens_model == "fisheye":
            depth_scale = np.linalg.norm(ray_face, axis=1)  # range along the ray
        else:
            depth_scale = (ray_face @ R.T)[:, 2]  # the point's z in the camera frame per unit face depth
        weight = np.bincount(nearest, minlength=ws * hs).reshape(hs, ws)
        # Which source pixels this face owns, and which of those land inside the output image.
        src_rays = geometry.pixel_rays(Kf, geometry.pixel_grid(ws, hs)) @ R.T
        if single:
            counted = np.ones(ws * hs, bool)
        else:
            unit = src_rays / np.linalg.norm(src_rays, axis=1, keepdims=True)
            counted = np.argmax(np.stack([unit @ np.array(_CUBE[m][0], float) for m in _CUBE], axis=1), axis=1) == k
        uv, seen = geometry.project_lens(K, lens_model, dist_coeffs, src_rays)
        with np.errstate(invalid="ignore"):
            inside = seen & (uv[:, 0] >= -0.5) & (uv[:, 0] <= W - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= H - 0.5)
        if len(owned) == 0:
            continue
        faces.append(Face(name=name, camera_from_face=R, width_px=ws, height_px=hs, fov_deg=fov, owned=owned, map_xy=map_xy,
                          nearest=nearest, ray_face=ray_face, depth_scale=depth_scale.astype(np.float32), weight=weight,
                          counted=counted.reshape(hs, ws), into_output=(counted & inside).reshape(hs, ws)))
    return LensPlan(width_px=W, height_px=H, lens_model=lens_model, dist_coeffs=tuple(dist_coeffs), K=K, faces=faces, single=single)


def plan_of(view: CameraView, params) -> LensPlan:
    return plan_for(view.width_px, view.height_px, float(view.fov_deg), params.lens_model, tuple(float(c) for c in params.dist_coeffs))


# -- ground truth through the lens ------------------------------------------------------------------
def box_corners_world(truth: ObjectTruth) -> np.ndarray:
    """The 8 corners (8×3, world) of a served 3-D box (centre, size along its heading, yaw),
    numbered by bits (x, y, z) = (i & 1, i >> 1 & 1, i >> 2 & 1)."""
    c, (l, w, h), yaw = np.asarray(truth.center_m), truth.size_m, math.radians(truth.yaw_deg)
    bits = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], float) - 0.5
    local = bits * [l, w, h]
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    return local @ R.T + c


def amodal_box(view_lens: LensView, corners_world: np.ndarray) -> tuple[float, float, float, float] | None:
    """The box around a 3-D box's projection through the lens: its 12 edges sampled densely
    (under distortion straight edges bow, so corners alone would not bound it); None when no
    part of it is imaged."""
    t = np.linspace(0.0, 1.0, _EDGE_SAMPLES)[:, None]
    pts = np.concatenate([corners_world[a] + t * (corners_world[b] - corners_world[a]) for a, b in _BOX_EDGES])
    uv, ok = project_points(view_lens, pts)
    if not ok.any():
        return None
    lo, hi = uv[ok].min(axis=0), uv[ok].max(axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def _instance_boxes(instance: np.ndarray) -> dict[int, tuple[int, tuple[int, int, int, int]]]:
    """id → (pixel count, tight box with exclusive maxima) for every id of an instance map."""
    H, W = instance.shape
    flat = instance.reshape(-1)
    idx = np.nonzero(flat)[0]
    if not len(idx):
        return {}
    ids, inverse, counts = np.unique(flat[idx], return_inverse=True, return_counts=True)
    rows, cols = idx // W, idx % W
    lo_r = np.full(len(ids), H); hi_r = np.full(len(ids), -1)
    lo_c = np.full(len(ids), W); hi_c = np.full(len(ids), -1)
    np.minimum.at(lo_r, inverse, rows); np.maximum.at(hi_r, inverse, rows)
    np.minimum.at(lo_c, inverse, cols); np.maximum.at(hi_c, inverse, cols)
    return {int(i): (int(n), (int(a), int(b), int(c) + 1, int(d) + 1)) for i, n, a, b, c, d in zip(ids, counts, lo_c, lo_r, hi_c, hi_r)}


def lens_objects(gt, view_lens: LensView, out: LensOutput, state) -> list[ObjectTruth]:
    """Per-object ground truth (ObjectTruth) of a lens camera's frame: the 3-D boxes of the
    source views' ground truth, the rest measured in the distorted image (module docstring).
    ``visible_fraction``, ``truncation`` keep their meaning; truncation is measured in source
    pixels (the part of the silhouette whose source pixels land outside the output image)."""
    plan, sources = out.plan, out.sources
    source_views = plan.source_views(view_lens.view)
    per_face = [gt.objects(v, state, s.instance, s.coarse_ids) for v, s in zip(source_views, sources)]
    first: dict[int, ObjectTruth] = {}
    for truths in per_face:
        for t in truths:
            first.setdefault(t.instance_id, t)
    if not first:
        return []
    visible = _instance_boxes(out.instance)
    silhouette = dict.fromkeys(first, 0)
    area_in = dict.fromkeys(first, 0.0)
    area_all = dict.fromkeys(first, 0.0)
    for face, v, truths, source in zip(plan.faces, source_views, per_face, sources):
        entities, rois = [], []
        for t in truths:
            x0, y0, x1, y1 = t.amodal_box_px
            x0, y0 = max(0, math.floor(x0)), max(0, math.floor(y0))
            x1, y1 = min(face.width_px, math.ceil(x1) + 1), min(face.height_px, math.ceil(y1) + 1)
            entities.append(state.entities[t.name])
            rois.append((x0, y0, max(x0, x1), max(y0, y1)))
        if not entities:
            continue
        canvases = gt.silhouettes(v, state, entities, rois, source.coarse_ids)  # unoccluded, on the meshes this view drew
        for t, (x0, y0, x1, y1), canvas in zip(truths, rois, canvases):
            i = t.instance_id
            silhouette[i] += int(face.weight[y0:y1, x0:x1][canvas].sum())
            area_in[i] += float(np.count_nonzero(face.into_output[y0:y1, x0:x1][canvas]))
            if plan.single:  # the whole silhouette, beyond the source view too
                area_all[i] += t.silhouette_px / (1.0 - t.truncation) if t.truncation < 1 else math.inf
            else:
                area_all[i] += float(np.count_nonzero(face.counted[y0:y1, x0:x1][canvas]))
    W, H = plan.width_px, plan.height_px
    result = []
    for i, t in first.items():
        visible_px, box = visible.get(i, (0, None))
        sil = silhouette[i]
        if sil == 0 and visible_px == 0:
            continue
        amodal = amodal_box(view_lens, box_corners_world(t))
        if amodal is None:
            amodal = tuple(float(a) for a in box) if box else (0.0, 0.0, float(W), float(H))
        truncation = 0.0 if area_all[i] <= 0 else float(min(1.0, max(0.0, 1.0 - area_in[i] / area_all[i])))
        update = {"box_px": box, "amodal_box_px": amodal, "visible_px": visible_px, "silhouette_px": sil,
                  "visible_fraction": min(1.0, visible_px / sil) if sil else 0.0, "truncation": truncation}
        if t.keypoints_px is not None:  # a person: keypoints through the lens, seen in the distorted image
            entity = state.entities[t.name]
            update["keypoints_px"], _ = keypoints.keypoints_px(gt.models[entity.template], entity, out.instance,
                                                               lambda P: project_points(view_lens, P),
                                                               view_lens.view.world_from_camera[:3, 3])
        result.append(t.model_copy(update=update))
    return result
