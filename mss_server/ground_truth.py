"""Per-object ground truth of one camera frame, computed without Blender.

From the camera view, the world state and the frame's instance pass: for each entity in
view its tight visible box and pixel count (from the instance pass, whose labels are
exact), its unoccluded silhouette (visible fraction, truncation), its 3-D box, the amodal
box of that box's projection, and its foot point (conventions: :class:`ObjectTruth`).

The unoccluded silhouette is the union of the projections of the entity's parts, posed
exactly as the renderer poses them (:class:`scenes.meshes.EntityModel`). Every template
part is a convex primitive (box, sphere, cylinder, plane), and the projection of a convex
body is the convex hull of its projected vertices, so each part is one convex polygon
(a part cut by the near plane is first clipped there, which keeps it convex; explicit
meshes, which may be concave, go triangle by triangle). Polygons are rasterised with the
renderer's rule — a pixel belongs to a polygon when its centre does — by scanlines in
numpy: OpenCV's ``fillConvexPoly`` also paints pixels its edges merely touch (13 % more
pixels than the centre rule over random triangles at 80×60). Truncation compares the area
of the polygons' union inside the image with its whole area (shapely, exact), so a
silhouette far beyond the image costs no canvas.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np

from mss_client.protocol import ObjectTruth
from mss_client.semantics import CLASS_BY_NAME
from mss_server.renderer import CameraView
from mss_server.world import EntityState, WorldState
from scenes.meshes import EntityModel, entity_models
from scenes.spec import MeshShape, SceneSpec

log = logging.getLogger(__name__)

# The 12 edges of a box whose corners are numbered by bits (x, y, z) = (i & 1, i >> 1 & 1, i >> 2 & 1).
_BOX_EDGES = np.array([(a, a | bit) for a in range(8) for bit in (1, 2, 4) if not a & bit])
_CORNER_BITS = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], dtype=bool)


@dataclass(frozen=True)
class _Shape:
    """A model split into convex pieces: the vertex range of each convex part (a model's
    vertices are stored part after part), and the triangles of the parts that may be concave."""

    starts: np.ndarray  # P, the first vertex of each convex part
    stops: np.ndarray  # P, one past its last
    loose_triangles: np.ndarray  # K×3 vertex indices


def _split(model: EntityModel) -> _Shape:
    starts, stops, loose = [], [], []
    for k, part in enumerate(model.parts):
        idx = np.nonzero(model.vertex_part == k)[0]
        if isinstance(part.shape, MeshShape):
            loose.append(model.faces[model.face_part == k])
        elif len(idx):
            if not np.array_equal(idx, np.arange(idx[0], idx[-1] + 1)):
                raise ValueError(f"part {k} of a model is not one vertex range")
            starts.append(int(idx[0]))
            stops.append(int(idx[-1]) + 1)
    return _Shape(np.array(starts, dtype=np.intp), np.array(stops, dtype=np.intp),
                  np.concatenate(loose) if loose else np.zeros((0, 3), np.int64))


def box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The 8 corners (8×3) of the axis-aligned box lo…hi, numbered by bits (x, y, z)."""
    return np.where(_CORNER_BITS, hi, lo)


def clip_convex_to_front(points_cam: np.ndarray, near_m: float) -> np.ndarray:
    """The vertices of (convex hull of ``points_cam``) ∩ {z ≥ near}: the points in front,
    and where every segment from a point in front to one behind crosses the plane (those
    include the clipped body's new vertices; the others lie inside it)."""
    z = points_cam[:, 2]
    front, back = points_cam[z >= near_m], points_cam[z < near_m]
    if len(back) == 0 or len(front) == 0:
        return front
    a, b = front[:, None, :], back[None, :, :]
    t = (near_m - a[..., 2]) / (b[..., 2] - a[..., 2])
    crossing = (a + t[..., None] * (b - a)).reshape(-1, 3)
    crossing[:, 2] = near_m  # exactly on the plane (no rounding to just behind it)
    return np.concatenate([front, crossing])


