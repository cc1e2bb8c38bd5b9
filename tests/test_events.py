"""World events from consecutive states: synthetic states, and the real city's traffic."""

import math

import numpy as np
import pytest

from mss_client import geometry
from mss_server.world.events import EventDetector, edge_of, lane_index
from mss_server.world.world import EntityState, WorldState


def _vehicle(name, iid, x, y, lane, yaw=0.0, class_name="car"):
    c, s = math.cos(yaw), math.sin(yaw)
    pose = geometry.pose(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), np.array([x, y, 0.0]))
    return EntityState(name, iid, class_name, pose, np.zeros(3), lane_id=lane)


def _state(t, *entities):
    return WorldState(tick=int(t * 10), sim_time_s=t, entities={e.name: e for e in entities})


def test_lane_ids_split_into_edge_and_index():
    assert edge_of("A0B0_1") == "A0B0" and lane_index("A0B0_1") == 1
    assert edge_of(":B0_3_0") == ":B0_3"


def test_a_vehicle_passing_another_in_the_next_lane_is_an_overtake():
    d = EventDetector()
    assert d.update(_state(0.0, _vehicle("a", 10, 0, 3.2, "E_1"), _vehicle("b", 11, 5, 0, "E_0"))) == []
    assert d.update(_state(0.5, _vehicle("a", 10, 4, 3.2, "E_1"), _vehicle("b", 11, 6, 0, "E_0"))) == []
    events = d.update(_state(1.0, _vehicle("a", 10, 10, 3.2, "E_1"), _vehicle("b", 11, 7, 0, "E_0")))
    assert [(e.type, e.entity, e.other, e.instance_id, e.other_instance_id, e.sim_time_s) for e in events] == [
        ("overtake", "a", "b", 10, 11, 1.0)]
    assert events[0].details == {"edge": "E", "lane": "E_1", "other_lane": "E_0"}


def test_overtakes_follow_the_direction_of_travel():
    # Westbound (yaw = π): "ahead" is smaller x.
    d = EventDetector()
    d.update(_state(0.0, _vehicle("a", 1, 10, 0, "W_1", math.pi), _vehicle("b", 2, 5, 3, "W_0", math.pi)))
    events = d.update(_state(1.0, _vehicle("a", 1, 1, 0, "W_1", math.pi), _vehicle("b", 2, 4, 3, "W_0", math.pi)))
    assert [(e.entity, e.other) for e in events] == [("a", "b")]


def test_creeping_side_by_side_is_no_overtake():
    d = EventDetector()
    for k, (xa, xb) in enumerate([(0, 1), (1.5, 1), (1.5, 2.9), (4.0, 3)]):
        assert d.update(_state(k, _vehicle("a", 1, xa, 0, "E_0"), _vehicle("b", 2, xb, 3, "E_1"))) == []


def test_passing_in_the_same_lane_or_on_another_edge_is_no_overtake():
    d = EventDetector()
    d.update(_state(0.0, _vehicle("a", 1, 0, 0, "E_0"), _vehicle("b", 2, 5, 0, "E_0"), _vehicle("c", 3, 2, 0, "F_1")))
    events = d.update(_state(1.0, _vehicle("a", 1, 9, 0, "E_0"), _vehicle("b", 2, 7, 0, "E_0"), _vehicle("c", 3, 1, 0, "F_1")))
    assert events == []


def test_lane_changes_on_one_edge_with_their_direction_not_turns():
    d = EventDetector()
    d.update(_state(0.0, _vehicle("a", 1, 0, 0, "E_0"), _vehicle("b", 2, 50, 3, "E_1"), _vehicle("c", 3, 90, 0, "E_0")))
    events = d.update(_state(0.1, _vehicle("a", 1, 1, 1, "E_1"), _vehicle("b", 2, 51, 2, "E_0"), _vehicle("c", 3, 91, 0, ":J_0_0")))
    assert [(e.type, e.entity, e.details["direction"], e.details["from_lane"], e.details["to_lane"]) for e in events] == [
        ("lane_change", "a", "left", "E_0", "E_1"), ("lane_change", "b", "right", "E_1", "E_0")]


def test_a_pedestrian_stepping_onto_and_off_a_crossing():
    d = EventDetector(crossing_lane_ids={":J_c0_0"})
    walker = lambda lane: _vehicle("pedestrian.p", 40, 0, 0, lane, class_name="person")  # noqa: E731
    d.update(_state(0.0, walker(":J_w0_0")))
    start = d.update(_state(0.1, walker(":J_c0_0")))
    assert [(e.type, e.entity, e.details) for e in start] == [("crossing_start", "pedestrian.p", {"crossing": ":J_c0_0"})]
    assert d.update(_state(0.2, walker(":J_c0_0"))) == []
    end = d.update(_state(0.3, walker(":J_w1_0")))
    assert [(e.type, e.sim_time_s) for e in end] == [("crossing_end", 0.3)]


def test_a_repeated_instant_finds_nothing():
    d = EventDetector()
    d.update(_state(1.0, _vehicle("a", 1, 0, 0, "E_0")))
    assert d.update(_state(1.0, _vehicle("a", 1, 0, 3, "E_1"))) == []


@pytest.mark.slow
def test_the_city_has_overtakes_lane_changes_and_crossings_in_two_minutes():
    import scenes
    from mss_server.world.world import World

    world = World(scenes.load("city_day"))
    try:
        detector = EventDetector(world.crossing_lane_ids)
        assert detector.crossing_lane_ids
        events = []
        for k in range(1, 1201):  # 120 s at 10 Hz
            events += detector.update(world.state_at(k, k / 10))
    finally:
        world.close()
    kinds = {e.type for e in events}
    assert {"overtake", "lane_change", "crossing_start", "crossing_end"} <= kinds, kinds
    for e in events:
        if e.type == "overtake":
            assert e.details["lane"] != e.details["other_lane"] and edge_of(e.details["lane"]) == e.details["edge"]
    counts = {k: sum(e.type == k for e in events) for k in sorted(kinds)}
    print("city events in 120 s:", counts)
