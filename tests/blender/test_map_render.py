"""The top-down map rendered by Blender (orthographic camera): every object lands on the
pixels the map's grid says, to the pixel."""

import numpy as np
import pytest

import scenes
from mss_client import protocol as p
from mss_client.decoding import decode_map
from mss_client.semantics import CLASS_BY_NAME, PALETTE_RGB
from mss_server.map_render import render_map
from mss_server.world import state_at_once
from scenes.extent import object_bounds_m

pytestmark = pytest.mark.blender


@pytest.fixture(scope="module")
def test_scene(renderer):
    spec = scenes.load("test")
    renderer.load_scene(spec)
    # At 1.5 s the bus (which starts over the parked car) and the drone are clear of the objects checked.
    renderer.set_world_state(state_at_once(spec, 1.5))
    return spec


def _footprint(grid, obj, shape):
    """Pixels whose centres lie inside the object's xy box, and those within 0.02 px of its edge."""
    lo, hi = object_bounds_m(obj)
    u = np.arange(shape[1])
    v = np.arange(shape[0])
    (u0, v1), (u1, v0) = grid.pixels_from_world([lo[:2], hi[:2]])
    inside = ((v[:, None] > v0) & (v[:, None] < v1)) & ((u[None, :] > u0) & (u[None, :] < u1))
    near_edge = (np.minimum(np.abs(u - u0), np.abs(u - u1))[None, :] < 0.02) | (np.minimum(np.abs(v - v0), np.abs(v - v1))[:, None] < 0.02)
    return inside, near_edge


def test_objects_appear_where_the_grid_says(renderer, test_scene):
    # 58×40 px over 84 m: 2.1 m per pixel, a grid whose pixel centres fall on no box edge.
    reply, parts = render_map(test_scene, renderer, p.GetMap(id=1, width_px=58, height_px=40, margin_m=2.0))
    m = decode_map(reply, parts)
    grid = m.grid
    semantic, rgb = m["semantic"], m["rgb"]
    assert semantic.shape == (40, 58) and rgb.shape == (40, 58, 3) and rgb.std() > 10
    expected = np.zeros(semantic.shape, bool)
    ambiguous = np.zeros(semantic.shape, bool)
    for name in ("building_a", "building_b", "building_c"):
        inside, near_edge = _footprint(grid, next(o for o in test_scene.objects if o.name == name), semantic.shape)
        assert inside.sum() >= 10, name
        expected |= inside
        ambiguous |= near_edge
    # Building pixels are exactly those whose centres fall in a building's footprint.
    seen = semantic == CLASS_BY_NAME["building"].id
    assert np.array_equal(seen[~ambiguous], expected[~ambiguous])
    # The road between the sidewalks, the sidewalk north of it.
    for xy, cls in (((30.0, 0.0), "road"), ((30.0, 7.0), "sidewalk"), ((-10.0, 15.0), "building")):
        u, v = np.round(grid.pixels_from_world([xy])[0]).astype(int)
        assert semantic[v, u] == CLASS_BY_NAME[cls].id, (xy, cls)
    # Outside the ground (the margin) is the background: sky.
    assert semantic[0, 0] == CLASS_BY_NAME["sky"].id
    assert set(np.unique(semantic)) <= set(range(len(PALETTE_RGB)))


def test_map_grid_is_exact_at_the_pixel_level(renderer, test_scene):
    # 0.25 m per pixel over building_c's south-west corner (-5, -19): the corner pixel and its
    # neighbours across both edges.
    reply, parts = render_map(test_scene, renderer, p.GetMap(id=2, width_px=336, height_px=336, margin_m=2.0, passes=["semantic"]))
    m = decode_map(reply, parts)
    assert m.grid.metres_per_px == pytest.approx(0.25)
    building = CLASS_BY_NAME["building"].id
    (u, v), = m.grid.pixels_from_world([[-5.0, -19.0]])  # on a pixel edge: centres at ±0.125 m
    assert u % 1 == pytest.approx(0.5) and v % 1 == pytest.approx(0.5)
    inside_u, inside_v = int(np.ceil(u)), int(np.floor(v))  # east of x = -5, north of y = -19
    assert m["semantic"][inside_v, inside_u] == building
    assert m["semantic"][inside_v, inside_u - 1] != building  # just west of the wall
    assert m["semantic"][inside_v + 1, inside_u] != building  # just south of it
    # The car, 4.3 × 1.8 m: every pixel whose centre is on it, and none beside it.
    car = next(o for o in test_scene.objects if o.name == "car_body")
    inside, near_edge = _footprint(m.grid, car, m["semantic"].shape)
    assert inside.sum() > 100 and (m["semantic"][inside & ~near_edge] == CLASS_BY_NAME["car"].id).all()
    grown, _ = _footprint(m.grid, car.model_copy(update={"shape": car.shape.model_copy(update={"size_m": (4.8, 2.3, 0.9)})}), m["semantic"].shape)
    assert not (m["semantic"][grown & ~inside & ~near_edge] == CLASS_BY_NAME["car"].id).any()


def test_map_of_a_blend_file_uses_the_box_blender_measured(renderer, tmp_path):
    from mss_server.blender.blend_import import describe
    from tests.blender.test_blend_and_weather import _make_blend

    path = tmp_path / "street.blend"
    _make_blend(path)  # a 40 m road plane and a 2 m car cube at the origin
    spec = describe(path)
    lo, hi = spec.blend.bounds_m
    assert np.allclose(lo, (-20, -20, 0)) and np.allclose(hi, (20, 20, 2))
    renderer.load_scene(spec)
    renderer.set_world_state(state_at_once(spec, 0.0))
    reply, parts = render_map(spec, renderer, p.GetMap(id=3, width_px=42, margin_m=1.0, passes=["semantic"]))  # 1 m per pixel
    m = decode_map(reply, parts)
    assert reply.bounds_m == pytest.approx((-21, -21, 21, 21)) and m.grid.metres_per_px == pytest.approx(1.0)
    semantic = m["semantic"]
    assert (semantic[20:22, 20:22] == CLASS_BY_NAME["car"].id).all()  # the cube, ±1 m around the centre
    assert semantic[5, 5] == CLASS_BY_NAME["road"].id and semantic[0, 0] == CLASS_BY_NAME["sky"].id
    assert (semantic == CLASS_BY_NAME["car"].id).sum() == 4
