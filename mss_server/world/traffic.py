"""City traffic on SUMO: a grid network, its geometry, and the vehicles and people on it.

:func:`build_network` writes a SUMO network for a :class:`~scenes.traffic_spec.TrafficSpec`
(cached), :func:`read_network` turns it into plain arrays for the renderer, and
:class:`Traffic` runs SUMO through libsumo and gives the state of the city at any time.

Coordinates: SUMO's network coordinates are the world's — x east, y north, metres, Z up —
with no offset: netgenerate puts junction ``A0`` at the origin and the junction centres on
0 … (grid - 1) · block_m; lanes and sidewalks reach beyond by their widths.

libsumo runs SUMO inside this process and holds ONE simulation per process; a second
``libsumo.start`` silently replaces the first. :class:`Traffic` therefore refuses to start
while another is open: close it (or use ``with``) before starting the next.

Nothing here runs at import time; libsumo and sumolib are imported when first used.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import math
import os
import random
import shlex
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from scenes.traffic_spec import TrafficSpec, VehicleClassSpec

NET_FILE = "city.net.xml"
# Bump when the netgenerate command changes, so cached networks are rebuilt.
_NET_FORMAT = 2
_NETWORK_FIELDS = {
    "grid_x", "grid_y", "block_m", "lanes_per_direction", "lane_width_m",
    "speed_limit_mps", "traffic_lights", "sidewalk_width_m", "crossings",
}

# SUMO's VAR_SIGNALS bits.
_BLINKER_RIGHT, _BLINKER_LEFT, _BRAKE_LIGHT = 1, 2, 8
_INVALID = -1073741824.0  # libsumo's INVALID_DOUBLE_VALUE: e.g. a teleporting vehicle
_EPS_MS = 1e-6
_PEDESTRIAN_TYPE = "DEFAULT_PEDTYPE"
_YAW_RATE_SMOOTHING_S = 0.3


class NetworkBuildError(RuntimeError):
    pass


# --------------------------------------------------------------------------- network


def _sumo_home() -> str:
    import sumo

    return sumo.SUMO_HOME


def network_hash(spec: TrafficSpec) -> str:
    """Key of the network cache: the spec's network fields and the SUMO version."""
    payload = {
        "net": spec.model_dump(include=_NETWORK_FIELDS),
        "sumo": importlib.metadata.version("eclipse-sumo"),
        "format": _NET_FORMAT,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def _netgenerate_command(spec: TrafficSpec, out_path: Path) -> list[str]:
    cmd = [
        os.path.join(_sumo_home(), "bin", "netgenerate"),
        "--grid",
        "--grid.x-number", str(spec.grid_x),
        "--grid.y-number", str(spec.grid_y),
        "--grid.x-length", repr(spec.block_m),
        "--grid.y-length", repr(spec.block_m),
        "--default.lanenumber", str(spec.lanes_per_direction),
        "--default.lanewidth", repr(spec.lane_width_m),
        "--default.speed", repr(spec.speed_limit_mps),
        "--default.junctions.type", "traffic_light" if spec.traffic_lights else "priority",
        # U-turn connections exist for the U-turn anomaly only: routes never use them
        # (Traffic._random_route), as U-turning traffic blocks the junctions.
        # Opposite lanes (<neigh>) let SUMO's lane changer drive a wrong-way vehicle there.
        "--opposites.guess",
        "--seed", "0",
        "--output-file", str(out_path),
    ]
    if spec.sidewalk_width_m > 0:
        # The speed bounds are widened because netgenerate otherwise guesses sidewalks
        # only on streets slower than 13.89 m/s.
        cmd += [
            "--sidewalks.guess", "--sidewalks.guess.min-speed", "0", "--sidewalks.guess.max-speed", "1000",
            "--default.sidewalk-width", repr(spec.sidewalk_width_m), "--walkingareas",
        ]
    if spec.crossings:
        # Same reason: by default no crossings at unsignalled junctions of fast streets.
        cmd += ["--crossings.guess", "--crossings.guess.speed-threshold", "1000"]
    return cmd


def build_network(spec: TrafficSpec, cache_dir: Path | None = None) -> Path:
    """The SUMO network file of ``spec``, built with netgenerate on first use and cached
    under ``cache_dir/<hash>/`` (default ``~/.cache/mss/sumo``). The cache entry appears
    in one rename, so a parallel run sees either nothing or the whole file."""
    root = Path(cache_dir) if cache_dir is not None else Path.home() / ".cache" / "mss" / "sumo"
    final = root / network_hash(spec)
    net_path = final / NET_FILE
    if net_path.is_file():
        return net_path
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".building-", dir=root))
    try:
        cmd = _netgenerate_command(spec, tmp / NET_FILE)
        # SUMO_HOME silences netgenerate's warning that it cannot find its schemas.
        result = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "SUMO_HOME": _sumo_home()})
        if result.returncode != 0 or not (tmp / NET_FILE).is_file():
            raise NetworkBuildError(
                f"netgenerate failed (exit {result.returncode}): {shlex.join(cmd)}\n{result.stderr.strip()}"
            )
        try:
            os.rename(tmp, final)
        except OSError:
            # Another process got there first; its network is the same one.
            if not net_path.is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return net_path


