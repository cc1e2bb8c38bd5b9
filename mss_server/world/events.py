"""World events from consecutive world states: lane changes, overtakes, pedestrian crossings.

Pure functions of the states (no SUMO, no Blender): the detector compares each state with
the one before, so how finely events are resolved in time is how finely the world is
sampled — every rendered instant, or the recording grid when the world is recorded
(``mss serve --record-world``). An event is stamped with the sim time of the first state
that shows it.

- ``lane_change``: a vehicle moves to another lane of the same road edge (SUMO lane index
  0 is the rightmost: a higher index is a change to the ``left``).
- ``overtake``: vehicle A, clearly behind B on the same road edge (by more than
  ``OVERTAKE_MARGIN_M`` along it) since they were both on it, is now clearly ahead, and they
  are in different lanes (passing in one lane is a crash, not an overtake).
- ``crossing_start`` / ``crossing_end``: a pedestrian steps onto / off a crossing lane.
- ``anomaly_start`` / ``anomaly_end``: an entity enters / leaves a scripted anomaly (its
  state's ``anomaly``, set by the simulators: docs/scenarios.md); ``details`` name the
  ``anomaly`` type, and the end also its ``start_s`` (AI City's anomaly start and end times).

Per-camera events (an object entering or leaving a camera's view, and the hand-over
between cameras) need the cameras' ground truth; :mod:`mss_client.dataset` derives them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from mss_server.world.world import EntityState, WorldState

EVENT_TYPES = ("lane_change", "overtake", "crossing_start", "crossing_end", "anomaly_start", "anomaly_end")
OVERTAKE_MARGIN_M = 2.0  # how far behind, then ahead, a vehicle must be to have overtaken


@dataclass(frozen=True)
class Event:
    type: str
    sim_time_s: float
    entity: str
    instance_id: int
    other: str | None = None  # overtake: the vehicle overtaken
    other_instance_id: int | None = None
    details: dict = field(default_factory=dict)  # lanes, edge, direction, crossing

    def to_json(self) -> dict:
        return asdict(self)


def edge_of(lane_id: str) -> str:
    """``E_2`` → ``E``; internal lanes (``:J_0_0``, inside junctions) keep their id."""
    return lane_id.rpartition("_")[0] if lane_id else ""


def lane_index(lane_id: str) -> int:
    return int(lane_id.rpartition("_")[2])


def _on_road(e: EntityState) -> bool:
    return bool(e.lane_id) and not e.lane_id.startswith(":") and e.class_name != "person"


class EventDetector:
    """Feed it the world's states in time order; each :meth:`update` returns the events
    between the previous state and this one."""

    def __init__(self, crossing_lane_ids: frozenset[str] | set[str] = frozenset()) -> None:
        self.crossing_lane_ids = frozenset(crossing_lane_ids)
        self._prev: WorldState | None = None
        self._lead: dict[tuple[str, str], int] = {}  # (a, b) on one edge: +1 a clearly ahead, -1 behind
        self._anomalous: dict[str, tuple[str, float, int]] = {}  # entity → (anomaly, start s, instance id)

    def update(self, state: WorldState) -> list[Event]:
        prev = self._prev
        if prev is not None and state.sim_time_s <= prev.sim_time_s:
            return []
        self._prev = state
        t = state.sim_time_s
        overtakes = self._overtakes(state, t)  # also learns who leads whom in the first state
        anomalies = self._anomalies(state, t)
        if prev is None:
            return anomalies
        return self._lane_changes(prev, state, t) + overtakes + self._crossings(prev, state, t) + anomalies

    def _anomalies(self, now: WorldState, t: float) -> list[Event]:
        out = []
        for name, (kind, start, iid) in sorted(self._anomalous.items()):
            e = now.entities.get(name)
            if e is None or e.anomaly != kind:
                out.append(Event("anomaly_end", t, name, iid, details={"anomaly": kind, "start_s": start}))
                del self._anomalous[name]
        for name, e in sorted(now.entities.items()):
            if e.anomaly and name not in self._anomalous:
                self._anomalous[name] = (e.anomaly, t, e.instance_id)
                out.append(Event("anomaly_start", t, name, e.instance_id, details={"anomaly": e.anomaly}))
        return out

    def _lane_changes(self, prev: WorldState, now: WorldState, t: float) -> list[Event]:
        out = []
        for name, e in now.entities.items():
            before = prev.entities.get(name)
            if before is None or not (_on_road(e) and _on_road(before)) or before.lane_id == e.lane_id:
                continue
            if edge_of(before.lane_id) != edge_of(e.lane_id):
                continue  # a new edge: it turned or went straight on through a junction
            a, b = lane_index(before.lane_id), lane_index(e.lane_id)
            out.append(Event("lane_change", t, name, e.instance_id, details={
                "edge": edge_of(e.lane_id), "from_lane": before.lane_id, "to_lane": e.lane_id,
                "direction": "left" if b > a else "right"}))
        return out

    def _overtakes(self, now: WorldState, t: float) -> list[Event]:
        by_edge: dict[str, list[str]] = {}
        for name, e in now.entities.items():
            if _on_road(e):
                by_edge.setdefault(edge_of(e.lane_id), []).append(name)
        order: dict[tuple[str, str], int] = {}
        out = []
        for edge, names in by_edge.items():
            if len(names) < 2:
                continue
            # Along the edge: the direction of travel of its vehicles (grid edges are straight).
            heading = np.mean([now.entities[n].world_from_entity[:2, 0] for n in names], axis=0)
            heading /= max(float(np.linalg.norm(heading)), 1e-9)
            s = {n: float(now.entities[n].world_from_entity[:2, 3] @ heading) for n in names}
            for a in names:
                for b in names:
                    if a >= b:
                        continue
                    # Hysteresis: who leads counts only when clearly ahead, so vehicles side by
                    # side in a queue, creeping past each other, overtake nobody.
                    gap = s[a] - s[b]
                    lead = 1 if gap > OVERTAKE_MARGIN_M else -1 if gap < -OVERTAKE_MARGIN_M else self._lead.get((a, b), 0)
                    order[(a, b)] = lead
                    before = self._lead.get((a, b), 0)
                    ea, eb = now.entities[a], now.entities[b]
                    if before == 0 or lead == before or ea.lane_id == eb.lane_id:
                        continue
                    fast, slow = (ea, eb) if lead == 1 else (eb, ea)
                    out.append(Event("overtake", t, fast.name, fast.instance_id, other=slow.name, other_instance_id=slow.instance_id,
                                     details={"edge": edge, "lane": fast.lane_id, "other_lane": slow.lane_id}))
        self._lead = order  # pairs that left the edge are forgotten
        return out

    def _crossings(self, prev: WorldState, now: WorldState, t: float) -> list[Event]:
        if not self.crossing_lane_ids:
            return []
        out = []
        for name in now.entities.keys() | prev.entities.keys():
            e, before = now.entities.get(name), prev.entities.get(name)
            on_now = e is not None and e.lane_id in self.crossing_lane_ids
            on_before = before is not None and before.lane_id in self.crossing_lane_ids
            if on_now and not on_before:
                out.append(Event("crossing_start", t, name, e.instance_id, details={"crossing": e.lane_id}))
            elif on_before and not on_now:
                who = e or before
                out.append(Event("crossing_end", t, name, who.instance_id, details={"crossing": before.lane_id}))
        out.sort(key=lambda ev: ev.entity)  # the set above has no order
        return out
