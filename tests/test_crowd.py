"""The crowd: validated floor plans, JuPedSim behind a forward-only clock, honest measurements."""

import math

import numpy as np
import pytest
import shapely
from pydantic import ValidationError

from mss_server.world.crowd import (
    GAIT_CYCLE_M,
    GOAL_REACH_M,
    Crowd,
    CrowdSimulationError,
    disc_overlaps,
    walkable_geometry,
)
from scenes.crowd_spec import MAX_STEP_S, Area, CrowdSpec, box, eps_hall_crowd, floor_area_m2, largest_step_s

ROOM = [(0.0, 0.0), (10.0, 0.0), (10.0, 6.0), (0.0, 6.0)]


def room(**kw) -> CrowdSpec:
    base = dict(
        walkable_m=ROOM,
        entrances=[box("door_in", 0, 2, 1, 4)],
        exits=[box("door_out", 9, 2, 10, 4)],
        goals=[box("desk", 4, 4.5, 6, 5.8)],
        agents=5,
        warmup_s=0.0,
    )
    return CrowdSpec(**(base | kw))


def bottleneck(agents: int = 100, step_s: float = 0.01) -> CrowdSpec:
    """Two 10 × 10 m rooms; a 0.2 m wall between them with a 0.8 m door; everyone starts
    in the west room and heads for the far end of the east one."""
    return CrowdSpec(
        walkable_m=[(0, 0), (20.2, 0), (20.2, 10), (0, 10)],
        obstacles=[box("wall_s", 10, 0, 10.2, 4.6), box("wall_n", 10, 5.4, 10.2, 10)],
        entrances=[box("room_a", 0, 0, 10, 10)],
        exits=[box("far_end", 19.5, 0, 20.2, 10)],
        agents=agents,
        initial_placement="entrances",
        warmup_s=0.0,
        step_s=step_s,
        seed=1,
    )


def positions(states) -> np.ndarray:
    return np.array([s.position_m for s in states]).reshape(-1, 3)


def check_sane(crowd: Crowd, states) -> None:
    """Finite, non-negative speeds, on the floor, inside the walkable area."""
    p = positions(states)
    assert np.all(np.isfinite(p))
    assert np.all(p[:, 2] == 0.0)
    for s in states:
        assert math.isfinite(s.yaw_rad) and -math.pi <= s.yaw_rad <= math.pi
        assert math.isfinite(s.speed_mps) and s.speed_mps >= 0
        assert 0 <= s.walk_phase_rad < 2 * math.pi
    if len(p):
        assert np.all(shapely.contains_xy(crowd.walkable, p[:, 0], p[:, 1]))


# -- the spec -------------------------------------------------------------------------------


def test_a_self_intersecting_polygon_is_refused_clearly():
    with pytest.raises(ValidationError, match=r"area 'bowtie': not a simple polygon \(Self-intersection"):
        Area(name="bowtie", polygon_m=[(0, 0), (2, 2), (2, 0), (0, 2)])
    with pytest.raises(ValidationError, match=r"walkable_m: not a simple polygon \(Self-intersection"):
        room(walkable_m=[(0, 0), (10, 6), (10, 0), (0, 6)])
    with pytest.raises(ValidationError, match="at least 3"):
        Area(name="line", polygon_m=[(0, 0), (1, 1)])
    with pytest.raises(ValidationError, match="no area"):
        Area(name="flat", polygon_m=[(0, 0), (1, 1), (2, 2)])


def test_an_obstacle_outside_the_floor_is_refused():
    with pytest.raises(ValidationError, match=r"obstacle 'kiosk' lies partly outside walkable_m \(1\.000 m² outside\)"):
        room(obstacles=[box("kiosk", 9, 1, 11, 2)])


def test_obstacles_that_cut_the_floor_in_two_are_refused():
    with pytest.raises(ValidationError, match="split the walkable area into 2 disconnected pieces"):
        room(obstacles=[box("wall", 5, 0, 5.2, 6)])
    # walkable_geometry says the same of a spec that skipped validation.
    raw = CrowdSpec.model_construct(**(room().__dict__ | {"obstacles": [box("wall", 5, 0, 5.2, 6)]}))
    with pytest.raises(ValueError, match="disconnected"):
        walkable_geometry(raw)


