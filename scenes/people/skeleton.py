"""The human skeleton: bones, their rest pivots per body shape, and forward kinematics.

Frame of a person (as every entity): x forward, y left, z up, origin on the floor between
the feet. The rest pose is an A-pose (arms 25° out, legs 3° apart) so that no limb touches
another when the body's surface is built around it; walking brings the arms down.

A pose is a dict of named angles in radians (the world state's ``joints``):
``hip_l.flex`` swings the left thigh forward, ``knee_l.flex`` bends the knee back,
``ankle_l.flex`` lifts the toes, ``shoulder_l.flex`` / ``.abd`` swing the arm forward / out,
``elbow_l.flex`` bends the elbow, ``pelvis.yaw`` / ``.roll``, ``spine.twist``,
``head.yaw`` / ``.pitch`` (nodding down is positive). Every angle is clamped to its joint's
limits (:data:`LIMITS_RAD`), so no pose bends a knee backwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ARM_REST_ABDUCTION_RAD = math.radians(25.0)
LEG_REST_ABDUCTION_RAD = math.radians(3.0)

# name → parent (order: parents first).
BONES: tuple[tuple[str, str | None], ...] = (
    ("pelvis", None), ("spine", "pelvis"), ("chest", "spine"), ("neck", "chest"), ("head", "neck"),
    ("upper_arm_l", "chest"), ("forearm_l", "upper_arm_l"), ("hand_l", "forearm_l"),
    ("upper_arm_r", "chest"), ("forearm_r", "upper_arm_r"), ("hand_r", "forearm_r"),
    ("thigh_l", "pelvis"), ("shin_l", "thigh_l"), ("foot_l", "shin_l"),
    ("thigh_r", "pelvis"), ("shin_r", "thigh_r"), ("foot_r", "shin_r"),
)
BONE_NAMES = tuple(b for b, _ in BONES)
BONE_INDEX = {b: i for i, b in enumerate(BONE_NAMES)}
PARENT_INDEX = tuple(-1 if p is None else BONE_INDEX[p] for _, p in BONES)

# Pose angle → (bone it turns, axis in the person's frame, sign). Signs make positive angles
# mean flexion/abduction as named (see the module docstring for the conventions).
DOFS: dict[str, tuple[str, str, float]] = {
    "pelvis.yaw": ("pelvis", "z", 1.0), "pelvis.roll": ("pelvis", "x", 1.0),
    "spine.twist": ("chest", "z", 1.0), "spine.flex": ("spine", "y", 1.0),
    "head.yaw": ("head", "z", 1.0), "head.pitch": ("head", "y", 1.0),
    **{f"{j}_{s}.flex": (bone, "y", sign) for s in "lr"
       for j, bone, sign in (("hip", f"thigh_{s}", -1.0), ("knee", f"shin_{s}", 1.0), ("ankle", f"foot_{s}", -1.0),
                             ("shoulder", f"upper_arm_{s}", -1.0), ("elbow", f"forearm_{s}", -1.0))},
    "hip_l.abd": ("thigh_l", "x", 1.0), "hip_r.abd": ("thigh_r", "x", -1.0),
    "shoulder_l.abd": ("upper_arm_l", "x", 1.0), "shoulder_r.abd": ("upper_arm_r", "x", -1.0),
}

_D = math.radians
LIMITS_RAD: dict[str, tuple[float, float]] = {
    "pelvis.yaw": (_D(-30), _D(30)), "pelvis.roll": (_D(-15), _D(15)),
    "spine.twist": (_D(-35), _D(35)), "spine.flex": (_D(-20), _D(60)),
    "head.yaw": (_D(-70), _D(70)), "head.pitch": (_D(-40), _D(50)),
    **{f"hip_{s}.flex": (_D(-30), _D(120)) for s in "lr"},
    **{f"knee_{s}.flex": (_D(0), _D(140)) for s in "lr"},
    **{f"ankle_{s}.flex": (_D(-45), _D(25)) for s in "lr"},
    **{f"shoulder_{s}.flex": (_D(-50), _D(170)) for s in "lr"},
    **{f"elbow_{s}.flex": (_D(0), _D(145)) for s in "lr"},
    # Relative to the A-pose: -25° brings the arm to the body's side.
    **{f"hip_{s}.abd": (_D(-15), _D(40)) for s in "lr"},
    **{f"shoulder_{s}.abd": (_D(-30), _D(150)) for s in "lr"},
}


@dataclass(frozen=True)
class Proportions:
    """Body proportions as fractions of the height (after Drillis & Contini's segment
    table), with the widths a build changes."""

    shoulder_half: float = 0.105  # shoulder joint from the mid-plane
    hip_half: float = 0.056
    upper_arm: float = 0.186
    forearm: float = 0.146
    hand: float = 0.10
    hip_z: float = 0.51
    knee_z: float = 0.285
    ankle_z: float = 0.043
    shoulder_z: float = 0.812
    head_z: float = 0.865  # the head's pivot: top of the neck


def rest_pivots(height_m: float, p: Proportions) -> dict[str, np.ndarray]:
    """Each bone's pivot (where it turns) and a few end points, at rest, in metres."""
    H = height_m
    j: dict[str, np.ndarray] = {
        "pelvis": np.array([0.0, 0.0, 0.53]) * H,
        "spine": np.array([-0.005, 0.0, 0.60]) * H,
        "chest": np.array([-0.01, 0.0, 0.70]) * H,
        "neck": np.array([-0.012, 0.0, 0.82]) * H,
        "head": np.array([-0.005, 0.0, p.head_z]) * H,
        "head_top": np.array([0.0, 0.0, 1.0]) * H,
    }
    for s, side in (("l", 1.0), ("r", -1.0)):
        arm = np.array([0.0, side * math.sin(ARM_REST_ABDUCTION_RAD), -math.cos(ARM_REST_ABDUCTION_RAD)])
        leg = np.array([0.0, side * math.sin(LEG_REST_ABDUCTION_RAD), -math.cos(LEG_REST_ABDUCTION_RAD)])
        j[f"upper_arm_{s}"] = np.array([-0.012, side * p.shoulder_half, p.shoulder_z]) * H
        j[f"forearm_{s}"] = j[f"upper_arm_{s}"] + arm * p.upper_arm * H
        j[f"hand_{s}"] = j[f"forearm_{s}"] + arm * p.forearm * H
        j[f"hand_tip_{s}"] = j[f"hand_{s}"] + arm * p.hand * H
        hip = np.array([0.0, side * p.hip_half, p.hip_z]) * H
        j[f"thigh_{s}"] = hip
        j[f"shin_{s}"] = hip + leg * (p.hip_z - p.knee_z) * H / leg[2] * -1
        j[f"foot_{s}"] = hip + leg * (p.hip_z - p.ankle_z) * H / leg[2] * -1 + np.array([-0.004 * H, 0, 0])
        j[f"toe_{s}"] = j[f"foot_{s}"] + np.array([0.105, 0.004 * side, -0.03]) * H
        j[f"heel_{s}"] = j[f"foot_{s}"] + np.array([-0.03, 0.0, -0.03]) * H
    return j


