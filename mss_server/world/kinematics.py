"""Kinematic motions: where a scripted entity is at time t, in closed form.

Closed form means no integration error and no dependence on the step: the state at t is
the same whether the clock got there in one step or a thousand.
"""

from __future__ import annotations

import math

import numpy as np

from scenes.spec import PathMotion


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class PathFollower:
    """Constant speed along a polyline; heading along the path, turning smoothly at corners
    (linear in distance over ``turn_distance_m`` centred on each waypoint)."""

    def __init__(self, motion: PathMotion) -> None:
        pts = np.asarray(motion.waypoints_m, dtype=float)
        if motion.loop:
            pts = np.vstack([pts, pts[:1]])
        else:
            # Out and back: the return leg is the same path reversed.
            pts = np.vstack([pts, pts[-2::-1]])
        self.points = pts
        seg = np.diff(pts, axis=0)
        self.lengths = np.linalg.norm(seg, axis=1)
        self.cum = np.concatenate([[0.0], np.cumsum(self.lengths)])
        self.total_m = float(self.cum[-1])
        self.directions = seg / self.lengths[:, None]
        self.headings = np.arctan2(self.directions[:, 1], self.directions[:, 0])
        self.speed_mps = motion.speed_mps
        self.turn_m = motion.turn_distance_m

    def state(self, t_s: float) -> tuple[np.ndarray, float, np.ndarray]:
        """(position_m, yaw_rad, velocity_mps) at time ``t_s``."""
        s = (self.speed_mps * t_s) % self.total_m
        i = int(np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self.lengths) - 1))
        along = s - self.cum[i]
        position = self.points[i] + self.directions[i] * along
        n = len(self.lengths)
        yaw = float(self.headings[i])
        half = min(self.turn_m / 2, self.lengths[i] / 2)
        if half > 0:
            # Blend with the previous segment near the start, the next near the end.
            if along < half:
                prev = float(self.headings[(i - 1) % n])
                w = 0.5 + 0.5 * along / half
                yaw = prev + w * _wrap_pi(yaw - prev)
            elif along > self.lengths[i] - half:
                nxt = float(self.headings[(i + 1) % n])
                w = 0.5 * (along - (self.lengths[i] - half)) / half
                yaw = yaw + w * _wrap_pi(nxt - yaw)
        velocity = self.directions[i] * self.speed_mps
        return position, _wrap_pi(yaw), velocity