def test_a_gap_narrower_than_a_person_is_reported():
    # A 0.4 m door: touching discs of radius 0.2 m cannot get through with any clearance.
    walls = [box("wall_s", 5, 0, 5.2, 2.8), box("wall_n", 5, 3.2, 5.2, 6)]
    with pytest.raises(ValidationError, match=r"exit 'door_out' cannot be reached from the rest: a passage is narrower than 0\.50 m"):
        room(obstacles=walls)
    room(obstacles=[box("wall_s", 5, 0, 5.2, 2.6), box("wall_n", 5, 3.4, 5.2, 6)])  # 0.8 m: fine


def test_other_spec_errors_are_clear():
    with pytest.raises(ValidationError, match="at least one exit"):
        room(exits=[])
    with pytest.raises(ValidationError, match="runs backwards"):
        room(linger_s=(10, 2))
    with pytest.raises(ValidationError, match="duplicate names desk"):
        room(goals=[box("desk", 4, 4.5, 6, 5.8), box("desk", 1, 1, 2, 2)])
    with pytest.raises(ValidationError, match="step_s"):
        room(step_s=0.0)
    with pytest.raises(ValidationError, match=rf"less than or equal to {MAX_STEP_S}"):
        room(step_s=MAX_STEP_S * 1.5)
    # The fastest person (1.34 + 3 × 0.26 m/s) must not outrun their 0.2 m radius in a step.
    assert largest_step_s(1.34, 0.26, 0.2) == pytest.approx(0.2 / 2.12)
    with pytest.raises(ValidationError, match=r"step_s = 0\.095 s is too large: .* move 0\.201 m per step.*step_s <= 0\.0943 s"):
        room(step_s=0.095)
    room(step_s=0.09)
    room(step_s=0.095, desired_speed_sd_mps=0.0)  # no one faster than 1.34 m/s
    with pytest.raises(ValidationError, match="no spot where a person"):
        room(goals=[box("corner", 0, 0, 0.2, 0.2)])  # a centre there puts the disc in the walls


def test_walkable_geometry_is_the_floor_minus_the_obstacles():
    spec = room(obstacles=[box("pillar", 3, 3, 3.5, 3.5), box("counter", 0, 5, 2, 6)])
    floor = walkable_geometry(spec)
    assert floor.area == pytest.approx(60 - 0.25 - 2)
    assert len(floor.interiors) == 1  # the pillar; the counter against the wall is a notch


@pytest.mark.parametrize("full, area_m2", [(True, 592.0), (False, 250.0)])
def test_the_eps_hall_is_documented_and_valid(full, area_m2):
    spec = eps_hall_crowd(full)
    assert floor_area_m2(spec) == pytest.approx(area_m2)
    assert len(spec.exits) == 2
    names = {a.name for a in (*spec.obstacles, *spec.entrances, *spec.exits, *spec.goals)}
    # The docstring is what the 3-D hall is built from: every area must be in it.
    for name in names - {f"pillar_{i}" for i in range(1, 5)}:
        assert f"``{name}``" in eps_hall_crowd.__doc__, name
    if full:
        assert {"main_stairs", "reception_desk", "bench_row_1", "pillar_4"} <= names
    xs, ys = zip(*spec.walkable_m)
    assert min(xs) == 0 and min(ys) == 0 and max(xs) > max(ys)  # corner at origin, x along the long side


# -- the crowd ------------------------------------------------------------------------------


def test_disc_overlaps_measures_interpenetration():
    assert disc_overlaps(np.array([[0.0, 0.0], [0.3, 0.0], [5.0, 5.0]]), 0.2) == pytest.approx([0.1])
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 8, (400, 2))  # above the brute-force size: the hashed path
    i, j = np.triu_indices(len(p), 1)
    d = np.hypot(*(p[i] - p[j]).T)
    assert np.sort(disc_overlaps(p, 0.2)) == pytest.approx(np.sort(0.4 - d[d < 0.4]))


