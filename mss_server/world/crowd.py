"""People walking through a hall: JuPedSim's collision-free speed model behind a clock.

:class:`Crowd` builds a JuPedSim simulation from a :class:`~scenes.crowd_spec.CrowdSpec`.
Every person appears at a random entrance, walks to one to three random goals and lingers
at each, then walks to a random exit and is removed; arrivals keep the head-count near
``spec.agents``. The crowd is simulated for ``spec.warmup_s`` before t = 0, so the hall is
already busy when the clock starts.

JuPedSim steps with a fixed ``spec.step_s``; :meth:`Crowd.state_at` interpolates linearly
between the two steps around the asked time, so a pose at a step time is exactly JuPedSim's.
The clock only moves forward. Everything is deterministic for a given spec: each person's
visit (goals, exit, speed, lingering times) and their candidate spots to appear come from
generators seeded by ``spec.seed`` and the person's number, and JuPedSim is deterministic
for the same inputs. A person's plan therefore does not change with the step size; only
where the crowd takes them does (see benchmarks/crowd_step_study.py).

Why the collision-free speed model (Tordeux et al. 2016): it is first order (no
acceleration state to blow up), built so that discs do not interpenetrate, and the fastest
of JuPedSim's models; the social-force and centrifugal-force models are second order, need
their forces tuned and let discs overlap under pressure.
"""

from __future__ import annotations

import heapq
import math
import random
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import jupedsim as jps
import numpy as np
import shapely
from shapely.geometry import Polygon

from scenes.crowd_spec import AGAINST_FLOW_M, CrowdSpec, Queue, exit_polygon, free_floor, standing_region

# One gait cycle (left step + right step) of an adult at normal speed.
GAIT_CYCLE_M = 1.4
# Below this the direction of a step is mostly noise from neighbours' nudges.
HEADING_MIN_SPEED_MPS = 0.1
# How often the head-count is topped up; arrivals wait while the entrances are crowded.
ARRIVAL_INTERVAL_S = 0.2
# Extra gap, beyond touching, between a newly placed person and anyone already there.
SPAWN_GAP_M = 0.1
SPAWN_TRIES = 25
# Rounds of SPAWN_TRIES candidates for one of the first people before the hall counts as full.
FIRST_PLACEMENT_ROUNDS = 20
# A goal is reached within this distance of the spot a person picked in it; people then
# stand where they are, so the goal fills from its edge rather than piling on one point.
GOAL_REACH_M = 0.5
QUEUE_HEAD_REACH_M = 0.3  # the person at the head of a line is served once this close to its head point
# Spots per goal that people pick from, spread over the goal with this spacing at least.
GOAL_SPOTS_MAX = 24
GOAL_SPOT_SPACING_M = 0.8
_TIME_EPS_S = 1e-9
GROUP_SPREAD_M = 1.5  # the first people of a group stand this close to its first member


class CrowdSimulationError(RuntimeError):
    """JuPedSim failed during a step (an agent was pushed out of the walkable area)."""


@dataclass(frozen=True)
class PersonState:
    id: str  # stable for the person's whole stay, never reused
    position_m: np.ndarray  # (3,), on the floor: z = 0
    yaw_rad: float  # facing = direction of motion, counter-clockwise from +X, in (-π, π]
    speed_mps: float
    walk_phase_rad: float  # 2π per GAIT_CYCLE_M walked, in [0, 2π)
    walked_m: float = 0.0  # distance walked since arrival (each body's gait sets its own stride from it)
    anomaly: str = ""  # the scripted anomaly they are in now (CrowdAnomaly.type), "" none
    anomaly_elapsed_s: float = 0.0  # since it began
    anomaly_duration_s: float = 0.0  # its whole window
    linger_goal: str = ""  # the goal they stand (or sit) at now, "" when not lingering
    linger_elapsed_s: float = 0.0
    linger_left_s: float = 0.0

    def to_json(self) -> dict:
        return {
            "id": self.id,
            "position_m": self.position_m.tolist(),
            "yaw_rad": self.yaw_rad,
            "speed_mps": self.speed_mps,
            "walk_phase_rad": self.walk_phase_rad,
        }


@dataclass(frozen=True)
class CrowdEvent:
    t_s: float  # on the crowd's clock (negative during the warm-up)
    person: str
    kind: Literal["enter", "goal", "exit"]
    area: str  # the entrance, goal or exit ("spread" for the first people, placed anywhere)


