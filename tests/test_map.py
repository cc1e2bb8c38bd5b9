"""The top-down map: its grid (pixel ↔ world), the scene's extent and the `get_map` request,
through the service with the fake renderer (which paints each object's footprint)."""

import numpy as np
import pytest

import scenes
from mss_client import protocol as p
from mss_client.decoding import decode_map
from mss_client.minimap import MapGrid
from mss_client.semantics import CLASS_BY_NAME
from mss_server.publisher import Publisher
from mss_server.service import Service, ServiceSettings
from scenes.extent import object_bounds_m, scene_bounds_m
from scenes.spec import Box, SceneObject, SceneSpec
from tests.fakes import FakeRenderer


def test_grid_maps_pixel_centres_and_back():
    grid = MapGrid(-10.0, -5.0, 10.0, 5.0, 40, 20)  # 0.5 m per pixel
    assert grid.metres_per_px == 0.5
    # Pixel (0, 0) is the top-left (north-west) corner; its centre is a quarter metre in.
    assert np.allclose(grid.world_from_pixels([[0, 0]]), [[-9.75, 4.75]])
    assert np.allclose(grid.world_from_pixels([[39, 19]]), [[9.75, -4.75]])
    # The image's edges: u = -0.5 is x_min, v = -0.5 is y_max.
    assert np.allclose(grid.world_from_pixels([[-0.5, -0.5], [39.5, 19.5]]), [[-10, 5], [10, -5]])
    xy = np.random.default_rng(0).uniform(-10, 10, (50, 2))
    assert np.allclose(grid.world_from_pixels(grid.pixels_from_world(xy)), xy)
    M = grid.world_from_pixel
    assert np.allclose((M @ [3, 7, 1])[:2], grid.world_from_pixels([[3, 7]])[0])


def test_fit_keeps_pixels_square_and_centres_the_area():
    grid = MapGrid.fit((0, 0, 100, 50), 200)  # height from the aspect ratio
    assert (grid.width_px, grid.height_px) == (200, 100) and grid.bounds_m == (0, 0, 100, 50)
    wide = MapGrid.fit((0, 0, 100, 50), 100, 100, margin_m=5)  # forced square: y grows, centred
    assert wide.metres_per_px == pytest.approx(1.1)
    assert wide.bounds_m == pytest.approx((-5, -30, 105, 80))
    with pytest.raises(ValueError, match="x_max > x_min"):
        MapGrid.fit((0, 0, 0, 10), 64)
    with pytest.raises(ValueError, match="square"):
        MapGrid(0, 0, 10, 10, 10, 20)


def test_map_camera_looks_straight_down_north_up():
    grid = MapGrid(-10.0, -5.0, 10.0, 5.0, 40, 20)
    T = grid.world_from_camera(30.0)
    assert np.allclose(T[:3, 3], [0, 0, 30])
    assert np.allclose(T[:3, 2], [0, 0, -1])  # forward: down
    assert np.allclose(T[:3, 0], [1, 0, 0]) and np.allclose(T[:3, 1], [0, -1, 0])  # right = east, down = south
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)


def test_extent_of_turned_objects_and_of_the_test_scene():
    obj = SceneObject(name="b", shape=Box(size_m=(4, 2, 2)), class_name="building", position_m=(10, 0, 1), rotation_deg=(0, 0, 90))
    lo, hi = object_bounds_m(obj)
    assert np.allclose(lo, [9, -2, 0]) and np.allclose(hi, [11, 2, 2])  # turned 90°: 2 m along x, 4 along y
    lo, hi = scene_bounds_m(scenes.load("test"))
    assert np.allclose(lo[:2], [-40, -40]) and np.allclose(hi[:2], [40, 40])  # the 80 m ground plane
    assert hi[2] == pytest.approx(22.0)  # building_b's roof
    with pytest.raises(ValueError, match="no static objects"):
        scene_bounds_m(SceneSpec(name="empty", description="", objects=[]))


def _service(spec=None):
    renderer = FakeRenderer()
    spec = spec or scenes.load("test")
    renderer.load_scene(spec)
    svc = Service(spec, renderer, Publisher(None, None, threaded=False), ServiceSettings(mode="on_demand"), 0.0)
    return svc, renderer


def _get_map(svc, **fields):
    out = svc.handle("c1", p.GetMap(id=5, **fields).model_dump_json().encode(), 0.0)
    assert len(out) == 1
    return out[0]