def test_an_empty_hall_stays_empty():
    crowd = Crowd(room(agents=0, warmup_s=1.0))
    assert crowd.state_at(0.0) == [] and crowd.state_at(2.0) == []
    s = crowd.stats()
    assert (s.people, s.entered, s.exited, s.max_overlap_m) == (0, 0, 0, 0.0)


def test_people_enter_visit_goals_and_leave():
    spec = eps_hall_crowd(False, seed=3).model_copy(update={"warmup_s": 10.0, "linger_s": (2.0, 6.0)})
    crowd = Crowd(spec)
    entrances = {a.name: a.polygon() for a in spec.entrances}
    exits = shapely.union_all([a.polygon() for a in spec.exits])
    goals = {a.name: a.polygon().buffer(GOAL_REACH_M + 0.05) for a in spec.goals}
    at_start = {s.id for s in crowd.state_at(0.0)}
    crowd.events.clear()
    first, last, counts, was_lingering = {}, {}, [], set()
    dt = spec.step_s
    for k in range(int(40 / dt) + 1):
        t = k * dt
        states = crowd.state_at(t)
        now = {s.id: s for s in states}
        for e in list(crowd.events):
            if e.kind == "goal":
                assert goals[e.area].contains(shapely.Point(now[e.person].position_m[:2])), e
            elif e.kind == "enter":
                assert e.area in entrances
        crowd.events.clear()
        for s in states:
            first.setdefault(s.id, s.position_m)
            last[s.id] = (t, s.position_m)
        # Standing at a goal means standing still (from the step after they arrived).
        lingering = crowd.lingering()
        assert all(now[pid].speed_mps == 0.0 for pid in lingering & was_lingering)
        was_lingering = lingering
        counts.append(len(states))
        if k % 10 == 0:
            check_sane(crowd, states)
    stats = crowd.stats()
    arrived = [pid for pid in first if pid not in at_start]
    left = [pid for pid, (t, _) in last.items() if t < 40 - 1e-9]
    assert len(arrived) >= 5 and len(left) >= 5 and stats.goal_visits >= 10
    doors = shapely.union_all(list(entrances.values())).buffer(0.05)
    for pid in arrived:
        assert doors.contains(shapely.Point(first[pid][:2])), pid
    for pid in left:
        assert exits.contains(shapely.Point(last[pid][1][:2])), pid
    # Ids are never reused: new people get new ones.
    assert len(set(first)) == len(first) and not (set(arrived) & at_start)
    assert min(counts) >= spec.agents - 3 and max(counts) <= spec.agents
    assert stats.max_overlap_m < 0.01


def test_the_hall_is_busy_at_t0_not_all_at_the_door():
    spec = eps_hall_crowd(False, seed=1)
    crowd = Crowd(spec.model_copy(update={"warmup_s": 15.0}))
    p = positions(crowd.state_at(0.0))
    assert spec.agents - 2 <= len(p) <= spec.agents  # a leaver may not be replaced yet
    doors = shapely.union_all([a.polygon() for a in spec.entrances]).buffer(2.0)
    at_doors = shapely.contains_xy(doors, p[:, 0], p[:, 1]).sum()
    assert at_doors < len(p) / 3
    assert np.ptp(p[:, 0]) > 10 and np.ptp(p[:, 1]) > 6  # spread over the 20 × 12.5 m hall


def test_deterministic_by_seed():
    spec = eps_hall_crowd(False, seed=7).model_copy(update={"warmup_s": 5.0})

    def run(s):
        crowd = Crowd(s)
        crowd.state_at(3.0)
        return {st.id: (tuple(st.position_m), st.yaw_rad, st.walk_phase_rad) for st in crowd.state_at(6.0)}

    a, b = run(spec), run(spec)
    assert a == b
    c = run(spec.model_copy(update={"seed": 8}))
    assert set(a) != set(c) or any(a[k] != c[k] for k in a)


