"""One person's 3-D model: the base body of their build at their height, their hair,
skirt and accessories as further closed surfaces, skinned to one skeleton; texture
coordinates into their own texture atlas; posing by linear blend skinning.

The renderer draws exactly :meth:`PersonModel.posed` and ground truth measures the same
vertices (keypoints included), so pixels, boxes and joints always agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
import trimesh

from scenes.people import body as body_mod
from scenes.people import gait, skeleton
from scenes.people.identity import Identity, identity as identity_of
from scenes.people.skeleton import BONE_INDEX, BONE_NAMES

ATLAS_PX = 256
# Texture atlas rectangles (x0, y0, width, height) in pixels of the ATLAS_PX atlas, image
# rows from the top. Body regions are cylindrical maps (azimuth across, height down).
RECTS: dict[str, tuple[int, int, int, int]] = {
    "torso": (0, 0, 128, 128), "head": (128, 0, 96, 96),
    "arm_l": (0, 128, 64, 128), "arm_r": (64, 128, 64, 128), "leg_l": (128, 128, 64, 128), "leg_r": (192, 128, 64, 128),
    "hair": (224, 0, 32, 32), "hat": (224, 32, 32, 32), "bag": (224, 64, 32, 32), "case": (224, 96, 32, 32),
    "skirt": (128, 96, 96, 32),
}
FACE_GAIN = 2.5  # the head's map gives the face 2.5× the texels of its back
NECK_RADIUS_FRAC, COLLAR_FRAC = 0.05, 0.795  # the neck's radius and the height under every collar, fractions of the height
U_MARGIN = 0.05  # azimuth painted beyond [0, 1] on each side, for the faces across the seam
EYE_HALF_SPACING = 0.018  # eye centres ±3.2 cm off the midline at 1.75 m (interpupillary ~6.3 cm), fraction of the height
# A full-face helmet: an ellipsoid (x, z of its centre; radii) in the head's own proportions
# (see PersonModel._components), a little larger than head and hair all round.
HELMET_CENTRE, HELMET_RADII = (-0.004, 0.935), (0.088, 0.072, 0.084)
SHADOW_PROXY_FACES = 96  # a planar shadow needs the outline, not the folds (benchmarks/workbench_look.py)

# How far each garment stands off the skin (metres).
TOP_THICKNESS_M = {"tshirt": 0.005, "shirt": 0.008, "sweater": 0.012, "hoodie": 0.018, "jacket": 0.02, "coat": 0.025, "dress": 0.005}
BOTTOM_THICKNESS_M = {"trousers": 0.01, "jeans": 0.009, "shorts": 0.01, "skirt": 0.004}
SHOE_THICKNESS_M = 0.006
REGION_INDEX_OF_BONE = [body_mod.REGIONS.index(body_mod.REGION_OF_BONE[b]) for b in BONE_NAMES]

# COCO's 17 keypoints, in COCO's order.
COCO_KEYPOINTS = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
                  "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
                  "left_knee", "right_knee", "left_ankle", "right_ankle")
COCO_SKELETON = ((16, 14), (14, 12), (17, 15), (15, 13), (12, 13), (6, 12), (7, 13), (6, 7), (6, 8), (7, 9), (8, 10),
                 (9, 11), (2, 3), (1, 2), (1, 3), (2, 4), (3, 5), (4, 6), (5, 7))  # 1-based, as in COCO's files
# The 3-D joints served beside them: every bone's pivot and the ends of the chain.
JOINTS_3D = BONE_NAMES + ("head_top", "hand_tip_l", "hand_tip_r", "toe_l", "toe_r", "heel_l", "heel_r")


@dataclass(frozen=True)
class Layout:
    """Where a base body's regions and face lie in texture space (shared by painting and UVs)."""

    axes: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, float, float]]  # region → origin, axis, front, v0, v1
    face_uv: dict[str, tuple[float, float]]  # eyes, nose, mouth, ... → (u, v) in the head region


