"""World state at any simulation time, for every entity of a scene."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mss_server.world.kinematics import PathFollower, SplineFollower
from scenes import people
from scenes.people import gait
from scenes.spec import PathMotion, SceneEntity, SceneSpec, SplineMotion
from scenes.traffic_spec import KERB_HEIGHT_M
from scenes.vehicles import SADDLES, WheelRig, wheel_rig


@dataclass(frozen=True)
class EntityState:
    name: str
    instance_id: int
    class_name: str
    world_from_entity: np.ndarray  # 4×4; entity frame x forward, y left, z up
    velocity_mps: np.ndarray  # (3,) in the world
    template: str = ""  # the 3-D model that draws it (a scene template, or the entity's own parts)
    joints: dict[str, float] = field(default_factory=dict)  # joint name → angle in radians
    lane_id: str = ""  # SUMO lane of a vehicle or pedestrian (for lane-change, overtake, crossing events)
    lamps: frozenset[str] = frozenset()  # a vehicle's lamps lit now: "brake", "indicator_left", "indicator_right"
    anomaly: str = ""  # the scripted anomaly it is in now (a scenario's; docs/scenarios.md), "" none

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "instance_id": self.instance_id,
            "class_name": self.class_name,
            "world_from_entity": self.world_from_entity.tolist(),
            "velocity_mps": self.velocity_mps.tolist(),
        }


@dataclass(frozen=True)
class WorldState:
    tick: int
    sim_time_s: float
    entities: dict[str, EntityState]
    # Traffic-light states: signal id → SUMO state string (one character per link).
    signals: dict[str, str] = field(default_factory=dict)
    # World events (lane changes, overtakes, crossings) since the previous state served.
    events: tuple = ()


BLINK_HZ = 1.5  # indicators flash at 90 a minute (UN R48: 60–120), lit the first half of each period
MAX_STEER_RAD = 0.6


def vehicle_joints(rig: WheelRig | None, odometer_m: float, yaw_rate_rps: float, speed_mps: float) -> dict[str, float]:
    """Wheel angles: every wheel rolled by the distance driven, the steered ones turned to the
    bicycle-model angle atan(wheelbase · yaw rate / speed) of the vehicle's turn."""
    if rig is None:
        return {}
    steer = math.atan(rig.wheelbase_m * yaw_rate_rps / max(speed_mps, 1.0))
    joints = dict.fromkeys(rig.spin, odometer_m / rig.radius_m)
    joints.update(dict.fromkeys(rig.steer, max(-MAX_STEER_RAD, min(MAX_STEER_RAD, steer))))
    return joints


def vehicle_lamps(braking: bool, blinker: int, sim_time_s: float) -> frozenset[str]:
    """The lamps lit: brake lights while braking, an indicator in the on half of its flash."""
    lit = {"brake"} if braking else set()
    if blinker and (sim_time_s * BLINK_HZ) % 1.0 < 0.5:
        lit.add("indicator_left" if blinker > 0 else "indicator_right")
    return frozenset(lit)


def _yaw_pose(position: np.ndarray, yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    x, y, z = position
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]])


