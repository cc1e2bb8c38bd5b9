"""Poses: a walk from its phase and speed, standing, looking at a phone, pulling a suitcase.

The walk follows the sagittal joint angles of normal gait (hip, knee and ankle over one
cycle, after Winter's "Biomechanics and motor control of human movement", tabulated at key
instants and interpolated periodically): heel strike at phase 0 with the knee nearly
straight, loading response, push-off with the toes down, swing with ~60° of knee flexion.
Arms swing against the legs, the pelvis turns and rolls a little, the chest and head turn
back so the gaze stays ahead.

No skating: the world advances the phase by 2π for every :func:`stride_m` walked, and the
hip swing is scaled so the standing foot sweeps back exactly as far as the body moves
forward while it is on the ground (60 % of the cycle).
"""

from __future__ import annotations

import math

import numpy as np

STANCE_FRACTION = 0.6
STRIDE_PER_HEIGHT = 0.72  # one left-right cycle: 1.26 m for a person of 1.75 m
LEG_PER_HEIGHT = 0.467  # hip to ankle
WALK_FULL_MPS = 0.6  # below this the walk fades into standing
RUN_MPS = 2.4

# (fraction of the cycle, degrees) for the left leg; the right leg is half a cycle later.
_HIP = ((0.0, 25.0), (0.12, 22.0), (0.5, -12.0), (0.62, -5.0), (0.87, 28.0))
_KNEE = ((0.0, 4.0), (0.15, 17.0), (0.4, 4.0), (0.6, 38.0), (0.73, 62.0), (0.88, 20.0))
_ANKLE = ((0.0, 0.0), (0.08, -7.0), (0.45, 10.0), (0.62, -17.0), (0.72, -5.0), (0.85, 2.0))
_HIP_MEAN = 6.5
_HIP_STANCE_SWEEP = math.sin(math.radians(25.0)) - math.sin(math.radians(-12.0))

ARMS_DOWN = {"shoulder_l.abd": math.radians(-16.0), "shoulder_r.abd": math.radians(-16.0),
             "elbow_l.flex": math.radians(8.0), "elbow_r.flex": math.radians(8.0)}
PULL_SUITCASE = {"shoulder_r.flex": math.radians(-22.0), "shoulder_r.abd": math.radians(-10.0), "elbow_r.flex": math.radians(4.0)}
PHONE = {"shoulder_r.flex": math.radians(28.0), "shoulder_r.abd": math.radians(-20.0), "elbow_r.flex": math.radians(100.0),
         "head.pitch": math.radians(30.0), "shoulder_l.flex": math.radians(12.0), "elbow_l.flex": math.radians(55.0)}


def _periodic(table, x: float) -> float:
    """Catmull-Rom interpolation of a periodic table at ``x`` (a fraction of the cycle)."""
    ts = np.array([t for t, _ in table])
    vs = np.array([v for _, v in table])
    n = len(ts)
    x = x % 1.0
    i = int(np.searchsorted(ts, x, side="right") - 1) % n
    t0, t1 = ts[i], ts[(i + 1) % n] + (1.0 if i + 1 == n else 0.0)
    s = (x - t0) / (t1 - t0) if t1 > t0 else 0.0
    p0, p1, p2, p3 = vs[(i - 1) % n], vs[i], vs[(i + 1) % n], vs[(i + 2) % n]
    return float(0.5 * (2 * p1 + (p2 - p0) * s + (2 * p0 - 5 * p1 + 4 * p2 - p3) * s * s + (3 * p1 - p0 + 3 * p2 - p3) * s ** 3))


def stride_m(height_m: float) -> float:
    """Distance walked in one gait cycle (two steps)."""
    return STRIDE_PER_HEIGHT * height_m


def _smoothstep(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return x * x * (3 - 2 * x)


def walk(phase_rad: float, speed_mps: float, pull_suitcase: bool = False, phone: bool = False) -> dict[str, float]:
    """Joint angles (radians) of a person walking at ``speed_mps``, ``phase_rad`` into the
    cycle (0 = left heel strike). At speed 0 this is the standing pose (or the phone pose)."""
    speed = max(0.0, float(speed_mps)) if math.isfinite(speed_mps) else 0.0
    a = _smoothstep(speed / WALK_FULL_MPS)
    run = _smoothstep((speed - RUN_MPS) / 0.8)
    x = (phase_rad / (2 * math.pi)) % 1.0 if math.isfinite(phase_rad) else 0.0
    hip_gain = (STANCE_FRACTION * STRIDE_PER_HEIGHT / LEG_PER_HEIGHT) / _HIP_STANCE_SWEEP
    pose: dict[str, float] = {}
    hips = {}
    for s, offset in (("l", 0.0), ("r", 0.5)):
        hip = _HIP_MEAN + hip_gain * (_periodic(_HIP, x + offset) - _HIP_MEAN)
        knee = _periodic(_KNEE, x + offset) * (1.0 + 0.8 * run)
        ankle = _periodic(_ANKLE, x + offset)
        hips[s] = hip
        pose[f"hip_{s}.flex"] = math.radians(a * hip)
        pose[f"knee_{s}.flex"] = math.radians(a * knee + (1 - a) * 2.0)
        pose[f"ankle_{s}.flex"] = math.radians(a * ankle)
    for s, other in (("l", "r"), ("r", "l")):
        swing = 0.55 * (hips[other] - _HIP_MEAN)
        pose[f"shoulder_{s}.flex"] = math.radians(a * swing)
        pose[f"shoulder_{s}.abd"] = ARMS_DOWN[f"shoulder_{s}.abd"]
        pose[f"elbow_{s}.flex"] = math.radians(8.0 + a * (10.0 + 0.45 * max(swing, 0.0)) + 70.0 * run)
    turn = math.sin(2 * math.pi * x)
    pose["pelvis.yaw"] = math.radians(a * 4.0 * turn)
    pose["pelvis.roll"] = math.radians(a * 2.5 * math.sin(4 * math.pi * x))
    pose["spine.twist"] = math.radians(-a * 6.0 * turn)
    pose["spine.flex"] = math.radians(2.0 + 8.0 * run)
    pose["head.yaw"] = math.radians(a * 2.0 * turn)
    if pull_suitcase:
        pose.update(PULL_SUITCASE)
    elif phone and a < 1.0:
        for name, angle in PHONE.items():
            pose[name] = (1 - a) * angle + a * pose.get(name, 0.0)
    return pose