@dataclass(frozen=True)
class LaneGeometry:
    id: str
    edge_id: str
    index: int
    kind: Literal["road", "sidewalk", "crossing"]
    shape_m: np.ndarray  # (N, 2) centre line in world metres
    width_m: float


@dataclass(frozen=True)
class JunctionGeometry:
    id: str
    polygon_m: np.ndarray  # (N, 2)


@dataclass(frozen=True)
class SignalHead:
    """One controlled link of a traffic light; its colour is ``state[link_index]`` of the
    light's state string. Links leaving the same lane (straight and turning) share the
    position. For a pedestrian link the head stands where its crossing begins."""

    tl_id: str
    link_index: int
    position_m: np.ndarray  # (2,) where the stop line of the incoming lane meets its right edge
    heading_rad: float  # the direction of travel of the incoming lane at its end
    # (2,) where that stop line meets the road's right edge (the kerb): the head's pole stands
    # beyond it, off the carriageway, whichever lane the head controls. The crossing's start
    # for a pedestrian link.
    kerb_m: np.ndarray
    lane_width_m: float  # of the incoming lane (the crossing, for a pedestrian link)
    pedestrian: bool = False  # a crossing's light (heading: across the road)


@dataclass(frozen=True)
class NetworkGeometry:
    lanes: list[LaneGeometry]
    junctions: list[JunctionGeometry]
    signals: list[SignalHead]
    bounds_m: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax of lanes and junctions


def _frozen_array(points) -> np.ndarray:
    a = np.asarray(points, dtype=float).reshape(-1, 2)
    a.setflags(write=False)
    return a


def _direction(shape: np.ndarray, at_end: bool) -> np.ndarray:
    """Unit direction of a polyline at its end (or start), skipping repeated points."""
    pts = shape[::-1] if at_end else shape
    for q in pts[1:]:
        d = (pts[0] - q) if at_end else (q - pts[0])
        n = float(np.hypot(*d))
        if n > 1e-9:
            return d / n
    raise ValueError("a lane shape without length")


def _signal_head(tl_id: str, index: int, in_lane, out_lane) -> SignalHead:
    if in_lane.getEdge().getFunction() == "walkingarea":
        # Pedestrians wait on a walking area, which has no stop line: use the crossing's start.
        shape, width, at_end = _frozen_array(out_lane.getShape()), out_lane.getWidth(), False
        kerb_lane = None
    else:
        shape, width, at_end = _frozen_array(in_lane.getShape()), in_lane.getWidth(), True
        # The rightmost lane that is road (a sidewalk, lane 0 where there is one, is not).
        kerb_lane = min((lane for lane in in_lane.getEdge().getLanes() if lane.allows("passenger")), key=lambda lane: lane.getIndex(),
                        default=in_lane)
    u = _direction(shape, at_end)
    right = np.array([u[1], -u[0]])
    position = (shape[-1] if at_end else shape[0]) + right * (width / 2)
    position.setflags(write=False)
    kerb = position
    if kerb_lane is not None and kerb_lane is not in_lane:
        kerb_shape = _frozen_array(kerb_lane.getShape())
        kerb = kerb_shape[-1] + right * (kerb_lane.getWidth() / 2)
        kerb.setflags(write=False)
    return SignalHead(tl_id, int(index), position, math.atan2(u[1], u[0]), kerb, float(width), pedestrian=kerb_lane is None)