def _rotation(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def clamp_pose(pose: dict[str, float]) -> dict[str, float]:
    """The pose with every angle inside its limits; unknown names are a ValueError."""
    out = {}
    for name, angle in pose.items():
        if name not in LIMITS_RAD:
            raise ValueError(f"unknown joint angle {name!r}; known: {', '.join(sorted(LIMITS_RAD))}")
        lo, hi = LIMITS_RAD[name]
        out[name] = min(hi, max(lo, float(angle)))
    return out


_DOF_NAMES = tuple(DOFS)
_DOF_BONE = np.array([BONE_INDEX[DOFS[n][0]] for n in _DOF_NAMES])
_DOF_AXIS = np.array(["xyz".index(DOFS[n][1]) for n in _DOF_NAMES])
_DOF_SIGN = np.array([DOFS[n][2] for n in _DOF_NAMES])
_DOF_LO = np.array([LIMITS_RAD[n][0] for n in _DOF_NAMES])
_DOF_HI = np.array([LIMITS_RAD[n][1] for n in _DOF_NAMES])
_DOF_INDEX = {n: k for k, n in enumerate(_DOF_NAMES)}
# Each bone's own rotations, in DOFS order (at most two per bone), and the bones by depth in
# the tree, so a level's transforms are one batched product with their parents'.
_BONE_DOFS = [[k for k in range(len(_DOF_NAMES)) if _DOF_BONE[k] == b] for b in range(len(BONE_NAMES))]
# The same padded to a rectangle with an extra index past the last DOF, whose rotation is the
# identity: a bone's rotation is then one batched product for all bones (an exact identity
# changes nothing, so the result is the unpadded product's, bit for bit).
_IDENTITY_DOF = len(_DOF_NAMES)
_BONE_DOF_TABLE = np.array([dofs + [_IDENTITY_DOF] * (max(map(len, _BONE_DOFS)) - len(dofs)) for dofs in _BONE_DOFS])


def _depth(k: int) -> int:
    return 0 if PARENT_INDEX[k] < 0 else 1 + _depth(PARENT_INDEX[k])


_LEVELS = [np.array([k for k in range(len(BONE_NAMES)) if _depth(k) == d]) for d in range(max(map(_depth, range(len(BONE_NAMES)))) + 1)]
_PARENTS = np.array(PARENT_INDEX)


def _angles(pose: dict[str, float]) -> np.ndarray:
    a = np.zeros(len(_DOF_NAMES))
    for name, angle in pose.items():
        k = _DOF_INDEX.get(name)
        if k is None:
            raise ValueError(f"unknown joint angle {name!r}; known: {', '.join(sorted(LIMITS_RAD))}")
        a[k] = angle
    return np.clip(a, _DOF_LO, _DOF_HI)


def bone_transforms(pivots: dict[str, np.ndarray], pose: dict[str, float]) -> np.ndarray:
    """Each bone's 3×4 rigid transform (B×3×4, float64) from its rest place to its posed
    place: parent's transform, then the bone's own rotations (in :data:`DOFS` order) about
    its pivot. All angles zero gives exact identities, so the rest pose reproduces the bind
    mesh exactly."""
    theta = _angles(pose) * _DOF_SIGN
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros((len(theta) + 1, 3, 3))
    R[_IDENTITY_DOF] = np.eye(3)
    for axis, (i, j) in enumerate(((1, 2), (0, 2), (0, 1))):  # the plane each axis turns
        sel = np.nonzero(_DOF_AXIS == axis)[0]
        R[sel, axis, axis] = 1.0
        R[sel, i, i] = c[sel]
        R[sel, j, j] = c[sel]
        # x: [[1,0,0],[0,c,-s],[0,s,c]]; y: [[c,0,s],[0,1,0],[-s,0,c]]; z: [[c,-s,0],[s,c,0],[0,0,1]]
        sign = -1.0 if axis != 1 else 1.0
        R[sel, i, j] = sign * s[sel]
        R[sel, j, i] = -sign * s[sel]
    Rb = R[_BONE_DOF_TABLE[:, 0]]
    for column in range(1, _BONE_DOF_TABLE.shape[1]):
        Rb = Rb @ R[_BONE_DOF_TABLE[:, column]]
    centres = np.array([pivots[b] for b in BONE_NAMES])
    own = np.zeros((len(BONE_NAMES), 4, 4))
    own[:, :3, :3] = Rb
    own[:, :3, 3] = centres - np.einsum("bij,bj->bi", Rb, centres)  # rotation about the pivot: x → R (x - c) + c
    own[:, 3, 3] = 1.0
    out = np.empty_like(own)
    for level in _LEVELS:
        parents = _PARENTS[level]
        if parents[0] < 0:
            out[level] = own[level]
        else:
            out[level] = out[parents] @ own[level]
    return out[:, :3, :]


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """A 3×4 transform applied to N×3 points."""
    return points @ T[:, :3].T + T[:, 3]
