"""Swinging legs and arms from a walk phase: what makes a walking person read as walking."""

from __future__ import annotations

import math

HIP_SWING_RAD = 0.45
SHOULDER_SWING_RAD = 0.35


def walking_joints(phase_rad: float, speed_mps: float) -> dict[str, float]:
    """Joint angles of the ``person`` template; the swing grows with speed up to a brisk walk."""
    amplitude = min(1.0, max(0.0, speed_mps) / 1.3)
    s = math.sin(phase_rad)
    leg, arm = HIP_SWING_RAD * amplitude * s, SHOULDER_SWING_RAD * amplitude * s
    return {"left_hip": leg, "right_hip": -leg, "left_shoulder": -arm, "right_shoulder": arm}
