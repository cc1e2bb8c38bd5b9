"""The four scenes of the seed: what they hold, what they leave out, and that they live."""

import subprocess
import sys

import numpy as np
import pytest

import scenes
from mss_client.semantics import CLASS_BY_NAME
from mss_server.world import World

pytestmark = pytest.mark.slow  # builds the city network and runs SUMO and JuPedSim warm-ups


@pytest.fixture(scope="module")
def city():
    return scenes.load("city_day")


@pytest.fixture(scope="module")
def hall():
    return scenes.load("eps_lite")


def test_the_scene_list_is_fixed_and_cheap():
    result = subprocess.run([sys.executable, "-m", "mss_client.cli", "scenes"], capture_output=True, text=True, timeout=60)
    names = [line.split()[0] for line in result.stdout.splitlines()]
    assert names == ["test", "eps_lite", "eps_full", "city_day", "city_night"]


def test_the_city_has_its_cameras_classes_and_simulations(city):
    assert len(city.cameras) >= 10
    parents = {c.parent: c for c in city.cameras if c.parent}
    assert city.entity(parents["bus_line"].parent).template == "bus"
    assert any(city.entity(p).template == "drone" for p in parents)
    assert city.traffic is not None and city.crowd is None
    classes = {o.class_name for o in city.objects} | {t.class_name for t in city.templates}
    assert {"road", "sidewalk", "building", "vegetation", "pole_sign", "person", "car", "bus_truck", "aircraft"} <= classes
    assert all(c in CLASS_BY_NAME for c in classes)
    assert len(city.signal_lamps) > 50 and city.signal_lamps_instance_id  # traffic lights show their state


def test_the_hall_has_its_cameras_and_no_traffic(hall):
    assert len(hall.cameras) >= 4
    assert hall.traffic is None and hall.crowd is not None
    assert {o.class_name for o in hall.objects} >= {"structure", "other", "pole_sign"} | {"floor", "wall", "ceiling", "stairs", "window", "door", "furniture"}