def _yaw_poses(states: list, lifts_m: list[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Poses (N×4×4) and velocities (N×3) of simulator states (vehicles, walkers: anything with
    position_m, yaw_rad and speed_mps), each raised by its lift, in a few array operations: one
    4×4 per entity cost more than the rest of the world's bookkeeping."""
    n = len(states)
    yaw = np.fromiter((st.yaw_rad for st in states), float, n)
    speed = np.fromiter((st.speed_mps for st in states), float, n)
    c, s = np.cos(yaw), np.sin(yaw)
    poses = np.zeros((n, 4, 4))
    poses[:, 0, 0], poses[:, 0, 1], poses[:, 1, 0], poses[:, 1, 1] = c, -s, s, c
    poses[:, 2, 2] = poses[:, 3, 3] = 1.0
    poses[:, :3, 3] = np.array([st.position_m for st in states], dtype=float).reshape(n, 3)
    if lifts_m is not None:
        poses[:, 2, 3] += np.asarray(lifts_m, dtype=float)
    velocities = np.zeros((n, 3))
    velocities[:, 0], velocities[:, 1] = c * speed, s * speed
    return poses, velocities


class InstanceIds:
    """Instance ids for entities that come and go: a new id per new entity, never reused,
    above every id the scene fixes, in the order they appear (so deterministic)."""

    def __init__(self, first: int) -> None:
        self._next = first
        self._ids: dict[str, int] = {}

    def of(self, key: str) -> int:
        if key not in self._ids:
            self._ids[key] = self._next
            self._next += 1
        return self._ids[key]


class World:
    """The entities of a scene on the simulation clock: scripted motions (closed form),
    and the scene's traffic (SUMO) and crowd (JuPedSim) when it has them — a scene without
    them never imports those simulators. Deterministic for a scene; time moves forward."""

    def __init__(self, spec: SceneSpec) -> None:
        self.spec = spec
        self._entities: list[tuple[SceneEntity, PathFollower | SplineFollower | None]] = [
            (e, _follower(e)) for e in spec.entities if not _driven_by_traffic(e)
        ]
        fixed = [o.instance_id for o in spec.objects] + [e.instance_id for e in spec.entities] + [spec.signal_lamps_instance_id or 0]
        self._ids = InstanceIds(max(fixed, default=0) + 1)
        self._traffic = self._crowd = None
        self._looks: dict[str, _Look] = {}  # walker name → their identity's model name and legs
        self._rider_posture: dict[str, tuple[float, float, float]] = {}  # a two-wheeler rider's lean and arms (gait.reach)
        # Identities of walkers are seeded by the scene's simulators' seeds: another seed, other people.
        self._people_seed = (spec.crowd.seed if spec.crowd is not None else 0) * 1_000_003 + (spec.traffic.seed if spec.traffic is not None else 0)
        self._named_vehicles: dict[str, str] = {}  # SUMO vehicle id → scene entity name
        self._seats = {seat.goal: seat for seat in spec.crowd.seats} if spec.crowd is not None else {}  # goal → its bench
        self._rigs = {t.name: wheel_rig(t) for t in spec.templates}  # which joints turn each template's wheels
        if spec.traffic is not None:
            from mss_server.world.traffic import Traffic, build_network

            named = {e.name: e.motion.vehicle_class for e in spec.entities if _driven_by_traffic(e)}
            self._traffic = Traffic(spec.traffic, build_network(spec.traffic), named_vehicles=named)
            self._named_vehicles = {f"named.{name}": name for name in named}
        if spec.crowd is not None:
            from mss_server.world.crowd import Crowd

            self._crowd = Crowd(spec.crowd)

    @property
    def crossing_lane_ids(self) -> frozenset[str]:
        """The traffic network's pedestrian crossings (empty without traffic)."""
        return self._traffic.crossing_lane_ids if self._traffic is not None else frozenset()

    def close(self) -> None:
        if self._traffic is not None:
            self._traffic.close()
            self._traffic = None

    def state_at(self, tick: int, sim_time_s: float) -> WorldState:
        states = {}
        for entity, follower in self._entities:
            if follower is None:
                pose = _yaw_pose(np.asarray(entity.position_m, dtype=float), math.radians(entity.yaw_deg))
                velocity = np.zeros(3)
            else:
                position, yaw, velocity = follower.state(sim_time_s)
                pose = _yaw_pose(position, yaw)
            template, joints = entity.template or entity.name, {}
            if template == people.PERSON_TEMPLATE:  # a scripted walker: a person of its own
                speed = float(np.linalg.norm(velocity))
                template, joints = self._person_look(entity.name, speed * sim_time_s, speed)
            states[entity.name] = EntityState(entity.name, entity.instance_id, entity.class_name, pose, velocity,
                                              template=template, joints=joints)
        signals: dict[str, str] = {}
        if self._traffic is not None:
            traffic = self._traffic.state_at(sim_time_s)
            signals = dict(traffic.signals)
            by_name = {e.name: e for e in self.spec.entities}
            poses, velocities = _yaw_poses(traffic.vehicles)
            for v, pose, velocity in zip(traffic.vehicles, poses, velocities):
                named = self._named_vehicles.get(v.id)
                name = named or f"vehicle.{v.id}"
                iid = by_name[named].instance_id if named else self._ids.of(name)
                states[name] = EntityState(name, iid, v.class_name, pose, velocity, template=v.template,
                                           joints=vehicle_joints(self._rigs.get(v.template), v.odometer_m, v.yaw_rate_rps, v.speed_mps),
                                           lane_id=v.lane_id, lamps=vehicle_lamps(v.braking, v.blinker, sim_time_s), anomaly=v.anomaly)
                saddle = SADDLES.get(v.template)
                if saddle is not None:
                    states[f"{name}.rider"] = self._rider(f"{name}.rider", states[name], saddle, v.odometer_m)
            walkers = [(f"pedestrian.{person.id}", person, KERB_HEIGHT_M) for person in traffic.persons]
        else:
            walkers = []
        if self._crowd is not None:
            walkers += [(f"person.{person.id}", person, 0.0) for person in self._crowd.state_at(sim_time_s)]
        states.update(self._pedestrians(walkers))
        return WorldState(tick=tick, sim_time_s=sim_time_s, entities=states, signals=signals)

    def _pedestrians(self, walkers: list[tuple[str, object, float]]) -> dict[str, EntityState]:
        """Walkers of the crowd and the traffic as people. Who they are follows from their
        name; their gait from the distance they walked (summed per simulator step, so the
        same whichever instants are asked for), all walkers' in one vectorised call."""
        if not walkers:
            return {}
        looks = [self._look(name) for name, _, _ in walkers]
        names, angles = gait.walk_many([2 * math.pi * p.walked_m / look.stride_m for (_, p, _), look in zip(walkers, looks)],
                                       [p.speed_mps for _, p, _ in walkers], [look.legs for look in looks],
                                       [look.pull_suitcase for look in looks], [look.phone for look in looks])
        poses, velocity = _yaw_poses([p for _, p, _ in walkers], [lift for _, _, lift in walkers])
        out = {}
        for (name, person, _), look, row, pose, v in zip(walkers, looks, angles.tolist(), poses, velocity):
            joints = dict(zip(names, row))
            anomaly = getattr(person, "anomaly", "")
            if anomaly == "falls":
                pose, joints = _fallen(pose, joints, look, gait.fall_fraction(person.anomaly_elapsed_s, person.anomaly_duration_s))
            elif getattr(person, "linger_goal", "") in self._seats:
                seat = self._seats[person.linger_goal]
                pose, joints = _seated(pose, joints, look, seat, gait.sit_fraction(person.linger_elapsed_s, person.linger_left_s))
            out[name] = EntityState(name, self._ids.of(name), "person", pose, v, template=look.template, joints=joints,
                                    lane_id=getattr(person, "lane_id", ""), anomaly=anomaly)
        return out

    def _rider(self, name: str, vehicle: EntityState, saddle, odometer_m: float) -> EntityState:
        """The person riding ``vehicle``: seated (``gait.riding``), the hips' centre on the
        saddle, facing as it does, moving with it. A person of their own (class person, an
        identity from their name, keypoints and attributes), like any walker."""
        look = self._look(name, rider_helmet=saddle.helmet)
        posture = self._rider_posture.get(name)
        if posture is None:  # once per rider: how their body reaches this handlebar
            hand = np.subtract(saddle.hand_m, saddle.hip_m)
            posture = self._rider_posture[name] = gait.reach(look.model.joint_positions, saddle.lean_deg, saddle.pedals, hand)
        lean_deg, shoulder, elbow = posture
        joints = gait.riding(odometer_m, lean_deg, saddle.pedals, (shoulder, elbow))
        posed = look.model.joint_positions(joints)
        hips = (posed["thigh_l"] + posed["thigh_r"]) / 2
        seat = np.eye(4)
        seat[:3, 3] = np.asarray(saddle.hip_m, float) - hips
        return EntityState(name, self._ids.of(name), "person", vehicle.world_from_entity @ seat, vehicle.velocity_mps.copy(),
                           template=look.template, joints=joints, lane_id=vehicle.lane_id)

    def _look(self, name: str, rider_helmet: str | None = None) -> "_Look":
        """A person's look; ``rider_helmet`` not None: a two-wheeler's rider (Saddle.helmet)."""
        look = self._looks.get(name)
        if look is None:
            identity = (people.identity_for(self._people_seed, name) if rider_helmet is None
                        else people.rider_identity(self._people_seed, name, rider_helmet))
            model = people.person_model(identity)
            look = self._looks[name] = _Look(people.template_name(identity), model.legs, gait.stride_m(model.legs),
                                             "suitcase" in model.identity.accessories, model.identity.phone_when_idle)
        return look

    def _person_look(self, name: str, walked_m: float, speed_mps: float) -> tuple[str, dict[str, float]]:
        look = self._look(name)
        joints = gait.walk(2 * math.pi * walked_m / look.stride_m, speed_mps, look.legs, pull_suitcase=look.pull_suitcase, phone=look.phone)
        return look.template, joints


_BUTTOCK_M = 0.09  # the seat's surface below the hip joint of someone sitting on it


def _seated(pose: np.ndarray, joints: dict[str, float], look: "_Look", seat, fraction: float) -> tuple[np.ndarray, dict[str, float]]:
    """Someone lingering at a goal with a seat, ``fraction`` of the way down onto it: moved from
    where JuPedSim holds them to their place on the seat, turned to face as it does, their hips
    lowered onto it (lifted for short legs, whose feet then hang) and their limbs seated."""
    if fraction <= 0.0:
        return pose, joints
    joints = gait.toward_pose(joints, gait.SEATED, fraction)
    model = look.model
    hip_z = float(model.joint_positions(joints)["thigh_l"][2])
    lift = max(0.0, seat.height_m + _BUTTOCK_M - hip_z) * fraction
    here, there = pose[:2, 3], np.asarray(seat.place_for(pose[:2, 3]))
    xy = here + fraction * (there - here)
    yaw_now = math.atan2(pose[1, 0], pose[0, 0])
    turn = math.remainder(math.radians(seat.facing_deg) - yaw_now, 2 * math.pi)
    return _yaw_pose(np.array([xy[0], xy[1], pose[2, 3] + lift]), yaw_now + fraction * turn), joints


def _fallen(pose: np.ndarray, joints: dict[str, float], look: "_Look", fraction: float) -> tuple[np.ndarray, dict[str, float]]:
    """A person ``fraction`` of the way down a fall forward: the limbs towards lying, the body
    pitched forward about the feet and lifted so that its lowest point touches the floor
    (the same posed mesh the renderer and the ground truth use)."""
    if fraction <= 0.0:
        return pose, joints
    joints = gait.toward_pose(joints, gait.LYING, fraction)
    pitch = fraction * math.pi / 2
    c, s = math.cos(pitch), math.sin(pitch)
    forward = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # +z (up) turns towards +x (ahead)
    model = look.model
    lowest = float((model.posed(joints) @ forward.T)[:, 2].min())
    tipped = np.eye(4)
    tipped[:3, :3] = forward
    tipped[2, 3] = -lowest
    return pose @ tipped, joints


@dataclass(frozen=True)
class _Look:
    """What the world needs of a walker's identity: their model's name and their legs."""

    template: str
    legs: gait.Legs
    stride_m: float
    pull_suitcase: bool
    phone: bool

    @property
    def model(self) -> "people.PersonModel":
        """The identity's body (cached by scenes.people)."""
        return people.person_model(people.identity_from_template(self.template))


def _follower(entity: SceneEntity):
    if isinstance(entity.motion, PathMotion):
        return PathFollower(entity.motion)
    if isinstance(entity.motion, SplineMotion):
        return SplineFollower(entity.motion)
    return None


def _driven_by_traffic(entity: SceneEntity) -> bool:
    return entity.motion is not None and entity.motion.kind == "traffic"


def state_at_once(spec: SceneSpec, sim_time_s: float = 0.0) -> WorldState:
    """The world of ``spec`` at one instant, its simulators closed again (for one-off
    renders and benchmarks; a server keeps its World)."""
    world = World(spec)
    try:
        return world.state_at(0, sim_time_s)
    finally:
        world.close()