def _project(K: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    xy = points_cam[:, :2] / points_cam[:, 2:3]
    return xy @ K[:2, :2].T + K[:2, 2]


def fill_convex(canvas: np.ndarray, polygons, origin: tuple[int, int] = (0, 0)) -> None:
    """Set to True the pixels of the boolean ``canvas`` whose centres lie inside any of the
    convex ``polygons`` (each k×2, in pixel coordinates of the full image; ``canvas[0, 0]``
    is pixel ``origin``). One pass for all of them: per polygon and row, the span between
    its edges' crossings; the spans' union by a running sum along each row."""
    if isinstance(polygons, np.ndarray) and polygons.ndim == 2:
        polygons = [polygons]
    if not polygons:
        return
    h, w = canvas.shape
    k = max(len(poly) for poly in polygons)
    # Pad every polygon to k vertices by repeating its last: the extra edges have no length.
    pts = np.empty((len(polygons), k, 2))
    for i, poly in enumerate(polygons):
        n = len(poly)
        pts[i, :n] = poly
        pts[i, n:] = poly[n - 1]
    ax, ay = pts[..., 0] - origin[0], pts[..., 1] - origin[1]  # P×k
    row0 = max(0, math.ceil(ay.min()))
    row1 = min(h - 1, math.floor(ay.max()))
    if row1 < row0 or ax.max() < 0 or ax.min() > w - 1:
        return
    bx, by = np.roll(ax, -1, axis=1), np.roll(ay, -1, axis=1)
    dy = by - ay
    rows = np.arange(row0, row1 + 1, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):  # level edges: t is ±inf or nan, and unused
        t = (rows[None, :, None] - ay[:, None, :]) / dy[:, None, :]  # P×R×k
        crosses = (dy != 0)[:, None, :] & (t >= 0) & (t <= 1)
        x = ax[:, None, :] + t * (bx - ax)[:, None, :]
    left = np.where(crosses, x, np.inf).min(axis=2)  # P×R
    right = np.where(crosses, x, -np.inf).max(axis=2)
    with np.errstate(invalid="ignore"):
        first = np.clip(np.ceil(left), 0, w)
        end = np.clip(np.floor(right) + 1, 0, w)
    span = first < end  # rows a polygon does not reach have first = inf > end = -inf
    if not span.any():
        return
    row_of = np.broadcast_to(np.arange(len(rows)), span.shape)[span]
    width = w + 1
    counts = (np.bincount(row_of * width + first[span].astype(np.intp), minlength=len(rows) * width)
              - np.bincount(row_of * width + end[span].astype(np.intp), minlength=len(rows) * width))
    covered = np.cumsum(counts.reshape(len(rows), width), axis=1)[:, :w] > 0
    canvas[row0:row1 + 1] |= covered


class GroundTruth:
    """Ground truth for the entities of one scene; call :meth:`objects` once per frame."""

    def __init__(self, spec: SceneSpec) -> None:
        self.models = entity_models(spec)
        self._shapes = {name: _split(m) for name, m in self.models.items()}
        # Boxes of the models that never change shape (no joints), in their own frame.
        self._rest_boxes = {name: (m.vertices.min(axis=0).astype(float), m.vertices.max(axis=0).astype(float))
                            for name, m in self.models.items() if not m.joints}
        self._state_key: tuple | None = None
        self._posed: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # per state: vertices, lo, hi
        self._missing: set[str] = set()

    # -- the posed models of one world state, shared by every camera of the tick ----------
    def _model_of(self, entity: EntityState) -> EntityModel | None:
        model = self.models.get(entity.template)
        if model is None and entity.template not in self._missing:
            self._missing.add(entity.template)
            log.warning("no model %r for entity %s: it gets no ground truth", entity.template, entity.name)
        return model

    def _entity_box(self, entity: EntityState) -> tuple[np.ndarray, np.ndarray]:
        rest = self._rest_boxes.get(entity.template)
        if rest is not None and not entity.joints:
            return rest
        _, lo, hi = self._posed_vertices(entity)
        return lo, hi

    def _posed_vertices(self, entity: EntityState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cached = self._posed.get(entity.name)
        if cached is None:
            model = self.models[entity.template]
            local = model.posed(entity.joints) if entity.joints else model.vertices
            local = local.astype(float)
            cached = self._posed[entity.name] = (local, local.min(axis=0), local.max(axis=0))
        return cached

    def _use_state(self, state: WorldState) -> None:
        key = (id(state), state.tick, state.sim_time_s)
        if key != self._state_key:
            self._state_key = key
            self._posed = {}

    # -- one frame ------------------------------------------------------------------------
    def objects(self, view: CameraView, state: WorldState, instance: np.ndarray) -> list[ObjectTruth]:
        """The ground truth of every entity in ``view`` (``instance``: its H×W uint32 pass)."""
        if instance.shape != (view.height_px, view.width_px):
            raise ValueError(f"instance pass is {instance.shape}, the view {view.height_px}×{view.width_px}")
        self._use_state(state)
        W, H = view.width_px, view.height_px
        K = view.K
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        R_wc, C = view.world_from_camera[:3, :3], view.world_from_camera[:3, 3]
        near = view.near_m
        entities = [e for e in state.entities.values() if self._model_of(e) is not None]
        if not entities:
            return []
        # Every entity's 3-D box corners in the camera frame (E×8×3), culled against the frustum.
        corners_local = np.stack([box_corners(*self._entity_box(e)) for e in entities])
        poses = np.stack([e.world_from_entity for e in entities])
        corners_world = corners_local @ poses[:, :3, :3].transpose(0, 2, 1) + poses[:, None, :3, 3]
        corners_cam = (corners_world - C) @ R_wc
        x, y, z = corners_cam[..., 0], corners_cam[..., 1], corners_cam[..., 2]
        outside = [z < near, z > view.far_m, fx * x + (cx + 0.5) * z < 0, (W - 0.5 - cx) * z - fx * x < 0,
                   fy * y + (cy + 0.5) * z < 0, (H - 0.5 - cy) * z - fy * y < 0]
        culled = np.any([o.all(axis=1) for o in outside], axis=0)
        truths = []
        for k in np.nonzero(~culled)[0]:
            truth = self._object(entities[k], corners_local[k], corners_world[k], corners_cam[k], view, K, R_wc, C, instance)
            if truth is not None:
                truths.append(truth)
        return truths

    def _object(self, entity: EntityState, corners_local, corners_world, corners_cam, view: CameraView, K, R_wc, C,
                instance: np.ndarray) -> ObjectTruth | None:
        W, H, near = view.width_px, view.height_px, view.near_m
        # Amodal box: the projection of the 3-D box, cut at the near plane.
        front = corners_cam[corners_cam[:, 2] >= near]
        edges = corners_cam[_BOX_EDGES]  # 12×2×3
        za, zb = edges[:, 0, 2], edges[:, 1, 2]
        cut = (za - near) * (zb - near) < 0
        t = (near - za[cut]) / (zb[cut] - za[cut])
        crossing = edges[cut, 0] + t[:, None] * (edges[cut, 1] - edges[cut, 0])
        crossing[:, 2] = near
        hull_uv = _project(K, np.concatenate([front, crossing]))
        amodal = (*hull_uv.min(axis=0), *hull_uv.max(axis=0))

        polygons = self._silhouette_polygons(entity, view, K, R_wc, C)
        # Pixels whose centres the silhouette (or, in the instance pass, the object) can cover.
        u_lo, v_lo = np.floor(np.array(amodal[:2])) - 1
        u_hi, v_hi = np.ceil(np.array(amodal[2:])) + 1
        x0, y0 = int(max(0, u_lo)), int(max(0, v_lo))
        x1, y1 = int(min(W, u_hi + 1)), int(min(H, v_hi + 1))
        silhouette_px = visible_px = 0
        box = None
        if x1 > x0 and y1 > y0:
            canvas = np.zeros((y1 - y0, x1 - x0), dtype=bool)
            fill_convex(canvas, polygons, (x0, y0))
            silhouette_px = int(np.count_nonzero(canvas))
            mask = instance[y0:y1, x0:x1] == entity.instance_id
            visible_px = int(np.count_nonzero(mask))
            if visible_px:
                rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
                box = (x0 + int(cols[0]), y0 + int(rows[0]), x0 + int(cols[-1]) + 1, y0 + int(rows[-1]) + 1)
        if silhouette_px == 0 and visible_px == 0:
            return None
        lo, hi = corners_local[0], corners_local[7]
        centre_local = (lo + hi) / 2
        pose = entity.world_from_entity
        centre = pose[:3, :3] @ centre_local + pose[:3, 3]
        foot = pose[:3, :3] @ np.array([centre_local[0], centre_local[1], lo[2]]) + pose[:3, 3]
        class_name = entity.class_name
        return ObjectTruth(
            instance_id=entity.instance_id, name=entity.name, class_name=class_name, class_id=CLASS_BY_NAME[class_name].id,
            box_px=box, amodal_box_px=tuple(float(a) for a in amodal), visible_px=visible_px, silhouette_px=silhouette_px,
            visible_fraction=min(1.0, visible_px / silhouette_px) if silhouette_px else 0.0,
            truncation=_truncation(polygons, W, H),
            center_m=tuple(centre.tolist()), size_m=tuple((hi - lo).tolist()),
            yaw_deg=math.degrees(math.atan2(pose[1, 0], pose[0, 0])), foot_m=tuple(foot.tolist()),
        )

    def silhouette(self, view: CameraView, state: WorldState, name: str) -> np.ndarray:
        """The H×W mask of the pixels entity ``name`` would cover in ``view`` if nothing hid it."""
        self._use_state(state)
        entity = state.entities[name]
        canvas = np.zeros((view.height_px, view.width_px), dtype=bool)
        if self._model_of(entity) is not None:
            fill_convex(canvas, self._silhouette_polygons(entity, view, view.K, view.world_from_camera[:3, :3], view.world_from_camera[:3, 3]))
        return canvas

    def _silhouette_polygons(self, entity: EntityState, view: CameraView, K, R_wc, C) -> list[np.ndarray]:
        """Convex polygons (pixel coordinates) whose union is the entity's unoccluded silhouette."""
        local, _, _ = self._posed_vertices(entity)
        pose = entity.world_from_entity
        world = local @ pose[:3, :3].T + pose[:3, 3]
        cam = (world - C) @ R_wc
        near = view.near_m
        shape = self._shapes[entity.template]
        z = cam[:, 2]
        polygons = []
        in_front = z >= near
        uv = np.full((len(cam), 2), np.nan)
        uv[in_front] = _project(K, cam[in_front])
        uv32 = uv.astype(np.float32)
        if len(shape.starts):
            # Per part: its vertices are z[start:stop] (every other segment of the bounds).
            bounds = np.column_stack([shape.starts, shape.stops]).ravel()
            z_ext = np.append(z, 0.0)
            z_min = np.minimum.reduceat(z_ext, bounds)[::2]
            z_max = np.maximum.reduceat(z_ext, bounds)[::2]
            for start, stop, lo, hi in zip(shape.starts, shape.stops, z_min, z_max):
                if hi < near:
                    continue
                if lo >= near:  # the common case: all of the part in front
                    # Hull indices (not its float32 points): keeps full precision far off the image.
                    hull = uv[start + cv2.convexHull(uv32[start:stop], returnPoints=False).ravel()]
                else:
                    hull = self._clipped_hull(cam[start:stop], near, K)
                if len(hull) >= 3:
                    polygons.append(hull)
        for tri in shape.loose_triangles:
            piece = cam[tri]
            if piece[:, 2].max() < near:
                continue
            hull = self._clipped_hull(piece, near, K) if piece[:, 2].min() < near else uv[tri]
            if len(hull) >= 3:
                polygons.append(hull)
        return polygons

    @staticmethod
    def _clipped_hull(piece_cam: np.ndarray, near: float, K: np.ndarray) -> np.ndarray:
        uv = _project(K, clip_convex_to_front(piece_cam, near))
        return uv[cv2.convexHull(uv.astype(np.float32), returnPoints=False).ravel()]


def _truncation(polygons: list[np.ndarray], width_px: int, height_px: int) -> float:
    """The fraction of the union of ``polygons`` outside the image (0 when all of it is in)."""
    if not polygons:
        return 0.0
    points = np.concatenate(polygons)
    lo, hi = points.min(axis=0), points.max(axis=0)
    if lo[0] >= -0.5 and lo[1] >= -0.5 and hi[0] <= width_px - 0.5 and hi[1] <= height_px - 0.5:
        return 0.0
    import shapely

    union = shapely.union_all([shapely.Polygon(p) for p in polygons])
    total = union.area
    if total <= 0:
        return 0.0
    inside = union.intersection(shapely.box(-0.5, -0.5, width_px - 0.5, height_px - 0.5)).area
    return float(min(1.0, max(0.0, 1.0 - inside / total)))
