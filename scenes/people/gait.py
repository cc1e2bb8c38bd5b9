"""Poses: a walk from its phase and speed, standing, looking at a phone, pulling a suitcase.

The walk is built from where the feet go, not from tabulated joint angles: each foot is
planted for the stance (60 % of the cycle) and moves back under the body exactly as far as
the body moves forward, then swings forward with a lift; the heel rises before toe-off;
the pelvis sinks a little where the front leg must reach. Hip and knee angles follow from
two-link inverse kinematics on the body's own thigh and shin, the ankle keeps the planted
foot flat (toes up at heel strike, down at push-off). So feet never skate, whatever the
body's height, as long as the world advances the phase by 2π per :func:`stride_m` walked.
Arms swing against the legs, the pelvis turns and rolls a little, the chest and head turn
back so the gaze stays ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scenes.people.skeleton import clamp_pose

STANCE_FRACTION = 0.6
STRIDE_PER_LEG = 1.33  # one left-right cycle per hip-to-ankle leg length (~1.1 m for a 1.75 m adult)
HEEL_STRIKE_AHEAD = 0.22  # of a stride: the front foot ahead of the hip at heel strike
REACH = 0.998  # the straightest a stance knee gets (≈ 7° of flexion)
SWING_LIFT = 0.12  # of the leg length, the foot's lift at mid-swing
HEEL_STRIKE_TOES_RAD = math.radians(8.0)
SWING_ANKLE_RAD = math.radians(5.0)
WALK_FULL_MPS = 0.6  # below this the walk fades into standing
RUN_MPS = 2.4


@dataclass(frozen=True)
class Legs:
    """A body's leg geometry (metres): what the inverse kinematics needs."""

    thigh_m: float
    shin_m: float
    hip_z_m: float  # hip joint above the floor, standing
    ankle_z_m: float  # ankle joint above the floor, standing
    heel_to_toe_m: float

    @property
    def length_m(self) -> float:
        return self.thigh_m + self.shin_m


ADULT_LEGS = Legs(thigh_m=0.394, shin_m=0.424, hip_z_m=0.8925, ankle_z_m=0.075, heel_to_toe_m=0.24)


def stride_m(legs: Legs) -> float:
    """Distance walked in one gait cycle (two steps)."""
    return STRIDE_PER_LEG * legs.length_m