def test_interpolation_is_exact_at_steps_and_linear_between():
    spec = room(agents=4, step_s=0.02)
    crowd = Crowd(spec)
    t_k = 50 * spec.step_s
    crowd.advance_to(t_k)
    at_k = {s.id: s.position_m[:2] for s in crowd.state_at(t_k)}
    raw_k = crowd.jupedsim_positions()
    assert at_k.keys() == raw_k.keys()
    for pid in at_k:
        assert tuple(at_k[pid]) == raw_k[pid]  # bit for bit
    mid = {s.id: s.position_m[:2] for s in crowd.state_at(t_k + 0.3 * spec.step_s)}
    raw_k1 = crowd.jupedsim_positions()  # JuPedSim is now one step on
    for pid in mid:
        np.testing.assert_allclose(mid[pid], 0.7 * np.array(raw_k[pid]) + 0.3 * np.array(raw_k1[pid]), atol=1e-12)
    at_k1 = {s.id: s.position_m[:2] for s in crowd.state_at(t_k + spec.step_s)}
    for pid in at_k1:
        assert tuple(at_k1[pid]) == raw_k1[pid]


def test_time_only_moves_forward():
    crowd = Crowd(room(warmup_s=1.0))
    crowd.state_at(1.0)
    crowd.state_at(1.0)  # the same time again is fine
    with pytest.raises(ValueError, match="only moves forward"):
        crowd.state_at(0.99)
    with pytest.raises(ValueError, match="only moves forward"):
        crowd.advance_to(-0.5)
    with pytest.raises(ValueError, match="finite"):
        crowd.advance_to(math.nan)


def test_walk_phase_follows_distance_and_holds_while_standing():
    corridor = CrowdSpec(
        walkable_m=[(0, 0), (30, 0), (30, 4), (0, 4)],
        entrances=[box("west", 0, 1.5, 1, 2.5)],
        exits=[box("east", 29, 0, 30, 4)],
        goals=[box("board", 14.5, 1.5, 15.5, 2.5)],
        agents=1,
        desired_speed_sd_mps=0.0,
        linger_s=(4.0, 4.0),
        goals_per_person=(1, 1),
        initial_placement="entrances",
        warmup_s=0.0,
    )
    crowd = Crowd(corridor)
    (p,) = crowd.state_at(0.0)
    (a,) = crowd.state_at(2.0)
    (b,) = crowd.state_at(3.0)
    assert a.id == b.id == p.id
    walked = np.linalg.norm(b.position_m - a.position_m)
    assert walked == pytest.approx(1.34, abs=0.05)  # free walking at the desired speed
    assert b.speed_mps == pytest.approx(1.34, abs=0.02)
    dphase = (b.walk_phase_rad - a.walk_phase_rad) % (2 * math.pi)
    assert dphase == pytest.approx((2 * math.pi * walked / GAIT_CYCLE_M) % (2 * math.pi), abs=0.05)
    assert abs(b.yaw_rad) < 0.3  # heading east along the corridor
    t = 3.0
    while p.id not in crowd.lingering():
        t += 0.1
        assert t < 20, "never reached the board"
        (p,) = crowd.state_at(t)
    standing = [crowd.state_at(t + dt)[0] for dt in (0.1, 1.0, 2.0, 3.0)]
    for s in standing:
        assert s.speed_mps == 0.0
        assert s.walk_phase_rad == standing[0].walk_phase_rad
        assert s.yaw_rad == standing[0].yaw_rad and math.isfinite(s.yaw_rad)
        np.testing.assert_array_equal(s.position_m, standing[0].position_m)
    (moving,) = crowd.state_at(t + 6.0)
    assert moving.speed_mps > 1.0 and moving.walk_phase_rad != standing[0].walk_phase_rad


def _run_checked(crowd: Crowd, until_s: float, every_s: float) -> None:
    for k in range(1, int(round(until_s / every_s)) + 1):
        check_sane(crowd, crowd.state_at(k * every_s))