def read_network(net_path: Path) -> NetworkGeometry:
    """Lanes (roads, sidewalks, crossings), junction outlines and signal heads of a network."""
    import sumolib

    net = sumolib.net.readNet(str(net_path), withInternal=True, withPedestrianConnections=True)
    lanes: list[LaneGeometry] = []
    for edge in net.getEdges(withInternal=True):
        function = edge.getFunction()
        # Other internal edges lie inside the junction polygons.
        if function not in ("", "normal", "crossing"):
            continue
        for lane in edge.getLanes():
            if function == "crossing":
                kind = "crossing"
            elif lane.getPermissions() == {"pedestrian"}:
                kind = "sidewalk"
            else:
                kind = "road"
            lanes.append(
                LaneGeometry(lane.getID(), edge.getID(), lane.getIndex(), kind, _frozen_array(lane.getShape()), float(lane.getWidth()))
            )
    junctions = [
        JunctionGeometry(node.getID(), _frozen_array(node.getShape()))
        for node in net.getNodes()
        if node.getType() != "internal" and len(node.getShape()) >= 3
    ]
    signals: list[SignalHead] = []
    for tls in net.getTrafficLights():
        seen: set[int] = set()
        for in_lane, out_lane, index in sorted(tls.getConnections(), key=lambda c: c[2]):
            if index not in seen:
                seen.add(index)
                signals.append(_signal_head(tls.getID(), index, in_lane, out_lane))
    lows = [lane.shape_m.min(axis=0) - lane.width_m / 2 for lane in lanes] + [j.polygon_m.min(axis=0) for j in junctions]
    highs = [lane.shape_m.max(axis=0) + lane.width_m / 2 for lane in lanes] + [j.polygon_m.max(axis=0) for j in junctions]
    lo, hi = np.min(lows, axis=0), np.max(highs, axis=0)
    return NetworkGeometry(lanes, junctions, signals, (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))


# --------------------------------------------------------------------------- traffic


@dataclass(frozen=True)
class VehicleState:
    id: str
    vclass: str  # the VehicleClassSpec name
    class_name: str  # the MSS semantic class
    template: str
    position_m: np.ndarray  # (3,) the centre of the vehicle's footprint, on the ground
    yaw_rad: float  # heading, counter-clockwise from +X
    speed_mps: float
    lane_id: str  # ":…" while crossing a junction
    length_m: float
    width_m: float
    braking: bool  # brake lights on
    blinker: int  # +1 left, -1 right, 0 none (or hazard lights)
    odometer_m: float = 0.0  # distance driven since it entered (turns its wheels)
    yaw_rate_rps: float = 0.0  # heading change per second, smoothed over SUMO steps (steers its wheels)
    anomaly: str = ""  # the scripted anomaly it is in now (scenes.traffic_spec.TrafficAnomaly), "" none


@dataclass(frozen=True)
class PersonState:
    id: str
    position_m: np.ndarray  # (3,)
    yaw_rad: float
    speed_mps: float
    lane_id: str = ""  # the sidewalk, walking area or crossing lane it is on (":…_c0_0": a crossing)
    walked_m: float = 0.0  # distance walked since it appeared, summed over SUMO steps (drives the gait)
    anomaly: str = ""  # the scripted anomaly it is in now (a jaywalker), "" none


@dataclass(frozen=True)
class TrafficState:
    time_s: float
    vehicles: list[VehicleState]
    persons: list[PersonState]
    signals: dict[str, str]  # tl id -> SUMO state string, one character per link index


@dataclass(frozen=True)
class _Snapshot:
    """The city at one SUMO step."""

    time_ms: int
    vehicles: dict[str, VehicleState]
    persons: dict[str, PersonState]
    signals: dict[str, str]


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _yaw_from_sumo_angle(angle_deg: float) -> float:
    # SUMO angles are compass bearings: degrees clockwise from north (+Y).
    return _wrap_pi(math.radians(90.0 - angle_deg))


def _readonly(a: np.ndarray) -> np.ndarray:
    # States share their arrays with the cached SUMO steps: nobody may edit them.
    a.setflags(write=False)
    return a


def _lerp(a: np.ndarray, b: np.ndarray, w: float) -> np.ndarray:
    return _readonly((1.0 - w) * a + w * b)


def _lerp_yaw(a: float, b: float, w: float) -> float:
    return _wrap_pi(a + w * _wrap_pi(b - a))


def _interpolate(a: _Snapshot, b: _Snapshot, w: float, time_s: float) -> TrafficState:
    """Poses at (1 - w)·a + w·b; what is present in one step only is shown as there;
    discrete state (lane, lights, signals) holds from ``a`` until ``b`` is reached."""
    return TrafficState(time_s, _blend(a.vehicles, b.vehicles, w), _blend(a.persons, b.persons, w), dict(a.signals))


def _with(state, **changes):
    """A frozen state's copy with some fields changed. dataclasses.replace re-runs __init__
    through the field list: 10 µs a copy against 2 µs, and the city copies ~1,000 a frame."""
    copy = object.__new__(type(state))
    copy.__dict__.update(state.__dict__, **changes)
    return copy