def _region_axes(pivots: dict[str, np.ndarray], H: float) -> dict:
    x, z = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    down = -z
    axes = {
        "torso": (np.array([-0.008 * H, 0, 0]), down, x, -0.87 * H, -0.43 * H),
        "head": (np.array([0.004 * H, 0, 0]), down, x, -1.0 * H, -0.845 * H, FACE_GAIN),
    }
    for s in "lr":
        top, tip = pivots[f"upper_arm_{s}"], pivots[f"hand_tip_{s}"]
        d = (tip - top) / np.linalg.norm(tip - top)
        axes[f"arm_{s}"] = (top, d, x, -0.04 * H, float(np.linalg.norm(tip - top)))
        hip = pivots[f"thigh_{s}"]
        axes[f"leg_{s}"] = (np.array([0.0, hip[1], hip[2]]), down, x, -0.025 * H, hip[2])
    return axes


def _cylinder_uv(points: np.ndarray, origin, axis, front, v0, v1, front_gain: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (0.5 = the front, 0/1 = the back) and position along the axis (0 … 1). A
    ``front_gain`` k > 1 gives the front k times the texels of a uniform map (the face), with
    s → (1 + k') s / (1 + k' |s|), k' = k - 1: monotonic, and the seam stays at the back."""
    r = points - origin
    t = r @ axis
    e1 = front - (front @ axis) * axis
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    s = np.arctan2(r @ e2, r @ e1) / math.pi
    if front_gain != 1.0:
        k = front_gain - 1.0
        s = (1 + k) * s / (1 + k * np.abs(s))
    return 0.5 + 0.5 * s, np.clip((t - v0) / (v1 - v0), 0.0, 1.0)


def rect_uv(rect: str, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(azimuth, height) in a rectangle → Blender UVs (origin at the atlas' bottom left).
    Azimuths are held to the painted margin and texel centres are kept half a texel inside
    the rectangle, so no face samples a neighbouring rectangle (bilinear filtering included)."""
    x0, y0, w, h = RECTS[rect]
    px = x0 + (np.clip(u, -U_MARGIN, 1 + U_MARGIN) + U_MARGIN) / (1 + 2 * U_MARGIN) * w
    px = np.clip(px, x0 + 0.5, x0 + w - 0.5)
    py = y0 + 0.5 + v * (h - 1.0)
    return np.stack([px / ATLAS_PX, 1.0 - py / ATLAS_PX], axis=-1)


def _corner_uv(faces: np.ndarray, u: np.ndarray, v: np.ndarray, rect: str) -> np.ndarray:
    """Per face corner UVs (F×3×2) of a cylindrical map. A face across the back seam takes
    all its azimuths on one branch (each corner within half a turn of the face's first, the
    face's mean in [0, 1)), which the margin of the rectangle paints; the few faces round
    the axis (shoulder tops, crotch), where azimuth is undefined, stay in their rectangle."""
    fu, fv = u[faces].astype(np.float64), v[faces]
    fu = fu[:, :1] + (fu - fu[:, :1] + 0.5) % 1.0 - 0.5
    fu -= np.floor(fu.mean(axis=1, keepdims=True))
    return rect_uv(rect, fu, fv)


def _collar_map(vertices: np.ndarray, axes: dict, H: float) -> np.ndarray:
    """The torso's vertices as its map sees them: the shoulder tops stand as high as the
    neck's base, where the neckline is painted, so a height-only map would bare them; off
    the neck (radius > NECK_RADIUS_FRAC) and away from the front's V they take the height of
    the cloth just under the collar."""
    origin, axis, front = axes["torso"][:3]
    r = vertices - origin
    radius = np.linalg.norm(r - np.outer(r @ axis, axis), axis=1)
    u, _ = _cylinder_uv(vertices, origin, axis, front, 0.0, 1.0)
    shoulder = (radius > NECK_RADIUS_FRAC * H) & (np.abs(u - 0.5) > 0.1) & (vertices[:, 2] > COLLAR_FRAC * H)
    out = vertices.copy()
    out[shoulder, 2] = COLLAR_FRAC * H
    return out


@dataclass(frozen=True)
class _Piece:
    vertices: np.ndarray
    faces: np.ndarray
    weight_bone: np.ndarray
    weight: np.ndarray
    uv: np.ndarray  # F×3×2


def _rigid_piece(mesh: trimesh.Trimesh, bone: str, rect: str, axis_origin) -> _Piece:
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int32)
    n = len(v)
    wb = np.zeros((n, 4), np.int32)
    wb[:, 0] = BONE_INDEX[bone]
    w = np.zeros((n, 4))
    w[:, 0] = 1.0
    zmin, zmax = v[:, 2].min(), v[:, 2].max()
    u, vv = _cylinder_uv(v, np.asarray(axis_origin, float), np.array([0, 0, -1.0]), np.array([1.0, 0, 0]), -zmax, -zmin)
    return _Piece(v, f, wb, w, _corner_uv(f, u, vv, rect))


def _ellipsoid(centre, radii, subdivisions=2) -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    m.vertices = m.vertices * np.asarray(radii) + np.asarray(centre)
    return m


def _box(centre, size, yaw_deg=0.0, pitch_deg=0.0) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=size)
    T = trimesh.transformations.euler_matrix(0.0, math.radians(pitch_deg), math.radians(yaw_deg), axes="sxyz")
    T[:3, 3] = centre
    m.apply_transform(T)
    return m


def _capsule(a, b, radius, count: int = 10) -> trimesh.Trimesh:
    a, b = np.asarray(a, float), np.asarray(b, float)
    m = trimesh.creation.capsule(height=float(np.linalg.norm(b - a)), radius=radius, count=[count, count])
    # trimesh's capsule runs along +Z from its base at the origin.
    T = trimesh.geometry.align_vectors([0, 0, 1.0], (b - a) / np.linalg.norm(b - a))
    T[:3, 3] = a
    m.apply_transform(T)
    return m


def _skirt(z_top, z_bottom, top_half, bottom_half, cx, sections=20, rings=4) -> tuple[trimesh.Trimesh, np.ndarray]:
    """A closed elliptic frustum; returns the mesh and each vertex's height fraction (0 top, 1 hem)."""
    verts = []
    for i in range(rings + 1):
        t = i / rings
        a = top_half[0] + t * (bottom_half[0] - top_half[0])
        b = top_half[1] + t * (bottom_half[1] - top_half[1])
        z = z_top + t * (z_bottom - z_top)
        for k in range(sections):
            phi = 2 * math.pi * k / sections
            verts.append((cx + a * math.cos(phi), b * math.sin(phi), z))
    verts.append((cx, 0, z_top))
    verts.append((cx, 0, z_bottom))
    top_c, bot_c = len(verts) - 2, len(verts) - 1
    faces = []
    for i in range(rings):
        for k in range(sections):
            a0, a1 = i * sections + k, i * sections + (k + 1) % sections
            b0, b1 = a0 + sections, a1 + sections
            faces += [(a0, b0, b1), (a0, b1, a1)]
    for k in range(sections):
        faces.append((top_c, k, (k + 1) % sections))
        o = rings * sections
        faces.append((bot_c, o + (k + 1) % sections, o + k))
    m = trimesh.Trimesh(np.array(verts), np.array(faces), process=False)
    if m.volume < 0:
        m.invert()
    frac = np.clip((z_top - np.asarray(verts)[:, 2]) / (z_top - z_bottom), 0.0, 1.0)
    return m, frac


def _snap(vertices: np.ndarray, faces: np.ndarray, point: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Where the ray from ``point`` along ``direction`` leaves the closed surface last: the
    point on the skin in front of a feature (an eye on the face, not inside the head).
    Möller–Trumbore against every triangle; ``point`` itself when the ray misses."""
    a = vertices[faces[:, 0]]
    e1, e2 = vertices[faces[:, 1]] - a, vertices[faces[:, 2]] - a
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-15
    inv = 1.0 / np.where(ok, det, 1.0)
    s = point - a
    bu = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    bv = (q @ direction) * inv
    t = np.einsum("ij,ij->i", q, e2) * inv
    hit = ok & (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t > 0)
    if not hit.any():
        return point
    return point + t[hit].max() * direction


class PersonModel:
    """The skinned model of one identity (vertices in the person's frame, metres)."""

    closed_mesh = True  # every piece is a closed surface: ground truth may skip back faces

    def __init__(self, ident: Identity, far: bool = False) -> None:
        self.identity = ident
        self.is_far = far  # the far stand-in (:attr:`far`): coarser body and pieces
        base = (body_mod.far_bodies() if far else body_mod.base_bodies())[body_mod.BUILD_INDEX[ident.build]]
        scale = ident.height_m / base.build.height_m
        H = ident.height_m
        self.height_m = H
        self.pivots = {k: v * scale for k, v in base.pivots.items()}
        axes = _region_axes(self.pivots, H)
        body_v = self._dressed(ident, base, base.vertices * scale, axes)
        # Body UVs, per face corner, each face in its own region's map.
        uv = np.zeros((len(base.faces), 3, 2))
        for r, region in enumerate(body_mod.REGIONS):
            sel = base.face_region == r
            if sel.any():
                u, v = _cylinder_uv(_collar_map(body_v, axes, H) if region == "torso" else body_v, *axes[region])
                uv[sel] = _corner_uv(base.faces[sel], u, v, region)
        pieces = [_Piece(body_v, base.faces, base.weight_bone, base.weight, uv)]
        pieces += self._components(ident, body_v)
        offset, faces, vb, w, uvs, verts = 0, [], [], [], [], []
        for p in pieces:
            verts.append(p.vertices)
            faces.append(p.faces + offset)
            vb.append(p.weight_bone)
            w.append(p.weight)
            uvs.append(p.uv)
            offset += len(p.vertices)
        self.vertices = np.concatenate(verts)
        self.faces = np.concatenate(faces).astype(np.int32)
        self.weight_bone = np.concatenate(vb)
        self.weight = np.concatenate(w)
        self.corner_uv = np.concatenate(uvs).astype(np.float32)
        self._dense_weight = np.zeros((len(self.vertices), len(BONE_NAMES)))
        np.add.at(self._dense_weight, (np.arange(len(self.vertices))[:, None], self.weight_bone), self.weight)
        self.body_vertex_count = len(body_v)
        # Face features on the surface, for keypoints and for painting the face.
        head = self.pivots["head"]
        hs = 1.16 if ident.build.startswith("child") else 1.0
        hz = head[2] / H

        def head_point(x, y, z):
            return np.array([x * hs, y * hs, hz + (z - 0.865) * hs]) * H

        fwd, left = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
        bv, bf = body_v, base.faces
        eye_y = EYE_HALF_SPACING
        self.features = {
            "nose": _snap(bv, bf, head_point(0.0, 0.0, 0.913), fwd),
            "left_eye": _snap(bv, bf, head_point(0.0, eye_y, 0.927), fwd),
            "right_eye": _snap(bv, bf, head_point(0.0, -eye_y, 0.927), fwd),
            "mouth": _snap(bv, bf, head_point(0.0, 0.0, 0.887), fwd),
            "left_ear": _snap(bv, bf, head_point(-0.004, 0.0, 0.922), left),
            "right_ear": _snap(bv, bf, head_point(-0.004, 0.0, 0.922), -left),
        }
        face_uv = {}
        for name, p in self.features.items():
            u, v = _cylinder_uv(p[None], *axes["head"])
            face_uv[name] = (float(u[0]), float(v[0]))
        eyebrow = head_point(0.0, eye_y, 0.944)
        u, v = _cylinder_uv(_snap(bv, bf, eyebrow, fwd)[None], *axes["head"])
        face_uv["brow"] = (float(u[0]), float(v[0]))
        chin = _snap(bv, bf, head_point(0.0, 0.0, 0.872), fwd)
        face_uv["chin"] = tuple(float(c[0]) for c in _cylinder_uv(chin[None], *axes["head"]))
        self.layout = Layout(axes, face_uv)
        self.joints = skeleton.DOFS  # truthy: the model is posed by joint angles
        # The named points (joints, chain ends, face points) and the bone each rides on.
        bone_of = {"head_top": "head", **{f"hand_tip_{s}": f"hand_{s}" for s in "lr"},
                   **{f"{p}_{s}": f"foot_{s}" for s in "lr" for p in ("toe", "heel")}}
        self._point_names = JOINTS_3D + tuple(self.features)
        self._point_bone = np.array([BONE_INDEX[bone_of.get(n, n)] if n in JOINTS_3D else BONE_INDEX["head"] for n in self._point_names])
        self._point_rest = np.stack([self.pivots[n] if n in JOINTS_3D else self.features[n] for n in self._point_names])
        self._attributes = ident.attributes()
        self._last_pose: tuple | None = None
        self._bones_pose: tuple | None = None
        self._bones: np.ndarray | None = None
        self._last_vertices: np.ndarray | None = None
        self._skeleton_of: PersonModel | None = None  # the full model whose bone transforms a far stand-in uses

    @cached_property
    def far(self) -> PersonModel:
        """The same person for a camera that sees them a few dozen pixels tall: the body
        decimated to body.FAR_FACES triangles, hair and accessories from coarser primitives,
        the same skeleton, skinning, texture map and atlas — about 30 % of the triangles. The
        renderer draws it for people far from every camera of an instant and ground truth
        measures it for them (mss_server/blender/people.py, mss_server/ground_truth.py)."""
        if self.is_far:
            return self
        far = PersonModel(self.identity, far=True)
        far._skeleton_of = self  # the same bones: posed once for both meshes
        return far

    # -- hair, garments and accessories -------------------------------------------------------
    @staticmethod
    def _dressed(ident: Identity, base, vertices: np.ndarray, axes) -> np.ndarray:
        """The body with its clothes' thickness: every vertex a garment covers moved out along
        its normal (a coat stands 2.5 cm off the body, a t-shirt 6 mm; the step at a hem or
        cuff reads as one). Topology is unchanged, so skinning and texture map stay valid."""
        normals = np.asarray(trimesh.Trimesh(vertices, base.faces, process=False).vertex_normals)
        H = ident.height_m
        region = np.array(body_mod.REGIONS)[np.array([REGION_INDEX_OF_BONE[b] for b in base.weight_bone[:, 0]])]
        z = vertices[:, 2] / H
        top = TOP_THICKNESS_M[ident.top]
        bottom = BOTTOM_THICKNESS_M[ident.bottom] if ident.top != "dress" else 0.0
        waist = 0.585 if ident.top != "coat" else 0.5
        t = np.zeros(len(vertices))
        torso = region == "torso"
        t[torso & (z > waist) & (z < 0.83)] = top
        t[torso & (z <= waist)] = max(bottom, top if ident.top in ("coat", "dress") else 0.0)
        cover = {"short": 0.3, "long": 0.8}[ident.sleeves]
        for s in "lr":
            arm = region == f"arm_{s}"
            _, v = _cylinder_uv(vertices, *axes[f"arm_{s}"])
            t[arm & (v < cover)] = top
            leg = region == f"leg_{s}"
            _, v = _cylinder_uv(vertices, *axes[f"leg_{s}"])
            legs_cover = {"shorts": 0.42, "skirt": 0.0}.get(ident.bottom, 0.93) if ident.top != "dress" else 0.0
            t[leg & (v < legs_cover)] = bottom
            t[leg & (v > 0.915)] = SHOE_THICKNESS_M
        return vertices + normals * t[:, None]

    def _components(self, ident: Identity, body_v: np.ndarray) -> list[_Piece]:
        H = ident.height_m
        hs = 1.16 if ident.build.startswith("child") else 1.0
        hz = self.pivots["head"][2] / H
        head_origin = np.array([0.0, 0.0, 0.0])

        def hp(x, y, z):  # a point of the head, as the base body's head is built
            return np.array([x * hs, y * hs, hz + (z - 0.865) * hs]) * H

        def hr(*radii):
            return np.asarray(radii) * hs * H

        far = self.is_far  # the far stand-in: each icosphere a subdivision coarser (¼ the triangles)

        def ellipsoid(centre, radii, subdivisions=2):
            return _ellipsoid(centre, radii, subdivisions - far)

        def capsule(a, b, radius):
            return _capsule(a, b, radius, count=6 if far else 10)

        pieces: list[_Piece] = []
        style = ident.hair_style
        if style in ("medium", "long", "ponytail"):
            shell = 0.97 if style == "ponytail" else 1.0
            pieces.append(_rigid_piece(ellipsoid(hp(-0.016, 0, 0.956), hr(0.062, 0.0515, 0.056) * shell), "head", "hair", head_origin))
        if style == "long":
            pieces.append(_rigid_piece(ellipsoid(hp(-0.052, 0, 0.875), hr(0.026, 0.048, 0.085)), "head", "hair", head_origin))
        if style == "ponytail":
            pieces.append(_rigid_piece(capsule(hp(-0.066, 0, 0.935), hp(-0.085, 0, 0.862), 0.017 * hs * H), "head", "hair", head_origin))
        if style == "bun" and "helmet" not in ident.accessories:  # (under a helmet the bun is let down)
            pieces.append(_rigid_piece(ellipsoid(hp(-0.064, 0, 0.968), hr(0.026, 0.026, 0.024)), "head", "hair", head_origin))
        if "helmet" in ident.accessories:  # a full-face shell over head and hair, its visor painted on (texture.py)
            pieces.append(_rigid_piece(ellipsoid(*self.helmet_shell(), subdivisions=3), "head", "hat", head_origin))
        if "cycling_helmet" in ident.accessories:  # a shell over the top of the head, its vents painted on (texture.py)
            pieces.append(_rigid_piece(ellipsoid(hp(-0.01, 0, 0.968), hr(0.078, 0.064, 0.052), subdivisions=3), "head", "hat", head_origin))
        if "hat" in ident.accessories:
            pieces.append(_rigid_piece(ellipsoid(hp(-0.004, 0, 0.962), hr(0.063, 0.052, 0.042)), "head", "hat", head_origin))
            pieces.append(_rigid_piece(_box(hp(0.066, 0, 0.958), hr(0.05, 0.085, 0.006), pitch_deg=-8), "head", "hat", head_origin))
        if "backpack" in ident.accessories:
            pieces.append(_rigid_piece(_box(np.array([-0.112, 0, 0.69]) * H, np.array([0.07, 0.16, 0.2]) * H), "chest", "bag", head_origin))
        if "shoulder_bag" in ident.accessories:
            y = -(self.pivots["thigh_r"][1] * -1 + 0.072 * H)
            pieces.append(_rigid_piece(_box(np.array([-0.01 * H, y, 0.535 * H]), np.array([0.16, 0.05, 0.13]) * H), "pelvis", "bag", head_origin))
        if "suitcase" in ident.accessories:
            # Pulled on its wheels behind the right hand (the walk holds that arm back: gait.py).
            case_c = np.array([-0.32, -0.2, 0.17]) * H
            pieces.append(_rigid_piece(_box(case_c, np.array([0.13, 0.21, 0.3]) * H, pitch_deg=-25), "pelvis", "case", head_origin))
            hand = self.pull_hand_position()
            top = case_c + np.array([0.06, 0.0, 0.14]) * H
            pieces.append(_rigid_piece(capsule(top, hand, 0.008 * H), "pelvis", "case", head_origin))
        skirt = ident.bottom == "skirt" or ident.top in ("dress", "coat")
        if skirt:
            g = 1.0 + 0.15 * (ident.build.endswith("heavy"))
            z_top = (0.6 if ident.top != "coat" else 0.58) * H
            z_bot = (0.33 if ident.top == "coat" else 0.36 if ident.top == "dress" else 0.4) * H
            mesh, frac = _skirt(z_top, z_bot, np.array([0.07, 0.092]) * H * g, np.array([0.105, 0.125]) * H * g, -0.01 * H,
                                **({"sections": 10, "rings": 2} if far else {}))
            v = np.asarray(mesh.vertices)
            wb = np.zeros((len(v), 4), np.int32)
            w = np.zeros((len(v), 4))
            wb[:, 0], wb[:, 1], wb[:, 2] = BONE_INDEX["pelvis"], BONE_INDEX["thigh_l"], BONE_INDEX["thigh_r"]
            side = 1.0 / (1.0 + np.exp(-v[:, 1] / (0.03 * H)))  # 1 on the left, 0 on the right
            follow = 0.45 * frac  # the hem follows the thighs, the waistband the pelvis
            w[:, 0] = 1.0 - follow
            w[:, 1] = follow * side
            w[:, 2] = follow * (1.0 - side)
            f = np.asarray(mesh.faces, dtype=np.int32)
            u, vv = _cylinder_uv(v, np.array([-0.01 * H, 0, 0]), np.array([0, 0, -1.0]), np.array([1.0, 0, 0]), -z_top, -z_bot)
            pieces.append(_Piece(v, f, wb, w, _corner_uv(f, u, vv, "skirt")))
        return pieces

    @cached_property
    def legs(self) -> gait.Legs:
        """This body's leg geometry, for the walk's inverse kinematics."""
        p = self.pivots
        return gait.Legs(thigh_m=float(np.linalg.norm(p["shin_l"] - p["thigh_l"])), shin_m=float(np.linalg.norm(p["foot_l"] - p["shin_l"])),
                         hip_z_m=float(p["thigh_l"][2]), ankle_z_m=float(p["foot_l"][2]),
                         heel_to_toe_m=float(np.linalg.norm(p["toe_l"] - p["heel_l"])))

    def pull_hand_position(self) -> np.ndarray:
        """Where the right hand holds a suitcase's handle (the pulling arm of gait.py)."""
        pose = {**gait.ARMS_DOWN, **gait.PULL_SUITCASE}
        T = skeleton.bone_transforms(self.pivots, pose)[BONE_INDEX["hand_r"]]
        return skeleton.apply(T, (0.6 * self.pivots["hand_r"] + 0.4 * self.pivots["hand_tip_r"])[None])[0]

    def helmet_shell(self) -> tuple[np.ndarray, np.ndarray]:
        """(centre, radii) of a full-face helmet's ellipsoid on this body, bind pose (metres)."""
        H = self.identity.height_m
        hs = 1.16 if self.identity.build.startswith("child") else 1.0
        hz = self.pivots["head"][2] / H
        x, z = HELMET_CENTRE
        return np.array([x * hs, 0.0, hz + (z - 0.865) * hs]) * H, np.asarray(HELMET_RADII) * hs * H

    # -- posing --------------------------------------------------------------------------------
    def bone_transforms(self, pose: dict[str, float]) -> np.ndarray:
        return skeleton.bone_transforms(self.pivots, pose)

    def posed(self, pose: dict[str, float]) -> np.ndarray:
        """The vertices (N×3 float64) in ``pose``, standing on the floor (z = 0 under the
        lower foot): linear blend skinning, Σ_k w_k (R_k v + t_k)."""
        key = tuple(sorted(pose.items()))
        if key == self._last_pose:
            return self._last_vertices
        out = _skinned(self.vertices, self._dense_weight, self._posed_bones(pose))
        self._last_pose, self._last_vertices = key, out
        return out

    @cached_property
    def shadow_proxy(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A coarse copy of the dressed person for Workbench's planar shadow (about
        SHADOW_PROXY_FACES triangles, where the full mesh's cost a CPU render 2× a frame):
        (rest vertices N×3, faces M×3, dense skin weights N×B), each vertex weighted as the
        full mesh's nearest vertex, so it poses by the same skinning (:meth:`shadow_posed`)."""
        import fast_simplification

        v, f = fast_simplification.simplify(self.vertices, self.faces.astype(np.int64), target_count=SHADOW_PROXY_FACES, agg=7)
        return v, f.astype(np.int32), self.weights_for(v)

    def shadow_posed(self, pose: dict[str, float]) -> np.ndarray:
        """The shadow proxy's vertices in ``pose`` (person frame), by the skinning of :meth:`posed`."""
        v, _, weight = self.shadow_proxy
        return _skinned(v, weight, self._posed_bones(pose))

    def weights_for(self, vertices: np.ndarray) -> np.ndarray:
        """Dense skin weights (N×B, rows sum to 1) for a stand-in's rest vertices: each as the
        full mesh's nearest vertex (the shadow proxy)."""
        from scipy.spatial import cKDTree

        return self._dense_weight[cKDTree(self.vertices).query(vertices)[1]]

    def _grounded(self, T: np.ndarray) -> np.ndarray:
        """Bone transforms lifted or lowered so the lowest heel or toe touches the floor."""
        soles = []
        for s in "lr":
            Tf = T[BONE_INDEX[f"foot_{s}"]]
            soles.append(skeleton.apply(Tf, np.stack([self.pivots[f"heel_{s}"], self.pivots[f"toe_{s}"]])))
        rest_low = min(self.pivots[f"heel_{s}"][2] for s in "lr")
        dz = rest_low - float(np.concatenate(soles)[:, 2].min())
        if dz:
            T = T.copy()
            T[:, 2, 3] += dz
        return T

    def _posed_bones(self, pose: dict[str, float]) -> np.ndarray:
        if self._skeleton_of is not None:
            return self._skeleton_of._posed_bones(pose)
        key = tuple(sorted(pose.items()))
        if key != self._bones_pose:
            self._bones_pose, self._bones = key, self._grounded(self.bone_transforms(pose))
        return self._bones

    def joint_positions(self, pose: dict[str, float]) -> dict[str, np.ndarray]:
        """Every named 3-D joint and face point in ``pose`` (person frame, metres)."""
        T = self._posed_bones(pose)[self._point_bone]  # P×3×4
        points = np.einsum("pij,pj->pi", T[:, :, :3], self._point_rest) + T[:, :, 3]
        return dict(zip(self._point_names, points))

    def attributes(self) -> dict:
        """The identity's attributes (a copy: JSON-ready)."""
        return dict(self._attributes)

    def coco_keypoints(self, pose: dict[str, float], joints: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """The 17 COCO keypoints (17×3, person frame, metres)."""
        j = self.joint_positions(pose) if joints is None else joints
        names = {"left_shoulder": "upper_arm_l", "right_shoulder": "upper_arm_r", "left_elbow": "forearm_l",
                 "right_elbow": "forearm_r", "left_wrist": "hand_l", "right_wrist": "hand_r", "left_hip": "thigh_l",
                 "right_hip": "thigh_r", "left_knee": "shin_l", "right_knee": "shin_r", "left_ankle": "foot_l", "right_ankle": "foot_r"}
        return np.stack([j[names.get(k, k)] for k in COCO_KEYPOINTS])


def _skinned(vertices: np.ndarray, dense_weight: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Linear blend skinning: each vertex by its weights' blend of the bones' 3×4 transforms ``T``."""
    M = (dense_weight @ T.reshape(len(T), 12)).reshape(-1, 3, 4)  # each vertex's blended transform
    return np.einsum("nij,nj->ni", M[:, :, :3], vertices) + M[:, :, 3]


@lru_cache(maxsize=4096)
def person_model(identity: int) -> PersonModel:
    """The model of ``identity``, built once per process (a few milliseconds)."""
    return PersonModel(identity_of(identity))
