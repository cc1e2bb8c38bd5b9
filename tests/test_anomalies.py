"""Scripted anomalies: each happens at its time, to its entity, through the simulators'
controls, and shows in the state (speeds, positions, the light it ran), not only in a log."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mss_server.world.crowd import Crowd
from mss_server.world.events import EventDetector
from mss_server.world.world import EntityState, WorldState
from scenes.crowd_spec import CrowdAnomaly, CrowdSpec, eps_hall_crowd
from scenes.traffic_spec import TrafficAnomaly, TrafficSpec

STEP_S = 0.1
START_S, DURATION_S, RUN_S = 2.0, 6.0, 11.0
TYPES = ["stalled_vehicle", "sudden_stop", "speeding", "red_light_runner", "lane_violation", "wrong_way", "illegal_u_turn"]


def _run_city(spec: TrafficSpec):
    from mss_server.world.traffic import Traffic, build_network

    with Traffic(spec, build_network(spec)) as traffic:
        states = [traffic.state_at(k * STEP_S) for k in range(int(RUN_S / STEP_S) + 1)]
        return states, traffic.anomaly_log(), traffic.collisions


@pytest.fixture(scope="module")
def city():
    """All seven vehicle anomalies at once (simultaneous anomalies), in the default city."""
    spec = TrafficSpec(warmup_s=20.0, anomalies=[
        TrafficAnomaly(type=t, start_s=START_S, duration_s=DURATION_S, speed_factor=1.6) for t in TYPES])
    states, log, _ = _run_city(spec)
    return spec, states, {entry["type"]: entry for entry in log}


def _track(states, vid):
    """(t, speed, lane, anomaly, position) of one vehicle in every state it is in."""
    out = []
    for s in states:
        for v in s.vehicles:
            if v.id == vid:
                out.append((s.time_s, v.speed_mps, v.lane_id, v.anomaly, v.position_m))
    return out


def test_every_anomaly_starts_at_its_time_to_a_vehicle_of_its_own(city):
    _, states, log = city
    assert sorted(log) == sorted(TYPES)
    assert len({e["vehicle"] for e in log.values()}) == len(TYPES)  # one vehicle each, at the same time
    for kind, e in log.items():
        assert e["start_s"] >= START_S - 1e-9 and e["start_s"] < START_S + 1.0, e
        if kind == "wrong_way":  # it ends once back on its side: at the window's end or later (None: not yet)
            assert e["end_s"] is None or e["end_s"] >= e["start_s"] + DURATION_S - 1e-9, e
        else:
            assert e["end_s"] == pytest.approx(e["start_s"] + DURATION_S, abs=STEP_S + 1e-9), e
        end_s = RUN_S + 1.0 if e["end_s"] is None else e["end_s"]
        # The label is on the vehicle's state exactly inside the window.
        for t, _, _, anomaly, _ in _track(states, e["vehicle"]):
            inside = e["start_s"] + STEP_S / 2 < t < end_s - STEP_S / 2
            outside = t < e["start_s"] - 1e-9 or t > end_s + STEP_S
            if inside:
                assert anomaly == kind, (kind, t)
            elif outside:
                assert anomaly == "", (kind, t)


def test_stalled_vehicle_comes_to_a_halt_and_stays(city):
    _, states, log = city
    e = log["stalled_vehicle"]
    track = _track(states, e["vehicle"])
    before = [v for t, v, *_ in track if t <= e["start_s"]]
    assert before[-1] > 3.0  # it was driving
    late = [(v, p) for t, v, _, _, p in track if e["start_s"] + 4.0 <= t < e["end_s"]]
    assert late and all(v == 0.0 for v, _ in late)
    assert np.linalg.norm(late[-1][1] - late[0][1]) < 1e-6  # not one centimetre


def test_sudden_stop_brakes_harder_than_the_vehicle_ever_would(city):
    spec, states, log = city
    e = log["sudden_stop"]
    track = _track(states, e["vehicle"])
    speeds = [(t, v) for t, v, *_ in track if e["start_s"] - 1e-9 <= t < e["end_s"]]
    decel = max((a[1] - b[1]) / STEP_S for a, b in zip(speeds, speeds[1:]))
    normal = max(c.decel_mps2 for c in spec.vehicles)
    assert decel > normal + 1.0, decel  # beyond its class's comfortable deceleration
    stopped = [t for t, v in speeds if v < 0.05]
    assert stopped and stopped[0] - e["start_s"] < 3.0
    assert all(v < 0.05 for t, v in speeds if t >= stopped[0])  # and it stays stopped in the window


def test_speeder_drives_above_the_speed_limit(city):
    spec, states, log = city
    e = log["speeding"]
    track = _track(states, e["vehicle"])
    inside = max(v for t, v, *_ in track if e["start_s"] <= t <= e["end_s"])
    assert inside > spec.speed_limit_mps * 1.15, inside


def test_red_light_runner_enters_the_junction_on_red(city):
    _, states, log = city
    e = log["red_light_runner"]
    vid, (tl, link) = e["vehicle"], (e["signal"], e["link_index"])
    previous = None
    for s in states:
        v = next((v for v in s.vehicles if v.id == vid), None)
        if v is None or s.time_s < e["start_s"]:
            previous = s
            continue
        if v.lane_id.startswith(":"):  # its first instant inside the junction
            assert previous.signals[tl][link] in "rR", (s.time_s, previous.signals[tl])
            break
        previous = s
    else:
        pytest.fail(f"{vid} never entered the junction")


def _lane_changes(states, t0: float, t1: float) -> dict[str, int]:
    """Per vehicle: how often its lane changed within one road edge between t0 and t1."""
    last, changes = {}, {}
    for s in states:
        if not t0 <= s.time_s <= t1:
            continue
        for v in s.vehicles:
            if v.lane_id.startswith(":"):
                continue
            edge, lane = v.lane_id.rsplit("_", 1)
            if v.id in last and last[v.id][0] == edge and last[v.id][1] != lane:
                changes[v.id] = changes.get(v.id, 0) + 1
            last[v.id] = (edge, lane)
    return changes


def test_lane_violator_weaves_from_lane_to_lane_as_no_one_else_does(city):
    _, states, log = city
    e = log["lane_violation"]
    changes = _lane_changes(states, e["start_s"], e["end_s"])
    mine = changes.pop(e["vehicle"], 0)
    assert mine >= 2, mine  # cut in, and back, within the window
    assert mine > max(changes.values(), default=0), (mine, changes)
    after = _lane_changes(states, e["end_s"] + STEP_S, RUN_S)  # its own lane-changing back after the window
    assert after.get(e["vehicle"], 0) <= 1


def _lane_direction(spec, lane_id: str) -> np.ndarray:
    from mss_server.world.traffic import build_network, read_network

    lane = next(l for l in read_network(build_network(spec)).lanes if l.id == lane_id)
    d = lane.shape_m[-1] - lane.shape_m[0]
    return d / np.linalg.norm(d)


def _heading(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw), math.sin(yaw)])


def _states_of(states, vid):
    return [(s.time_s, v) for s in states for v in s.vehicles if v.id == vid]


def test_wrong_way_driver_drives_against_its_lane_in_the_oncoming_lane(city):
    spec, states, log = city
    e = log["wrong_way"]
    opposite = f"{e['opposite_edge']}_{spec.lanes_per_direction}"  # the oncoming side's leftmost lane (0 is the sidewalk)
    against = _lane_direction(spec, opposite)
    window_end = e["start_s"] + DURATION_S
    wrong = [(t, v) for t, v in _states_of(states, e["vehicle"])
             if e["start_s"] <= t <= window_end and v.lane_id == opposite and _heading(v.yaw_rad) @ against < -0.9]
    assert len(wrong) * STEP_S >= 1.5, len(wrong)  # in the oncoming lane, facing the traffic
    moved = (wrong[-1][1].position_m - wrong[0][1].position_m)[:2]
    assert moved @ against < -5.0, moved  # and driving against it, not only standing there
    before = [v for t, v in _states_of(states, e["vehicle"]) if t < e["start_s"]]
    assert before[-1].lane_id.startswith(e["edge"] + "_")  # it came from its own side of the same street
    # It never drives on into the junction on the wrong side: from the oncoming lane it only
    # ever goes back to its own side, and after the window, while still there, it stands.
    track = [(t, v) for t, v in _states_of(states, e["vehicle"]) if t >= wrong[0][0]]
    leaves = next((v.lane_id for t, v in track if v.lane_id != opposite), None)
    assert leaves is None or leaves.startswith(e["edge"] + "_"), leaves
    waiting = [v.speed_mps for t, v in track if t > window_end + 2.0 and v.lane_id == opposite]
    assert all(speed < 0.1 for speed in waiting), waiting
    if e["end_s"] is None:
        assert waiting and track[-1][1].anomaly == "wrong_way"  # still in the oncoming lane: still labelled


def test_u_turner_turns_round_within_its_window(city):
    spec, states, log = city
    e = log["illegal_u_turn"]
    track = [(t, v) for t, v in _states_of(states, e["vehicle"]) if t <= e["end_s"] + 1e-9]
    start_yaw = next(v.yaw_rad for t, v in track if t >= e["start_s"] - 1e-9)
    assert next(v for t, v in track if t >= e["start_s"] - 1e-9).lane_id.startswith(e["edge"] + "_")
    turned = [(t, v) for t, v in track if t > e["start_s"] and abs(math.remainder(v.yaw_rad - start_yaw, math.tau)) > math.radians(150)]
    assert turned, "no reversal of heading in the window"
    assert turned[-1][1].lane_id.startswith(e["opposite_edge"] + "_")  # back along the street it came
    # Nobody else turns round (the wrong-way driver only crosses the street's middle): the
    # traffic's own routes use no turnaround.
    anomalous = {a["vehicle"] for a in log.values()}
    last_edge = {}
    for s in states:
        for v in s.vehicles:
            if v.id not in anomalous and not v.lane_id.startswith(":"):
                edge = v.lane_id.rsplit("_", 1)[0]
                prev = last_edge.get(v.id)
                # (the default grid's junction ids have two characters: B2A2 runs back along A2B2)
                assert prev is None or prev == edge or prev[2:] + prev[:2] != edge, (v.id, prev, edge)
                last_edge[v.id] = edge


def test_same_spec_same_anomalies():
    spec = TrafficSpec(warmup_s=10.0, anomalies=[TrafficAnomaly(type="stalled_vehicle", start_s=1.0, duration_s=2.0)])
    a, log_a, _ = _run_city(spec)
    b, log_b, _ = _run_city(spec)
    assert log_a == log_b
    pa = {v.id: v.position_m for v in a[-1].vehicles}
    pb = {v.id: v.position_m for v in b[-1].vehicles}
    assert pa.keys() == pb.keys() and all(np.array_equal(pa[k], pb[k]) for k in pa)


def _hall(anomalies):
    base = eps_hall_crowd(False, seed=4).model_dump()
    return Crowd(CrowdSpec(**{**base, "warmup_s": 10.0, "anomalies": anomalies}))


def test_runner_runs_and_loiterer_stands_still_in_their_windows():
    crowd = _hall([CrowdAnomaly(type="runs", start_s=1.0, duration_s=4.0), CrowdAnomaly(type="loiters", start_s=1.0, duration_s=4.0)])
    states = [crowd.state_at(k * 0.05) for k in range(0, 121)]
    log = {e["type"]: e for e in crowd.anomaly_log()}
    assert log["runs"]["person"] != log["loiters"]["person"]
    for e in log.values():
        assert e["start_s"] == pytest.approx(1.0, abs=0.011) and e["end_s"] == pytest.approx(5.0, abs=0.011)

    def of(name, lo, hi):
        return [(i * 0.05, p) for i, s in enumerate(states) for p in s if p.id == name and lo <= i * 0.05 <= hi]

    runner = of(log["runs"]["person"], 1.5, 4.9)
    assert runner and max(p.speed_mps for _, p in runner) > 2.4  # where gait.walk runs
    assert all(p.anomaly == "runs" for _, p in runner)
    walker_max = crowd.spec.desired_speed_mps + 3 * crowd.spec.desired_speed_sd_mps
    assert all(p.speed_mps <= walker_max + 0.05 for s in states for p in s if not p.anomaly)
    loiterer = of(log["loiters"]["person"], 1.5, 4.9)
    drift = max(math.dist(p.position_m[:2], loiterer[0][1].position_m[:2]) for _, p in loiterer)
    assert drift < 0.3, drift  # stands (neighbours may nudge them a little)
    assert all(p.anomaly == "" for s in states[-10:] for p in s)  # over after the window


def _state(t, anomaly):
    e = EntityState("vehicle.car.1", 7, "car", np.eye(4), np.zeros(3), anomaly=anomaly)
    return WorldState(tick=0, sim_time_s=t, entities={e.name: e})


def test_anomaly_events_start_and_end_with_the_entity_and_its_start_time():
    detector = EventDetector()
    events = [ev for t, a in [(0.0, ""), (1.0, "speeding"), (2.0, "speeding"), (3.0, "")] for ev in detector.update(_state(t, a))]
    assert [(e.type, e.sim_time_s, e.entity, e.instance_id) for e in events] == [
        ("anomaly_start", 1.0, "vehicle.car.1", 7), ("anomaly_end", 3.0, "vehicle.car.1", 7)]
    assert events[0].details == {"anomaly": "speeding"} and events[1].details == {"anomaly": "speeding", "start_s": 1.0}
    # On in the first state: its start is that state.
    assert [e.type for e in EventDetector().update(_state(0.0, "runs"))] == ["anomaly_start"]


def test_against_the_flow_turns_round_and_walks_back():
    crowd = _hall([CrowdAnomaly(type="against_flow", start_s=1.0, duration_s=4.0)])
    states = [crowd.state_at(k * 0.05) for k in range(0, 101)]
    (e,) = crowd.anomaly_log()
    assert e["start_s"] == pytest.approx(1.0, abs=0.011)
    track = {round(i * 0.05, 2): p for i, s in enumerate(states) for p in s if p.id == e["person"]}
    heading_before = np.array([math.cos(track[0.95].yaw_rad), math.sin(track[0.95].yaw_rad)])
    # Within two seconds they walk the other way: their displacement opposes their heading before.
    moved = track[3.0].position_m[:2] - track[1.0].position_m[:2]
    assert float(np.linalg.norm(moved)) > 0.5 and float(moved @ heading_before) < 0, (moved, heading_before)
    assert all(track[t].anomaly == "against_flow" for t in track if 1.05 <= t <= 4.95)


def test_groups_walk_together():
    """Groups of three share a visit and start side by side: they stay close (median spread
    ~1–2 m measured) while people alone are spread over the hall (~10–15 m)."""

    def spread(group_size):
        base = eps_hall_crowd(True, seed=2).model_dump()
        crowd = Crowd(CrowdSpec(**{**base, "agents": 60, "warmup_s": 0.0, "group_size": group_size}))
        at = {p.id: p.position_m[:2] for p in crowd.state_at(10.0)}
        out = []
        for g in range(0, 60, 3):
            names = [f"person-{k:05d}" for k in range(g, g + 3)]
            if all(n in at for n in names):
                out.append(np.mean([math.dist(at[a], at[b]) for a in names for b in names if a < b]))
        return float(np.median(out)), len(out)

    together, groups = spread((3, 3))
    alone, _ = spread((1, 1))
    assert groups >= 10 and together < 3.0 and alone > 3 * together, (together, alone)


def test_a_faller_stands_still_in_the_crowd_for_the_window_and_knows_how_far_into_it():
    crowd = _hall([CrowdAnomaly(type="falls", start_s=1.0, duration_s=4.0)])
    states = [crowd.state_at(k * 0.05) for k in range(0, 121)]
    (e,) = crowd.anomaly_log()
    track = [(round(i * 0.05, 2), p) for i, s in enumerate(states) for p in s if p.id == e["person"]]
    during = [(t, p) for t, p in track if 1.05 <= t <= 4.95]
    assert during and all(p.anomaly == "falls" and p.anomaly_duration_s == pytest.approx(4.0) for _, p in during)
    assert all(p.anomaly_elapsed_s == pytest.approx(t - e["start_s"], abs=1e-9) for t, p in during)
    drift = max(math.dist(p.position_m[:2], during[0][1].position_m[:2]) for _, p in during)
    assert drift < 0.3, drift
    assert all(p.anomaly == "" for t, p in track if t >= 5.05)


def test_a_fall_goes_down_lies_on_the_floor_and_gets_up_again():
    from mss_server.world.world import _fallen, _Look
    from scenes import people
    from scenes.people import gait

    assert gait.fall_fraction(0.0, 10.0) == 0.0 and gait.fall_fraction(10.0, 10.0) == 0.0
    assert gait.fall_fraction(gait.FALL_S, 10.0) == 1.0 and gait.fall_fraction(10.0 - gait.RISE_S, 10.0) == 1.0
    ramp = [gait.fall_fraction(t, 10.0) for t in np.linspace(0.0, gait.FALL_S, 20)]
    assert all(b >= a for a, b in zip(ramp, ramp[1:]))
    assert 0.0 < gait.fall_fraction(0.5, 1.0) < 1.0  # a short window falls and rises in proportion

    identity = people.identity_for(1, "person.faller")
    model = people.person_model(identity)
    look = _Look(people.template_name(identity), model.legs, gait.stride_m(model.legs), False, False)
    walking = gait.walk(1.0, 1.3, model.legs)
    start = np.eye(4)
    start[:3, 3] = (3.0, -2.0, 0.0)
    assert _fallen(start, walking, look, 0.0) == (start, walking)
    tops = []
    for fraction in (0.25, 0.5, 1.0):
        pose, joints = _fallen(start, walking, look, fraction)
        world = model.posed(joints) @ pose[:3, :3].T + pose[:3, 3]
        assert world[:, 2].min() == pytest.approx(0.0, abs=1e-9)  # on the floor, never through it
        tops.append(world[:, 2].max())
    assert tops[0] > tops[1] > tops[2]
    nose = model.joint_positions(joints)["nose"] @ pose[:3, :3].T + pose[:3, 3]
    height = model.identity.height_m
    assert tops[2] < 0.4 * height and nose[2] < 0.35  # lying: a bent leg below knee height, the face near the floor
    assert nose[0] - start[0, 3] > 0.6 * height  # fallen forward, along the way they faced (+x)


@pytest.fixture(scope="module")
def jaywalking():
    """A jaywalker from 2 s on: the first pedestrian found waiting at a red crossing."""
    spec = TrafficSpec(warmup_s=20.0, pedestrians=120, anomalies=[TrafficAnomaly(type="jaywalker", start_s=2.0, duration_s=25.0)])
    from mss_server.world.traffic import Traffic, build_network

    with Traffic(spec, build_network(spec)) as traffic:
        states = [traffic.state_at(k * STEP_S) for k in range(int(30.0 / STEP_S) + 1)]
        return states, {entry["type"]: entry for entry in traffic.anomaly_log()}


def test_a_jaywalker_walks_onto_its_crossing_while_the_light_shows_it_red(jaywalking):
    states, log = jaywalking
    e = log["jaywalker"]
    pid, (tl, link) = e["vehicle"], (e["signal"], e["link_index"])
    assert pid.startswith("person.") and e["start_s"] >= 2.0 - 1e-9
    entered = None
    for s in states:
        person = next((p for p in s.persons if p.id == pid), None)
        if person is None or s.time_s <= e["start_s"]:
            continue
        assert person.anomaly == "jaywalker" or s.time_s >= e["end_s"] - STEP_S / 2, s.time_s
        if "_c" in person.lane_id and person.lane_id.startswith(":"):  # its first instant on a crossing
            entered = s.time_s
            # The light of the same simulator step (a state's lanes and lights are both its last step's): red.
            assert s.signals[tl][link] in "rs", (s.time_s, s.signals[tl])
            break
    assert entered is not None, f"{pid} never stepped onto its crossing"
    # Just before: standing at the kerb, not labelled yet.
    before = [p for s in states if s.time_s < e["start_s"] - 1e-9 for p in s.persons if p.id == pid][-1]
    assert before.speed_mps <= 0.2 and before.anomaly == "" and before.lane_id.startswith(":")


def _crossing_entries(probability: float):
    """Every (person, on red?, labelled?) at the first state a pedestrian is on a crossing, in
    40 s of a city with ``probability`` of habitual jaywalkers."""
    from mss_server.world.anomalies import crossing_signals
    from mss_server.world.traffic import Traffic, build_network

    spec = TrafficSpec(warmup_s=20.0, pedestrians=120, jaywalk_probability=probability)
    with Traffic(spec, build_network(spec)) as traffic:
        crossings = crossing_signals(traffic._ls)
        entries, last = [], {}
        for k in range(int(40.0 / STEP_S) + 1):
            s = traffic.state_at(k * STEP_S)
            for p in s.persons:
                edge = p.lane_id.rsplit("_", 1)[0]
                if edge in crossings and last.get(p.id) != edge:
                    tl, link = crossings[edge]
                    entries.append((p.id, s.signals[tl][link] in "rs", p.anomaly == "jaywalker"))
                last[p.id] = edge
        return entries


def test_a_share_of_pedestrians_jaywalk_and_are_labelled_exactly_when_they_step_on_at_red():
    lawful = _crossing_entries(0.0)
    assert lawful and not any(red for _, red, _ in lawful)  # without jaywalkers everyone waits for green
    assert not any(label for *_, label in lawful)
    everyone = _crossing_entries(1.0)
    on_red = [e for e in everyone if e[1]]
    assert len(on_red) >= 10, len(on_red)  # they do not wait
    assert all(label == red for _, red, label in everyone)  # the label is the red entry, no more, no less
    some = _crossing_entries(0.3)
    some_red = {pid for pid, red, _ in some if red}
    assert 0 < len(some_red) < len(on_red) and {pid for pid, *_ in some} - some_red  # a share jaywalks, the rest do not


def test_a_named_wrong_way_driver_waits_until_it_fits_and_keeps_its_own_speed_factor():
    """Named, it starts only once it is on its leftmost lane with room ahead (a named vehicle
    inside a junction used to crash the step); class, lane change mode and speed factor are its
    own again once the window is over."""
    from mss_server.world.traffic import Traffic, build_network

    spec = TrafficSpec(warmup_s=20.0, anomalies=[TrafficAnomaly(type="wrong_way", start_s=0.0, duration_s=3.0, vehicle="car.3")])
    with Traffic(spec, build_network(spec)) as traffic:
        ls = traffic._ls
        own = (ls.vehicle.getSpeedFactor("car.3"), ls.vehicle.getVehicleClass("car.3"), ls.vehicle.getLaneChangeMode("car.3"))
        for k in range(int(60.0 / STEP_S) + 1):
            traffic.state_at(k * STEP_S)
            (e,) = traffic.anomaly_log() or [None]
            if e is not None and e["end_s"] is not None:
                break
        assert e is not None and e["vehicle"] == "car.3" and e["end_s"] is not None, e
        assert (ls.vehicle.getSpeedFactor("car.3"), ls.vehicle.getVehicleClass("car.3"), ls.vehicle.getLaneChangeMode("car.3")) == own