def _smoothstep(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return x * x * (3 - 2 * x)


def _foot(xs: float, S: float, L: float) -> tuple[float, float, bool]:
    """Ankle ahead of the hip (m), lift above its standing height (m), in stance? — at
    ``xs`` of the cycle after this foot's heel strike."""
    ahead = HEEL_STRIKE_AHEAD * S
    if xs < STANCE_FRACTION:
        return ahead - xs * S, 0.0, True
    s = (xs - STANCE_FRACTION) / (1.0 - STANCE_FRACTION)
    behind = ahead - STANCE_FRACTION * S
    return behind + (ahead - behind) * _smoothstep(s), SWING_LIFT * L * math.sin(math.pi * s) * (1.3 - 0.6 * s), False


def _ik(x: float, drop: float, legs: Legs) -> tuple[float, float]:
    """Hip and knee flexion (radians) that put the ankle ``x`` ahead of and ``drop`` below the hip."""
    L1, L2 = legs.thigh_m, legs.shin_m
    d = min(math.hypot(x, drop), REACH * (L1 + L2))
    cos_knee = (d * d - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    knee = math.acos(min(1.0, max(-1.0, cos_knee)))
    hip = math.atan2(x, drop) + math.atan2(L2 * math.sin(knee), L1 + L2 * math.cos(knee))
    return hip, knee


def walk(phase_rad: float, speed_mps: float, legs: Legs = ADULT_LEGS, pull_suitcase: bool = False,
         phone: bool = False) -> dict[str, float]:
    """Joint angles (radians) of a person walking at ``speed_mps``, ``phase_rad`` into the
    cycle (0 = left heel strike). At speed 0 this is the standing pose (or the phone pose)."""
    speed = max(0.0, float(speed_mps)) if math.isfinite(speed_mps) else 0.0
    a = _smoothstep(speed / WALK_FULL_MPS)
    run = _smoothstep((speed - RUN_MPS) / 0.8)
    x = (phase_rad / (2 * math.pi)) % 1.0 if math.isfinite(phase_rad) else 0.0
    S, L = stride_m(legs), legs.length_m
    feet = {s: _foot((x + offset) % 1.0, S, L) for s, offset in (("l", 0.0), ("r", 0.5))}
    span = legs.hip_z_m - legs.ankle_z_m  # hip above a standing ankle
    reach = REACH * L
    # The pelvis as high as the front stance leg lets it be.
    height = min([reach] + [math.sqrt(max(reach * reach - ax * ax, 0.0)) for ax, _, stance in feet.values() if stance and ax >= 0])
    height = min(height, span)
    pose: dict[str, float] = {}
    hips = {}
    strike_hip, strike_knee = _ik(HEEL_STRIKE_AHEAD * S, height, legs)
    strike_ankle = HEEL_STRIKE_TOES_RAD + strike_knee - strike_hip
    for s, (ax, lift, stance) in feet.items():
        rise = 0.0
        if stance and ax < 0:  # behind the body: the heel rises rather than the leg stretching
            rise = max(0.0, height - math.sqrt(max(reach * reach - ax * ax, 0.0)))
        hip, knee = _ik(ax, height - rise - lift, legs)
        if stance:  # the foot flat, toes up just after heel strike, down as the heel rises
            toes = -math.asin(min(1.0, rise / legs.heel_to_toe_m))
            if ax > 0.8 * HEEL_STRIKE_AHEAD * S:
                toes = HEEL_STRIKE_TOES_RAD * (ax - 0.8 * HEEL_STRIKE_AHEAD * S) / (0.2 * HEEL_STRIKE_AHEAD * S)
            ankle = toes + knee - hip
        else:  # swing: a slightly lifted foot, turning to meet the floor at heel strike
            xs = (x + (0.0 if s == "l" else 0.5)) % 1.0
            late = _smoothstep((xs - 0.8) / 0.2)
            ankle = (1 - late) * SWING_ANKLE_RAD + late * strike_ankle
        knee *= 1.0 + 0.6 * run
        hips[s] = hip
        pose[f"hip_{s}.flex"] = a * hip
        pose[f"knee_{s}.flex"] = a * knee + (1 - a) * math.radians(2.0)
        pose[f"ankle_{s}.flex"] = a * ankle
    mean_hip = 0.5 * (hips["l"] + hips["r"])
    for s, other in (("l", "r"), ("r", "l")):
        swing = 0.55 * (hips[other] - mean_hip)
        pose[f"shoulder_{s}.flex"] = a * swing
        pose[f"shoulder_{s}.abd"] = ARMS_DOWN[f"shoulder_{s}.abd"]
        pose[f"elbow_{s}.flex"] = math.radians(8.0) + a * (math.radians(10.0) + 0.45 * max(swing, 0.0)) + math.radians(70.0) * run
    turn = math.sin(2 * math.pi * x)
    pose["pelvis.yaw"] = math.radians(a * 3.0 * turn)
    pose["pelvis.roll"] = math.radians(a * 2.5 * math.sin(4 * math.pi * x))
    pose["spine.twist"] = math.radians(-a * 5.0 * turn)
    pose["spine.flex"] = math.radians(2.0 + 8.0 * run)
    pose["head.yaw"] = math.radians(a * 2.0 * turn)
    if pull_suitcase:
        pose.update(PULL_SUITCASE)
    elif phone and a < 1.0:
        for name, angle in PHONE.items():
            pose[name] = (1 - a) * angle + a * pose.get(name, 0.0)
    return clamp_pose(pose)


ARMS_DOWN = {"shoulder_l.abd": math.radians(-16.0), "shoulder_r.abd": math.radians(-16.0),
             "elbow_l.flex": math.radians(8.0), "elbow_r.flex": math.radians(8.0)}
PULL_SUITCASE = {"shoulder_r.flex": math.radians(-22.0), "shoulder_r.abd": math.radians(-10.0), "elbow_r.flex": math.radians(4.0)}
PHONE = {"shoulder_r.flex": math.radians(28.0), "shoulder_r.abd": math.radians(-20.0), "elbow_r.flex": math.radians(100.0),
         "head.pitch": math.radians(30.0), "shoulder_l.flex": math.radians(12.0), "elbow_l.flex": math.radians(55.0)}