@dataclass(frozen=True)
class CrowdStats:
    people: int  # in the hall now
    waiting_to_enter: int  # short of spec.agents: not yet replaced, or their entrance is crowded
    entered: int  # arrivals at entrances, first people included
    goal_visits: int
    exited: int
    max_overlap_m: float  # deepest interpenetration of two discs, any step so far
    max_overlap_at_s: float
    overlap_steps: int  # steps with any two discs overlapping by more than 1 mm
    max_wall_overlap_m: float  # deepest a disc reached into a wall or obstacle


@dataclass
class _Plan:
    stages: list[int]  # goal spots, then the exit
    v0_mps: float
    linger_s: list[float]  # at each goal
    entrance: int
    yaw_rad: float  # facing before their first step


@dataclass
class _Person:
    name: str
    v0_mps: float
    stage: int  # the stage JuPedSim has them walk to now
    linger_s: deque[float]  # at the goals still ahead
    lingering: bool = False
    route: list[int] = field(default_factory=list)  # the stages still ahead, the one they walk to first
    linger_window: tuple[str, float, float] | None = None  # (goal, from_s, until_s) while lingering


@dataclass
class _Queue:
    spec: "Queue"
    stage: object  # JuPedSim's NotifiableQueueStage
    rng: random.Random  # service times, per queue: they do not depend on anyone else's draws
    head: int | None = None  # the agent at the head of the line
    served_from_s: float | None = None  # when the head reached the counter
    service_s: float = 0.0
    served: int = 0


@dataclass
class _Frame:
    """The last JuPedSim step: each person's pose at its start (t0) and end (t1)."""

    t0: float
    t1: float
    jids: list[int]
    names: list[str]
    p0: np.ndarray  # (n, 2)
    p1: np.ndarray
    yaw0: np.ndarray
    yaw1: np.ndarray
    speed: np.ndarray  # over the step, so it matches the interpolated motion
    dist0: np.ndarray  # distance walked since arrival
    dist1: np.ndarray


def _wrap_pi(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def walkable_geometry(spec: CrowdSpec) -> Polygon:
    """The floor people can walk on: ``walkable_m`` minus the obstacles, one polygon.
    ValueError when the obstacles split it (a validated spec never does)."""
    return free_floor(spec.walkable_m, spec.obstacles)


def disc_overlaps(points: np.ndarray, radius_m: float) -> np.ndarray:
    """2r − d for every pair of discs of radius ``radius_m`` closer than 2r (d their
    centres' distance), by hashing the centres into cells 2r wide."""
    n = len(points)
    if n < 2:
        return np.zeros(0)
    cell = 2.0 * radius_m
    if n <= 128:
        # Few people: all pairs at once is cheaper than hashing.
        i, j = np.triu_indices(n, 1)
        d = np.hypot(*(points[i] - points[j]).T)
        return cell - d[d < cell]
    c = np.floor(points / cell).astype(np.int64)
    c -= c.min(axis=0)
    span = int(c[:, 1].max()) + 3
    key = c[:, 0] * span + c[:, 1] + 1
    order = np.argsort(key, kind="stable")
    ks, ps = key[order], points[order]
    out = []
    # Half the 3×3 neighbourhood, so each pair is seen once.
    for dx, dy in ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1)):
        target = ks + dx * span + dy
        lo = np.searchsorted(ks, target, "left")
        hi = np.searchsorted(ks, target, "right")
        counts = hi - lo
        total = int(counts.sum())
        if total == 0:
            continue
        i = np.repeat(np.arange(n), counts)
        j = lo[i] + np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        if dx == 0 and dy == 0:
            keep = j > i
            i, j = i[keep], j[keep]
        d = np.hypot(*(ps[i] - ps[j]).T)
        out.append(cell - d[d < cell])
    return np.concatenate(out) if out else np.zeros(0)


class _Sampler:
    """Uniform random points in a polygon, by rejection from its bounding box."""

    def __init__(self, poly: Polygon) -> None:
        self.poly = poly
        shapely.prepare(poly)
        self.bounds = poly.bounds

    def point(self, rng: random.Random, max_tries: int = 1000) -> tuple[float, float] | None:
        x0, y0, x1, y1 = self.bounds
        for _ in range(max_tries):
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
            if shapely.contains_xy(self.poly, x, y):
                return x, y
        return None


