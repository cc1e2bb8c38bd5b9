"""Declarative crowds: a hall's floor, its obstacles and the places people come, go and linger.

A :class:`CrowdSpec` is pure, validated data in world metres (Z up, x along the hall's long
side); :class:`mss_server.world.crowd.Crowd` turns it into a JuPedSim simulation. The
geometry is checked when the spec is built, so a spec that validates can be simulated:
every polygon is simple, the obstacles lie on the floor and leave it in one piece, and every
entrance, exit and goal has room for a person that can reach it from the others.
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

import numpy as np

import shapely
from pydantic import Field, field_validator, model_validator
from shapely.geometry import MultiPolygon, Point, Polygon
from shapely.validation import explain_validity

from scenes.spec import StrictModel

# Kept clear between a person's disc and a wall where people are placed or sent: JuPedSim
# refuses agents closer than their radius to a wall, and this leaves a little slack.
CLEARANCE_M = 0.05

# JuPedSim itself accepts any step (even a negative one) and fails mid-run when an agent
# jumps out of the walkable area; with the collision-free speed model that happened from
# 0.15 s on in our stress cases (a 0.8 m door, 400–1000 people in the EPS hall), while at
# 0.1 s discs already reached 0.17 m (of 0.2 m) into walls. So a step is accepted when no
# one moves more than their radius in it (largest_step_s), and never above MAX_STEP_S.
MAX_STEP_S = 0.1


def largest_step_s(desired_speed_mps: float, desired_speed_sd_mps: float, radius_m: float) -> float:
    """The largest step a crowd accepts: the fastest person (mean + 3 sd) covers one
    radius in it."""
    return min(MAX_STEP_S, radius_m / (desired_speed_mps + 3 * desired_speed_sd_mps))

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
Point2 = tuple[FiniteFloat, FiniteFloat]


def polygon_from_points(points: list[tuple[float, float]], what: str) -> Polygon:
    """A shapely polygon from an outline, or a ValueError that says what is wrong with it."""
    if len(points) < 3:
        raise ValueError(f"{what}: a polygon needs at least 3 points, got {len(points)}")
    poly = Polygon(points)
    if poly.convex_hull.area < 1e-6:
        raise ValueError(f"{what}: the polygon has no area (its points are collinear or repeated)")
    if not poly.is_valid:
        raise ValueError(f"{what}: not a simple polygon ({explain_validity(poly)})")
    return poly


def _pieces(geom) -> list[Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    if isinstance(geom, MultiPolygon):
        return list(geom.geoms)
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and g.area > 0]


def free_floor(walkable_m: list[tuple[float, float]], obstacles: list["Area"]) -> Polygon:
    """The walkable outline minus the obstacles; ValueError unless that is one polygon."""
    floor = polygon_from_points(walkable_m, "walkable_m")
    if not obstacles:
        return floor
    free = floor.difference(shapely.union_all([o.polygon() for o in obstacles]))
    # Slivers of a few mm² come from obstacles that touch the outline at a corner or along
    # an edge; they are not places anyone can stand.
    pieces = [p for p in _pieces(free) if p.area > 1e-6]
    if not pieces:
        raise ValueError("the obstacles cover the whole walkable area")
    if len(pieces) > 1:
        sizes = ", ".join(f"{p.area:.2f} m² around ({p.centroid.x:.2f}, {p.centroid.y:.2f})" for p in sorted(pieces, key=lambda p: -p.area))
        raise ValueError(f"the obstacles split the walkable area into {len(pieces)} disconnected pieces: {sizes}")
    return pieces[0]


def standing_region(free: Polygon, radius_m: float) -> list[Polygon]:
    """Where a person's centre may be with their disc clear of every wall, one polygon per
    connected piece, largest first. A passage narrower than the person's width splits it."""
    return sorted(_pieces(free.buffer(-(radius_m + CLEARANCE_M))), key=lambda p: -p.area)


