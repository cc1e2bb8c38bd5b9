"""City traffic on SUMO: the network, its geometry, and a deterministic, finite simulation."""

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from mss_server.world import traffic
from mss_server.world.traffic import Traffic, build_network, read_network
from scenes.traffic_spec import TrafficSpec, VehicleClassSpec

SMALL = TrafficSpec(
    grid_x=3, grid_y=3,
    vehicles=[
        VehicleClassSpec(name="car", class_name="car", template="car", count=25),
        VehicleClassSpec(name="car_fast", class_name="car", template="car", count=8, speed_factor=1.3),
        VehicleClassSpec(name="bus", class_name="bus_truck", template="bus", sumo_vclass="bus", count=3, length_m=12, width_m=2.55, height_m=3.2),
    ],
    pedestrians=15,
    warmup_s=10,
)


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("sumo-cache")


@pytest.fixture
def open_traffic(cache_dir):
    """Starts Traffic for a spec; whatever happens, closes it (libsumo holds one per process)."""
    opened: list[Traffic] = []

    def start(spec: TrafficSpec) -> Traffic:
        opened.append(Traffic(spec, build_network(spec, cache_dir)))
        return opened[-1]

    try:
        yield start
    finally:
        for t in opened:
            t.close()


def _assert_sane(state) -> None:
    for v in state.vehicles:
        assert np.all(np.isfinite(v.position_m)) and math.isfinite(v.yaw_rad), v
        assert math.isfinite(v.speed_mps) and v.speed_mps >= 0, v
        assert v.blinker in (-1, 0, 1)
    for p in state.persons:
        assert np.all(np.isfinite(p.position_m)) and math.isfinite(p.yaw_rad) and p.speed_mps >= 0, p


# --------------------------------------------------------------------------- network


def test_the_network_is_built_once_then_read_from_the_cache(tmp_path, monkeypatch):
    calls = []
    real_run = traffic.subprocess.run
    monkeypatch.setattr(traffic.subprocess, "run", lambda *a, **k: calls.append(a) or real_run(*a, **k))
    first = build_network(SMALL, tmp_path)
    second = build_network(SMALL, tmp_path)
    assert first == second and first.is_file() and len(calls) == 1
    # No half-built leftovers beside the entry; another network gets another entry.
    assert [p.name for p in tmp_path.iterdir()] == [first.parent.name]
    assert build_network(SMALL.model_copy(update={"block_m": 70.0}), tmp_path) != first
    # The network does not depend on the demand.
    assert build_network(SMALL.model_copy(update={"pedestrians": 3, "seed": 9}), tmp_path) == first


