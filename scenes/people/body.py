"""Body meshes: one smooth, closed surface around the skeleton, skinned to its bones.

A body shape is a set of round cones and ellipsoids on the bones (thighs, calves, a pelvis,
a chest, a head with nose and ears ...), joined by a smooth union of their distance fields;
marching cubes (scikit-image) turns the field into a surface, Taubin smoothing removes the
voxel steps and quadric decimation (fast-simplification) brings it to 1,100 triangles —
enough for a smooth outline at 1080p, and cheap on a CPU renderer where 200 people share a
frame. Skinning weights come from the same primitives: a vertex follows each bone in
proportion to exp(-(d/σ)²) of its distance d to that bone's primitives (top four, summing
to one), so joints bend smoothly and limbs never pull on each other.

Building the eight base shapes takes a few seconds; they are cached in
``assets/people/bodies.npz`` (deterministic: the same file on every machine) and rebuilt
when missing or when :data:`BODY_VERSION` changes.
"""

from __future__ import annotations

import hashlib
import logging
import math
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from scenes.people import skeleton
from scenes.people.skeleton import BONE_INDEX, BONE_NAMES, Proportions

log = logging.getLogger(__name__)

BODY_VERSION = 4
ASSET_DIR = Path(__file__).resolve().parents[2] / "assets" / "people"
TARGET_FACES = 1100
# The far stand-in's body (:func:`far_bodies`): 30 % of the triangles, for people a few dozen
# pixels tall, where the full mesh's extra triangles change no pixel but cost a CPU render.
FAR_FACES = 330
FAR_AGGRESSION = 5  # fast-simplification's; at 5 every base body stays one closed surface
VOXEL_M = 0.011
BLEND_M = 0.022  # smooth-union radius of the primitives
WEIGHT_SIGMA_M = 0.03
MAX_INFLUENCES = 4

# Texture regions of the body (each vertex's by its dominant bone).
REGIONS = ("torso", "head", "arm_l", "arm_r", "leg_l", "leg_r")
REGION_OF_BONE = {
    "pelvis": "torso", "spine": "torso", "chest": "torso", "neck": "torso", "head": "head",
    **{f"{b}_{s}": f"arm_{s}" for s in "lr" for b in ("upper_arm", "forearm", "hand")},
    **{f"{b}_{s}": f"leg_{s}" for s in "lr" for b in ("thigh", "shin", "foot")},
}


@dataclass(frozen=True)
class Build:
    """How a base body differs from the average: widths and the sex's proportions."""

    name: str
    height_m: float
    female: bool = False
    child: bool = False
    girth: float = 1.0  # limbs and trunk
    belly: float = 1.0
    shoulders: float = 1.0
    hips: float = 1.0


BUILDS: tuple[Build, ...] = (
    Build("male_slim", 1.78, girth=0.88, belly=0.85, shoulders=0.97),
    Build("male_average", 1.76),
    Build("male_heavy", 1.75, girth=1.18, belly=1.45, shoulders=1.05, hips=1.08),
    Build("female_slim", 1.66, female=True, girth=0.88, belly=0.85, shoulders=0.9, hips=1.05),
    Build("female_average", 1.64, female=True, shoulders=0.92, hips=1.1),
    Build("female_heavy", 1.62, female=True, girth=1.18, belly=1.35, shoulders=0.95, hips=1.22),
    Build("child_boy", 1.25, child=True, girth=0.95, shoulders=0.92),
    Build("child_girl", 1.22, child=True, female=True, girth=0.92, shoulders=0.9, hips=1.02),
)
BUILD_INDEX = {b.name: i for i, b in enumerate(BUILDS)}


def proportions(build: Build) -> Proportions:
    p = Proportions()
    if build.child:  # a bigger head, shorter limbs (a child of ~8 years)
        p = replace(p, head_z=0.835, shoulder_z=0.78, hip_z=0.49, knee_z=0.27, upper_arm=0.18, forearm=0.14, hand=0.1)
    return replace(p, shoulder_half=p.shoulder_half * build.shoulders * (0.94 if build.female else 1.0),
                   hip_half=p.hip_half * (1.06 if build.female else 1.0) * math.sqrt(build.hips))


# -- distance fields ---------------------------------------------------------------------------