def _blend(a: dict, b: dict, w: float) -> list:
    """Vehicles or persons (both carry position, yaw and speed) between two steps."""
    keys = sorted(a.keys() | b.keys())
    both = [key for key in keys if key in a and key in b]
    # Everyone's position in one array operation; each state gets a (read-only) row of it.
    positions = iter(_lerp(np.array([a[key].position_m for key in both]).reshape(-1, 3),
                           np.array([b[key].position_m for key in both]).reshape(-1, 3), w))
    out = []
    for key in keys:
        sa, sb = a.get(key), b.get(key)
        if sa is None or sb is None:
            out.append(sa or sb)
            continue
        if isinstance(sa, PersonState):
            walked = {"walked_m": (1.0 - w) * sa.walked_m + w * sb.walked_m}
        else:
            walked = {"odometer_m": (1.0 - w) * sa.odometer_m + w * sb.odometer_m,
                      "yaw_rate_rps": (1.0 - w) * sa.yaw_rate_rps + w * sb.yaw_rate_rps}
        out.append(_with(sa, position_m=next(positions), yaw_rad=_lerp_yaw(sa.yaw_rad, sb.yaw_rad, w),
                         speed_mps=(1.0 - w) * sa.speed_mps + w * sb.speed_mps, **walked))
    return out


def _as_state(s: _Snapshot, time_s: float) -> TrafficState:
    return TrafficState(
        time_s, [s.vehicles[k] for k in sorted(s.vehicles)], [s.persons[k] for k in sorted(s.persons)], dict(s.signals)
    )


def _write_vehicle_types(spec: TrafficSpec, path: Path) -> None:
    root = ET.Element("additional")
    for v in spec.vehicles:
        attrs = {
            "id": v.name, "vClass": v.sumo_vclass,
            "length": repr(v.length_m), "width": repr(v.width_m), "height": repr(v.height_m),
            "maxSpeed": repr(v.max_speed_mps), "accel": repr(v.accel_mps2), "decel": repr(v.decel_mps2),
            # SUMO warns (and clamps) when the emergency deceleration is below the normal one.
            "emergencyDecel": repr(max(9.0, v.decel_mps2)),
            "minGap": repr(v.min_gap_m), "sigma": repr(v.imperfection),
            # Each vehicle gets its own factor from our generator (see Traffic._add_vehicle).
            "speedFactor": repr(v.speed_factor), "speedDev": "0",
            "carFollowModel": "Krauss", "laneChangeModel": spec.lane_change_model,
        }
        attrs.update({k: repr(float(x)) for k, x in spec.lane_change_params.items()})
        ET.SubElement(root, "vType", attrs)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)


def _speed_factor(rng: random.Random, mean: float, dev: float) -> float:
    # SUMO's normc(mean, dev, 0.2, 2): a normal draw cut to the range it accepts.
    return min(2.0, max(0.2, rng.gauss(mean, dev))) if dev > 0 else mean


_open_traffic: "Traffic | None" = None  # libsumo runs one simulation per process


