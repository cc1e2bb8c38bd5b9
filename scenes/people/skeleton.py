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


def bone_transforms(pivots: dict[str, np.ndarray], pose: dict[str, float]) -> np.ndarray:
    """Each bone's 3×4 rigid transform (B×3×4, float64) from its rest place to its posed
    place: parent's transform, then the bone's own rotations about its pivot. All angles
    zero gives exact identities, so the rest pose reproduces the bind mesh exactly."""
    local: dict[int, np.ndarray] = {}
    for name, angle in clamp_pose(pose).items():
        if angle:
            bone, axis, sign = DOFS[name]
            k = BONE_INDEX[bone]
            R = _rotation(axis, sign * angle)
            local[k] = local[k] @ R if k in local else R
    out = np.empty((len(BONE_NAMES), 4, 4))
    for k, bone in enumerate(BONE_NAMES):
        parent = PARENT_INDEX[k]
        R = local.get(k)
        if R is None:  # a bone that does not turn moves with its parent
            out[k] = out[parent] if parent >= 0 else np.eye(4)
            continue
        c = pivots[bone]
        own = np.eye(4)
        own[:3, :3] = R
        own[:3, 3] = c - R @ c  # rotation about the pivot: x → R (x - c) + c
        out[k] = out[parent] @ own if parent >= 0 else own
    return out[:, :3, :]


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """A 3×4 transform applied to N×3 points."""
    return points @ T[:, :3].T + T[:, 3]