def test_the_hall_never_imports_sumo():
    code = (
        "import sys, scenes\nfrom mss_server.world import World\n"
        "w = World(scenes.load('eps_lite')); w.state_at(1, 0.5)\n"
        "bad = [m for m in sys.modules if 'sumo' in m]\nassert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)


def test_night_lamps_exist_only_at_night(city):
    night = scenes.load("city_night")
    assert city.lights and all(l.night_only for l in city.lights)
    assert not city.lighting.night and night.lighting.night
    # The surroundings' facades show lit windows after dark, glowing; by day the daylight curtain wall.
    outer = lambda spec: [o for o in spec.objects if o.name.startswith("outer_buildings_")]  # noqa: E731
    assert outer(city) and all(o.texture == "glass_facade" and not o.emissive for o in outer(city))
    assert all(o.texture == "night_facade" and o.emissive for o in outer(night))
    assert [o.shape for o in outer(night)] == [o.shape for o in outer(city)]


def test_city_traffic_moves_and_the_bus_line_is_on_the_road(city):
    world = World(city)
    try:
        a, b = world.state_at(1, 0.0), world.state_at(2, 2.0)
        vehicles = [n for n in a.entities if n.startswith("vehicle.")]
        assert len(vehicles) > 50 and any(n.startswith("pedestrian.") for n in a.entities)
        assert "bus_line" in a.entities and a.entities["bus_line"].class_name == "bus_truck"
        moved = [np.linalg.norm(b.entities[n].world_from_entity[:3, 3] - a.entities[n].world_from_entity[:3, 3]) for n in vehicles if n in b.entities]
        assert max(moved) > 5.0
        assert a.signals and all(set(s) <= set("rRyYgGuoOs") for s in a.signals.values())
        # Ids are unique, above the scene's fixed ones, and stay with their entity.
        ids = [e.instance_id for e in a.entities.values()]
        assert len(ids) == len(set(ids))
        assert all(b.entities[n].instance_id == a.entities[n].instance_id for n in a.entities if n in b.entities)
        assert all(np.isfinite(e.world_from_entity).all() for e in b.entities.values())
    finally:
        world.close()


def test_the_hall_crowd_walks_with_swinging_limbs(hall):
    world = World(hall)
    a, b = world.state_at(1, 0.0), world.state_at(2, 1.0)
    people = [n for n in a.entities if n.startswith("person.")]
    assert len(people) >= 20 and set(a.entities) == set(people)  # only what the scene declares
    walking = [n for n in people if n in b.entities and np.linalg.norm(a.entities[n].velocity_mps) > 0.5]
    assert walking
    assert any(abs(a.entities[n].joints["hip_l.flex"] - b.entities[n].joints["hip_l.flex"]) > 0.05 for n in walking)


def test_same_seed_same_world_other_seed_other_world():
    from scenes import hall

    def positions(spec):
        state = World(spec).state_at(1, 2.0)
        return sorted((n, tuple(np.round(e.world_from_entity[:3, 3], 9))) for n, e in state.entities.items())

    assert positions(hall.build(False, seed=1)) == positions(hall.build(False, seed=1))
    assert positions(hall.build(False, seed=1)) != positions(hall.build(False, seed=2))


def test_the_city_goes_on_to_the_skyline_built_up_with_parks_and_no_building_on_a_road(city):
    """Past the two outer rings the street grid goes on, built up: grass there is parks only,
    and no building (far block or skyline tower) stands on a road."""
    from shapely import contains_xy
    from shapely.geometry import MultiPolygon, Polygon
    from shapely.ops import unary_union

    from scenes.city import FAR_PARK_FRACTION, FAR_RINGS, OUTER_RINGS

    def area_of(obj, polygon: Polygon) -> float:
        v, f = np.asarray(obj.shape.vertices_m), np.asarray(obj.shape.faces)
        triangles = MultiPolygon([Polygon(t) for t in v[f][:, :, :2]])
        return triangles.intersection(polygon).area

    objects = {o.name: o for o in city.objects}
    b, rings = city.traffic.block_m, OUTER_RINGS + FAR_RINGS
    g = city.traffic.grid_x
    far_ring = Polygon([(-rings * b, -rings * b), ((g - 1 + rings) * b, -rings * b), ((g - 1 + rings) * b, (g - 1 + rings) * b),
                        (-rings * b, (g - 1 + rings) * b)]).difference(
        Polygon([(-OUTER_RINGS * b, -OUTER_RINGS * b), ((g + OUTER_RINGS) * b, -OUTER_RINGS * b),
                 ((g + OUTER_RINGS) * b, (g + OUTER_RINGS) * b), (-OUTER_RINGS * b, (g + OUTER_RINGS) * b)]))
    grass = area_of(objects["ground"], far_ring) / far_ring.area
    paved = area_of(objects["outer_plazas"], far_ring) / far_ring.area
    assert 0.3 * FAR_PARK_FRACTION < grass < 2 * FAR_PARK_FRACTION and paved > 0.4, (grass, paved)
    v, f = np.asarray(objects["outer_roads"].shape.vertices_m), np.asarray(objects["outer_roads"].shape.faces)
    roads = unary_union([Polygon(t) for t in v[f][:, :, :2]]).buffer(-0.01)
    for name in [n for n in objects if n.startswith("outer_buildings_")]:
        corners = np.asarray(objects[name].shape.vertices_m)[:, :2]
        assert not contains_xy(roads, corners[:, 0], corners[:, 1]).any(), name


def test_roof_details_stand_on_their_roofs_clear_of_the_edges_and_of_each_other():
    from scenes.city import PARAPET_M, _roof_details

    roofs = [(0.0, 0.0, 30.0, 24.0, 16.0), (40.0, 0.0, 70.0, 40.0, 38.4), (80.0, 0.0, 86.0, 6.0, 9.6)]  # the last too small
    objects = {o.name.split("_", 1)[1]: o for o in _roof_details("t", roofs)}
    assert set(objects) == {"parapets", "housings", "units"} or set(objects) == {"parapets", "units"}
    parapet = np.asarray(objects["parapets"].shape.vertices_m)
    assert parapet[:, 0].max() <= 70.0 and set(np.round(parapet[:, 2], 3)) <= {16.0, 16.0 + PARAPET_M[0], 38.4, 38.4 + PARAPET_M[0]}
    boxes = []
    for key in ("housings", "units"):
        if key in objects:
            v = np.asarray(objects[key].shape.vertices_m)
            n = len(v) // 20  # a box: its top's 4 vertices (all tops first), then its sides' 16
            tops, sides = v[:4 * n].reshape(n, 4, 3), v[4 * n:].reshape(n, 16, 3)
            boxes += [(t[:, 0].min(), t[:, 1].min(), t[:, 0].max(), t[:, 1].max(), s[:, 2].min()) for t, s in zip(tops, sides)]
    assert len(boxes) >= 2
    for k, (x0, y0, x1, y1, z) in enumerate(boxes):
        roof = next(r for r in roofs if r[0] <= x0 and x1 <= r[2])
        assert z == pytest.approx(roof[4]) and x0 >= roof[0] + 3 - 1e-9 and x1 <= roof[2] - 3 + 1e-9 and y0 >= roof[1] + 3 - 1e-9 and y1 <= roof[3] - 3 + 1e-9
        for a0, b0, a1, b1, _ in boxes[k + 1:]:
            assert a1 <= x0 or x1 <= a0 or b1 <= y0 or y1 <= b0  # no two overlap