class Traffic:
    """The city's traffic on SUMO, at any time t ≥ 0 on a clock that only moves forward.

    Demand is ours, not SUMO's: vehicle ``<class>.<k>`` and person ``person.<k>`` get
    their start, routes and speed factor from ``random.Random(f"{seed}/{id}/…")``, so the
    same seed gives the same city, and the k-th vehicle is the same vehicle whatever the
    step. Vehicles and people never finish: near the end of its route each gets a new
    destination, so the city keeps ``count`` of each class; one that leaves anyway (a
    route that could not be extended) is replaced by a new one.

    ``spec.warmup_s`` of SUMO time is run at construction; t = 0 is its end.
    """

    def __init__(self, spec: TrafficSpec, net_path: Path, named_vehicles: dict[str, str] | None = None) -> None:
        """``named_vehicles``: scene name → vehicle class of vehicles a scene follows by name
        (see :meth:`add_named_vehicle`); added before the warm-up, so they are on the road at t = 0."""
        global _open_traffic
        if _open_traffic is not None:
            raise RuntimeError("libsumo runs one simulation per process and a Traffic is open: close() it first")
        import libsumo

        if libsumo.simulation.isLoaded():
            raise RuntimeError("libsumo already runs a simulation in this process (started outside Traffic): close it first")
        self.spec = spec
        self.network = read_network(Path(net_path))
        self._ls = libsumo
        self._road_edges = sorted({lane.edge_id for lane in self.network.lanes if lane.kind == "road"})
        self._reverse_edge: dict[str, str] = {}  # a road edge → the one from its end junction back to its start
        self._walk_edges = sorted({lane.edge_id for lane in self.network.lanes if lane.kind == "sidewalk"})
        # The shortest lane of an edge, so a position along it exists on all its lanes.
        self._edge_length_m: dict[str, float] = {}
        for lane in self.network.lanes:
            length = float(np.sum(np.linalg.norm(np.diff(lane.shape_m, axis=0), axis=1)))
            self._edge_length_m[lane.edge_id] = min(length, self._edge_length_m.get(lane.edge_id, math.inf))
        if spec.pedestrians > 0 and not self._walk_edges:
            raise ValueError("the spec has pedestrians but its network has no sidewalks")
        with tempfile.TemporaryDirectory(prefix="mss-sumo-") as tmp:
            vtypes = Path(tmp) / "vtypes.add.xml"
            _write_vehicle_types(spec, vtypes)
            libsumo.start(self._sumo_args(Path(net_path), vtypes))  # reads the file here
        _open_traffic = self
        self._closed = False
        self.collisions = 0  # distinct collision events so far, warm-up included
        self._colliding: set[tuple[str, str]] = set()
        self._class_of: dict[str, VehicleClassSpec] = {}
        self._routes: dict[str, list[str]] = {}
        self._legs: dict[str, int] = {}
        self._live = {v.name: 0 for v in spec.vehicles}  # counted vehicles, pending ones included
        self._uncounted: set[str] = set()  # named vehicles, outside the counts
        self._next_vehicle = {v.name: 0 for v in spec.vehicles}
        self._walk_end: dict[str, str] = {}
        self._walk_legs: dict[str, int] = {}
        self._persons_live = 0
        self._walked: dict[str, float] = {}  # person → metres walked
        self._turning: dict[str, tuple[float, float]] = {}  # vehicle → (yaw, smoothed yaw rate) at the last step
        self._next_person = 0
        self._jaywalkers: set[str] = set()  # pedestrians who cross on red (spec.jaywalk_probability)
        self._crossing_entry: dict[str, tuple[str, bool]] = {}  # a jaywalker on a crossing → (that crossing, stepped on at red)
        self._crossings: dict[str, tuple[str, int]] = {}  # crossing edge → (signal, link index)
        self._cur: _Snapshot | None = None
        self._prev: _Snapshot | None = None
        self._time_s = 0.0
        self._anomalies = None  # scripted anomalies (mss_server/world/anomalies.py), from t = 0
        try:
            self._dt_ms = int(round(libsumo.simulation.getDeltaT() * 1000))
            self._tl_ids = sorted(libsumo.trafficlight.getIDList())
            self._person_half_m = libsumo.vehicletype.getLength(_PEDESTRIAN_TYPE) / 2
            ends = {(libsumo.edge.getFromJunction(e), libsumo.edge.getToJunction(e)): e for e in self._road_edges}
            self._reverse_edge = {e: ends[(b, a)] for (a, b), e in ends.items() if (b, a) in ends}
            from mss_server.world.anomalies import crossing_signals

            self._crossings = crossing_signals(libsumo)
            self._manage_demand()
            for name, vclass in (named_vehicles or {}).items():
                self.add_named_vehicle(name, vclass)
            warmup_ms = spec.warmup_s * 1000
            while self._now_ms() < warmup_ms - _EPS_MS:
                self._step()
            self._t0_ms = self._now_ms()
            if spec.anomalies:
                from mss_server.world.anomalies import TrafficAnomalies

                self._anomalies = TrafficAnomalies(libsumo, spec.anomalies, set(self._road_edges), self._reverse_edge,
                                                   self._set_route, self._crossings, _PEDESTRIAN_TYPE)
        except BaseException:
            self.close()
            raise

    def _sumo_args(self, net_path: Path, vtypes: Path) -> list[str]:
        s = self.spec
        return [
            "sumo", "--net-file", str(net_path), "--additional-files", str(vtypes),
            "--no-step-log", "--no-warnings", "--duration-log.disable",
            # The eclipse-sumo wheel ships no XML schemas.
            "--xml-validation", "never",
            "--seed", str(s.seed), "--step-length", repr(s.step_s),
            # Collisions are reported and counted, not resolved by removing vehicles; only
            # real contact counts (not a violated minimum gap).
            "--collision.action", "warn", "--collision.check-junctions", "--collision.mingap-factor", "0",
            "--time-to-teleport", repr(s.time_to_teleport_s) if s.time_to_teleport_s is not None else "-1",
            "--lanechange.duration", repr(s.lane_change_duration_s),
        ]

    # ----------------------------------------------------------------- clock

    @property
    def step_s(self) -> float:
        """The step SUMO really takes: ``spec.step_s`` rounded to whole milliseconds."""
        return self._dt_ms / 1000

    @property
    def time_s(self) -> float:
        """The latest time asked for; earlier ones are gone."""
        return self._time_s

    def _now_ms(self) -> int:
        return int(round(self._ls.simulation.getTime() * 1000))

    def _check_time(self, t_s: float) -> None:
        if self._closed:
            raise RuntimeError("this Traffic is closed")
        if not math.isfinite(t_s) or t_s < 0:
            raise ValueError(f"time must be finite and ≥ 0, got {t_s!r}")
        if t_s < self._time_s:
            raise ValueError(f"traffic time only moves forward: asked for t = {t_s} s, already at {self._time_s} s")

    def advance_to(self, t_s: float) -> None:
        """Step SUMO until its time reaches or passes ``t_s``."""
        self._check_time(t_s)
        target_ms = self._t0_ms + t_s * 1000
        while self._now_ms() < target_ms - _EPS_MS:
            if self._now_ms() + self._dt_ms >= target_ms - _EPS_MS:
                self._prev = self._snapshot()  # the lower end of the bracket around t
            self._step()
        self._time_s = t_s

    def anomaly_log(self) -> list[dict]:
        """The scripted anomalies that started: type, vehicle, start_s, end_s (None: still on)."""
        return self._anomalies.log() if self._anomalies is not None else []

    @property
    def crossing_lane_ids(self) -> frozenset[str]:
        """The lanes pedestrians cross roads on (for crossing events)."""
        return frozenset(lane.id for lane in self.network.lanes if lane.kind == "crossing")

    def state_at(self, t_s: float) -> TrafficState:
        """The city at exactly ``t_s``: interpolated between the SUMO steps around it."""
        self.advance_to(t_s)
        b = self._snapshot()
        target_ms = self._t0_ms + t_s * 1000
        if self._prev is None or abs(b.time_ms - target_ms) <= _EPS_MS:
            return _as_state(b, t_s)
        a = self._prev
        w = (target_ms - a.time_ms) / (b.time_ms - a.time_ms)
        if w <= _EPS_MS / self._dt_ms:
            return _as_state(a, t_s)
        return _interpolate(a, b, w, t_s)

    # ----------------------------------------------------------------- SUMO

    def _step(self) -> None:
        ls = self._ls
        before_ms = self._now_ms()
        ls.simulation.step()
        self._cur = None
        for vid in ls.simulation.getArrivedIDList():
            cls = self._class_of.pop(vid, None)
            if cls is not None:
                if vid in self._uncounted:
                    self._uncounted.discard(vid)
                else:
                    self._live[cls.name] -= 1
                self._routes.pop(vid, None)
                self._legs.pop(vid, None)
        # Distance walked per SUMO step, not per query: the gait is then the same whichever
        # instants the world is asked for (a recording's grid, other cameras).
        dt_s = (self._now_ms() - before_ms) / 1000
        for pid in ls.person.getIDList():
            self._walked[pid] = self._walked.get(pid, 0.0) + ls.person.getSpeed(pid) * dt_s
        # Yaw rate per SUMO step too (not per query), smoothed over ~0.3 s: it steers the wheels.
        for vid in ls.vehicle.getIDList():
            yaw = _yaw_from_sumo_angle(ls.vehicle.getAngle(vid))
            last = self._turning.get(vid)
            if last is not None and dt_s > 0:
                rate = _wrap_pi(yaw - last[0]) / dt_s
                keep = math.exp(-dt_s / _YAW_RATE_SMOOTHING_S)
                self._turning[vid] = (yaw, keep * last[1] + (1.0 - keep) * rate)
            else:
                self._turning[vid] = (yaw, 0.0)
        for vid in ls.simulation.getArrivedIDList():
            self._turning.pop(vid, None)
        for pid in ls.simulation.getArrivedPersonIDList():
            self._walked.pop(pid, None)
            self._jaywalkers.discard(pid)
            self._crossing_entry.pop(pid, None)
            if self._walk_end.pop(pid, None) is not None:
                self._walk_legs.pop(pid, None)
                self._persons_live -= 1
        self._track_jaywalkers()  # after the arrivals: an arrived person is no longer known to SUMO
        # A pair that keeps touching is one collision, not one per step.
        pairs = {(c.collider, c.victim) for c in ls.simulation.getCollisions()}
        self.collisions += len(pairs - self._colliding)
        self._colliding = pairs
        # Demand on whole seconds of SUMO time, so it barely depends on the step.
        if self._now_ms() // 1000 != before_ms // 1000:
            self._manage_demand()
        if self._anomalies is not None:
            self._anomalies.step((self._now_ms() - self._t0_ms) / 1000)

    def _rng(self, key: str) -> random.Random:
        return random.Random(f"{self.spec.seed}/{key}")

    def _random_route(self, rng: random.Random, vtype: str, start: str) -> list[str]:
        """The shortest route to a random road edge that makes no U-turn (only the U-turn
        anomaly uses those connections)."""
        for _ in range(20):
            target = rng.choice(self._road_edges)
            if target != start:
                edges = self._ls.simulation.findRoute(start, target, vType=vtype).edges
                if edges and not any(self._reverse_edge.get(a) == b for a, b in zip(edges, edges[1:])):
                    return list(edges)
        return []

    def _set_route(self, vid: str, edges: list[str]) -> None:
        """A new route from the vehicle's current edge on, extended from its end as usual."""
        self._ls.vehicle.setRoute(vid, edges)
        self._routes[vid] = list(edges)

    def add_named_vehicle(self, name: str, vclass: str) -> str:
        """One more vehicle of class ``vclass`` (a VehicleClassSpec name) for a scene to
        follow by name, e.g. a bus a camera rides on. It enters at the next step and drives
        for ever like the others, outside its class's ``count``. Returns its SUMO id."""
        if self._closed:
            raise RuntimeError("this Traffic is closed")
        cls = self.spec.vehicle_class(vclass)
        vid = f"named.{name}"
        if vid in self._class_of:
            raise ValueError(f"a vehicle named {name!r} is already in the traffic")
        if self._add_vehicle(cls, vid) is None:
            raise RuntimeError(f"no route for a {vclass!r} in this network")
        return vid

    def _add_vehicle(self, cls: VehicleClassSpec, vid: str | None = None) -> str | None:
        counted = vid is None
        if vid is None:
            vid = f"{cls.name}.{self._next_vehicle[cls.name]}"
            self._next_vehicle[cls.name] += 1
        rng = self._rng(f"{vid}/0")
        start = rng.choice(self._road_edges)
        route = self._random_route(rng, cls.name, start)
        if not route:
            return None
        length = self._edge_length_m[start]
        # SUMO's position is the front bumper: start with the whole vehicle on the edge.
        depart_pos = rng.uniform(min(cls.length_m, length), length)
        self._ls.route.add(f"{vid}/0", route)
        self._ls.vehicle.add(
            vid, f"{vid}/0", typeID=cls.name, depart="now", departLane="best",
            departPos=f"{depart_pos:.2f}", departSpeed="max",
        )
        self._ls.vehicle.setSpeedFactor(vid, _speed_factor(rng, cls.speed_factor, cls.speed_dev))
        self._class_of[vid] = cls
        self._routes[vid] = route
        self._legs[vid] = 1
        if counted:
            self._live[cls.name] += 1
        else:
            self._uncounted.add(vid)
        return vid

    def _extend_route(self, vid: str) -> None:
        route, idx = self._routes[vid], self._ls.vehicle.getRouteIndex(vid)
        if len(route) - idx > 2:
            return
        # Extended while on its second-to-last edge, so it picks the lane for its next turn in time.
        more = self._random_route(self._rng(f"{vid}/{self._legs[vid]}"), self._class_of[vid].name, route[-1])
        self._legs[vid] += 1
        if more:
            new = route[idx:] + more[1:]
            try:
                self._ls.vehicle.setRoute(vid, new)
            except self._ls.TraCIException:
                return
            self._routes[vid] = new

    def _add_person(self) -> None:
        pid = f"person.{self._next_person}"
        self._next_person += 1
        rng = self._rng(f"{pid}/0")
        edge = rng.choice(self._walk_edges)
        ptype = _PEDESTRIAN_TYPE
        # Its own stream, so the probability leaves everyone's walks as they were.
        if self.spec.jaywalk_probability > 0 and self._rng(f"{pid}/jaywalks").random() < self.spec.jaywalk_probability:
            from mss_server.world.anomalies import jaywalker_type

            ptype = jaywalker_type(self._ls, _PEDESTRIAN_TYPE)
            self._jaywalkers.add(pid)
        self._ls.person.add(pid, edge, rng.uniform(0, self._edge_length_m[edge]), typeID=ptype)
        # Walkers differ by ±10 % around SUMO's 1.39 m/s, like drivers around the speed limit.
        self._ls.person.setSpeedFactor(pid, _speed_factor(rng, 1.0, 0.1))
        self._walk_end[pid] = edge
        self._walk_legs[pid] = 1
        self._persons_live += 1
        # Two walks queued, so a person never stands at the end of its last one.
        self._extend_walk(pid)
        self._extend_walk(pid)

    def _extend_walk(self, pid: str) -> None:
        rng = self._rng(f"{pid}/{self._walk_legs[pid]}")
        self._walk_legs[pid] += 1
        start = self._walk_end[pid]
        for _ in range(20):
            target = rng.choice(self._walk_edges)
            if target == start:
                continue
            stages = self._ls.simulation.findIntermodalRoute(start, target, pType=_PEDESTRIAN_TYPE)
            edges = [e for stage in stages for e in stage.edges]
            if edges:
                self._ls.person.appendWalkingStage(pid, edges, rng.uniform(0, self._edge_length_m[target]))
                self._walk_end[pid] = target
                return

    def _manage_demand(self) -> None:
        ls = self._ls
        for vid in ls.vehicle.getIDList():
            if vid in self._routes:
                self._extend_route(vid)
        for pid in ls.person.getIDList():
            if pid in self._walk_end and ls.person.getRemainingStages(pid) < 2:
                self._extend_walk(pid)
        for cls in self.spec.vehicles:
            while self._live[cls.name] < cls.count and self._add_vehicle(cls) is not None:
                pass
        while self._persons_live < self.spec.pedestrians:
            self._add_person()

    def _track_jaywalkers(self) -> None:
        """Per SUMO step: the crossing each jaywalker is on and whether it showed them red
        when they stepped onto it (a light turning red behind them does not count)."""
        ls = self._ls
        for pid in self._jaywalkers:
            road = ls.person.getRoadID(pid)
            if road not in self._crossings:
                self._crossing_entry.pop(pid, None)
            elif self._crossing_entry.get(pid, ("",))[0] != road:
                tl, link = self._crossings[road]
                self._crossing_entry[pid] = (road, ls.trafficlight.getRedYellowGreenState(tl)[link] in "rs")

    def _snapshot(self) -> _Snapshot:
        now = self._now_ms()
        if self._cur is None or self._cur.time_ms != now:
            self._cur = self._read(now)
        return self._cur

    def _read(self, now_ms: int) -> _Snapshot:
        # Plain getters: measured faster in libsumo than subscriptions (no result maps).
        ls = self._ls
        vehicles: dict[str, VehicleState] = {}
        for vid in ls.vehicle.getIDList():
            x, y, z = ls.vehicle.getPosition3D(vid)
            if x == _INVALID:  # off the network (teleporting)
                continue
            cls = self._class_of[vid]
            yaw = _yaw_from_sumo_angle(ls.vehicle.getAngle(vid))
            # SUMO places a vehicle by the middle of its front bumper.
            half = cls.length_m / 2
            centre = _readonly(np.array([x - half * math.cos(yaw), y - half * math.sin(yaw), z]))
            signals = ls.vehicle.getSignals(vid)
            left, right = bool(signals & _BLINKER_LEFT), bool(signals & _BLINKER_RIGHT)
            vehicles[vid] = VehicleState(
                id=vid, vclass=cls.name, class_name=cls.class_name, template=cls.template,
                position_m=centre, yaw_rad=yaw, speed_mps=ls.vehicle.getSpeed(vid), lane_id=ls.vehicle.getLaneID(vid),
                length_m=cls.length_m, width_m=cls.width_m,
                braking=bool(signals & _BRAKE_LIGHT), blinker=int(left) - int(right),
                odometer_m=max(0.0, ls.vehicle.getDistance(vid)), yaw_rate_rps=self._turning.get(vid, (0.0, 0.0))[1],
                anomaly=self._anomalies.active.get(vid, "") if self._anomalies is not None else "",
            )
        persons: dict[str, PersonState] = {}
        for pid in ls.person.getIDList():
            x, y, z = ls.person.getPosition3D(pid)
            if x == _INVALID:
                continue
            yaw = _yaw_from_sumo_angle(ls.person.getAngle(pid))
            # Like vehicles, a person is placed by its front.
            centre = _readonly(np.array([x - self._person_half_m * math.cos(yaw), y - self._person_half_m * math.sin(yaw), z]))
            anomaly = self._anomalies.active.get(pid, "") if self._anomalies is not None else ""
            persons[pid] = PersonState(pid, centre, yaw, ls.person.getSpeed(pid), ls.person.getLaneID(pid), self._walked.get(pid, 0.0),
                                       anomaly=anomaly or ("jaywalker" if self._crossing_entry.get(pid, ("", False))[1] else ""))
        signals = {tl: ls.trafficlight.getRedYellowGreenState(tl) for tl in self._tl_ids}
        return _Snapshot(now_ms, vehicles, persons, signals)

    # ----------------------------------------------------------------- lifetime

    def close(self) -> None:
        global _open_traffic
        if getattr(self, "_closed", True):
            return
        self._closed = True
        try:
            self._ls.close()
        finally:
            if _open_traffic is self:
                _open_traffic = None

    def __enter__(self) -> "Traffic":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