class Crowd:
    """The crowd of ``spec`` on the simulation clock (seconds, from 0 after the warm-up).

    ``state_at(t)`` gives everyone's pose at t; ``stats()`` the head-count, arrivals, goal
    visits, departures and the measured disc overlaps; ``events`` what happened, in order.
    """

    def __init__(self, spec: CrowdSpec) -> None:
        self.spec = spec
        # Only for laying out the goals' spots; each person's visit and where they appear
        # come from generators of their own (_plan, _free_spot).
        self._rng = random.Random(spec.seed)
        self.walkable = walkable_geometry(spec)
        self._dt = spec.step_s
        self._sim = jps.Simulation(model=jps.CollisionFreeSpeedModel(), geometry=self.walkable, dt=spec.step_s)
        # JuPedSim's own time starts at 0 at the start of the warm-up.
        self._warmup_steps = math.ceil(spec.warmup_s / spec.step_s - 1e-9)
        self._arrival_every = max(1, round(ARRIVAL_INTERVAL_S / spec.step_s))
        self._boundary = self.walkable.boundary
        shapely.prepare(self._boundary)

        self._stage_area: dict[int, str] = {}
        self._goal_spots: list[list[int]] = []
        self._exit_stages: list[int] = []
        self._exit_points: dict[int, tuple[float, float]] = {}
        self._entrances: list[tuple[str, _Sampler]] = []
        self._everywhere: _Sampler | None = None
        self._queues: dict[int, _Queue] = {}  # queue stage → its line and who is being served
        self._build_stages()

        self._people: dict[int, _Person] = {}
        self._lingering: list[tuple[int, int, int]] = []  # (release step, seq, jid)
        self._linger_seq = 0
        self._next_person = 0
        self._place_attempts: dict[int, int] = {}
        self._spawned: dict[int, tuple[float, float, float]] = {}  # jid → (x, y, yaw) this step
        self._entered = self._exited = self._goal_visits = 0
        self._max_overlap_m = 0.0
        self._max_overlap_at_s = 0.0
        self._overlap_steps = 0
        self._max_wall_overlap_m = 0.0
        # The latest arrivals, goal visits and departures; bounded for long runs.
        self.events: deque[CrowdEvent] = deque(maxlen=100_000)
        self._requested_s = -math.inf
        # Scripted anomalies: [spec, person name | None, start, end, saved v0], and who is in one now.
        self._anomaly_runs = [[a, None, None, None, 0.0] for a in sorted(spec.anomalies, key=lambda a: a.start_s)]
        self.anomaly_active: dict[str, str] = {}
        self._anomaly_window: dict[str, tuple[float, float]] = {}  # person → (start_s, duration_s) of their anomaly

        self._group_of: list[int] = []  # person → their group's first member
        self._group_rng = random.Random(f"{spec.seed}/groups")
        self._placed_at: dict[int, tuple[float, float]] = {}  # first people: where each group's first member stands
        self._place_first_people()
        self._frame = self._still_frame()
        for _ in range(self._warmup_steps):
            self._step()
        self._requested_s = 0.0

    # -- construction --------------------------------------------------------------------

    def _build_stages(self) -> None:
        spec = self.spec
        if not (spec.entrances or spec.exits or spec.goals):
            return
        regions = standing_region(self.walkable, spec.radius_m)
        areas = [a.polygon() for a in (*spec.entrances, *spec.exits, *spec.goals)]
        # The validated spec guarantees one piece reaches every area; people live there.
        home = next(r for r in regions if all(r.intersects(a) for a in areas))
        self._everywhere = _Sampler(home)
        for a in spec.entrances:
            self._entrances.append((a.name, _Sampler(_largest(home.intersection(a.polygon())))))
        for a in spec.exits:
            piece = exit_polygon(a, self.walkable)
            stage = self._sim.add_exit_stage(piece)
            self._exit_points[stage] = (piece.centroid.x, piece.centroid.y)
            self._exit_stages.append(stage)
            self._stage_area[stage] = a.name
        queue_of = {q.goal: q for q in spec.queues}
        for a in spec.goals:
            if a.name in queue_of:  # one queue stage: its visitors line up on its waiting points
                q = queue_of[a.name]
                stage = self._sim.add_queue_stage(q.points())
                self._stage_area[stage] = a.name
                self._queues[stage] = _Queue(q, self._sim.get_stage(stage), random.Random(f"{spec.seed}/queue/{a.name}"))
                self._goal_spots.append([stage])
                continue
            region = home.intersection(a.polygon())
            sampler = _Sampler(_largest(region))
            want = int(min(GOAL_SPOTS_MAX, max(1, region.area / GOAL_SPOT_SPACING_M**2)))
            spots: list[tuple[float, float]] = []
            for _ in range(want * 20):
                if len(spots) == want:
                    break
                p = sampler.point(self._rng)
                if p is not None and all(math.dist(p, q) >= GOAL_SPOT_SPACING_M for q in spots):
                    spots.append(p)
            if not spots:
                spots.append(sampler.point(self._rng) or _largest(region).representative_point().coords[0])
            stages = []
            for p in spots:
                stage = self._sim.add_waypoint_stage(p, GOAL_REACH_M)
                self._stage_area[stage] = a.name
                stages.append(stage)
            self._goal_spots.append(stages)

    def _leader(self, k: int) -> int:
        """The first member of person ``k``'s group (``k`` itself when alone)."""
        lo, hi = self.spec.group_size
        if hi == 1:
            return k
        while len(self._group_of) <= k:
            start = len(self._group_of)
            self._group_of += [start] * self._group_rng.randint(lo, hi)
        return self._group_of[k]

    def _plan(self, k: int, first: bool) -> _Plan:
        """Person ``k``'s visit. Drawn from their own generator, so it does not depend on
        what happened to anyone else (nor on the step size): only where and when they
        appear does."""
        spec = self.spec
        # A group's members draw their visit from its first member's generator: the same visit.
        rng = random.Random(f"{spec.seed}/person/{self._leader(k)}")
        lo, hi = spec.goals_per_person
        # The first people are part-way through their visit: some of their goals are done.
        n_goals = min(rng.randint(0 if first else lo, hi), len(self._goal_spots))
        goals = rng.sample(range(len(self._goal_spots)), n_goals)
        stages = [rng.choice(self._goal_spots[g]) for g in goals] + [rng.choice(self._exit_stages)]
        mean, sd = spec.desired_speed_mps, spec.desired_speed_sd_mps
        v0 = min(max(rng.gauss(mean, sd), mean - 3 * sd, 0.2), mean + 3 * sd)
        queued = {k for k, a in enumerate(spec.goals) if any(q.goal == a.name for q in spec.queues)}
        # At a queued goal the wait is the line and the service: no lingering after it.
        linger = [0.0 if g in queued else x for g, x in zip(goals, (rng.uniform(*spec.linger_s) for _ in goals))]
        entrance = rng.randrange(len(self._entrances))
        return _Plan(stages=stages, v0_mps=float(v0), linger_s=linger, entrance=entrance, yaw_rad=rng.uniform(-math.pi, math.pi))

    def _occupied(self) -> np.ndarray:
        placed = [(x, y) for x, y, _ in self._spawned.values()]
        return np.vstack([self._frame.p1, np.asarray(placed, dtype=float).reshape(-1, 2)])

    def _free_spot(self, sampler: _Sampler, occupied: np.ndarray, k: int) -> tuple[float, float] | None:
        """Where person ``k`` can appear now, clear of everyone, or None. The candidates are
        theirs alone, so the spot does not depend on others' placements; a new round of
        candidates after each failed try keeps a crowded entrance from being retried in vain."""
        attempt = self._place_attempts.get(k, 0)
        rng = random.Random(f"{self.spec.seed}/place/{k}/{attempt}")
        gap2 = (2 * self.spec.radius_m + SPAWN_GAP_M) ** 2
        for _ in range(SPAWN_TRIES):
            p = sampler.point(rng)
            if p is None:
                return None
            if len(occupied) == 0 or float(np.min(np.sum((occupied - p) ** 2, axis=1))) > gap2:
                self._place_attempts.pop(k, None)
                return p
        self._place_attempts[k] = attempt + 1
        return None

    def _queue_full(self, stage: int, joining: bool = False) -> bool:
        """A line with as many people in it or on their way to it as it has places (besides
        the one ``joining``, who JuPedSim counts already)."""
        q = self._queues.get(stage)
        return q is not None and q.stage.count_targeting() - joining >= q.spec.places

    def _journey(self, stages: list[int]) -> int:
        journey = jps.JourneyDescription(stages)
        for a, b in zip(stages, stages[1:]):
            journey.set_transition_for_stage(a, jps.Transition.create_fixed_transition(b))
        return self._sim.add_journey(journey)

    def _skip_full_queue(self, jid: int, person: _Person) -> None:
        """Someone about to walk to a line that is full goes on to their next goal instead
        (and does not come back): no crowd piles up behind its last place."""
        if len(person.route) > 1 and self._queue_full(person.route[0], joining=True):
            person.route.pop(0)
            person.linger_s.popleft()
            self._sim.switch_agent_journey(jid, self._journey(person.route), person.route[0])
            person.stage = person.route[0]

    def _add_person(self, xy: tuple[float, float], plan: _Plan, area: str) -> None:
        stages, linger = list(plan.stages), list(plan.linger_s)
        while len(stages) > 1 and self._queue_full(stages[0]):
            stages.pop(0)
            linger.pop(0)
        params = jps.CollisionFreeSpeedModelAgentParameters(
            position=xy,
            v0=plan.v0_mps,
            radius=self.spec.radius_m,
            journey_id=self._journey(stages),
            stage_id=stages[0],
        )
        jid = self._sim.add_agent(params)
        name = f"person-{self._next_person:05d}"
        self._next_person += 1
        self._people[jid] = _Person(name=name, v0_mps=plan.v0_mps, stage=stages[0], linger_s=deque(linger), route=stages)
        # A heading for the instant before their first step (JuPedSim has none yet); the
        # first step replaces it with the direction they set off in.
        self._spawned[jid] = (xy[0], xy[1], plan.yaw_rad)
        self._entered += 1
        self.events.append(CrowdEvent(self.time_s, name, "enter", area))

    def _place_first_people(self) -> None:
        spec = self.spec
        occupied = np.zeros((0, 2))
        failures = 0
        while len(self._people) < spec.agents:
            if spec.initial_placement == "spread":
                plan = self._plan(self._next_person, first=True)
                area, sampler = "spread", self._everywhere
                near = self._placed_at.get(self._leader(self._next_person))
                if near is not None:  # the rest of a group stand by its first member
                    around = self._everywhere.poly.intersection(shapely.Point(near).buffer(GROUP_SPREAD_M))
                    if isinstance(around, Polygon) and around.area > 0:
                        sampler = _Sampler(around)
            else:
                plan = self._plan(self._next_person, first=False)
                area, sampler = self._entrances[plan.entrance]
            xy = self._free_spot(sampler, occupied, self._next_person)
            if xy is None:
                failures += 1
                if failures == FIRST_PLACEMENT_ROUNDS:
                    return  # the hall is full; the others arrive through the entrances later
                continue  # the same person, with fresh candidates
            failures = 0
            self._placed_at.setdefault(self._leader(self._next_person), xy)
            self._add_person(xy, plan, area)
            occupied = np.vstack([occupied, xy])

    def _still_frame(self) -> _Frame:
        jids = list(self._spawned)
        xy = np.array([self._spawned[j][:2] for j in jids], dtype=float).reshape(-1, 2)
        yaw = np.array([self._spawned[j][2] for j in jids], dtype=float)
        self._spawned.clear()
        t = self.time_s
        zeros = np.zeros(len(jids))
        return _Frame(t, t, jids, [self._people[j].name for j in jids], xy, xy.copy(), yaw, yaw.copy(), zeros, zeros, zeros.copy())

    # -- stepping --------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Time of JuPedSim's latest step on the crowd's clock."""
        return (self._sim.iteration_count() - self._warmup_steps) * self._dt

    def _top_up(self) -> None:
        missing = self.spec.agents - len(self._people)
        if missing <= 0 or not self._entrances:
            return
        occupied = self._occupied()
        for _ in range(missing):
            plan = self._plan(self._next_person, first=False)
            area, sampler = self._entrances[plan.entrance]
            xy = self._free_spot(sampler, occupied, self._next_person)
            if xy is None:
                return  # their entrance is crowded: they try again at the next arrival time
            self._add_person(xy, plan, area)
            occupied = np.vstack([occupied, xy])

    def _release_lingering(self) -> None:
        k = self._sim.iteration_count()
        while self._lingering and self._lingering[0][0] <= k:
            _, _, jid = heapq.heappop(self._lingering)
            person = self._people.get(jid)
            if person is not None:
                self._sim.agent(jid).model.v0 = person.v0_mps
                person.lingering = False
                person.linger_window = None

    def _serve_queues(self, t_s: float) -> None:
        """The person at the head of each line, once they stand at its head, is served for a
        time drawn from the queue's ``service_s``, then released (JuPedSim's ``pop``): they
        walk on to their next goal and the line moves up."""
        for q in self._queues.values():
            line = q.stage.enqueued()
            if not line:
                q.head = None
                continue
            head = line[0]
            if head != q.head:
                q.head, q.served_from_s = head, None
            if q.served_from_s is None:
                if math.dist(self._sim.agent(head).position, q.spec.head_m) <= QUEUE_HEAD_REACH_M:
                    q.served_from_s, q.service_s = t_s, q.rng.uniform(*q.spec.service_s)
            elif t_s - q.served_from_s >= q.service_s - _TIME_EPS_S:
                q.stage.pop(1)
                q.served += 1
                q.head, q.served_from_s = None, None

    def queue_lengths(self) -> dict[str, int]:
        """How many people stand in each goal's line now."""
        return {self._stage_area[stage]: q.stage.count_enqueued() for stage, q in self._queues.items()}

    def queue_lines(self) -> dict[str, dict]:
        """Each queued goal's line now: who stands in it, head first; how many walk to it or
        stand in it (``targeting``); how many it has served."""
        return {self._stage_area[stage]: {"people": [self._people[j].name for j in q.stage.enqueued() if j in self._people],
                                          "targeting": q.stage.count_targeting(), "served": q.served}
                for stage, q in self._queues.items()}

    def _step(self) -> None:
        if self._sim.iteration_count() % self._arrival_every == 0:
            self._top_up()
        self._release_lingering()
        if self._queues:
            self._serve_queues(self.time_s)
        if self._anomaly_runs and self.time_s >= -_TIME_EPS_S:
            self._run_anomalies(self.time_s)
        prev = self._frame
        t0 = self.time_s
        try:
            self._sim.iterate()
        except RuntimeError as e:
            raise CrowdSimulationError(
                f"JuPedSim failed in the step from t = {t0:.3f} s with step_s = {self._dt} s: {e}. "
                f"A smaller step_s keeps agents inside the walkable area"
            ) from e
        t1 = self.time_s
        agents = list(self._sim.agents())
        jids = [a.id for a in agents]
        p1 = np.array([a.position for a in agents], dtype=float).reshape(-1, 2)
        for a in agents:
            person = self._people[a.id]
            if person.stage != (stage := a.stage_id):
                self._reached(a, person, t1)
                person.stage = stage
                if person.route and person.route[0] != stage:
                    person.route.pop(0)  # the stage they reached
                if self._queues:
                    self._skip_full_queue(a.id, person)

        # Each person's pose at the start of this step: last step's end, or where they were placed.
        row = dict(zip(prev.jids, range(len(prev.jids))))
        rows = np.array([row.get(j, -1) for j in jids], dtype=np.int64)
        old = rows >= 0
        p0 = np.empty_like(p1)
        yaw0 = np.empty(len(jids))
        dist0 = np.zeros(len(jids))
        p0[old], yaw0[old], dist0[old] = prev.p1[rows[old]], prev.yaw1[rows[old]], prev.dist1[rows[old]]
        for i in np.flatnonzero(~old):
            x, y, yaw = self._spawned[jids[i]]
            ox, oy = agents[i].orientation  # where the model sent them off
            p0[i], yaw0[i] = (x, y), math.atan2(oy, ox) if (ox or oy) else yaw
        self._spawned.clear()

        d = p1 - p0
        step_m = np.hypot(d[:, 0], d[:, 1])
        speed = step_m / self._dt
        yaw1 = np.where(speed > HEADING_MIN_SPEED_MPS, np.arctan2(d[:, 1], d[:, 0]), yaw0)
        self._frame = _Frame(t0, t1, jids, [self._people[j].name for j in jids], p0, p1, yaw0, yaw1, speed, dist0, dist0 + step_m)
        self._measure(p1, t1)
        # JuPedSim lists as removed those who stepped into their exit in this step; they
        # are still there, inside the exit, and gone after the next step.
        for jid in self._sim.removed_agents():
            person = self._people.pop(jid)
            self._exited += 1
            self.events.append(CrowdEvent(t1, person.name, "exit", self._stage_area[person.stage]))

    def _run_anomalies(self, t_s: float) -> None:
        """Start and end the scripted anomalies through each agent's desired speed: a runner's
        is raised, a loiterer's set to 0; the model moves them (and everyone around) as ever."""
        by_name = {p.name: jid for jid, p in self._people.items()}
        for run in self._anomaly_runs:
            a, name, start, end, saved = run
            if start is not None and end is None:
                jid = by_name.get(name)
                if jid is None:  # they left the hall
                    run[3] = t_s
                    self.anomaly_active.pop(name, None)
                elif t_s >= start + a.duration_s - _TIME_EPS_S:
                    run[3] = t_s
                    self.anomaly_active.pop(name, None)
                    person = self._people[jid]
                    person.v0_mps = saved
                    if not person.lingering:
                        self._sim.agent(jid).model.v0 = saved
        walking = {n: v for n, v in zip(self._frame.names, self._frame.speed)}
        for run in self._anomaly_runs:
            a, name, start = run[0], run[1], run[2]
            if start is not None or t_s < a.start_s - _TIME_EPS_S:
                continue
            if a.person is not None:
                pick = a.person if a.person in by_name and a.person not in self.anomaly_active else None
            else:
                pick = next((n for n in sorted(by_name) if n not in self.anomaly_active and walking.get(n, 0.0) > 0.5
                             and not self._people[by_name[n]].lingering), None)
            if pick is None:
                continue
            jid = by_name[pick]
            person = self._people[jid]
            run[1], run[2], run[4] = pick, t_s, person.v0_mps
            self.anomaly_active[pick] = a.type
            self._anomaly_window[pick] = (t_s, a.duration_s)
            if a.type == "against_flow":
                self._turn_back(jid, person)
                continue
            person.v0_mps = a.speed_mps if a.type == "runs" else 0.0  # a faller stands still in JuPedSim, as a loiterer
            if not person.lingering:
                self._sim.agent(jid).model.v0 = person.v0_mps

    def _turn_back(self, jid: int, person: _Person) -> None:
        """Send ``jid`` to a spot behind them, then out by the nearest exit: a new journey."""
        agent = self._sim.agent(jid)
        x, y = agent.position
        row = self._frame.jids.index(jid)
        yaw = float(self._frame.yaw1[row])
        home = self._everywhere.poly
        back = None
        for d in (AGAINST_FLOW_M, AGAINST_FLOW_M * 2 / 3, AGAINST_FLOW_M / 3):
            bx, by = x - d * math.cos(yaw), y - d * math.sin(yaw)
            if shapely.contains_xy(home, bx, by):
                back = (bx, by)
                break
        exits = [(math.dist((x, y), self._exit_points[s]), s) for s in self._exit_stages]
        out = min(exits)[1]
        stages = ([self._sim.add_waypoint_stage(back, GOAL_REACH_M)] if back is not None else []) + [out]
        for s in stages[:-1]:
            self._stage_area[s] = "against_flow"
        self._sim.switch_agent_journey(jid, self._journey(stages), stages[0])
        person.stage = stages[0]
        person.route = list(stages)
        # The turn-back waypoint counts as a goal with no lingering, so _reached does not misread it.
        person.linger_s = deque([0.0] * (len(stages) - 1))

    def anomaly_log(self) -> list[dict]:
        """The scripted anomalies that started: type, person, start_s, end_s (None: still on)."""
        return [{"type": a.type, "person": name, "start_s": start, "end_s": end} for a, name, start, end, _ in self._anomaly_runs if start is not None]

    def _reached(self, agent, person: _Person, t_s: float) -> None:
        """JuPedSim moved ``person`` past the stage they were walking to."""
        area = self._stage_area[person.stage]
        if person.stage in self._exit_stages:
            return
        self._goal_visits += 1
        linger_s = person.linger_s.popleft()
        self.events.append(CrowdEvent(t_s, person.name, "goal", area))
        if linger_s <= 0 or self.anomaly_active.get(person.name) == "runs":
            return  # a runner runs on to their next goal
        # A desired speed of 0 makes the model hold them still while others walk around.
        agent.model.v0 = 0.0
        person.lingering = True
        release = self._sim.iteration_count() + max(1, round(linger_s / self._dt))
        person.linger_window = (area, t_s, t_s + (release - self._sim.iteration_count()) * self._dt)
        self._linger_seq += 1
        heapq.heappush(self._lingering, (release, self._linger_seq, agent.id))

    def _measure(self, p: np.ndarray, t_s: float) -> None:
        if len(p) == 0:
            return
        overlaps = disc_overlaps(p, self.spec.radius_m)
        if len(overlaps):
            worst = float(overlaps.max())
            if worst > 1e-3:
                self._overlap_steps += 1
            if worst > self._max_overlap_m:
                self._max_overlap_m, self._max_overlap_at_s = worst, t_s
        r = self.spec.radius_m
        near = shapely.dwithin(self._boundary, shapely.points(p), r)
        if near.any():
            wall = r - float(shapely.distance(self._boundary, shapely.points(p[near])).min())
            self._max_wall_overlap_m = max(self._max_wall_overlap_m, wall)

    # -- the clock ------------------------------------------------------------------------

    def advance_to(self, t_s: float) -> None:
        """Step JuPedSim until its time reaches or passes ``t_s``. Time only moves forward:
        a ``t_s`` before one already asked for is a ValueError."""
        if not math.isfinite(t_s):
            raise ValueError(f"time must be finite, got {t_s!r}")
        if t_s < self._requested_s - _TIME_EPS_S:
            raise ValueError(f"the crowd's clock only moves forward: asked for t = {t_s} s after t = {self._requested_s} s")
        self._requested_s = max(self._requested_s, t_s)
        while self.time_s < t_s - _TIME_EPS_S:
            self._step()

    def state_at(self, t_s: float) -> list[PersonState]:
        """Everyone in the hall at ``t_s``, interpolated between the JuPedSim steps around it."""
        self.advance_to(t_s)
        f = self._frame
        if t_s >= f.t1 - _TIME_EPS_S:
            p, yaw, dist = f.p1, f.yaw1, f.dist1
        else:
            w = (t_s - f.t0) / (f.t1 - f.t0)
            p = f.p0 + w * (f.p1 - f.p0)
            yaw = f.yaw0 + w * _wrap_pi(f.yaw1 - f.yaw0)
            dist = f.dist0 + w * (f.dist1 - f.dist0)
        yaw = _wrap_pi(yaw)
        phase = np.mod(2 * math.pi * dist / GAIT_CYCLE_M, 2 * math.pi)
        odd, window = self.anomaly_active, self._anomaly_window
        lingering = {pp.name: pp.linger_window for pp in self._people.values() if pp.linger_window is not None}
        out = []
        for name, (x, y), a, v, ph, d in zip(f.names, p, yaw, f.speed, phase, dist):
            kind = odd.get(name, "")
            start, duration = window.get(name, (t_s, 0.0)) if kind else (t_s, 0.0)
            goal, since, until = lingering.get(name, ("", t_s, t_s))
            out.append(PersonState(name, np.array([x, y, 0.0]), float(a), float(v), float(ph), float(d), kind,
                                   max(0.0, t_s - start), duration, goal, max(0.0, t_s - since), max(0.0, until - t_s)))
        return out

    # -- reporting ----------------------------------------------------------------------------

    @property
    def max_overlap_m(self) -> float:
        """Deepest interpenetration of two people's discs over every step so far, warm-up
        included (measured after each step, not hidden or corrected)."""
        return self._max_overlap_m

    def stats(self) -> CrowdStats:
        return CrowdStats(
            people=len(self._people),
            waiting_to_enter=max(0, self.spec.agents - len(self._people)),
            entered=self._entered,
            goal_visits=self._goal_visits,
            exited=self._exited,
            max_overlap_m=self._max_overlap_m,
            max_overlap_at_s=self._max_overlap_at_s,
            overlap_steps=self._overlap_steps,
            max_wall_overlap_m=self._max_wall_overlap_m,
        )

    def lingering(self) -> set[str]:
        """Who is standing at a goal now."""
        return {p.name for p in self._people.values() if p.lingering}

    def jupedsim_positions(self) -> dict[str, tuple[float, float]]:
        """Positions as JuPedSim holds them at its latest step (for checks and debugging)."""
        # By the last frame's names: those who just left are not people any more but are
        # still in JuPedSim until its next step.
        names = dict(zip(self._frame.jids, self._frame.names))
        return {names[a.id]: tuple(a.position) for a in self._sim.agents()}


def _largest(geom) -> Polygon:
    if isinstance(geom, Polygon):
        return geom
    polys = [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon)]
    return max(polys, key=lambda g: g.area)


__all__ = [
    "Crowd",
    "CrowdEvent",
    "CrowdSimulationError",
    "CrowdStats",
    "GAIT_CYCLE_M",
    "PersonState",
    "disc_overlaps",
    "walkable_geometry",
]
