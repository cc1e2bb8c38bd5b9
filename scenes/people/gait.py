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

import numpy as np

from scenes.people.skeleton import LIMITS_RAD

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




def _smooth(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _foot(xs: np.ndarray, S: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ankle ahead of the hip (m), lift above its standing height (m), in stance? — at
    ``xs`` of the cycle after this foot's heel strike (arrays over walkers)."""
    ahead = HEEL_STRIKE_AHEAD * S
    stance = xs < STANCE_FRACTION
    s = (xs - STANCE_FRACTION) / (1.0 - STANCE_FRACTION)
    behind = ahead - STANCE_FRACTION * S
    ax = np.where(stance, ahead - xs * S, behind + (ahead - behind) * _smooth(s))
    lift = np.where(stance, 0.0, SWING_LIFT * L * np.sin(np.pi * s) * (1.3 - 0.6 * s))
    return ax, lift, stance


def _ik(x: np.ndarray, drop: np.ndarray, L1: np.ndarray, L2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hip and knee flexion (radians) that put the ankle ``x`` ahead of and ``drop`` below the hip."""
    d = np.minimum(np.hypot(x, drop), REACH * (L1 + L2))
    knee = np.arccos(np.clip((d * d - L1 * L1 - L2 * L2) / (2 * L1 * L2), -1.0, 1.0))
    hip = np.arctan2(x, drop) + np.arctan2(L2 * np.sin(knee), L1 + L2 * np.cos(knee))
    return hip, knee


def walk_many(phase_rad, speed_mps, legs: list[Legs], pull_suitcase=None, phone=None) -> tuple[tuple[str, ...], np.ndarray]:
    """:func:`walk` for many walkers at once: (joint names, N×len(names) angles in radians)."""
    phase = np.asarray(phase_rad, dtype=float)
    speed = np.asarray(speed_mps, dtype=float)
    n = len(phase)
    pull = np.zeros(n, bool) if pull_suitcase is None else np.asarray(pull_suitcase, bool)
    on_phone = np.zeros(n, bool) if phone is None else np.asarray(phone, bool)
    speed = np.where(np.isfinite(speed), np.maximum(speed, 0.0), 0.0)
    a = _smooth(speed / WALK_FULL_MPS)
    run = _smooth((speed - RUN_MPS) / 0.8)
    x = np.where(np.isfinite(phase), np.mod(np.where(np.isfinite(phase), phase, 0.0) / (2 * math.pi), 1.0), 0.0)
    L1 = np.array([g.thigh_m for g in legs])
    L2 = np.array([g.shin_m for g in legs])
    span = np.array([g.hip_z_m - g.ankle_z_m for g in legs])  # hip above a standing ankle
    heel_to_toe = np.array([g.heel_to_toe_m for g in legs])
    L = L1 + L2
    S = STRIDE_PER_LEG * L
    reach = REACH * L
    feet = {s: _foot(np.mod(x + offset, 1.0), S, L) for s, offset in (("l", 0.0), ("r", 0.5))}
    # The pelvis as high as the front stance leg lets it be.
    height = np.minimum(reach, span)
    for ax, _, stance in feet.values():
        front = stance & (ax >= 0)
        height = np.where(front, np.minimum(height, np.sqrt(np.maximum(reach * reach - ax * ax, 0.0))), height)
    strike_hip, strike_knee = _ik(HEEL_STRIKE_AHEAD * S, height, L1, L2)
    strike_ankle = HEEL_STRIKE_TOES_RAD + strike_knee - strike_hip
    out: dict[str, np.ndarray] = {}
    hips = {}
    for s, (ax, lift, stance) in feet.items():
        # Behind the body: the heel rises rather than the leg stretching.
        rise = np.where(stance & (ax < 0), np.maximum(0.0, height - np.sqrt(np.maximum(reach * reach - ax * ax, 0.0))), 0.0)
        hip, knee = _ik(ax, height - rise - lift, L1, L2)
        # Stance: the foot flat, toes up just after heel strike, down as the heel rises.
        toes = -np.arcsin(np.minimum(1.0, rise / heel_to_toe))
        strike = ax > 0.8 * HEEL_STRIKE_AHEAD * S
        toes = np.where(strike, HEEL_STRIKE_TOES_RAD * (ax - 0.8 * HEEL_STRIKE_AHEAD * S) / (0.2 * HEEL_STRIKE_AHEAD * S), toes)
        # Swing: a slightly lifted foot, turning to meet the floor at heel strike.
        xs = np.mod(x + (0.0 if s == "l" else 0.5), 1.0)
        late = _smooth((xs - 0.8) / 0.2)
        ankle = np.where(stance, toes + knee - hip, (1 - late) * SWING_ANKLE_RAD + late * strike_ankle)
        knee = knee * (1.0 + 0.6 * run)
        hips[s] = hip
        out[f"hip_{s}.flex"] = a * hip
        out[f"knee_{s}.flex"] = a * knee + (1 - a) * math.radians(2.0)
        out[f"ankle_{s}.flex"] = a * ankle
    mean_hip = 0.5 * (hips["l"] + hips["r"])
    for s, other in (("l", "r"), ("r", "l")):
        swing = 0.55 * (hips[other] - mean_hip)
        out[f"shoulder_{s}.flex"] = a * swing
        out[f"shoulder_{s}.abd"] = np.full(n, ARMS_DOWN[f"shoulder_{s}.abd"])
        out[f"elbow_{s}.flex"] = math.radians(8.0) + a * (math.radians(10.0) + 0.45 * np.maximum(swing, 0.0)) + math.radians(70.0) * run
    turn = np.sin(2 * math.pi * x)
    out["pelvis.yaw"] = np.radians(a * 3.0 * turn)
    out["pelvis.roll"] = np.radians(a * 2.5 * np.sin(4 * math.pi * x))
    out["spine.twist"] = np.radians(-a * 5.0 * turn)
    out["spine.flex"] = np.radians(2.0 + 8.0 * run)
    out["head.yaw"] = np.radians(a * 2.0 * turn)
    out["head.pitch"] = np.zeros(n)
    for name, angle in PHONE.items():  # standing with a phone: blended out as the walk starts
        blend = on_phone & ~pull & (a < 1.0)
        out[name] = np.where(blend, (1 - a) * angle + a * out.get(name, 0.0), out.get(name, np.zeros(n)))
    for name, angle in PULL_SUITCASE.items():
        out[name] = np.where(pull, angle, out[name])
    names = tuple(out)
    angles = np.stack([out[k] for k in names], axis=1)
    lo = np.array([LIMITS_RAD[k][0] for k in names])
    hi = np.array([LIMITS_RAD[k][1] for k in names])
    return names, np.clip(angles, lo, hi)  # the interpolation may overshoot a key angle by a few degrees


def walk(phase_rad: float, speed_mps: float, legs: Legs = ADULT_LEGS, pull_suitcase: bool = False,
         phone: bool = False) -> dict[str, float]:
    """Joint angles (radians) of a person walking at ``speed_mps``, ``phase_rad`` into the
    cycle (0 = left heel strike). At speed 0 this is the standing pose (or the phone pose)."""
    names, angles = walk_many([phase_rad], [speed_mps], [legs], [pull_suitcase], [phone])
    return dict(zip(names, angles[0].tolist()))


ARMS_DOWN = {"shoulder_l.abd": math.radians(-16.0), "shoulder_r.abd": math.radians(-16.0),
             "elbow_l.flex": math.radians(8.0), "elbow_r.flex": math.radians(8.0)}
# Lying face down after a fall forward: arms out ahead on the floor (overhead in the body's
# frame), head turned aside, one knee bent with its foot up. With the body pitched 90° forward about the feet (world.py).
_D = math.radians
LYING = {"shoulder_l.flex": _D(165.0), "shoulder_r.flex": _D(150.0), "shoulder_l.abd": _D(20.0), "shoulder_r.abd": _D(35.0),
         "elbow_l.flex": _D(15.0), "elbow_r.flex": _D(30.0), "hip_l.flex": _D(-4.0), "hip_r.flex": _D(-8.0),
         "knee_l.flex": _D(10.0), "knee_r.flex": _D(40.0), "ankle_l.flex": _D(-35.0), "ankle_r.flex": _D(-25.0),
         "head.yaw": _D(65.0), "head.pitch": _D(-10.0)}
FALL_S = 0.9  # upright to the floor
RISE_S = 1.6  # back on the feet at the end of the window


def fall_fraction(elapsed_s: float, duration_s: float) -> float:
    """How far down a falling person is: 0 upright, 1 lying; eased in over FALL_S, held, and
    eased out over the window's last RISE_S (shorter windows fall and rise in proportion)."""
    fall, rise = FALL_S, RISE_S
    if duration_s < fall + rise:
        fall, rise = duration_s * fall / (fall + rise), duration_s * rise / (fall + rise)
    x = min(elapsed_s / fall, 1.0, max(0.0, (duration_s - elapsed_s) / rise)) if fall > 0 and rise > 0 else 0.0
    return float(_smooth(x))  # no jolt at either end


def toward_pose(joints: dict[str, float], target: dict[str, float], fraction: float) -> dict[str, float]:
    """``joints`` blended towards ``target`` (:data:`LYING`, :data:`SEATED`) by ``fraction``."""
    return {k: (1.0 - fraction) * joints.get(k, 0.0) + fraction * target.get(k, 0.0) for k in {*joints, *target}}


# Sitting on a bench at a desk: thighs level, shins down, a slight lean, hands on the desk.
SEATED = {"hip_l.flex": _D(88.0), "hip_r.flex": _D(84.0), "knee_l.flex": _D(86.0), "knee_r.flex": _D(94.0),
          "ankle_l.flex": _D(2.0), "ankle_r.flex": _D(-4.0), "spine.flex": _D(8.0), "head.pitch": _D(12.0),
          "shoulder_l.flex": _D(38.0), "shoulder_r.flex": _D(34.0), "shoulder_l.abd": _D(-12.0), "shoulder_r.abd": _D(-12.0),
          "elbow_l.flex": _D(70.0), "elbow_r.flex": _D(75.0)}
SIT_S = 1.2  # from standing at the goal to seated
STAND_S = 1.0  # back up before walking on
MIN_SIT_S = 4.0  # a shorter stop is spent standing


def sit_fraction(elapsed_s: float, left_s: float) -> float:
    """How far seated someone lingering for ``elapsed_s`` (``left_s`` to go) is: 0 standing,
    1 seated; eased over SIT_S after they stop and STAND_S before they leave."""
    if elapsed_s + left_s < MIN_SIT_S:
        return 0.0
    return float(_smooth(min(elapsed_s / SIT_S, left_s / STAND_S)))


CRANK_TURN_M = 5.0  # a bicycle's ground covered per turn of the pedals (a middle gear)


def riding(distance_m: float, lean_deg: float, pedals: bool, arms: tuple[float, float] = (_D(75.0), _D(18.0))) -> dict[str, float]:
    """A rider's joints: torso leaned forward by ``lean_deg``, arms forward to the handlebar
    (``arms``: shoulder and elbow flexion, :func:`reach` finds them for a body), head up to
    look ahead; the legs turn the pedals with the distance ridden (one turn per CRANK_TURN_M,
    the feet half a turn apart) or rest on a motorbike's pegs."""
    shoulder, elbow = arms
    joints = {"spine.flex": _D(lean_deg), "head.pitch": _D(-0.7 * lean_deg),
              "shoulder_l.flex": shoulder, "shoulder_r.flex": shoulder,
              "shoulder_l.abd": _D(-4.0), "shoulder_r.abd": _D(-4.0), "elbow_l.flex": elbow, "elbow_r.flex": elbow}
    for side, offset in (("l", 0.0), ("r", math.pi)):
        if pedals:
            crank = 2 * math.pi * distance_m / CRANK_TURN_M + offset
            joints[f"hip_{side}.flex"] = _D(62.0 + 22.0 * math.sin(crank))
            joints[f"knee_{side}.flex"] = _D(72.0 + 36.0 * math.sin(crank + 0.5))
            joints[f"ankle_{side}.flex"] = _D(8.0 * math.cos(crank))
        else:
            joints[f"hip_{side}.flex"] = _D(68.0)
            joints[f"knee_{side}.flex"] = _D(100.0)
            joints[f"ankle_{side}.flex"] = _D(-10.0)
    return joints


def reach(joint_positions, lean_deg: float, pedals: bool, hand_from_hips_m) -> tuple[float, float, float]:
    """How a rider's body reaches the handlebar, ``hand_from_hips_m`` ahead of and above the
    hips (x, z): the torso's lean (``lean_deg`` or up to 20° more, for short arms) and the
    shoulder and elbow flexion that bring the hands nearest it, by a grid search over the
    body's own posed joints (``joint_positions``: PersonModel.joint_positions). Returns
    (lean, shoulder, elbow) in degrees, radians, radians."""
    target = np.array([hand_from_hips_m[0], hand_from_hips_m[2]])
    best = (np.inf, (lean_deg, _D(75.0), _D(18.0)))
    for lean in (lean_deg, lean_deg + 10.0, lean_deg + 20.0):
        for shoulder in np.radians(np.arange(20.0, 122.0, 6.0)):
            for elbow in np.radians(np.arange(0.0, 95.0, 10.0)):
                p = joint_positions(riding(0.0, lean, pedals, (float(shoulder), float(elbow))))
                hips = (p["thigh_l"] + p["thigh_r"]) / 2
                miss = float(np.hypot(*(np.array([p["hand_l"][0] - hips[0], p["hand_l"][2] - hips[2]]) - target)))
                best = min(best, (miss + 0.002 * (lean - lean_deg) / 10.0, (lean, float(shoulder), float(elbow))))
    return best[1]


PULL_SUITCASE = {"shoulder_r.flex": math.radians(-22.0), "shoulder_r.abd": math.radians(-10.0), "elbow_r.flex": math.radians(4.0)}
PHONE = {"shoulder_r.flex": math.radians(28.0), "shoulder_r.abd": math.radians(-20.0), "elbow_r.flex": math.radians(100.0),
         "head.pitch": math.radians(30.0), "shoulder_l.flex": math.radians(12.0), "elbow_l.flex": math.radians(55.0)}


