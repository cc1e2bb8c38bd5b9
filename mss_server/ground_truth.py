"""Per-object ground truth of one camera frame, computed without Blender.

From the camera view, the world state and the frame's instance pass: for each entity in
view its tight visible box and pixel count (from the instance pass, whose labels are
exact), its unoccluded silhouette (visible fraction, truncation), its 3-D box, the amodal
box of that box's projection, and its foot point (conventions: :class:`ObjectTruth`).

The unoccluded silhouette is the union of the projections of the entity's parts, posed
exactly as the renderer poses them (:class:`scenes.meshes.EntityModel`). Every template
part is a convex primitive (box, sphere, cylinder, plane); explicit meshes, which may be
concave, are split into their triangles. The projection of a convex piece is the convex
hull of its projected vertices, and a horizontal line meets it in the span between the
leftmost and rightmost crossings of the piece's projected edges (its outline edges are
among them; every other edge lies inside). So each row of each piece is one span, found
for every edge of every object of the frame in one vectorised pass, and a pixel belongs to
the silhouette when its centre lies in a span — the renderer's rule (OpenCV's
``fillConvexPoly`` also paints pixels its edges merely touch: 13 % more pixels than the
centre rule over random triangles at 80×60). A piece cut by the near plane is clipped
there first (it stays convex). Truncation compares the area of the silhouette inside the
image with its whole area, the silhouette rasterised over its whole amodal box at the scale
that gives _TRUNCATION_PX pixels (up for a small one, down for a huge one): within 0.3 % of
the exact area of the pieces' union (shapely's, measured on 65 truncated city vehicles) at
a third of its cost, and a silhouette far beyond the image costs no more canvas.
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
from mss_server import keypoints
from scenes.meshes import EntityModel, entity_models
from scenes.people import PersonModel
from scenes.spec import MeshShape, Plane, SceneSpec

log = logging.getLogger(__name__)

# The 12 edges of a box whose corners are numbered by bits (x, y, z) = (i & 1, i >> 1 & 1, i >> 2 & 1).
_BOX_EDGES = np.array([(a, a | bit) for a in range(8) for bit in (1, 2, 4) if not a & bit])
_TRUNCATION_PX = 2**16  # the pixels a truncation is measured on (benchmarks/ground_truth_cost.py)
_BATCH_PX = 2**22  # pixels of regions of interest rasterised in one pass (bounds the memory)
_CORNER_BITS = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], dtype=bool)


@dataclass(frozen=True)
class _Shape:
    """A model as convex pieces (its convex parts, and each triangle of a part that may be
    concave): the unique edges of every piece, grouped piece after piece, and its vertices."""

    edge_a: np.ndarray  # E, vertex indices
    edge_b: np.ndarray  # E
    edge_piece: np.ndarray  # E, non-decreasing
    piece_first_edge: np.ndarray  # P
    piece_vertices: tuple[np.ndarray, ...]  # P
    # A closed surface split into its triangles (P×3 vertex indices, counter-clockwise from
    # outside): only the triangles facing a camera can bound what it sees of the surface.
    closed_faces: np.ndarray | None = None
    face_across: np.ndarray | None = None  # F×3: the face on the other side of edge k (vertex k → k+1)


def _split(model: EntityModel) -> _Shape:
    if getattr(model, "closed_mesh", False):  # a skinned person: every triangle a piece
        faces = np.asarray(model.faces, dtype=np.intp)
        n = len(faces)
        return _Shape(faces.ravel(), faces[:, [1, 2, 0]].ravel(), np.repeat(np.arange(n, dtype=np.intp), 3),
                      np.arange(0, 3 * n, 3, dtype=np.intp), tuple(faces), closed_faces=faces, face_across=_face_across(faces))
    pieces = []  # (vertex indices, triangles)
    convex = []  # (part, vertex indices, triangles) of the closed convex parts
    for k, part in enumerate(model.parts):
        if part.interior:
            continue
        faces = model.faces[model.face_part == k]
        if isinstance(part.shape, MeshShape) and not part.shape.convex:
            pieces += [(tri, tri[None]) for tri in faces]
        elif len(faces):
            convex.append((part, np.unique(faces), faces))
    # A convex part inside another one that moves with it (a car's seats inside its glass)
    # adds nothing to any silhouette: the projection of a subset is a subset, near plane or not.
    vertices = np.asarray(model.vertices, dtype=float)

    lo = [vertices[idx].min(axis=0) for _, idx, _ in convex]
    hi = [vertices[idx].max(axis=0) for _, idx, _ in convex]

    def within(i: int, j: int) -> bool:
        (a, idx, _), (b, _, faces_b) = convex[i], convex[j]
        return (i != j and a.joint == b.joint and not isinstance(b.shape, Plane) and bool(np.all(lo[i] >= lo[j]) and np.all(hi[i] <= hi[j]))
                and _inside(vertices[idx], vertices, faces_b))

    for i, (_, idx, faces) in enumerate(convex):
        # Of two equal parts, the first stays.
        if not any(within(i, j) and (j < i or not within(j, i)) for j in range(len(convex))):
            pieces.append((idx, faces))
    edge_a, edge_b, edge_piece, first = [], [], [], []
    for p, (_, faces) in enumerate(pieces):
        pairs = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
        pairs = np.unique(pairs, axis=0)
        first.append(sum(len(a) for a in edge_a))
        edge_a.append(pairs[:, 0])
        edge_b.append(pairs[:, 1])
        edge_piece.append(np.full(len(pairs), p, dtype=np.intp))
    return _Shape(np.concatenate(edge_a), np.concatenate(edge_b), np.concatenate(edge_piece), np.array(first, dtype=np.intp),
                  tuple(v for v, _ in pieces))


def _inside(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, tol_m: float = 1e-6) -> bool:
    """Whether every point lies in the closed convex mesh ``faces`` (outward triangles)."""
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ok = np.linalg.norm(normal, axis=1) > 1e-12  # degenerate triangles bound nothing
    normal, origin = normal[ok], tri[ok, 0]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return bool(np.all(points @ normal.T - np.einsum("ij,ij->i", normal, origin) <= tol_m))


def _face_across(faces: np.ndarray) -> np.ndarray:
    """For a closed manifold mesh, the face across each edge of each face (F×3)."""
    start, end = faces.ravel(), faces[:, [1, 2, 0]].ravel()
    n = int(faces.max()) + 1
    forward = start.astype(np.int64) * n + end  # each directed edge once: the mesh is oriented
    backward = end.astype(np.int64) * n + start
    order = np.argsort(forward)
    match = order[np.searchsorted(forward[order], backward)]
    if not np.array_equal(forward[match], backward):
        raise ValueError("not a closed, consistently oriented surface")
    return (match // 3).reshape(-1, 3)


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


def rasterise_pieces(segments: np.ndarray, segment_piece: np.ndarray, piece_item: np.ndarray, rois) -> list[np.ndarray]:
    """For each item (an object), the pixels of its region of interest whose centres lie in
    any of its convex pieces. ``segments`` (S×4: u0, v0, u1, v1 in image pixel coordinates)
    are edges of the pieces — at least their outlines, and nothing outside them — and
    ``segment_piece`` their piece; ``piece_item`` (P) the item of each piece; ``rois`` one
    (x0, y0, x1, y1) pixel range per item (maxima exclusive). Returns one boolean
    (y1 - y0)×(x1 - x0) canvas per item."""
    rois = np.asarray(rois, dtype=np.intp).reshape(-1, 4)
    x0, y0 = rois[:, 0], rois[:, 1]
    w, h = rois[:, 2] - x0, rois[:, 3] - y0
    row_len = w + 1  # a spare column per row, where spans that reach the right edge end
    item_base = np.cumsum(h * row_len) - h * row_len
    size = int((h * row_len).sum())
    piece_item = np.asarray(piece_item, dtype=np.intp)
    counts = np.zeros(size + 1, dtype=np.int64)
    if len(segments) and size:
        u0, v0, u1, v1 = np.asarray(segments, dtype=float).T
        item = piece_item[segment_piece]
        # The rows whose pixel centres each segment crosses, within its item's region.
        first_row = np.maximum(np.ceil(np.minimum(v0, v1)), y0[item])
        last_row = np.minimum(np.floor(np.maximum(v0, v1)), y0[item] + h[item] - 1)
        n = np.maximum(last_row - first_row + 1, 0).astype(np.intp)
        # Each piece's own rows (not its item's whole region: a small triangle of a large
        # person spans a few rows of hundreds).
        crossing = n > 0
        piece_lo = np.full(len(piece_item), np.inf)
        piece_hi = np.full(len(piece_item), -np.inf)
        np.minimum.at(piece_lo, segment_piece[crossing], first_row[crossing])
        np.maximum.at(piece_hi, segment_piece[crossing], last_row[crossing])
        piece_h = np.where(piece_hi >= piece_lo, piece_hi - piece_lo + 1, 0).astype(np.intp)
        piece_lo = np.where(piece_h > 0, piece_lo, 0).astype(np.intp)
        piece_base = np.cumsum(piece_h) - piece_h
        seg = np.repeat(np.arange(len(n)), n)
        row = first_row[seg] + (np.arange(len(seg)) - np.repeat(np.cumsum(n) - n, n))
        dv = (v1 - v0)[seg]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = u0[seg] + (row - v0[seg]) / dv * (u1 - u0)[seg]
        level = dv == 0  # a segment along a pixel row: both its ends
        x_left = np.where(level, np.minimum(u0, u1)[seg], x)
        x_right = np.where(level, np.maximum(u0, u1)[seg], x)
        key = piece_base[segment_piece[seg]] + (row - piece_lo[segment_piece[seg]]).astype(np.intp)
        n_rows = int(piece_h.sum())
        left, right = np.full(n_rows, np.inf), np.full(n_rows, -np.inf)
        np.minimum.at(left, key, x_left)
        np.maximum.at(right, key, x_right)
        # Each piece's span in each row → +1 where it starts, -1 after it ends; a running sum
        # along the row is then the number of pieces covering each pixel.
        span_piece = np.repeat(np.arange(len(piece_item)), piece_h)
        span_item = piece_item[span_piece]
        span_row = np.arange(n_rows) - np.repeat(piece_base, piece_h) + piece_lo[span_piece] - y0[span_item]
        with np.errstate(invalid="ignore"):
            start = np.clip(np.ceil(left - x0[span_item]), 0, w[span_item])
            end = np.clip(np.floor(right - x0[span_item]) + 1, 0, w[span_item])
        ok = start < end
        base = item_base[span_item] + span_row * row_len[span_item]
        counts += np.bincount((base + start)[ok].astype(np.intp), minlength=size + 1)
        counts -= np.bincount((base + end)[ok].astype(np.intp), minlength=size + 1)
    covered = np.cumsum(counts[:size]) > 0
    return [covered[b:b + hi * rl].reshape(hi, rl)[:, :wi] for b, hi, rl, wi in zip(item_base, h, row_len, w)]


def rasterise_outline(uv: np.ndarray, faces: np.ndarray, face_across: np.ndarray, cam: np.ndarray, roi) -> np.ndarray:
    """The pixels of ``roi`` whose centres a closed surface covers, from its outline alone.

    The union of a closed surface's camera-facing triangles is its projection, and it is
    where their summed coverage (the winding number of their edges) is positive. An edge
    shared by two facing triangles is crossed once each way and cancels; what is left are
    the outline edges, tens of times fewer than all edges. Each adds its direction (+1 down,
    -1 up) at the pixel centres to the right of where it crosses a pixel row (rows half-open
    at the vertices, so a vertex on a row counts once); a running sum along the row is the
    winding number. ``uv``: N×2 projected vertices, ``cam`` their camera coordinates (all in
    front of the camera), ``faces`` counter-clockwise from outside, ``face_across`` each
    face's neighbours (:func:`_face_across`)."""
    x0, y0, x1, y1 = roi
    w, h = x1 - x0, y1 - y0
    if w <= 0 or h <= 0:
        return np.zeros((max(h, 0), max(w, 0)), dtype=bool)
    a, b, c = cam[faces[:, 0]], cam[faces[:, 1]], cam[faces[:, 2]]
    facing = np.einsum("ij,ij->i", np.cross(b - a, c - a), a) < 0
    # An edge of a facing triangle is on the outline when the triangle across it faces away.
    outline = facing[:, None] & ~facing[face_across]
    start, end = faces[outline], faces[:, [1, 2, 0]][outline]
    p, q = uv[start], uv[end]
    v_lo, v_hi = np.minimum(p[:, 1], q[:, 1]), np.maximum(p[:, 1], q[:, 1])
    first = np.maximum(np.ceil(v_lo), y0).astype(np.intp)
    last = np.minimum(np.ceil(v_hi), y1).astype(np.intp)  # exclusive
    count = np.maximum(last - first, 0)
    seg = np.repeat(np.arange(len(count)), count)
    row = first[seg] + (np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count))
    t = (row - p[seg, 1]) / (q[seg, 1] - p[seg, 1])
    x = p[seg, 0] + t * (q[seg, 0] - p[seg, 0])
    col = np.clip(np.ceil(x - x0), 0, w).astype(np.intp)  # the first pixel centre at or right of the crossing
    direction = np.where(q[seg, 1] > p[seg, 1], 1.0, -1.0)
    # Sums of ±1 (exact in float64); bincount is several times faster than np.add.at.
    events = np.bincount((row - y0) * (w + 1) + col, weights=direction, minlength=h * (w + 1))
    winding = np.cumsum(events.reshape(h, w + 1), axis=1)[:, :w]
    return winding != 0