class Area(StrictModel):
    """A named region of the floor plan."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,63}$")]
    polygon_m: Annotated[list[Point2], Field(min_length=3)]

    @model_validator(mode="after")
    def _simple(self) -> "Area":
        polygon_from_points(self.polygon_m, f"area {self.name!r}")
        return self

    def polygon(self) -> Polygon:
        return Polygon(self.polygon_m)


def box(name: str, x0: float, y0: float, x1: float, y1: float) -> Area:
    """An axis-aligned rectangular area from its corners (x0, y0) and (x1, y1)."""
    return Area(name=name, polygon_m=[(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


# Crowd anomalies (scenarios, docs/scenarios.md), through each agent's desired speed in JuPedSim:
# - runs: the person runs at ``speed_mps`` (3.5 m/s: a jog) for the window;
# - loiters: the person stops where they are and stays for the window;
# - against_flow: the person turns round, walks back the way they came (a waypoint up to
#   AGAINST_FLOW_M behind them) against the people behind, then leaves by the nearest exit;
# - falls: the person falls forward where they are (gait.FALL_S), lies face down for the
#   window and gets up at its end (gait.RISE_S), then walks on. JuPedSim keeps them as a
#   standing agent of desired speed 0, so others walk round their disc (a lying body is
#   longer than that disc: people may step over their legs).
CrowdAnomalyType = Literal["runs", "loiters", "against_flow", "falls"]
AGAINST_FLOW_M = 6.0
RUN_SPEED_MPS = 3.5


class CrowdAnomaly(StrictModel):
    """One scripted anomaly of a person, from ``start_s`` for ``duration_s``: ``person`` (a
    crowd name such as ``person-00003``) or, when None, the first person (in name order)
    walking at ``start_s`` and not already in an anomaly."""

    type: CrowdAnomalyType
    start_s: Annotated[float, Field(ge=0, le=86_400)]
    duration_s: Annotated[float, Field(gt=0, le=86_400)] = 10.0
    person: Annotated[str, Field(min_length=1, max_length=63)] | None = None
    speed_mps: Annotated[float, Field(gt=0.5, le=6.0)] = RUN_SPEED_MPS


class Queue(StrictModel):
    """A line of people waiting at a goal (JuPedSim's queue stage): everyone who visits
    ``goal`` joins it instead of lingering there. Its waiting points run from ``head_m``
    back along ``direction`` every ``spacing_m``; the person at the head is served for a
    time drawn from ``service_s`` and then walks on to their next goal, and the line moves up."""

    goal: Annotated[str, Field(min_length=1, max_length=63)]
    head_m: Point2
    direction: Point2  # from the head towards the back of the line
    places: Annotated[int, Field(ge=2, le=40)] = 8
    spacing_m: Annotated[float, Field(ge=0.5, le=3.0)] = 0.7
    service_s: tuple[Annotated[float, Field(gt=0, le=3600)], Annotated[float, Field(gt=0, le=3600)]] = (4.0, 12.0)

    def points(self) -> list[tuple[float, float]]:
        """The waiting points, head first."""
        dx, dy = self.direction
        n = math.hypot(dx, dy)
        if n < 1e-9:
            raise ValueError(f"queue at {self.goal!r}: direction {self.direction} has no length")
        return [(self.head_m[0] + k * self.spacing_m * dx / n, self.head_m[1] + k * self.spacing_m * dy / n) for k in range(self.places)]


class Seat(StrictModel):
    """A bench people sit on while they linger at ``goal``: its seat's centre line from
    ``from_m`` to ``to_m`` at ``height_m``, the sitter facing ``facing_deg`` (counter-clockwise
    from +X). Each sits down on the point of the line nearest to where JuPedSim holds them
    (``END_MARGIN_M`` in from its ends); JuPedSim keeps them standing at the goal meanwhile
    (the seat lies inside an obstacle, where no one walks)."""

    goal: Annotated[str, Field(min_length=1, max_length=63)]
    from_m: Point2
    to_m: Point2
    height_m: Annotated[float, Field(ge=0.2, le=1.0)] = 0.45
    facing_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0

    END_MARGIN_M: ClassVar[float] = 0.3

    def place_for(self, xy) -> tuple[float, float]:
        """Where on the seat someone standing at ``xy`` sits."""
        a, b = np.asarray(self.from_m, float), np.asarray(self.to_m, float)
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            return tuple(a)
        u = (b - a) / length
        s = float(np.clip((np.asarray(xy, float) - a) @ u, min(self.END_MARGIN_M, length / 2), max(length - self.END_MARGIN_M, length / 2)))
        return tuple(a + s * u)


class CrowdSpec(StrictModel):
    """People walking through a hall: they appear at an entrance, visit a few goals and
    linger at each, then leave by an exit; new arrivals keep about ``agents`` in the hall."""

    walkable_m: Annotated[list[Point2], Field(min_length=3)]  # the floor's outline
    obstacles: list[Area] = []  # desks, pillars, stairs' footprints: not walkable
    entrances: list[Area] = []  # where people appear
    exits: list[Area] = []  # where they leave
    goals: list[Area] = []  # where they walk to and linger
    agents: Annotated[int, Field(ge=0, le=20_000)] = 50
    # Weidmann's free walking speed, 1.34 ± 0.26 m/s; drawn per person, clipped to ±3 sd.
    desired_speed_mps: Annotated[float, Field(gt=0.1, le=3.0)] = 1.34
    desired_speed_sd_mps: Annotated[float, Field(ge=0, le=1.0)] = 0.26
    radius_m: Annotated[float, Field(ge=0.1, le=0.5)] = 0.2  # JuPedSim's default body disc
    linger_s: tuple[Annotated[float, Field(ge=0, le=3600)], Annotated[float, Field(ge=0, le=3600)]] = (5.0, 30.0)
    goals_per_person: tuple[Annotated[int, Field(ge=0, le=20)], Annotated[int, Field(ge=0, le=20)]] = (1, 3)
    # People come in groups of this many (drawn per group): a group shares its visit — goals,
    # speed, lingering — and its entrance, so its members walk together. (1, 1): everyone alone.
    group_size: tuple[Annotated[int, Field(ge=1, le=5)], Annotated[int, Field(ge=1, le=5)]] = (1, 1)
    # JuPedSim's step; 0.01 s is the library's default and recommendation.
    step_s: Annotated[float, Field(gt=0, le=MAX_STEP_S)] = 0.01
    # Simulated before t = 0 so the hall is already lived in when the clock starts.
    warmup_s: Annotated[float, Field(ge=0, le=3600)] = 30.0
    # "spread": the first people stand all over the hall, part-way through their visit;
    # "entrances": they all start inside the entrances (a room filling up, an evacuation).
    initial_placement: Literal["spread", "entrances"] = "spread"
    seed: int = 0
    anomalies: list[CrowdAnomaly] = []
    queues: list[Queue] = []  # goals served one person at a time (a counter, a machine)
    seats: list[Seat] = []  # goals where people sit while they linger (benches)

    @field_validator("linger_s", "goals_per_person", "group_size")
    @classmethod
    def _ordered(cls, v: tuple) -> tuple:
        if v[0] > v[1]:
            raise ValueError(f"range {v} runs backwards: give (min, max)")
        return v

    @model_validator(mode="after")
    def _step(self) -> "CrowdSpec":
        largest = largest_step_s(self.desired_speed_mps, self.desired_speed_sd_mps, self.radius_m)
        for a in self.anomalies:  # a runner moves farther per step than any walker
            if a.type == "runs" and self.step_s * a.speed_mps > self.radius_m:
                raise ValueError(f"a runner at {a.speed_mps} m/s moves {self.step_s * a.speed_mps:.3f} m per step of {self.step_s} s, "
                                 f"more than their radius {self.radius_m} m: give a smaller step_s or speed_mps")
        if self.step_s > largest + 1e-12:
            fastest = self.desired_speed_mps + 3 * self.desired_speed_sd_mps
            raise ValueError(
                f"step_s = {self.step_s} s is too large: the fastest person ({fastest:.2f} m/s) would move "
                f"{self.step_s * fastest:.3f} m per step, more than their radius {self.radius_m} m, and JuPedSim "
                f"then pushes people into walls and out of the hall; use step_s <= {largest:.4f} s"
            )
        return self

    @model_validator(mode="after")
    def _geometry(self) -> "CrowdSpec":
        floor = polygon_from_points(self.walkable_m, "walkable_m")
        for kind in ("obstacles", "entrances", "exits", "goals"):
            names = [a.name for a in getattr(self, kind)]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"{kind}: duplicate names {', '.join(dup)}")
        for o in self.obstacles:
            outside = o.polygon().difference(floor).area
            if outside > 1e-6:
                raise ValueError(f"obstacle {o.name!r} lies partly outside walkable_m ({outside:.3f} m² outside)")
        free = free_floor(self.walkable_m, self.obstacles)
        if self.agents > 0 and not self.entrances:
            raise ValueError("people need at least one entrance")
        if self.agents > 0 and not self.exits:
            raise ValueError("people need at least one exit")
        goal_names = {a.name for a in self.goals}
        for kind, goals in (("seat", [x.goal for x in self.seats]), ("queue", [x.goal for x in self.queues])):
            for g in goals:
                if g not in goal_names:
                    raise ValueError(f"{kind} at {g!r}: no goal has that name; goals: {', '.join(sorted(goal_names)) or 'none'}")
            if len(set(goals)) != len(goals):
                raise ValueError(f"a goal has more than one {kind}")
        for q in self.queues:
            if q.service_s[0] > q.service_s[1]:
                raise ValueError(f"queue at {q.goal!r}: service_s {q.service_s} runs backwards: give (min, max)")
        areas = [("entrance", a) for a in self.entrances] + [("exit", a) for a in self.exits] + [("goal", a) for a in self.goals]
        if not areas:
            return self
        regions = standing_region(free, self.radius_m)
        width = 2 * (self.radius_m + CLEARANCE_M)
        touches = {}
        for kind, a in areas:
            touches[(kind, a.name)] = {i for i, r in enumerate(regions) if r.intersects(a.polygon())}
            if not touches[(kind, a.name)]:
                raise ValueError(
                    f"{kind} {a.name!r} has no spot where a person of radius {self.radius_m} m fits clear of walls and obstacles"
                )
        common = set.intersection(*touches.values())
        if not common:
            # Name what the largest piece holding an entrance cannot reach.
            start = min(i for (kind, _), s in touches.items() if kind == "entrance" for i in s) if self.entrances else 0
            cut_off = [f"{kind} {name!r}" for (kind, name), s in touches.items() if start not in s]
            raise ValueError(
                f"{', '.join(cut_off)} cannot be reached from the rest: a passage is narrower than {width:.2f} m "
                f"(a person's width {2 * self.radius_m:.2f} m plus {2 * CLEARANCE_M:.2f} m clearance)"
            )
        for q in self.queues:
            home = next(iter(common))
            for k, pt in enumerate(q.points()):
                if not regions[home].contains(Point(pt)):
                    raise ValueError(f"queue at {q.goal!r}: waiting point {k} {tuple(round(c, 2) for c in pt)} is not where a person "
                                     f"of radius {self.radius_m} m stands clear of walls and obstacles: give fewer places or another direction")
        for a in self.exits:
            # JuPedSim places an exit by its polygon's centroid, which must be walkable.
            piece = exit_polygon(a, free)
            if not free.contains(piece.centroid):
                raise ValueError(f"exit {a.name!r}: the centroid of its walkable part is not walkable; make the exit area convex")
        return self

    def free_floor(self) -> Polygon:
        return free_floor(self.walkable_m, self.obstacles)


def exit_polygon(area: Area, free: Polygon) -> Polygon:
    """The part of an exit area that JuPedSim gets: its largest walkable piece, without holes."""
    pieces = _pieces(area.polygon().intersection(free))
    return Polygon(max(pieces, key=lambda p: p.area).exterior)


def eps_hall_crowd(full: bool, seed: int = 0) -> CrowdSpec:
    """The entrance hall of the Escuela Politécnica Superior (EPS), as a crowd spec.

    Coordinates in metres, the hall's south-west corner at the origin, x east along the long
    side, y north. Walls stand on the ``walkable_m`` outline; a door is the stretch of that
    outline covered by an entrance/exit area (``main_door``, ``east_corridor``). Obstacles
    are solid from the floor up; goals are floor zones in front of the thing people visit.

    **Full** (``full=True``, 592 m², 60 people): an L-shaped hall, 32 × 20 m less the
    north-east corner [24, 32] × [14, 20] (offices behind a wall).

    - ``main_door`` [14, 18] × [0, 1.2] — the building's glass doors in the south façade
      (a 4 m opening in the wall y = 0); entrance and exit.
    - ``east_corridor`` [31, 32] × [4, 8] — the 4 m opening in the east wall x = 32 to the
      classroom corridor; entrance and exit.
    - ``main_stairs`` [4, 12] × [16, 20] — footprint of the main staircase against the north
      wall, climbing west from its first step at x = 12; goal ``stairs_foot``
      [12.2, 14.5] × [16.2, 19.8] in front of it.
    - ``reception_desk`` [20, 24] × [9, 10] — the counter; goal ``reception``
      [20, 24] × [7.5, 8.8] on its south (visitor) side.
    - ``info_board`` — a notice board on the west wall x = 0 between y = 5 and 9 (no
      obstacle); goal ``info_board`` [0.3, 2.5] × [5, 9] in front of it.
    - ``bench_row_1`` [3, 9] × [3.4, 4], ``bench_row_2`` [3, 9] × [10.6, 11.2],
      ``bench_row_3`` [3, 9] × [13.2, 13.8] — rows of desks with benches, 0.6 m deep;
      goals ``benches_a`` [3, 9] × [4.2, 5.4] and ``benches_b`` [3, 9] × [11.4, 13]
      (between the rows, where people sit).
    - ``pillar_1`` … ``pillar_4`` — 0.6 × 0.6 m columns centred on (10.5, 5.5),
      (10.5, 13.0), (21.5, 5.5), (21.5, 13.0).
    - ``vending_machines`` [27, 31] × [0, 0.8] against the south wall; goal ``vending``
      [27, 31] × [1.0, 2.4].

    **Lite** (``full=False``, 250 m², 30 people): a 20 × 12.5 m rectangle.

    - ``main_door`` [8, 12] × [0, 1.2] in the south wall; ``east_corridor`` [19, 20] × [5, 8]
      in the east wall; both entrance and exit.
    - ``main_stairs`` [1, 7] × [9, 12.5] against the north wall, first step at x = 7; goal
      ``stairs_foot`` [7.2, 9.2] × [9.2, 12.3].
    - ``reception_desk`` [13, 16] × [7, 7.8]; goal ``reception`` [13, 16] × [5.6, 6.8].
    - ``info_board`` on the west wall, goal ``info_board`` [0.3, 2.3] × [3, 7].
    - ``pillar_1``, ``pillar_2`` — 0.5 × 0.5 m columns centred on (6, 5) and (16.5, 10.5).
    """
    if full:
        walkable = [(0.0, 0.0), (32.0, 0.0), (32.0, 14.0), (24.0, 14.0), (24.0, 20.0), (0.0, 20.0)]
        door = box("main_door", 14, 0, 18, 1.2)
        corridor = box("east_corridor", 31, 4, 32, 8)
        pillars = [box(f"pillar_{i + 1}", x - 0.3, y - 0.3, x + 0.3, y + 0.3) for i, (x, y) in enumerate([(10.5, 5.5), (10.5, 13.0), (21.5, 5.5), (21.5, 13.0)])]
        obstacles = [
            box("main_stairs", 4, 16, 12, 20),
            box("reception_desk", 20, 9, 24, 10),
            box("bench_row_1", 3, 3.4, 9, 4.0),
            box("bench_row_2", 3, 10.6, 9, 11.2),
            box("bench_row_3", 3, 13.2, 9, 13.8),
            box("vending_machines", 27, 0, 31, 0.8),
            *pillars,
        ]
        goals = [
            box("stairs_foot", 12.2, 16.2, 14.5, 19.8),
            box("reception", 20, 7.5, 24, 8.8),
            box("info_board", 0.3, 5, 2.5, 9),
            box("benches_a", 3, 4.2, 9, 5.4),
            box("benches_b", 3, 11.4, 9, 13.0),
            box("vending", 27, 1.0, 31, 2.4),
        ]
        agents = 60  # "several people walking": 60 keeps a Workbench frame near the 50 ms budget
        # Visitors line up at the counter (clear of pillar_3) and at the machines, out into the hall.
        queues = [Queue(goal="reception", head_m=(22.6, 8.6), direction=(0.0, -1.0), places=10, service_s=(2.0, 6.0)),
                  Queue(goal="vending", head_m=(29.0, 1.3), direction=(0.0, 1.0), places=6, service_s=(3.0, 9.0))]
        # Each desk row's bench runs along its north edge (scenes/hall.py): those who linger
        # north of a row sit on its bench, facing the desk (south).
        seats = [Seat(goal="benches_a", from_m=(3.0, 3.875), to_m=(9.0, 3.875), facing_deg=-90.0),
                 Seat(goal="benches_b", from_m=(3.0, 11.075), to_m=(9.0, 11.075), facing_deg=-90.0)]
    else:
        walkable = [(0.0, 0.0), (20.0, 0.0), (20.0, 12.5), (0.0, 12.5)]
        door = box("main_door", 8, 0, 12, 1.2)
        corridor = box("east_corridor", 19, 5, 20, 8)
        obstacles = [
            box("main_stairs", 1, 9, 7, 12.5),
            box("reception_desk", 13, 7, 16, 7.8),
            box("pillar_1", 5.75, 4.75, 6.25, 5.25),
            box("pillar_2", 16.25, 10.25, 16.75, 10.75),
        ]
        goals = [
            box("stairs_foot", 7.2, 9.2, 9.2, 12.3),
            box("reception", 13, 5.6, 16, 6.8),
            box("info_board", 0.3, 3, 2.3, 7),
        ]
        agents = 30
        queues = [Queue(goal="reception", head_m=(14.5, 6.5), direction=(0.0, -1.0), places=8, service_s=(1.5, 4.5))]
        seats = []
    return CrowdSpec(
        walkable_m=walkable,
        obstacles=obstacles,
        entrances=[door, corridor],
        exits=[door, corridor],
        goals=goals,
        agents=agents,
        seed=seed,
        queues=queues,
        seats=seats,
    )


def floor_area_m2(spec: CrowdSpec) -> float:
    """The outline's area (obstacles included), for quoting a hall's size."""
    return Polygon(spec.walkable_m).area


__all__ = [
    "Area",
    "CrowdAnomaly",
    "CLEARANCE_M",
    "CrowdSpec",
    "Queue",
    "Seat",
    "MAX_STEP_S",
    "box",
    "eps_hall_crowd",
    "exit_polygon",
    "floor_area_m2",
    "free_floor",
    "largest_step_s",
    "polygon_from_points",
    "standing_region",
]