def test_get_map_reply_shape_bounds_and_passes():
    svc, renderer = _service()
    o = _get_map(svc, width_px=160)
    reply = o.reply
    assert isinstance(reply, p.MapImage), reply
    assert (reply.width_px, reply.height_px) == (160, 160)  # the square test scene
    assert reply.bounds_m == pytest.approx((-42, -42, 42, 42))  # ± 40 m ground, 2 m margin
    assert reply.metres_per_px == pytest.approx(84 / 160)
    assert reply.scene_bounds_m == pytest.approx((-40, -40, 0, 40, 40, 22))
    assert reply.camera_height_m == pytest.approx(23.0)
    assert [(i.name, i.dtype, i.shape) for i in reply.passes] == [("rgb", "uint8", [160, 160, 3]), ("semantic", "uint8", [160, 160])]
    view = renderer.calls[-1][0]
    assert view.ortho_width_m == pytest.approx(84) and (view.width_px, view.height_px) == (160, 160)
    m = decode_map(p.REPLY_ADAPTER.validate_json(reply.model_dump_json()), o.parts)
    assert m["rgb"].shape == (160, 160, 3) and m["semantic"].shape == (160, 160)


def test_map_pixels_show_the_objects_the_grid_says():
    svc, _ = _service()
    o = _get_map(svc, width_px=200, height_px=120, margin_m=0)
    m = decode_map(o.reply, o.parts)
    grid = m.grid
    assert grid.height_px == 120 and grid.metres_per_px == pytest.approx(80 / 120)  # widened in x to stay square
    spec = scenes.load("test")
    for name, cls in (("building_b", "building"), ("car_body", "car"), ("building_c", "building")):
        obj = next(x for x in spec.objects if x.name == name)
        u, v = np.round(grid.pixels_from_world([obj.position_m])[0]).astype(int)
        assert m["semantic"][v, u] == CLASS_BY_NAME[cls].id, name
    # The street between the sidewalks is road; north of the street the sidewalk.
    u, v = np.round(grid.pixels_from_world([[30, 0]])[0]).astype(int)
    assert m["semantic"][v, u] == CLASS_BY_NAME["road"].id
    u, v = np.round(grid.pixels_from_world([[30, 7]])[0]).astype(int)
    assert m["semantic"][v, u] == CLASS_BY_NAME["sidewalk"].id


def test_cut_height_leaves_out_what_is_above():
    svc, _ = _service()
    crown = [[17.5, 7.0]]  # the tree's crown (2.5…6.5 m up) over the sidewalk, beside its trunk
    for cut_m, seen in ((None, "vegetation"), (2.0, "sidewalk")):
        o = _get_map(svc, width_px=160, cut_height_m=cut_m, passes=["semantic"])
        m = decode_map(o.reply, o.parts)
        assert list(m.passes) == ["semantic"]
        u, v = np.round(m.grid.pixels_from_world(crown)[0]).astype(int)
        assert m["semantic"][v, u] == CLASS_BY_NAME[seen].id, cut_m
    assert o.reply.camera_height_m == 2.0


def test_bad_map_requests_are_typed_errors():
    svc, _ = _service()
    assert _get_map(svc, cut_height_m=-5.0).reply.code == "bad_request"
    out = svc.handle("c1", b'{"id": 3, "type": "get_map", "width_px": 4}', 0.0)
    assert out[0].reply.code == "bad_request" and "width_px" in out[0].reply.message
    out = svc.handle("c1", b'{"id": 4, "type": "get_map", "passes": ["depth"]}', 0.0)
    assert out[0].reply.code == "bad_request"
    # A very elongated scene at a small width would need a map below the minimum height.
    long = SceneSpec(name="long", description="", objects=[SceneObject(name="r", shape=Box(size_m=(1000, 1, 1)), class_name="road")])
    svc, _ = _service(long)
    reply = _get_map(svc, width_px=64, margin_m=0).reply
    assert reply.code == "bad_request" and "height_px" in reply.message


def test_the_orthographic_view_survives_the_trip_to_a_render_worker():
    from mss_server.workers.wire import decode_view, encode_view

    svc, renderer = _service()
    _get_map(svc, width_px=64)
    view = renderer.calls[-1][0]
    back = decode_view(encode_view(view))
    assert back.ortho_width_m == view.ortho_width_m == pytest.approx(84.0)
    assert np.array_equal(back.world_from_camera, view.world_from_camera)