def test_a_bottleneck_of_100_people_drains_without_overlap():
    crowd = Crowd(bottleneck(100))
    start = positions(crowd.state_at(0.0))
    assert len(start) == 100 and np.all(start[:, 0] < 10)  # all in the west room
    _run_checked(crowd, 30.0, 0.01)  # every step
    s = crowd.stats()
    assert s.exited >= 10  # the collision-free speed model passes ~0.6 person/s through 0.8 m
    assert 95 <= s.people <= 100  # topped up from the west room
    assert s.max_overlap_m < 0.01
    assert s.max_wall_overlap_m < 0.05


LARGEST_STEP_S = largest_step_s(1.34, 0.26, 0.2)


@pytest.mark.parametrize("step_s", [0.01, 0.02, 0.05, LARGEST_STEP_S])
def test_every_accepted_step_keeps_the_bottleneck_sane(step_s):
    crowd = Crowd(bottleneck(100, step_s))
    _run_checked(crowd, 20.0, 0.1)
    s = crowd.stats()
    assert s.exited >= 5
    # Larger steps let discs reach further into walls and each other; both stay under a radius.
    assert s.max_overlap_m < 0.1 and s.max_wall_overlap_m < bottleneck().radius_m


def test_a_step_jupedsim_cannot_take_fails_clearly():
    # The spec refuses such a step; forced through, JuPedSim pushes someone out of the
    # walkable area and we say so.
    forced = CrowdSpec.model_construct(**(bottleneck(100).__dict__ | {"step_s": 0.3}))
    with pytest.raises(CrowdSimulationError, match=r"step_s = 0\.3 s: .*outside of accessible area.*smaller step_s"):
        Crowd(forced).advance_to(30.0)


@pytest.mark.slow
def test_a_thousand_people_in_the_full_hall():
    spec = eps_hall_crowd(True, seed=2).model_copy(update={"agents": 1000, "warmup_s": 2.0})
    crowd = Crowd(spec)
    _run_checked(crowd, 5.0, 0.5)
    s = crowd.stats()
    assert s.people + s.waiting_to_enter == 1000 and s.people > 900
    assert s.max_overlap_m < 0.02


# -- queues ---------------------------------------------------------------------------------------
def test_visitors_line_up_at_the_counter_and_are_served_one_at_a_time():
    """The full hall's reception and vending machines are JuPedSim queues: the people in a
    line stand along it, head first, no more walk to it than it has places, and the line is
    served one person at a time (each then visits the goal and walks on)."""
    spec = eps_hall_crowd(True, seed=4)
    crowd = Crowd(spec)
    queues = {q.goal: q for q in spec.queues}
    served_before = {g: line["served"] for g, line in crowd.queue_lines().items()}
    longest = dict.fromkeys(queues, 0)
    off_axis = []
    for k in range(0, 121):
        t = k * 0.5
        crowd.state_at(t)
        where = crowd.jupedsim_positions()
        for goal, line in crowd.queue_lines().items():
            q = queues[goal]
            assert line["targeting"] <= q.places, (t, goal, line)  # a full line is skipped, not crowded
            head, (dx, dy) = np.array(q.head_m), np.array(q.direction) / np.hypot(*q.direction)
            for name in line["people"]:
                rel = np.array(where[name]) - head
                along, across = rel @ [dx, dy], abs(rel @ [-dy, dx])
                # One who just joined may still be walking to their place: within 2 m of the line.
                assert across < 2.0 and -0.5 < along < q.spacing_m * (q.places - 1) + 2.0, (t, goal, name, along, across)
                off_axis.append(across)
            longest[goal] = max(longest[goal], len(line["people"]))
    # Standing on it: measured median 0.00 m, 90th percentile 0.15 m off the line's axis.
    assert np.median(off_axis) < 0.1 and np.percentile(off_axis, 90) < 0.4, np.percentile(off_axis, [50, 90, 99])
    after = crowd.queue_lines()
    # Served one at a time: no more than one person per shortest service time.
    for goal, q in queues.items():
        served = after[goal]["served"] - served_before[goal]
        assert 3 <= served <= 60.0 / q.service_s[0] + 1, (goal, served)
        assert longest[goal] >= 3, (goal, longest)  # a line, not a person or two
    visits = [e for e in crowd.events if e.kind == "goal" and e.area == "reception"]
    assert visits  # the served count as visitors of their goal


