"""Scenario files: validation with the line of the error, round trips, the knobs reaching the
simulators, determinism by seed, and the extremes of population."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenes import scenario as sc
from mss_server.world.world import World

GOOD = """\
name = "t"
scene = "eps_lite"
seed = 5

[weather]
kind = "overcast"

[population]
people = 12

[[event]]
type = "runs"
start_s = 1.0

[[event]]
type = "loiters"
start_s = 2.0
duration_s = 3.0
"""


def test_shipped_scenarios_load_and_round_trip():
    names = sc.shipped_names()
    assert {"rush_hour", "night_rain", "empty_sunday", "exam_day"} <= set(names)
    for name in names:
        s = sc.load_scenario(name)
        assert sc.parse_scenario(s.to_toml()) == s


@pytest.mark.parametrize(("text", "line", "field"), [
    (GOOD.replace('kind = "overcast"', 'kind = "snow"'), 6, "weather.kind"),
    (GOOD.replace("people = 12", "people = 401"), 9, "population.people"),
    (GOOD.replace("duration_s = 3.0", "duration_s = -1"), 18, "event.1.duration_s"),
    (GOOD.replace('type = "loiters"', 'type = "moonwalks"'), 16, "event.1.type"),
    (GOOD.replace("seed = 5", "seed = 5\ncolour = 3"), 4, "colour"),
    (GOOD.replace("seed = 5", "seed = -5"), 3, "seed"),
])
def test_errors_name_the_line_and_the_field(text, line, field):
    with pytest.raises(sc.ScenarioError) as err:
        sc.parse_scenario(text, "my.toml")
    assert str(err.value).startswith(f"my.toml:{line}: field {field}:"), str(err.value)


def test_bad_toml_names_its_line():
    with pytest.raises(sc.ScenarioError, match=r"^x.toml:5: not valid TOML"):
        sc.parse_scenario(GOOD.replace("[weather]", "[weather"), "x.toml")


def test_anomalies_and_population_must_fit_the_scene():
    with pytest.raises(sc.ScenarioError, match="'stalled_vehicle' does not happen in the hall"):
        sc.parse_scenario(GOOD.replace('type = "runs"', 'type = "stalled_vehicle"'))
    with pytest.raises(sc.ScenarioError, match="the city has pedestrians"):
        sc.parse_scenario(GOOD.replace('scene = "eps_lite"', 'scene = "city"').replace('type = "runs"', 'type = "speeding"')
                          .replace('type = "loiters"', 'type = "speeding"'))


def test_the_crowd_step_reaches_the_hall_and_round_trips():
    text = GOOD.replace("seed = 5", "seed = 5\ncrowd_step_s = 0.02")
    s = sc.parse_scenario(text)
    assert sc.parse_scenario(s.to_toml()) == s
    assert sc.build(s).crowd.step_s == 0.02
    assert sc.build(sc.parse_scenario(GOOD)).crowd.step_s == 0.01  # unset: the crowd's own default


@pytest.mark.parametrize(("change", "message"), [
    (lambda t: t.replace("seed = 5", "seed = 5\ncrowd_step_s = 0.08"), "field crowd_step_s: Input should be less than or equal to 0.05"),
    (lambda t: t.replace("seed = 5", "seed = 5\ncrowd_step_s = 0"), "field crowd_step_s: Input should be greater than 0"),
    # A runner at 6 m/s moves 0.3 m in 0.05 s: more than a person's 0.2 m disc.
    (lambda t: t.replace("seed = 5", "seed = 5\ncrowd_step_s = 0.05").replace('start_s = 1.0', 'start_s = 1.0\nspeed_mps = 6.0'),
     "event 1: a runner at 6.0 m/s moves 0.300 m per crowd step of 0.05 s"),
    (lambda t: 'scene = "city"\ncrowd_step_s = 0.02\n', "crowd_step_s is the hall's crowd step"),
])
def test_a_crowd_step_that_cannot_work_is_refused(change, message):
    with pytest.raises(sc.ScenarioError, match=message.replace("(", r"\(").replace(".", r"\.")):
        sc.parse_scenario(change(GOOD), "s.toml")


def test_rig_path_is_relative_to_the_scenario(tmp_path):
    (tmp_path / "s.toml").write_text(GOOD.replace('seed = 5', 'seed = 5\nrig = "cams.toml"'))
    assert sc.load_scenario(tmp_path / "s.toml").rig == str(tmp_path / "cams.toml")


def test_overrides_are_validated_and_vary_draws_distinct_reproducible_seeds():
    s = sc.parse_scenario(GOOD)
    assert sc.with_overrides(s, seed=9, weather="fog", people=40).model_dump(include={"seed", "population"}) == {
        "seed": 9, "population": {"people": 40, "vehicles": None, "cyclists": None, "pedestrians": None, "jaywalk_probability": None,
                                   "group_size": None}}
    with pytest.raises(sc.ScenarioError, match="population"):
        sc.with_overrides(s, vehicles=10)  # the hall has no vehicles
    runs = sc.vary(s, 5, master_seed=1)
    assert [r.seed for r in runs] == [r.seed for r in sc.vary(s, 5, master_seed=1)]
    assert len({r.seed for r in runs}) == 5 and {r.seed for r in runs} != {r.seed for r in sc.vary(s, 5, master_seed=2)}
    assert [r.name for r in runs] == [f"t_run{k}" for k in range(5)]


def test_hall_scenario_reaches_the_crowd_and_the_light():
    spec = sc.build(sc.parse_scenario(GOOD))
    assert spec.crowd.agents == 12 and spec.crowd.seed == 5
    assert [a.type for a in spec.crowd.anomalies] == ["runs", "loiters"]
    assert spec.lighting.sun_strength <= sc.OVERCAST_SUN_STRENGTH and spec.lighting.sky_rgb == sc.OVERCAST_SKY_RGB


def _positions(spec, t_s: float):
    world = World(spec)
    try:
        state = world.state_at(0, t_s)
    finally:
        world.close()
    return {n: (e.world_from_entity[:2, 3].copy(), e.template) for n, e in state.entities.items() if e.class_name == "person"}


def test_same_scenario_and_seed_same_world_another_seed_another():
    s = sc.parse_scenario(GOOD.replace("people = 12", "people = 30"))
    a = _positions(sc.build(s), 2.0)
    b = _positions(sc.build(s), 2.0)
    assert a.keys() == b.keys() and all(np.array_equal(a[k][0], b[k][0]) and a[k][1] == b[k][1] for k in a)
    c = _positions(sc.build(sc.with_overrides(s, seed=6)), 2.0)
    same_place = [k for k in a.keys() & c.keys() if np.allclose(a[k][0], c[k][0])]
    assert len(same_place) < len(a) // 4
    # Another seed, other people: the same names look different.
    assert sum(a[k][1] != c[k][1] for k in a.keys() & c.keys()) > len(a) // 2


def test_an_empty_hall():
    assert _positions(sc.build(sc.with_overrides(sc.parse_scenario(GOOD), people=0)), 1.0) == {}


def test_400_people_in_the_hall_do_not_overlap():
    from mss_server.world.crowd import Crowd

    spec = sc.build(sc.Scenario(scene="eps_full", seed=1, population=sc.Population(people=400)))
    crowd = Crowd(spec.crowd.model_copy(update={"warmup_s": 5.0}))
    closest = math.inf
    for k in range(1, 21):
        people = crowd.state_at(k * 0.1)
        p = np.array([q.position_m[:2] for q in people])
        i, j = np.triu_indices(len(p), 1)
        closest = min(closest, float(np.hypot(*(p[i] - p[j]).T).min()))
    assert len(people) >= 380
    print(f"400 people in eps_full: closest centres {closest:.3f} m (discs touch at {2 * spec.crowd.radius_m} m); "
          f"deepest overlap over every step {crowd.max_overlap_m * 1000:.1f} mm")
    assert crowd.max_overlap_m < 0.02  # 2 cm of two 20 cm discs
    assert closest > 2 * spec.crowd.radius_m - 0.02


def test_city_population_spreads_over_the_classes():
    spec = sc.build(sc.Scenario(scene="city", seed=4, hour=22.0, weather=sc.ScenarioWeather(kind="rain", wet_roads=True),
                                population=sc.Population(vehicles=600, cyclists=40, pedestrians=300)))
    t = spec.traffic
    motor = sum(v.count for v in t.vehicles if v.sumo_vclass != "bicycle")
    assert motor == 600 and t.vehicle_class("bicycle").count == 40 and t.pedestrians == 300 and t.seed == 4
    assert spec.lighting.night and spec.weather.kind == "rain"
    roads = [o for o in spec.objects if o.class_name == "road"]
    assert roads and all(o.roughness == sc.WET_ROAD_ROUGHNESS for o in roads)


def test_600_vehicles_and_300_pedestrians_all_on_the_road():
    from mss_server.world.traffic import Traffic, build_network

    spec = sc.build(sc.Scenario(scene="city", seed=4, population=sc.Population(vehicles=600, cyclists=0, pedestrians=300))).traffic
    spec = spec.model_copy(update={"warmup_s": 20.0})
    with Traffic(spec, build_network(spec)) as traffic:
        teleports = 0
        for k in range(1, 51):
            state = traffic.state_at(k * spec.step_s)
            teleports += traffic._ls.simulation.getStartingTeleportNumber()
        present = len([v for v in state.vehicles if not v.id.startswith("named.")])
        waiting = len(traffic._ls.simulation.getPendingVehicles())
    print(f"600 vehicles in the 4 × 4 city: {present} on the road, {waiting} waiting to enter, {len(state.persons)} pedestrians, "
          f"{teleports} teleports, {traffic.collisions} collisions")
    # SUMO inserts a vehicle where there is room: the rest wait their turn, none is lost or jumps.
    assert present + waiting == 600 and present >= 300 and len(state.persons) == 300 and teleports == 0


def _recorded(spec, path) -> str:
    import gzip

    from mss_server.world.recording import open_world

    world = open_world(spec, record_path=path)
    try:
        for k in range(31):
            world.state_at(k, k / 10)
    finally:
        world.close()
    with gzip.open(path, "rt", encoding="utf-8") as f:
        return f.read()


def test_same_scenario_and_seed_record_the_same_world_byte_for_byte(tmp_path):
    # The loiterer's window (0.5–2.5 s) starts and ends within the 3 s recorded.
    s = sc.parse_scenario(GOOD.replace("start_s = 2.0", "start_s = 0.5").replace("duration_s = 3.0", "duration_s = 2.0"))
    a = _recorded(sc.build(s), tmp_path / "a.jsonl.gz")
    b = _recorded(sc.build(s), tmp_path / "b.jsonl.gz")
    assert a == b and '"anomaly_start"' in a and '"anomaly_end"' in a
    assert _recorded(sc.build(sc.with_overrides(s, seed=6)), tmp_path / "c.jsonl.gz") != a