def test_a_failing_netgenerate_names_its_command_and_stderr(tmp_path, monkeypatch):
    real = traffic._netgenerate_command
    monkeypatch.setattr(traffic, "_netgenerate_command", lambda spec, out: real(spec, out) + ["--no-such-option"])
    with pytest.raises(traffic.NetworkBuildError, match="netgenerate.*--no-such-option(.|\n)*no-such-option"):
        build_network(SMALL, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_geometry_has_two_lane_roads_sidewalks_crossings_junctions_and_signals(cache_dir):
    import sumolib

    net_path = build_network(SMALL, cache_dir)
    geo = read_network(net_path)
    kinds = Counter(lane.kind for lane in geo.lanes)
    road_lanes = Counter(lane.edge_id for lane in geo.lanes if lane.kind == "road")
    # 3 × 3 junctions: 12 two-way streets, 24 one-way edges of 2 lanes each.
    assert len(road_lanes) == 24 and set(road_lanes.values()) == {2}
    assert {lane.edge_id for lane in geo.lanes if lane.kind == "sidewalk"} == set(road_lanes)
    assert kinds["crossing"] > 0 and all(lane.edge_id.startswith(":") for lane in geo.lanes if lane.kind == "crossing")
    assert not any(lane.edge_id.startswith(":") for lane in geo.lanes if lane.kind != "crossing")
    for lane in geo.lanes:
        assert lane.shape_m.ndim == 2 and lane.shape_m.shape[1] == 2 and lane.width_m > 0
    assert len(geo.junctions) == 9 and all(len(j.polygon_m) >= 3 for j in geo.junctions)

    # One signal head per link index of every light, standing on the right edge of its lane's end.
    net = sumolib.net.readNet(str(net_path), withPrograms=True)
    assert len(net.getTrafficLights()) == 9
    for tls in net.getTrafficLights():
        n_links = len(next(iter(tls.getPrograms().values())).getPhases()[0].state)
        heads = [s for s in geo.signals if s.tl_id == tls.getID()]
        assert sorted(s.link_index for s in heads) == list(range(n_links))
    # Each stands where the end of a road lane (or the start of a crossing) meets its right edge.
    anchors = []
    for lane in geo.lanes:
        if lane.kind == "road":
            p, u = lane.shape_m[-1], lane.shape_m[-1] - lane.shape_m[-2]
        elif lane.kind == "crossing":
            p, u = lane.shape_m[0], lane.shape_m[1] - lane.shape_m[0]
        else:
            continue
        u = u / np.linalg.norm(u)
        anchors.append((p + np.array([u[1], -u[0]]) * lane.width_m / 2, math.atan2(u[1], u[0])))
    for head in geo.signals:
        assert any(np.linalg.norm(head.position_m - p) < 1e-9 and abs(head.heading_rad - h) < 1e-9 for p, h in anchors), head


def test_every_signal_heads_pole_stands_off_the_road_beyond_its_kerb(cache_dir):
    """Poles stood 1 m right of their own lane's edge: for the inner lane of an approach, in
    the outer lane, where the traffic drove through them (and the bus's camera met one)."""
    import shapely
    from shapely.geometry import LineString

    geo = read_network(build_network(SMALL, cache_dir))
    road = shapely.union_all([LineString(lane.shape_m).buffer(lane.width_m / 2, cap_style="flat") for lane in geo.lanes if lane.kind == "road"])
    heads = [h for h in geo.signals if not np.array_equal(h.kerb_m, h.position_m)]
    assert heads  # the inner lanes' heads
    for head in geo.signals:
        side = np.array([math.sin(head.heading_rad), -math.cos(head.heading_rad)])
        assert np.isclose(np.linalg.norm(head.kerb_m - head.position_m) % 3.2, 0.0, atol=0.05) or np.array_equal(head.kerb_m, head.position_m)
        forward = np.array([math.cos(head.heading_rad), math.sin(head.heading_rad)])
        pole = head.kerb_m + (-forward if head.pedestrian else side) * 1.0  # scenes/city.py's pole: 1 m beyond the kerb
        assert road.distance(shapely.Point(pole)) > 0.5, head
        assert road.distance(shapely.Point(head.kerb_m)) < 0.05, head  # the kerb is the road's edge


def test_the_default_city_covers_about_65000_square_metres(cache_dir):
    xmin, ymin, xmax, ymax = read_network(build_network(TrafficSpec(), cache_dir)).bounds_m
    assert (xmax - xmin) * (ymax - ymin) == pytest.approx(65_000, rel=0.3)
    assert xmin < 0 < xmax and ymin < 0 < ymax  # junction A0 at the origin


def test_the_spec_rejects_nonsense():
    with pytest.raises(ValidationError):
        TrafficSpec(step_s=0.0005)
    with pytest.raises(ValidationError):
        TrafficSpec(sidewalk_width_m=0)  # pedestrians and crossings need sidewalks
    with pytest.raises(ValidationError):
        TrafficSpec(vehicles=[VehicleClassSpec(name="a", class_name="car", template="car", count=1)] * 2)
    with pytest.raises(ValidationError):
        VehicleClassSpec(name="a.b", class_name="car", template="car", count=1)
    with pytest.raises(ValidationError):
        TrafficSpec(lane_change_params={"speedGain": 1.0})


# --------------------------------------------------------------------------- simulation


def _run(t: Traffic, times) -> list:
    return [t.state_at(x) for x in times]


def _flatten(states) -> list:
    return [
        (v.id, tuple(v.position_m), v.yaw_rad, v.speed_mps, v.lane_id) for s in states for v in s.vehicles
    ] + [(p.id, tuple(p.position_m), p.yaw_rad) for s in states for p in s.persons] + [sorted(s.signals.items()) for s in states]


def test_the_same_seed_gives_the_same_city_and_another_seed_another(open_traffic):
    times = [0.0, 0.05, 1 / 3, 2.0, 7.5, 15.0]
    a = open_traffic(SMALL)
    first = _run(a, times)
    a.close()
    b = open_traffic(SMALL)
    again = _run(b, times)
    b.close()
    c = open_traffic(SMALL.model_copy(update={"seed": SMALL.seed + 1}))
    other = _run(c, times)
    assert len(first[0].vehicles) > 0 and len(first[0].persons) > 0  # populated from t = 0
    assert _flatten(first) == _flatten(again)
    assert _flatten(first) != _flatten(other)


def test_only_one_traffic_at_a_time(open_traffic):
    open_traffic(SMALL)
    with pytest.raises(RuntimeError, match="one simulation per process"):
        open_traffic(SMALL)


def test_interpolation_is_exact_at_steps_and_linear_between(open_traffic):
    import libsumo

    t = open_traffic(SMALL)
    dt = t.step_s
    k = 37
    at_a = t.state_at(k * dt)
    # At a step the state is SUMO's own: the front bumper is half a length ahead of the centre.
    for v in at_a.vehicles:
        front = v.position_m[:2] + v.length_m / 2 * np.array([math.cos(v.yaw_rad), math.sin(v.yaw_rad)])
        np.testing.assert_allclose(front, libsumo.vehicle.getPosition(v.id), atol=1e-9)
        assert v.speed_mps == libsumo.vehicle.getSpeed(v.id)
    mid = t.state_at((k + 0.25) * dt)
    at_b = t.state_at((k + 1) * dt)
    a, m, b = ({v.id: v for v in s.vehicles} for s in (at_a, mid, at_b))
    both = a.keys() & b.keys()
    assert both
    for vid in both:
        np.testing.assert_allclose(m[vid].position_m, 0.75 * a[vid].position_m + 0.25 * b[vid].position_m, atol=1e-9)
        assert m[vid].speed_mps == pytest.approx(0.75 * a[vid].speed_mps + 0.25 * b[vid].speed_mps)
        turn = (b[vid].yaw_rad - a[vid].yaw_rad + math.pi) % (2 * math.pi) - math.pi
        assert abs((m[vid].yaw_rad - a[vid].yaw_rad + math.pi) % (2 * math.pi) - math.pi - 0.25 * turn) < 1e-9
    for vid in (a.keys() | b.keys()) - both:
        assert vid in m
    assert _flatten([t.state_at((k + 1) * dt)]) == _flatten([at_b])  # asking twice is no step
    with pytest.raises(ValueError, match="only moves forward"):
        t.state_at(k * dt)
    with pytest.raises(ValueError):
        t.advance_to(-1.0)


def test_drivers_differ_in_speed_and_overtake_each_other(open_traffic):
    """On the default city within a minute of SUMO time some vehicle passes another that is
    moving, on a parallel lane of the same edge."""
    import libsumo

    t = open_traffic(TrafficSpec())
    lanes = {lane.id: lane for lane in t.network.lanes if lane.kind == "road"}
    factors = [libsumo.vehicle.getSpeedFactor(v) for v in libsumo.vehicle.getIDList()]
    assert np.std(factors) > 0.1

    def along(v):
        lane = lanes.get(v.lane_id)
        if lane is None:
            return None
        start, end = lane.shape_m[0], lane.shape_m[-1]
        return lane.edge_id, lane.index, float(np.dot(v.position_m[:2] - start, (end - start) / np.linalg.norm(end - start))), v.speed_mps

    overtakes, previous, top_speed = [], {}, Counter()
    for k in range(121):
        state = t.state_at(0.5 * k)
        _assert_sane(state)
        now = {v.id: x for v in state.vehicles if (x := along(v))}
        for v in state.vehicles:
            top_speed[v.id] = max(top_speed[v.id], v.speed_mps)
        for a in now.keys() & previous.keys():
            for b in now.keys() & previous.keys():
                (ea, la, sa, _), (eb, lb, sb, vb) = now[a], now[b]
                (pea, pla, psa, _), (peb, plb, psb, pvb) = previous[a], previous[b]
                if ea == eb == pea == peb and la != lb and pla != plb and psa < psb and sa > sb and min(vb, pvb) > 1.0:
                    overtakes.append((0.5 * k, a, b, ea))
        previous = now
    assert overtakes, "no vehicle passed a moving one within 60 s"
    assert np.ptp(list(top_speed.values())) > 3.0


@pytest.mark.parametrize(
    "name, spec",
    [
        ("tiny headways, dense", SMALL.model_copy(update={"vehicles": [
            VehicleClassSpec(name="car", class_name="car", template="car", count=250, min_gap_m=0.1, speed_factor=1.2),
            VehicleClassSpec(name="truck", class_name="bus_truck", template="truck", sumo_vclass="truck", count=20, min_gap_m=0.1, length_m=8, decel_mps2=3.0),
        ]})),
        ("step 1/120 s", SMALL.model_copy(update={"step_s": 1 / 120})),
        ("step 1 s", SMALL.model_copy(update={"step_s": 1.0})),
        ("empty city", SMALL.model_copy(update={"vehicles": [], "pedestrians": 0})),
    ],
)
def test_stiff_and_extreme_cases_stay_finite(open_traffic, name, spec):
    t = open_traffic(spec)
    assert t.step_s == pytest.approx(spec.step_s, abs=0.0005)  # SUMO keeps whole milliseconds
    for k in range(41):
        _assert_sane(t.state_at(0.5 * k))
    assert isinstance(t.collisions, int) and t.collisions >= 0
    if spec.vehicles:
        assert t.state_at(20.0).vehicles
    else:
        assert not t.state_at(20.0).vehicles and not t.state_at(20.0).persons


def test_collisions_are_counted_not_hidden(open_traffic):
    import libsumo

    t = open_traffic(SMALL.model_copy(update={"pedestrians": 0}))
    assert t.collisions == 0
    # A driver who ignores everyone (SUMO's speed mode 0) at full speed hits someone soon.
    reckless = t.state_at(0.0).vehicles[0].id
    libsumo.vehicle.setSpeedMode(reckless, 0)
    libsumo.vehicle.setSpeed(reckless, 15.0)
    touching = 0
    for k in range(1, 121):
        t.state_at(0.25 * k)
        touching = max(touching, libsumo.simulation.getCollidingVehiclesNumber())
    assert t.collisions >= 1 and touching >= 1


def test_a_named_vehicle_joins_the_traffic_outside_the_counts(open_traffic):
    t = open_traffic(SMALL)
    vid = t.add_named_vehicle("bus_line", "bus")
    with pytest.raises(ValueError, match="already"):
        t.add_named_vehicle("bus_line", "bus")
    with pytest.raises(KeyError, match="no vehicle class"):
        t.add_named_vehicle("tram", "tram")
    state = t.state_at(5.0)
    bus = [v for v in state.vehicles if v.id == vid]
    assert bus and bus[0].vclass == "bus" and bus[0].class_name == "bus_truck" and bus[0].template == "bus"
    assert sum(v.vclass == "bus" for v in state.vehicles) == 3 + 1


@pytest.mark.slow
def test_a_thousand_vehicles_on_a_bigger_grid(open_traffic):
    spec = TrafficSpec(
        grid_x=8, grid_y=8,
        vehicles=[
            VehicleClassSpec(name="car", class_name="car", template="car", count=900),
            VehicleClassSpec(name="truck", class_name="bus_truck", template="truck", sumo_vclass="truck", count=100, length_m=8),
        ],
        pedestrians=200,
        warmup_s=30,
    )
    t = open_traffic(spec)
    for k in range(21):
        state = t.state_at(0.5 * k)
        _assert_sane(state)
    # SUMO inserts a vehicle only where there is room: 892 of 1,000 are on the road at 40 s
    # (916 before the network had turnaround connections, whose links lengthen the lights'
    # programmes), 973 at 90 s. (Its speed is benchmarks/world_step.py's, not a test's.)
    assert len(state.vehicles) > 850 and len(state.persons) == 200