def _round_cone(p: np.ndarray, a: np.ndarray, b: np.ndarray, ra: float, rb: float) -> np.ndarray:
    """Signed distance (approximate, exact on the axis) to a cone from a (radius ra) to b (rb) with round ends."""
    ab = b - a
    length = float(np.linalg.norm(ab))
    t = np.clip(((p - a) @ ab) / (length * length), 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1) - (ra + t * (rb - ra))


def _ellipsoid(p: np.ndarray, c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Signed distance (first-order approximation) to an axis-aligned ellipsoid."""
    q = (p - c) / r
    k = np.linalg.norm(q, axis=-1)
    return (k - 1.0) * float(r.min())


def _loft(p: np.ndarray, lo: tuple, hi: tuple) -> np.ndarray:
    """Signed distance (approximate) to a slab of an elliptic cylinder whose centre and
    half axes change linearly from level ``lo`` to level ``hi`` (each z, centre x, half
    width, half depth); neighbouring slabs meet exactly, so a chain of them is one smooth trunk."""
    z0, x0, a0, b0 = lo
    z1, x1, a1, b1 = hi
    t = np.clip((p[..., 2] - z0) / (z1 - z0), 0.0, 1.0)
    cx, a, b = x0 + t * (x1 - x0), a0 + t * (a1 - a0), b0 + t * (b1 - b0)
    k = np.sqrt(((p[..., 0] - cx) / b) ** 2 + (p[..., 1] / a) ** 2)
    side = (k - 1.0) * np.minimum(a, b)
    cap = np.maximum(z0 - p[..., 2], p[..., 2] - z1)
    return np.maximum(side, cap)


@dataclass(frozen=True)
class _Primitive:
    bone: str
    kind: str  # "cone" | "ellipsoid"
    a: tuple
    b: tuple = ()
    ra: float = 0.0
    rb: float = 0.0

    def distance(self, p: np.ndarray) -> np.ndarray:
        if self.kind == "loft":
            return _loft(p, self.a, self.b)
        if self.kind == "cone":
            return _round_cone(p, np.asarray(self.a), np.asarray(self.b), self.ra, self.rb)
        return _ellipsoid(p, np.asarray(self.a), np.asarray(self.b))


def primitives(build: Build) -> tuple[list[_Primitive], dict[str, np.ndarray]]:
    """The shapes a body is made of (metres, at the build's height) and its rest pivots."""
    H = build.height_m
    prop = proportions(build)
    j = skeleton.rest_pivots(H, prop)
    g, f = build.girth, build.female
    prims: list[_Primitive] = []

    def ell(bone, centre, radii):
        prims.append(_Primitive(bone, "ellipsoid", tuple(np.asarray(centre, float) * H), tuple(np.asarray(radii, float) * H)))

    def cone(bone, a, b, ra, rb):
        prims.append(_Primitive(bone, "cone", tuple(a), tuple(b), ra * H, rb * H))

    hips, sh, belly = build.hips, build.shoulders, build.belly
    fem = 0.93 if f else 1.0
    # Trunk: elliptical cross-sections lofted from the crotch to the shoulders
    # (z, centre x, half width along y, half depth along x; fractions of the height).
    levels = [
        (0.445, -0.012, 0.050 * g, 0.040 * g, "pelvis"),
        (0.47, -0.014, 0.085 * g * hips, 0.058 * g, "pelvis"),
        (0.505, -0.016, 0.100 * g * hips * (1.04 if f else 1.0), 0.066 * g, "pelvis"),
        (0.56, -0.006, 0.090 * g * math.sqrt(hips) * (1.0 + 0.08 * (belly - 1)), 0.060 * g * belly, "spine"),
        (0.62, 0.004 * belly, 0.080 * g * fem * (1.0 + 0.12 * (belly - 1)), 0.058 * g * belly, "spine"),
        (0.675, -0.002, 0.088 * g * sh * fem, 0.064 * g * math.sqrt(belly), "chest"),
        (0.725, -0.006, 0.094 * g * sh * fem, 0.068 * g, "chest"),
        (0.775, -0.011, 0.098 * g * sh * fem, 0.062 * g, "chest"),
        (0.808, -0.014, 0.085 * g * sh * fem, 0.048 * g, "chest"),
        (0.83, -0.014, 0.045 * g, 0.036 * g, "neck"),
    ]
    for lo_level, hi_level in zip(levels, levels[1:]):
        prims.append(_Primitive(hi_level[4] if hi_level[4] != "neck" else "chest", "loft",
                                tuple(v * H for v in lo_level[:4]), tuple(v * H for v in hi_level[:4])))
    cone("chest", j["upper_arm_l"] + np.array([0, -0.035, 0.012]) * H, j["upper_arm_r"] + np.array([0, 0.035, 0.012]) * H, 0.034 * g, 0.034 * g)
    if f and not build.child:
        for side in (1, -1):
            ell("chest", (0.045, side * 0.043, 0.722), (0.034 * g, 0.038 * g, 0.034 * g))
    cone("neck", j["neck"] - np.array([0, 0, 0.01]) * H, j["head"] + np.array([0.008, 0, 0.02]) * H, 0.033 * g, 0.029 * (g ** 0.5))
    # Head: cranium, face, jaw, nose, ears. A child's head is larger for its height.
    hs = 1.16 if build.child else 1.0
    hz = j["head"][2] / H

    def head(centre, radii):
        c = np.array([centre[0] * hs, centre[1] * hs, hz + (centre[2] - 0.865) * hs])
        ell("head", c, np.asarray(radii) * hs)

    head((0.0, 0, 0.937), (0.058, 0.046 * (0.97 if f else 1.0), 0.062))
    head((0.022, 0, 0.905), (0.042, 0.04 * (0.95 if f else 1.0), 0.046))
    head((0.028, 0, 0.884), (0.03, 0.028, 0.022))  # jaw and chin
    head((0.064, 0, 0.913), (0.011, 0.0085, 0.017))  # nose
    for side in (1, -1):
        head((-0.004, side * 0.046, 0.922), (0.011, 0.007, 0.018))  # ears
    # Arms.
    for s in "lr":
        cone(f"upper_arm_{s}", j[f"upper_arm_{s}"], j[f"forearm_{s}"], 0.035 * g, 0.026 * g)
        cone(f"forearm_{s}", j[f"forearm_{s}"], j[f"hand_{s}"], 0.026 * g, 0.018 * (g ** 0.5))
        # A hand is flat: palm and fingers as pairs of cones side by side along the body's
        # forward axis (the palm faces the thigh), joined by the smooth union into a mitten
        # ~8 cm wide and 3 cm thick, and a thumb in front (a single round cone was a 7 cm
        # thick spike).
        wrist, tip = j[f"hand_{s}"], j[f"hand_tip_{s}"]
        knuckles = wrist + 0.55 * (tip - wrist)
        fwd = np.array([1.0, 0.0, 0.0]) * H
        for side in (1, -1):
            cone(f"hand_{s}", wrist + 0.08 * (tip - wrist) + side * 0.009 * fwd, knuckles + side * 0.011 * fwd, 0.0085, 0.008)
            cone(f"hand_{s}", knuckles + side * 0.007 * fwd, tip - 0.05 * (tip - wrist) + side * 0.005 * fwd, 0.0068, 0.0052)
        cone(f"hand_{s}", wrist + 0.2 * (tip - wrist) + 0.016 * fwd, wrist + 0.5 * (tip - wrist) + 0.026 * fwd, 0.0065, 0.0055)
    # Legs and shoes.
    for s, side in (("l", 1), ("r", -1)):
        # Thighs a little apart at the top, so walking never stretches skin between them.
        thigh_r = min(0.047 * g * math.sqrt(hips), prop.hip_half - 0.008)
        cone(f"thigh_{s}", j[f"thigh_{s}"] + np.array([0, 0, 0.01]) * H, j[f"shin_{s}"], thigh_r, 0.032 * g)
        cone(f"shin_{s}", j[f"shin_{s}"], j[f"foot_{s}"], 0.032 * g, 0.02 * g)
        calf = j[f"shin_{s}"] * 0.7 + j[f"foot_{s}"] * 0.3 + np.array([-0.012, 0, 0]) * H
        ell(f"shin_{s}", calf / H, (0.033 * g, 0.03 * g, 0.06))
        cone(f"foot_{s}", j[f"heel_{s}"] + np.array([0.0, 0, 0.012]) * H, j[f"toe_{s}"] + np.array([-0.01, 0, 0.01]) * H, 0.021, 0.019)
        cone(f"foot_{s}", j[f"foot_{s}"], j[f"heel_{s}"] * 0.5 + j[f"toe_{s}"] * 0.5 + np.array([0, 0, 0.012]) * H, 0.02, 0.024)
    return prims, j


def _smooth_min(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b * (1 - h) + a * h - k * h * (1 - h)


def _field(points: np.ndarray, prims: list[_Primitive]) -> np.ndarray:
    # Left and right limbs join the trunk smoothly but never each other: the two legs
    # (and an arm and the body) stay separate surfaces where they come close.
    groups: dict[str, np.ndarray] = {}
    for prim in prims:
        group = REGION_OF_BONE[prim.bone]
        d = prim.distance(points)
        groups[group] = d if group not in groups else _smooth_min(groups[group], d, BLEND_M)
    trunk = _smooth_min(groups["torso"], groups["head"], BLEND_M)
    trunk = _smooth_min(trunk, np.minimum(groups["leg_l"], groups["leg_r"]), BLEND_M)
    return _smooth_min(trunk, np.minimum(groups["arm_l"], groups["arm_r"]), BLEND_M)


@dataclass(frozen=True)
class BaseBody:
    """One base shape at its build's height: the skinned surface and its texture mapping."""

    build: Build
    vertices: np.ndarray  # N×3 float64, rest pose
    faces: np.ndarray  # M×3 int32, counter-clockwise seen from outside
    weight_bone: np.ndarray  # N×4 int32
    weight: np.ndarray  # N×4 float64, rows sum to 1
    face_region: np.ndarray  # M int8, index into REGIONS
    pivots: dict[str, np.ndarray]


def _surface(build: Build) -> tuple[np.ndarray, np.ndarray, list[_Primitive], dict[str, np.ndarray]]:
    from skimage import measure
    import fast_simplification
    import trimesh

    prims, pivots = primitives(build)
    H = build.height_m
    lo = np.array([-0.16 * H, -0.42 * H, -0.01])
    hi = np.array([0.2 * H, 0.42 * H, 1.01 * H])
    h = VOXEL_M * H / 1.75
    axes = [np.arange(lo[k], hi[k] + h, h) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    values = np.empty(grid.shape[:3])
    for i in range(grid.shape[0]):  # slab by slab: bounded memory
        values[i] = _field(grid[i].reshape(-1, 3), prims).reshape(grid.shape[1:3])
    verts, faces, _, _ = measure.marching_cubes(values, level=0.0, spacing=(h, h, h))
    verts = verts + lo
    mesh = trimesh.Trimesh(verts, faces, process=True)
    mesh.update_faces(mesh.nondegenerate_faces())
    trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=-0.53, iterations=12)
    v, f = fast_simplification.simplify(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64),
                                        target_count=TARGET_FACES, agg=6)
    mesh = trimesh.Trimesh(v, f, process=True)
    components = mesh.split(only_watertight=False)
    mesh = max(components, key=lambda m: len(m.faces))  # marching cubes can leave specks
    if mesh.volume < 0:
        mesh.invert()
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    return verts, np.asarray(mesh.faces, dtype=np.int32), prims, pivots


def _weights(vertices: np.ndarray, prims: list[_Primitive]) -> tuple[np.ndarray, np.ndarray]:
    dist = np.full((len(vertices), len(BONE_NAMES)), np.inf)
    for prim in prims:
        k = BONE_INDEX[prim.bone]
        dist[:, k] = np.minimum(dist[:, k], prim.distance(vertices))
    # Limbs of the other side are never an influence (a hand near a thigh does not follow it).
    side = np.sign(vertices[:, 1])
    for k, bone in enumerate(BONE_NAMES):
        if bone.endswith("_l"):
            dist[side < -0.5, k] = np.inf
        elif bone.endswith("_r"):
            dist[side > 0.5, k] = np.inf
    d = np.maximum(dist - dist.min(axis=1, keepdims=True), 0.0)
    w = np.exp(-(d / WEIGHT_SIGMA_M) ** 2)
    top = np.argsort(-w, axis=1)[:, :MAX_INFLUENCES]
    wt = np.take_along_axis(w, top, axis=1)
    wt[wt < 1e-3] = 0.0
    wt /= wt.sum(axis=1, keepdims=True)
    return top.astype(np.int32), wt


def build_base(build: Build) -> BaseBody:
    vertices, faces, prims, pivots = _surface(build)
    bone, weight = _weights(vertices, prims)
    return BaseBody(build, vertices, faces, bone, weight, _face_regions(faces, bone, weight), pivots)


def _face_regions(faces: np.ndarray, bone: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """A face's region: the one holding most of its vertices' weight (UVs are per face corner,
    so a face never straddles two texture regions)."""
    region_of_bone = np.array([REGIONS.index(REGION_OF_BONE[b]) for b in BONE_NAMES])
    score = np.zeros((len(faces), len(REGIONS)))
    for c in range(3):
        for k in range(MAX_INFLUENCES):
            np.add.at(score, (np.arange(len(faces)), region_of_bone[bone[faces[:, c], k]]), weight[faces[:, c], k])
    return score.argmax(axis=1).astype(np.int8)


def far_body(base: BaseBody) -> BaseBody:
    """``base`` decimated to FAR_FACES triangles (quadric collapse, deterministic), each new
    vertex skinned as the base's nearest vertex, regions by the same rule: the body of a
    person's far stand-in (scenes.people.model.PersonModel.far)."""
    import fast_simplification
    import trimesh
    from scipy.spatial import cKDTree

    v, f = fast_simplification.simplify(base.vertices, base.faces.astype(np.int64), target_count=FAR_FACES, agg=FAR_AGGRESSION)
    mesh = trimesh.Trimesh(v, f, process=False)
    mesh.remove_unreferenced_vertices()
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
        raise ValueError(f"the far body of {base.build.name} is not one closed, outward surface")
    v, f = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int32)
    nearest = cKDTree(base.vertices).query(v)[1]
    bone, weight = base.weight_bone[nearest], base.weight[nearest]
    return BaseBody(base.build, v, f, bone, weight, _face_regions(f, bone, weight), base.pivots)


def _cache_key() -> str:
    text = repr((BODY_VERSION, TARGET_FACES, VOXEL_M, BLEND_M, WEIGHT_SIGMA_M, BUILDS, Proportions()))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _save(path: Path, bodies: list[BaseBody]) -> None:
    arrays: dict[str, np.ndarray] = {"key": np.array(_cache_key())}
    for b in bodies:
        n = b.build.name
        arrays.update({f"{n}.vertices": b.vertices.astype(np.float32), f"{n}.faces": b.faces, f"{n}.weight_bone": b.weight_bone.astype(np.int8),
                       f"{n}.weight": b.weight.astype(np.float32), f"{n}.face_region": b.face_region})
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(path)


def _load(path: Path) -> list[BaseBody] | None:
    try:
        data = np.load(path)
    except (OSError, ValueError):
        return None
    if "key" not in data or str(data["key"]) != _cache_key():
        return None
    out = []
    for build in BUILDS:
        n = build.name
        w = data[f"{n}.weight"].astype(np.float64)
        w /= w.sum(axis=1, keepdims=True)  # exactly one in float64 after the float32 round trip
        out.append(BaseBody(build, data[f"{n}.vertices"].astype(np.float64), data[f"{n}.faces"].astype(np.int32),
                            data[f"{n}.weight_bone"].astype(np.int32), w, data[f"{n}.face_region"].astype(np.int8),
                            skeleton.rest_pivots(build.height_m, proportions(build))))
    return out


@lru_cache(maxsize=1)
def base_bodies() -> tuple[BaseBody, ...]:
    """The base shapes, from the asset cache (built and written there when missing or stale)."""
    path = ASSET_DIR / "bodies.npz"
    bodies = _load(path)
    if bodies is None:
        log.info("building %d body shapes into %s", len(BUILDS), path)
        built = [build_base(b) for b in BUILDS]
        try:
            _save(path, built)
        except OSError as exc:  # a read-only checkout still works, only slower to start
            log.warning("cannot cache body shapes in %s: %s", path, exc)
        bodies = _load(path) if path.exists() else None
        if bodies is None:  # the same rounding as the cached copy, so both paths agree
            bodies = [BaseBody(b.build, b.vertices.astype(np.float32).astype(np.float64), b.faces, b.weight_bone,
                               (lambda w: w / w.sum(axis=1, keepdims=True))(b.weight.astype(np.float32).astype(np.float64)),
                               b.face_region, b.pivots) for b in built]
    return tuple(bodies)


@lru_cache(maxsize=1)
def far_bodies() -> tuple[BaseBody, ...]:
    """:func:`far_body` of every base shape (milliseconds each: made when first needed, not cached on disk)."""
    return tuple(far_body(b) for b in base_bodies())