def test_a_queue_whose_places_are_not_walkable_is_refused_naming_the_point():
    spec = eps_hall_crowd(True)
    bad = spec.queues[0].model_copy(update={"places": 20})  # 20 × 0.7 m south of the counter runs through the south wall
    with pytest.raises(ValidationError, match=r"queue at 'reception': waiting point 1[0-9]"):
        CrowdSpec(**{**spec.model_dump(), "queues": [bad.model_dump()]})
    with pytest.raises(ValidationError, match=r"queue at 'nowhere': no goal has that name"):
        CrowdSpec(**{**spec.model_dump(), "queues": [{**bad.model_dump(), "goal": "nowhere", "places": 3}]})


# -- seats ----------------------------------------------------------------------------------------
def test_people_lingering_at_the_benches_sit_on_them_and_stand_up_before_leaving():
    from mss_server.world.world import _Look, _seated
    from scenes import people
    from scenes.people import gait

    spec = eps_hall_crowd(True, seed=4)
    seat = next(s for s in spec.seats if s.goal == "benches_a")
    crowd = Crowd(spec)
    at_benches = [p for t in (0.0, 5.0, 10.0) for p in crowd.state_at(t) if p.linger_goal == "benches_a"]
    assert at_benches, "nobody lingers at the benches in 10 s"
    for p in at_benches:
        assert p.linger_elapsed_s >= 0 and p.linger_left_s >= 0 and p.speed_mps < 0.3

    assert gait.sit_fraction(0.0, 20.0) == 0.0 and gait.sit_fraction(gait.SIT_S, 20.0) == 1.0
    assert gait.sit_fraction(10.0, 0.0) == 0.0 and gait.sit_fraction(1.0, 1.0) == 0.0  # a short stop: standing
    identity = people.identity_for(4, "person.sitter")
    model = people.person_model(identity)
    look = _Look(people.template_name(identity), model.legs, gait.stride_m(model.legs), False, False)
    standing = np.eye(4)
    standing[:3, 3] = (5.0, 4.9, 0.0)  # where JuPedSim holds them, north of the bench
    assert _seated(standing, {}, look, seat, 0.0) == (standing, {})
    pose, joints = _seated(standing, {}, look, seat, 1.0)
    assert np.allclose(pose[:2, 3], seat.place_for((5.0, 4.9))) and seat.place_for((5.0, 4.9))[1] == pytest.approx(3.875)
    assert math.degrees(math.atan2(pose[1, 0], pose[0, 0])) == pytest.approx(-90.0)  # facing the desk
    hip = model.joint_positions(joints)["thigh_l"] @ pose[:3, :3].T + pose[:3, 3]
    assert hip[2] >= seat.height_m + 0.05  # on the seat, not through it
    assert abs(hip[1] - 3.875) < 0.1  # over the bench's strip (3.75–4.0)
    world = model.posed(joints) @ pose[:3, :3].T + pose[:3, 3]
    assert world[:, 2].min() >= -1e-9  # the feet on (or above) the floor
    knee = model.joint_positions(joints)["shin_l"] @ pose[:3, :3].T + pose[:3, 3]
    assert knee[1] < hip[1] - 0.3 and knee[2] < 0.7  # thighs forward under the desk top (0.7 m)


def test_a_seat_at_an_unknown_goal_is_refused():
    spec = eps_hall_crowd(True)
    bad = {**spec.seats[0].model_dump(), "goal": "nowhere"}
    with pytest.raises(ValidationError, match=r"seat at 'nowhere': no goal has that name"):
        CrowdSpec(**{**spec.model_dump(), "seats": [bad]})
