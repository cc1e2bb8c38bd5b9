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


class SplineFollower:
    """A closed centripetal Catmull-Rom curve flown at the fastest speed profile that keeps
    speed ≤ v_max and the total acceleration within a_max (sideways v²κ and along-path
    |dv/dt| each ≤ a_max/√2), with
    optional hovers (speed 0 for ``hover_s[i]`` at waypoint i). Closed form in t after a
    one-off tabulation at construction."""

    DENSE_SAMPLES_PER_SEGMENT = 256
    SPACING_M = 0.05  # the tabulation step along the curve: fine enough for tight turns

    def __init__(self, motion) -> None:
        pts = np.asarray(motion.waypoints_m, dtype=float)
        n = len(pts)
        dense = np.vstack([_catmull_rom(pts[(i - 1) % n], pts[i], pts[(i + 1) % n], pts[(i + 2) % n], self.DENSE_SAMPLES_PER_SEGMENT)
                           for i in range(n)])
        # Resample at equal arc length: curvature from turn/ds is only consistent on an even spacing.
        closed = np.vstack([dense, dense[:1]])
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
        count = max(int(cum[-1] / self.SPACING_M), 8 * n)
        s_new = np.linspace(0.0, cum[-1], count, endpoint=False)
        xyz = np.column_stack([np.interp(s_new, cum, closed[:, d]) for d in range(3)])
        waypoint_samples = [int(round(np.interp(cum[i * self.DENSE_SAMPLES_PER_SEGMENT], s_new, np.arange(count)))) % count for i in range(n)]
        seg = np.diff(np.vstack([xyz, xyz[:1]]), axis=0)
        ds = np.linalg.norm(seg, axis=1)
        tangent = seg / ds[:, None]
        # Curvature from the turn between consecutive tangents over the mean step.
        turn = np.arccos(np.clip(np.sum(tangent * np.roll(tangent, 1, axis=0), axis=1), -1.0, 1.0))
        kappa = turn / np.maximum(0.5 * (ds + np.roll(ds, 1)), 1e-9)
        a, vmax = motion.max_accel_mps2 / math.sqrt(2.0), motion.max_speed_mps
        v = np.minimum(vmax, np.sqrt(a / np.maximum(kappa, 1e-12)))
        hover = np.zeros(len(xyz))
        if motion.hover_s:
            for i, h in enumerate(motion.hover_s):
                if h > 0:
                    k = waypoint_samples[i]
                    v[k], hover[k] = 0.0, h
        # Forward and backward passes (twice round the loop, so the wrap-around is settled).
        m = len(v)
        for _ in range(2):
            for k in range(1, 2 * m):
                i, j = (k - 1) % m, k % m
                v[j] = min(v[j], math.sqrt(v[i] ** 2 + 2 * a * ds[i]))
            for k in range(2 * m - 2, -1, -1):
                i, j = k % m, (k + 1) % m
                v[i] = min(v[i], math.sqrt(v[j] ** 2 + 2 * a * ds[i]))
        v_next = np.roll(v, -1)
        dt = 2 * ds / np.maximum(v + v_next, 1e-9)
        # Each sample: arrive at t_arrive[k], hover there, leave at t_leave[k].
        t_leave = np.concatenate([[hover[0]], np.zeros(m - 1)])
        t_arrive = np.zeros(m)
        for k in range(1, m):
            t_arrive[k] = t_leave[k - 1] + dt[k - 1]
            t_leave[k] = t_arrive[k] + hover[k]
        self.period_s = float(t_leave[-1] + dt[-1])
        self.xyz, self.tangent, self.speed, self.ds, self.dt = xyz, tangent, v, ds, dt
        self.t_arrive, self.t_leave = t_arrive, t_leave
        self.max_speed_mps, self.max_accel_mps2 = vmax, motion.max_accel_mps2

    def state(self, t_s: float) -> tuple[np.ndarray, float, np.ndarray]:
        t = t_s % self.period_s
        k = int(np.clip(np.searchsorted(self.t_arrive, t, side="right") - 1, 0, len(self.xyz) - 1))
        yaw = math.atan2(self.tangent[k, 1], self.tangent[k, 0])
        if t <= self.t_leave[k]:
            return self.xyz[k].copy(), yaw, self.tangent[k] * self.speed[k]
        # Constant acceleration between samples k and k+1: solve for the distance covered.
        tau = t - self.t_leave[k]
        v0, v1 = self.speed[k], self.speed[(k + 1) % len(self.speed)]
        acc = (v1 - v0) / self.dt[k] if self.dt[k] > 0 else 0.0
        s = min(v0 * tau + 0.5 * acc * tau * tau, self.ds[k])
        position = self.xyz[k] + self.tangent[k] * s
        return position, yaw, self.tangent[k] * (v0 + acc * tau)


def _catmull_rom(p0, p1, p2, p3, samples: int, alpha: float = 0.5) -> np.ndarray:
    """Samples of the centripetal Catmull-Rom segment from p1 to p2 (p2 excluded): no
    cusps or self-intersections within a segment, unlike the uniform variant."""

    def knot(ti, a, b):
        return ti + max(np.linalg.norm(b - a), 1e-6) ** alpha

    t0 = 0.0
    t1 = knot(t0, p0, p1)
    t2 = knot(t1, p1, p2)
    t3 = knot(t2, p2, p3)
    t = np.linspace(t1, t2, samples, endpoint=False)[:, None]
    a1 = (t1 - t) / (t1 - t0) * p0 + (t - t0) / (t1 - t0) * p1
    a2 = (t2 - t) / (t2 - t1) * p1 + (t - t1) / (t2 - t1) * p2
    a3 = (t3 - t) / (t3 - t2) * p2 + (t - t2) / (t3 - t2) * p3
    b1 = (t2 - t) / (t2 - t0) * a1 + (t - t0) / (t2 - t0) * a2
    b2 = (t3 - t) / (t3 - t1) * a2 + (t - t1) / (t3 - t1) * a3
    return (t2 - t) / (t2 - t1) * b1 + (t - t1) / (t2 - t1) * b2