class GroundTruth:
    """Ground truth for the entities of one scene; call :meth:`objects` once per frame."""

    def __init__(self, spec: SceneSpec) -> None:
        self.models = entity_models(spec)
        self._shapes: dict[str, _Shape] = {}  # by template, split when first needed
        # Boxes of the models that never change shape (no joints), in their own frame.
        self._rest_boxes = {name: (m.vertices.min(axis=0).astype(float), m.vertices.max(axis=0).astype(float))
                            for name, m in self.models.items() if not m.joints}
        self._state_key: tuple | None = None
        self._posed: dict[tuple[str, bool], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # per state: vertices, lo, hi
        self._missing: set[str] = set()
        # The people the frame being measured drew by their far stand-in (RenderOutput.coarse_ids).
        self._coarse: frozenset[int] = frozenset()

    def _drawn(self, entity: EntityState) -> tuple[str, bool]:
        """(template, whether the frame drew the entity's far stand-in instead of its model)."""
        return entity.template, entity.instance_id in self._coarse and isinstance(self.models[entity.template], PersonModel)

    def _shape_of(self, entity: EntityState) -> _Shape:
        key = self._drawn(entity)
        shape = self._shapes.get(key)
        if shape is None:
            model = self.models[entity.template]
            shape = self._shapes[key] = _split(model.far if key[1] else model)
        return shape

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
        coarse = self._drawn(entity)[1]
        cached = self._posed.get((entity.name, coarse))
        if cached is None:
            model = self.models[entity.template]
            if coarse:
                model = model.far
            local = model.posed(entity.joints) if entity.joints else model.vertices
            local = local.astype(float)
            cached = self._posed[entity.name, coarse] = (local, local.min(axis=0), local.max(axis=0))
        return cached

    def _use_state(self, state: WorldState) -> None:
        key = (id(state), state.tick, state.sim_time_s)
        if key != self._state_key:
            self._state_key = key
            self._posed = {}

    # -- one frame ------------------------------------------------------------------------
    def objects(self, view: CameraView, state: WorldState, instance: np.ndarray,
                coarse_ids: frozenset[int] = frozenset()) -> list[ObjectTruth]:
        """The ground truth of every entity in ``view`` (``instance``: its H×W uint32 pass;
        ``coarse_ids``: the people that pass drew by their far stand-in, whose silhouettes and
        boxes are then measured on it, as drawn — their keypoints and joints stay the model's)."""
        if instance.shape != (view.height_px, view.width_px):
            raise ValueError(f"instance pass is {instance.shape}, the view {view.height_px}×{view.width_px}")
        self._use_state(state)
        self._coarse = frozenset(coarse_ids)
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
        kept = np.nonzero(~np.any([o.all(axis=1) for o in outside], axis=0))[0]
        amodal = [_amodal_box(corners_cam[k], K, near) for k in kept]
        # The pixels whose centres the object's silhouette (and so its pixels) can cover.
        rois = []
        for box in amodal:
            x0, y0 = max(0, math.floor(box[0])), max(0, math.floor(box[1]))
            x1, y1 = min(W, math.ceil(box[2]) + 1), min(H, math.ceil(box[3]) + 1)
            rois.append((x0, y0, max(x0, x1), max(y0, y1)))
        canvases = self._rasterise([entities[k] for k in kept], rois, K, R_wc, C, near)
        truths = []
        for k, box, roi, canvas in zip(kept, amodal, rois, canvases):
            entity = entities[k]
            x0, y0, x1, y1 = roi
            mask = instance[y0:y1, x0:x1] == entity.instance_id
            # Every pixel seen is a pixel of the unoccluded silhouette, also the few where the
            # rasterised model and the render disagree: so visible_px ≤ silhouette_px always.
            silhouette_px = int(np.count_nonzero(canvas | mask))
            visible_px = int(np.count_nonzero(mask))
            if silhouette_px == 0 and visible_px == 0:
                continue
            tight = None
            if visible_px:
                rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
                tight = (x0 + int(cols[0]), y0 + int(rows[0]), x0 + int(cols[-1]) + 1, y0 + int(rows[-1]) + 1)
            inside = box[0] >= -0.5 and box[1] >= -0.5 and box[2] <= W - 0.5 and box[3] <= H - 0.5
            truncation = 0.0 if inside else self._raster_truncation(entity, box, K, R_wc, C, near, W, H)
            if (corners_cam[k][:, 2] < near).any():  # crossing the camera's plane: its part in the view frustum
                box = _amodal_box(corners_cam[k], K, near, (W, H))
            lo, hi = corners_local[k][0], corners_local[k][7]
            centre_local = (lo + hi) / 2
            pose = entity.world_from_entity
            centre = pose[:3, :3] @ centre_local + pose[:3, 3]
            foot = pose[:3, :3] @ np.array([centre_local[0], centre_local[1], lo[2]]) + pose[:3, 3]
            truths.append(ObjectTruth(
                instance_id=entity.instance_id, name=entity.name, class_name=entity.class_name,
                class_id=CLASS_BY_NAME[entity.class_name].id, box_px=tight, amodal_box_px=tuple(float(a) for a in box),
                visible_px=visible_px, silhouette_px=silhouette_px,
                visible_fraction=visible_px / silhouette_px if silhouette_px else 0.0, truncation=truncation,
                center_m=tuple(centre.tolist()), size_m=tuple((hi - lo).tolist()),
                yaw_deg=math.degrees(math.atan2(pose[1, 0], pose[0, 0])), foot_m=tuple(foot.tolist()),
                **self._person_truth(entity, view, instance),
            ))
        return truths

    def _raster_truncation(self, entity, box, K, R_wc, C, near: float, W: int, H: int) -> float:
        """Truncation: the silhouette rasterised over its whole amodal box, scaled to
        _TRUNCATION_PX pixels, and the share of it outside the image."""
        area = max(1.0, (box[2] - box[0] + 2) * (box[3] - box[1] + 2))
        s = math.sqrt(_TRUNCATION_PX / area)
        Ks = K.astype(float).copy()
        Ks[0, 0] *= s
        Ks[1, 1] *= s
        Ks[0, 2] = s * (K[0, 2] + 0.5) - 0.5  # pixel u' covers original u = (u' + 0.5) / s - 0.5 ± ...
        Ks[1, 2] = s * (K[1, 2] + 0.5) - 0.5
        x0, y0 = math.floor(s * (box[0] + 0.5) - 0.5), math.floor(s * (box[1] + 0.5) - 0.5)
        x1, y1 = math.ceil(s * (box[2] + 0.5) - 0.5) + 1, math.ceil(s * (box[3] + 0.5) - 0.5) + 1
        (canvas,) = self._rasterise([entity], [(x0, y0, x1, y1)], Ks, R_wc, C, near)
        total = int(np.count_nonzero(canvas))
        if total == 0:
            return 0.0
        cols = np.arange(x0, x1)
        rows = np.arange(y0, y1)
        in_u = (cols >= -0.5) & (cols <= s * W - 0.5)
        in_v = (rows >= -0.5) & (rows <= s * H - 0.5)
        inside = int(np.count_nonzero(canvas[np.ix_(in_v, in_u)]))
        return float(min(1.0, max(0.0, 1.0 - inside / total)))

    def _person_truth(self, entity: EntityState, view: CameraView, instance: np.ndarray) -> dict:
        """Identity, keypoints, joints and attributes of a person (nothing for other entities)."""
        model = self.models.get(entity.template)
        if not isinstance(model, PersonModel):
            return {}
        T = view.world_from_camera

        def pinhole(points_world):
            cam = (points_world - T[:3, 3]) @ T[:3, :3]
            in_front = cam[:, 2] >= view.near_m
            uv = np.full((len(cam), 2), np.nan)
            uv[in_front] = _project(view.K, cam[in_front])
            return uv, in_front

        kp, joints = keypoints.keypoints_px(model, entity, instance, pinhole, T[:3, 3])
        return {"identity": model.identity.identity, "keypoints_px": kp, "joints_m": joints, "attributes": model.attributes()}

    def silhouette(self, view: CameraView, state: WorldState, name: str, coarse: bool = False) -> np.ndarray:
        """The H×W mask of the pixels entity ``name`` would cover in ``view`` if nothing hid it
        (``coarse``: a person drawn by their far stand-in)."""
        entity = state.entities[name]
        if self._model_of(entity) is None:
            return np.zeros((view.height_px, view.width_px), dtype=bool)
        (canvas,) = self.silhouettes(view, state, [entity], [(0, 0, view.width_px, view.height_px)],
                                     frozenset({entity.instance_id}) if coarse else frozenset())
        return canvas

    def silhouettes(self, view: CameraView, state: WorldState, entities: list[EntityState], rois,
                    coarse_ids: frozenset[int] = frozenset()) -> list[np.ndarray]:
        """The unoccluded silhouettes of ``entities`` in ``view``, each over its region of
        interest (x0, y0, x1, y1); ``coarse_ids`` as for :meth:`objects`."""
        self._use_state(state)
        self._coarse = frozenset(coarse_ids)
        T = view.world_from_camera
        return self._rasterise(entities, rois, view.K, T[:3, :3], T[:3, 3], view.near_m)

    def _camera_vertices(self, entity: EntityState, R_wc, C) -> np.ndarray:
        local, _, _ = self._posed_vertices(entity)
        pose = entity.world_from_entity
        return (local @ pose[:3, :3].T + (pose[:3, 3] - C)) @ R_wc

    def _rasterise(self, entities: list[EntityState], rois, K, R_wc, C, near: float) -> list[np.ndarray]:
        """Each entity's unoccluded silhouette over its region of interest. A closed surface
        wholly in front of the camera by its outline (:func:`rasterise_outline`); the rest in
        batches of about _BATCH_PX pixels of regions, which bounds the memory of a frame full
        of large objects."""
        out: list[np.ndarray | None] = [None] * len(entities)
        rest = []
        for k, (entity, roi) in enumerate(zip(entities, rois)):
            shape = self._shape_of(entity)
            if shape.closed_faces is not None:
                cam = self._camera_vertices(entity, R_wc, C)
                if cam[:, 2].min() >= near:
                    out[k] = rasterise_outline(_project(K, cam), shape.closed_faces, shape.face_across, cam, roi)
                    continue
            rest.append(k)
        start, area = 0, 0
        for end, k in enumerate(rest, start=1):
            x0, y0, x1, y1 = rois[k]
            area += max(0, x1 - x0) * max(0, y1 - y0)
            if area >= _BATCH_PX or end == len(rest):
                chunk = rest[start:end]
                for j, canvas in zip(chunk, self._rasterise_batch([entities[j] for j in chunk], [rois[j] for j in chunk], K, R_wc, C, near)):
                    out[j] = canvas
                start, area = end, 0
        return out

    def _rasterise_batch(self, entities: list[EntityState], rois, K, R_wc, C, near: float) -> list[np.ndarray]:
        segments, segment_piece, piece_item = [], [], []
        n_pieces = 0
        for i, (entity, (x0, y0, x1, y1)) in enumerate(zip(entities, rois)):
            shape = self._shape_of(entity)
            piece_count = len(shape.piece_first_edge)
            piece_item.append(np.full(piece_count, i, dtype=np.intp))
            if x1 <= x0 or y1 <= y0:
                n_pieces += piece_count
                continue
            cam = self._camera_vertices(entity, R_wc, C)
            z = cam[:, 2]
            z_a, z_b = z[shape.edge_a], z[shape.edge_b]
            piece_near = np.minimum.reduceat(np.minimum(z_a, z_b), shape.piece_first_edge)
            piece_far = np.maximum.reduceat(np.maximum(z_a, z_b), shape.piece_first_edge)
            in_front = piece_near >= near
            uv = np.full((len(cam), 2), np.nan)
            front_vertices = z >= near
            uv[front_vertices] = _project(K, cam[front_vertices])
            drawn = in_front
            if shape.closed_faces is not None:  # a closed surface: its triangles that face the camera cover all it covers
                a, b, c = (cam[shape.closed_faces[:, k]] for k in range(3))
                drawn = in_front & (np.einsum("ij,ij->i", np.cross(b - a, c - a), a) < 0)
            chosen = drawn[shape.edge_piece]
            segments.append(np.column_stack([uv[shape.edge_a[chosen]], uv[shape.edge_b[chosen]]]))
            segment_piece.append(shape.edge_piece[chosen] + n_pieces)
            for p in np.nonzero(~in_front & (piece_far >= near))[0]:  # cut by the near plane
                hull = _clipped_hull(cam[shape.piece_vertices[p]], near, K)
                if len(hull) >= 3:
                    segments.append(np.column_stack([hull, np.roll(hull, -1, axis=0)]))
                    segment_piece.append(np.full(len(hull), n_pieces + p, dtype=np.intp))
            n_pieces += piece_count
        return rasterise_pieces(np.concatenate(segments) if segments else np.zeros((0, 4)),
                                np.concatenate(segment_piece) if segment_piece else np.zeros(0, np.intp),
                                np.concatenate(piece_item) if piece_item else np.zeros(0, np.intp), rois)


def _clipped_hull(piece_cam: np.ndarray, near: float, K: np.ndarray) -> np.ndarray:
    """The outline (k×2 pixels) of a convex piece's projection, cut at the near plane."""
    uv = _project(K, clip_convex_to_front(piece_cam, near))
    # Hull indices (not its float32 points): keeps full precision far off the image.
    return uv[cv2.convexHull(uv.astype(np.float32), returnPoints=False).ravel()]


def _amodal_box(corners_cam: np.ndarray, K: np.ndarray, near: float,
                frustum_px: tuple[int, int] | None = None) -> tuple[float, float, float, float]:
    """The box around the projection of a 3-D box (its 8 corners in the camera frame), cut at
    the near plane; with ``frustum_px`` (W, H) the projection of the part inside the view
    frustum (the projection cut to the image), for boxes crossing the camera's plane, whose
    near-plane cut otherwise projects tens of thousands of pixels away."""
    front = corners_cam[corners_cam[:, 2] >= near]
    if len(front) < 8:
        edges = corners_cam[_BOX_EDGES]  # 12×2×3
        za, zb = edges[:, 0, 2], edges[:, 1, 2]
        cut = (za - near) * (zb - near) < 0
        t = (near - za[cut]) / (zb[cut] - za[cut])
        crossing = edges[cut, 0] + t[:, None] * (edges[cut, 1] - edges[cut, 0])
        crossing[:, 2] = near
        front = np.concatenate([front, crossing])
    uv = _project(K, front)
    if frustum_px is not None:
        import shapely

        W, H = frustum_px
        seen = shapely.MultiPoint(uv).convex_hull.intersection(shapely.box(-0.5, -0.5, W - 0.5, H - 0.5))
        if not seen.is_empty:
            return tuple(float(a) for a in seen.bounds)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])
