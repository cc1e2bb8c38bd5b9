"""Scripted traffic anomalies, done through SUMO's own controls (never by moving a vehicle or
person by hand): speeds, speed factors, speed modes and a pedestrian's type, for a window of
the simulation clock; a lane violator and a wrong-way driver also get lane changes asked of
them, and a U-turner a new route.

:class:`TrafficAnomalies` is driven by :class:`mss_server.world.traffic.Traffic` after every
SUMO step once the warm-up is over. Which vehicle does an anomaly is decided at its start
time (the one named, or the first in id order that fits), so the same spec and seed pick
the same vehicle. ``active`` names the anomaly each vehicle is in now; the world puts it in
the vehicle's state (``EntityState.anomaly``), and :mod:`mss_server.world.events` turns its
start and end into ``anomaly_start`` / ``anomaly_end`` events.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from scenes.traffic_spec import TrafficAnomaly

# SUMO's speed mode bits: 1 safe speed, 2 max accel, 4 max decel, 8 right of way, 16 brake at red.
SPEED_MODE_DEFAULT = 31
SPEED_MODE_NO_DECEL_LIMIT = 31 & ~4
SPEED_MODE_IGNORE_SIGNALS = 1 | 2 | 4  # keeps its distance to leaders, disregards lights and right of way
EMERGENCY_DECEL_MPS2 = 8.0  # a sudden stop brakes at about the emergency deceleration of a car
MOVING_MPS = 3.0  # a vehicle that counts as driving when an anomaly picks one
RED_LIGHT_NEAR_M = 25.0
SPEEDER_ACCEL_MPS2 = 4.5
FREE_ROAD_M = 60.0  # a speeder is picked among vehicles with no leader or red light this close
# A jaywalker's type: SUMO's pedestrians cross on red while the red has lasted less than
# jmDriveAfterRedTime (the junction model's red-light tolerance), so a day's worth is "always".
JAYWALKER_TYPE = "mss_jaywalker"
JAYWALKER_RED_TOLERANCE_S = 86_400.0
WAITING_MPS = 0.2
# A lane violator weaves: every WEAVE_PERIOD_S it cuts into the other lane with SUMO's lane
# change mode 0 (no strategic, cooperative or speed-gain changes of its own, and no respect
# for the gaps of the vehicles it cuts in front of), so only our requests move it.
WEAVE_PERIOD_S = 2.5
LANE_CHANGE_MODE_NONE = 0
# A wrong-way driver crosses into the oncoming lane (the network's <neigh> opposite lane) and
# stays there for the window. SUMO's lane changer looks at the opposite side of a road with
# more than one lane each way only for emergency vehicles (MSLaneChanger::change), so the
# driver is of class "emergency" for the window (its type, speeds and look stay its own). The
# request into the opposite lane is short: SUMO grants it only if the request's duration ×
# the speed limit fits in the lane ahead. Its own safety model (safe speeds kept) stops it
# for the oncoming traffic, which stops for it too. SUMO would let it on into the junction on
# the wrong side (seen in night_rain: head-on into a car there), so before the opposite lane
# ends it brakes to a halt (up to the emergency deceleration) and waits. After the window it
# gets its own class, mode and speed factor back and still stands until its own lane changer
# has taken it back to its side; only then does the anomaly end (so it lasts at least
# ``duration_s``).
WRONG_WAY_REQUEST_S = 1.0
LANE_CHANGE_MODE_TRACI_SAFE = 512  # none of its own, and our requests only into safe gaps
WRONG_WAY_CLASS = "emergency"
ONCOMING_FREE_M = 60.0  # a wrong-way driver is picked with no oncoming vehicle this close
LANE_AHEAD_M = 40.0  # … and this much of its lane still ahead (the change takes --lanechange.duration)
JUNCTION_MARGIN_M = 3.0  # where a wrong-way driver halts before the junction
# A U-turner is one on the leftmost lane (where the turnaround connection starts) with a green
# light this close and no one before it. Its route goes round through the junction's
# turnaround (built, but never used by the traffic's own routes).
U_TURN_NEAR_M = 50.0


def crossing_signals(ls) -> dict[str, tuple[str, int]]:
    """Crossing edge (an internal edge ``:J_c0``) → the signal and link index that control it."""
    out: dict[str, tuple[str, int]] = {}
    for tl in ls.trafficlight.getIDList():
        for k, links in enumerate(ls.trafficlight.getControlledLinks(tl)):
            for incoming, outgoing, _ in links:
                for lane in (incoming, outgoing):
                    if lane.startswith(":") and "_c" in lane:
                        out.setdefault(lane.rsplit("_", 1)[0], (tl, k))
    return out


def jaywalker_type(ls, pedestrian_type: str) -> str:
    """The person type of a jaywalker (made once per simulation from ``pedestrian_type``)."""
    if JAYWALKER_TYPE not in ls.vehicletype.getIDList():
        ls.vehicletype.copy(pedestrian_type, JAYWALKER_TYPE)
        ls.vehicletype.setParameter(JAYWALKER_TYPE, "junctionModel.jmDriveAfterRedTime", str(JAYWALKER_RED_TOLERANCE_S))
    return JAYWALKER_TYPE


def _order(vid: str) -> tuple:
    """Ids in natural order: car.2 before car.10."""
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", vid))


@dataclass
class AnomalyRun:
    spec: TrafficAnomaly
    vehicle: str | None = None
    started_s: float | None = None
    ended_s: float | None = None
    phase: str = "pending"  # pending → active → done
    saved: tuple[float, float] | None = None  # what the anomaly changed, to restore (speed factor, acceleration)
    signal: tuple[str, int] | None = None  # a red-light runner's or jaywalker's light: (signal id, link index)
    saved_type: str | None = None  # a jaywalker's own person type
    saved_mode: int | None = None  # a lane violator's or wrong-way driver's own lane change mode
    saved_class: str | None = None  # a wrong-way driver's own vehicle class
    edges: tuple[str, str] | None = None  # a wrong-way driver's or U-turner's (own road, the opposite one)
    halted: bool = False  # a wrong-way driver told to stop before the junction
    returning: bool = False  # a wrong-way driver past its window, waiting in the oncoming lane to change back
    next_weave_s: float = 0.0  # a lane violator's next cut into the other lane


class TrafficAnomalies:
    def __init__(self, ls, anomalies: list[TrafficAnomaly], road_edges: set[str], reverse_edge: dict[str, str],
                 set_route, crossings: dict[str, tuple[str, int]], pedestrian_type: str = "DEFAULT_PEDTYPE") -> None:
        """``reverse_edge`` maps a road edge to the one back along it; ``set_route(vid, edges)``
        gives a vehicle a new route (the traffic's, which extends it from its end);
        ``crossings``: :func:`crossing_signals` of this simulation."""
        self._ls = ls
        self._road_edges = road_edges
        self._reverse = reverse_edge
        self._set_route = set_route
        self._pedestrian_type = pedestrian_type
        self.runs = [AnomalyRun(a) for a in sorted(anomalies, key=lambda a: a.start_s)]
        self.active: dict[str, str] = {}  # vehicle or person id → anomaly type
        self._crossing_links = crossings  # crossing edge → (signal, link index)

    def step(self, t_s: float) -> None:
        ls = self._ls
        ids = set(ls.vehicle.getIDList())
        persons = set(ls.person.getIDList()) if any(r.spec.type == "jaywalker" and r.phase != "done" for r in self.runs) else set()
        for run in self.runs:
            present = persons if run.spec.type == "jaywalker" else ids
            if run.phase == "active" and run.vehicle not in present:  # it left the network
                self._end(run, t_s, present=False)
            elif run.phase == "active" and t_s >= run.started_s + run.spec.duration_s - 1e-9:
                if run.spec.type == "wrong_way" and self._on_wrong_side(run.vehicle):
                    self._wrong_way_returns(run)  # its window is over once it is back on its side
                else:
                    self._end(run, t_s, present=True)
            elif run.phase == "active":
                self._hold(run, t_s)
        for run in self.runs:
            if run.phase == "pending" and t_s >= run.spec.start_s - 1e-9:
                vid = self._pick(run.spec, persons if run.spec.type == "jaywalker" else ids)
                if vid is not None:
                    self._start(run, vid, t_s)

    # ------------------------------------------------------------------ choosing

    def _pick(self, a: TrafficAnomaly, ids: set[str]) -> str | None:
        ls = self._ls
        busy = set(self.active)
        if a.vehicle is not None:  # the one named, once it can (a wrong-way driver or U-turner on its leftmost lane …)
            if a.vehicle not in ids or a.vehicle in busy:
                return None
            if a.type == "wrong_way" and not self._fits_wrong_way(a.vehicle) or a.type == "illegal_u_turn" and not self._fits_u_turn(a.vehicle):
                return None
            return a.vehicle
        if a.type == "jaywalker":
            return self._pick_jaywalker(ids - busy)
        for vid in sorted(ids - busy, key=_order):
            if vid.startswith("named."):
                continue  # a scene's own vehicles (a bus a camera rides) keep their role
            if ls.vehicle.getRoadID(vid) not in self._road_edges:
                continue
            speed = ls.vehicle.getSpeed(vid)
            if ls.vehicle.getVehicleClass(vid) == "bicycle":
                continue  # anomalies of motor vehicles (cyclists have their own rules)
            if a.type == "lane_violation" and len(self._drivable_lanes(vid)) < 2:
                continue  # a street with one lane each way has no lane to cut into
            if a.type == "wrong_way" and not self._fits_wrong_way(vid):
                continue
            if a.type == "illegal_u_turn" and not self._fits_u_turn(vid):
                continue
            if a.type == "red_light_runner":
                tls = ls.vehicle.getNextTLS(vid)
                # Waiting at the red light, first in line (no one between it and the stop line).
                if tls and tls[0][3] in "rR" and tls[0][2] < RED_LIGHT_NEAR_M and speed < 0.5:
                    leader = ls.vehicle.getLeader(vid, tls[0][2] + 1.0)
                    if leader is None or not leader[0]:
                        return vid
            elif speed > MOVING_MPS:
                if a.type in ("speeding", "lane_violation"):  # one with free road ahead, so it can speed or weave
                    leader = ls.vehicle.getLeader(vid, FREE_ROAD_M)
                    if leader is not None and leader[0]:
                        continue
                    tls = ls.vehicle.getNextTLS(vid)
                    if tls and tls[0][2] < FREE_ROAD_M and tls[0][3] in "rRyY":
                        continue
                return vid
        return None

    def _leftmost(self, vid: str) -> bool:
        """On the leftmost lane its class may use, of a road with a road back the other way."""
        lanes = self._drivable_lanes(vid)
        return self._ls.vehicle.getRoadID(vid) in self._reverse and bool(lanes) and self._ls.vehicle.getLaneIndex(vid) == lanes[-1]

    def _fits_wrong_way(self, vid: str) -> bool:
        """Leftmost, with LANE_AHEAD_M of its lane ahead and no oncoming vehicle within
        ONCOMING_FREE_M on the opposite lane."""
        ls = self._ls
        if not self._leftmost(vid):
            return False
        ahead_m = ls.lane.getLength(ls.vehicle.getLaneID(vid)) - ls.vehicle.getLanePosition(vid)
        if ahead_m < LANE_AHEAD_M:
            return False
        back = self._reverse[ls.vehicle.getRoadID(vid)]
        opposite = f"{back}_{ls.edge.getLaneNumber(back) - 1}"
        # Positions on the opposite lane run from our lane's end: the vehicle is at ``ahead_m``
        # there, and an oncoming vehicle before it is at a smaller position.
        return all(not 0.0 <= ahead_m - ls.vehicle.getLanePosition(o) < ONCOMING_FREE_M for o in ls.lane.getLastStepVehicleIDs(opposite))

    def _fits_u_turn(self, vid: str) -> bool:
        """Leftmost, with a green light within U_TURN_NEAR_M and no one before it, so it
        reaches the junction in the window."""
        ls = self._ls
        if not self._leftmost(vid):
            return False
        tls = ls.vehicle.getNextTLS(vid)
        if not tls or tls[0][3] not in "gG" or tls[0][2] > U_TURN_NEAR_M:
            return False
        leader = ls.vehicle.getLeader(vid, tls[0][2] + 5.0)
        return leader is None or not leader[0]

    def _crossing_signal(self, edge: str) -> tuple[str, int] | None:
        """The signal and link index that control a crossing (an internal edge ``:J_c0``)."""
        return self._crossing_links.get(edge)

    def _pick_jaywalker(self, persons: set[str]) -> str | None:
        """A pedestrian standing at the kerb (a walking area) whose next step is a crossing
        that shows it red."""
        ls = self._ls
        for pid in sorted(persons, key=_order):
            if ls.person.getSpeed(pid) > WAITING_MPS or not ls.person.getRoadID(pid).startswith(":"):
                continue
            signal = self._crossing_signal(ls.person.getNextEdge(pid))
            if signal is not None and ls.trafficlight.getRedYellowGreenState(signal[0])[signal[1]] in "rs":
                return pid
        return None

    # ------------------------------------------------------------------ controls

    def _start(self, run: AnomalyRun, vid: str, t_s: float) -> None:
        ls, kind = self._ls, run.spec.type
        run.vehicle, run.started_s, run.phase = vid, t_s, "active"
        self.active[vid] = kind
        if kind == "stalled_vehicle":
            ls.vehicle.setSpeed(vid, 0.0)  # it rolls to a halt at its normal deceleration
        elif kind == "sudden_stop":
            ls.vehicle.setSpeedMode(vid, SPEED_MODE_NO_DECEL_LIMIT)
            ls.vehicle.slowDown(vid, 0.0, max(0.1, ls.vehicle.getSpeed(vid) / EMERGENCY_DECEL_MPS2))
        elif kind == "speeding":
            run.saved = (ls.vehicle.getSpeedFactor(vid), ls.vehicle.getAccel(vid))
            # The acceleration first: it gives the vehicle a type of its own, which resets its speed factor.
            ls.vehicle.setAccel(vid, max(run.saved[1], SPEEDER_ACCEL_MPS2))  # and accelerates hard
            ls.vehicle.setSpeedFactor(vid, run.spec.speed_factor)
        elif kind == "red_light_runner":
            tls = ls.vehicle.getNextTLS(vid)
            run.signal = (tls[0][0], int(tls[0][1])) if tls else None
            ls.vehicle.setSpeedMode(vid, SPEED_MODE_IGNORE_SIGNALS)
        elif kind == "lane_violation":
            run.saved_mode = ls.vehicle.getLaneChangeMode(vid)
            ls.vehicle.setLaneChangeMode(vid, LANE_CHANGE_MODE_NONE)
            self._weave(run, t_s)
        elif kind == "wrong_way":
            run.edges = (ls.vehicle.getRoadID(vid), self._reverse[ls.vehicle.getRoadID(vid)])
            run.saved_mode, run.saved_class = ls.vehicle.getLaneChangeMode(vid), ls.vehicle.getVehicleClass(vid)
            run.saved = (ls.vehicle.getSpeedFactor(vid), ls.vehicle.getAccel(vid))
            ls.vehicle.setVehicleClass(vid, WRONG_WAY_CLASS)
            ls.vehicle.setSpeedFactor(vid, run.saved[0])  # a new class resets it: the driver keeps its own
            ls.vehicle.setLaneChangeMode(vid, LANE_CHANGE_MODE_TRACI_SAFE)  # no change back of its own
            ls.vehicle.changeLaneRelative(vid, 1, WRONG_WAY_REQUEST_S)  # left of the leftmost lane: the opposite one
        elif kind == "illegal_u_turn":
            # Round at the junction ahead through its turnaround connection, then on as usual.
            road = ls.vehicle.getRoadID(vid)
            run.edges = (road, self._reverse[road])
            try:
                self._set_route(vid, list(run.edges))
            except ls.TraCIException:  # SUMO refused the route (no turnaround from where it is): try again later
                run.vehicle, run.started_s, run.phase, run.edges = None, None, "pending", None
                self.active.pop(vid, None)
        elif kind == "jaywalker":
            run.signal = self._crossing_signal(ls.person.getNextEdge(vid))
            run.saved_type = ls.person.getTypeID(vid)
            ls.person.setType(vid, jaywalker_type(ls, self._pedestrian_type))

    def _hold(self, run: AnomalyRun, t_s: float) -> None:
        if run.spec.type == "sudden_stop" and self._ls.vehicle.getSpeed(run.vehicle) < 0.05:
            self._ls.vehicle.setSpeed(run.vehicle, 0.0)  # stopped: it stays stopped for the window
        if run.spec.type == "lane_violation" and t_s >= run.next_weave_s - 1e-9:
            self._weave(run, t_s)
        if run.spec.type == "wrong_way":
            self._hold_wrong_way(run)

    def _on_wrong_side(self, vid: str) -> bool:
        """On the lane of the street back along its route's current edge: the oncoming side."""
        ls = self._ls
        route, k = ls.vehicle.getRoute(vid), ls.vehicle.getRouteIndex(vid)
        lane_edge = ls.vehicle.getLaneID(vid).rsplit("_", 1)[0]
        return 0 <= k < len(route) and lane_edge == self._reverse.get(route[k])

    def _hold_wrong_way(self, run: AnomalyRun) -> None:
        ls, vid = self._ls, run.vehicle
        if not run.returning:
            # Asked every step: into the opposite lane until it is there, then (the same
            # request, from there) to stay.
            ls.vehicle.changeLaneRelative(vid, 1, WRONG_WAY_REQUEST_S)
        if run.halted:
            if ls.vehicle.getSpeed(vid) < 1.0:
                ls.vehicle.setSpeed(vid, 0.0)  # nearly stopped: it stays stopped
            return
        if not self._on_wrong_side(vid):
            return
        # On the opposite lane its position counts down to the junction ahead of it.
        speed, left_m = ls.vehicle.getSpeed(vid), ls.vehicle.getLanePosition(vid) - JUNCTION_MARGIN_M
        step_s = ls.simulation.getDeltaT()
        if run.returning or left_m <= speed * step_s + speed * speed / (2 * EMERGENCY_DECEL_MPS2) + 0.5:
            ls.vehicle.setSpeedMode(vid, SPEED_MODE_NO_DECEL_LIMIT)
            ls.vehicle.slowDown(vid, 0.0, max(step_s, 2 * max(left_m, 0.1) / max(speed, 0.1)))
            run.halted = True

    def _wrong_way_returns(self, run: AnomalyRun) -> None:
        """The window is over but the driver is still in the oncoming lane: its own class, lane
        change mode and speed factor back, so its lane changer takes it back to its side when
        there is a gap; until then it stands (a driver going on would meet cross traffic
        head-on in the junction). The label stays until it is back. Called every step until then."""
        if not run.returning:
            run.returning = True
            self._restore_wrong_way(run)
        self._hold_wrong_way(run)

    def _restore_wrong_way(self, run: AnomalyRun) -> None:
        ls, vid = self._ls, run.vehicle
        ls.vehicle.setVehicleClass(vid, run.saved_class)
        ls.vehicle.setSpeedFactor(vid, run.saved[0])
        ls.vehicle.setLaneChangeMode(vid, run.saved_mode)

    def _weave(self, run: AnomalyRun, t_s: float) -> None:
        """Cut into the neighbouring lane (left from the rightmost, else right), where the
        road has one; inside a junction it tries again next step."""
        ls, vid = self._ls, run.vehicle
        lanes = self._drivable_lanes(vid)
        lane = ls.vehicle.getLaneIndex(vid)
        if lane not in lanes or len(lanes) < 2:
            return
        ls.vehicle.changeLane(vid, lane + 1 if lane + 1 in lanes else lane - 1, WEAVE_PERIOD_S)
        run.next_weave_s = t_s + WEAVE_PERIOD_S

    def _drivable_lanes(self, vid: str) -> list[int]:
        """The indices of the lanes of the vehicle's road that its class may use (a road's
        lane 0 is its sidewalk); none inside a junction."""
        ls = self._ls
        road = ls.vehicle.getRoadID(vid)
        if road.startswith(":"):
            return []
        vclass = ls.vehicle.getVehicleClass(vid)
        out = []
        for k in range(ls.edge.getLaneNumber(road)):
            lane = f"{road}_{k}"
            allowed, disallowed = ls.lane.getAllowed(lane), ls.lane.getDisallowed(lane)
            if (not allowed or vclass in allowed) and vclass not in disallowed:
                out.append(k)
        return out

    def _end(self, run: AnomalyRun, t_s: float, present: bool) -> None:
        ls, vid = self._ls, run.vehicle
        run.ended_s, run.phase = t_s, "done"
        self.active.pop(vid, None)
        if not present:
            return
        kind = run.spec.type
        if kind in ("stalled_vehicle", "sudden_stop"):
            ls.vehicle.setSpeed(vid, -1.0)  # back to SUMO's own driving
        if kind in ("sudden_stop", "red_light_runner"):
            ls.vehicle.setSpeedMode(vid, SPEED_MODE_DEFAULT)
        if kind == "speeding":
            ls.vehicle.setAccel(vid, run.saved[1])
            ls.vehicle.setSpeedFactor(vid, run.saved[0])
        if kind == "jaywalker":
            ls.person.setType(vid, run.saved_type)
        if kind == "lane_violation":
            ls.vehicle.setLaneChangeMode(vid, run.saved_mode)
        if kind == "wrong_way":
            if not run.returning:
                self._restore_wrong_way(run)
            if run.halted:
                ls.vehicle.setSpeed(vid, -1.0)
                ls.vehicle.setSpeedMode(vid, SPEED_MODE_DEFAULT)

    def log(self) -> list[dict]:
        """Every anomaly that started: type, vehicle (or a jaywalker's person), start and end on
        the simulation clock, and the light a red-light runner or jaywalker ran."""
        return [{"type": r.spec.type, "vehicle": r.vehicle, "start_s": r.started_s, "end_s": r.ended_s,
                 **({"signal": r.signal[0], "link_index": r.signal[1]} if r.signal else {}),
                 **({"edge": r.edges[0], "opposite_edge": r.edges[1]} if r.edges else {})}
                for r in self.runs if r.started_s is not None]


__all__ = ["AnomalyRun", "TrafficAnomalies", "crossing_signals", "jaywalker_type"]
