"""Tiny analytic renders: what the camera math predicts is what Blender draws."""

import bpy
import numpy as np
import pytest

import scenes
from mss_client import geometry
from mss_client.semantics import CLASS_BY_NAME, PALETTE_RGB
from mss_server.cameras import scene_camera_view
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import World
from scenes.spec import Box, Lighting, Plane, SceneObject, SceneSpec, Sphere

pytestmark = pytest.mark.blender

ALL = frozenset(RenderPass)
LABELS = frozenset({RenderPass.INSTANCE, RenderPass.SEMANTIC, RenderPass.DEPTH})
FAST = RenderQuality(engine="workbench", samples=1)


def _load_test_scene(renderer):
    spec = scenes.load("test")
    renderer.load_scene(spec)
    state = World(spec).state_at(0, 0.0)
    renderer.set_world_state(state)
    return spec, state


def _scene_view(spec, state, name, w=32, h=24):
    return scene_camera_view(spec, spec.camera(name), state, w, h)


def _view(name, eye, target, w=32, h=24, fov=60.0):
    return CameraView(name=name, width_px=w, height_px=h, fov_deg=fov, world_from_camera=geometry.look_at(eye, target))


@pytest.mark.parametrize("fov_deg", [60.0, 120.0])
def test_camera_inside_a_10m_sphere_sees_depth_10(renderer, fov_deg):
    sphere = SceneObject(name="shell", shape=Sphere(radius_m=10.0, subdivisions=6), class_name="structure")
    renderer.load_scene(SceneSpec(name="sphere", description="", objects=[sphere]))
    # Odd sizes put pixel (16, 12) on the optical axis.
    view = _view("inside", [0, 0, 0], [1, 0.3, 0.2], w=33, h=25, fov=fov_deg)
    out = renderer.render(view, frozenset({RenderPass.DEPTH}), FAST)
    assert out.depth.shape == (25, 33) and out.depth.dtype == np.float32
    assert out.depth[12, 16] == pytest.approx(10.0, abs=0.01)
    # Depth is along the optical axis, so the distance from the centre is 10 m on every pixel.
    np.testing.assert_allclose(geometry.range_from_depth(view.K, out.depth), 10.0, atol=0.01)


@pytest.mark.parametrize("origin", [(0.0, 0.0, 0.0), (10_000.0, -10_000.0, 50.0)])
def test_markers_land_where_the_camera_math_says(renderer, origin):
    origin = np.array(origin)
    points = origin + np.array([[0.0, 0.0, 1.0], [0.8, -0.6, 1.4], [-0.7, 0.5, 0.5], [0.3, 0.9, 1.8]])
    markers = [
        SceneObject(name=f"m{i}", shape=Sphere(radius_m=0.15, subdivisions=3), class_name="other", position_m=tuple(p))
        for i, p in enumerate(points)
    ]
    spec = SceneSpec(name="markers", description="", objects=markers)
    renderer.load_scene(spec)
    view = _view("probe", origin + [-4.0, -1.0, 2.0], origin + [0.0, 0.2, 1.1], w=32, h=24, fov=50.0)
    out = renderer.render(view, frozenset({RenderPass.INSTANCE, RenderPass.DEPTH}), FAST)
    uv, depth = geometry.project_points(view.K, view.world_from_camera, points)
    for obj, expected_uv, expected_depth in zip(spec.objects, uv, depth):
        rows, cols = np.nonzero(out.instance == obj.instance_id)
        assert rows.size > 0, f"{obj.name} not visible"
        np.testing.assert_allclose([cols.mean(), rows.mean()], expected_uv, atol=1.0, err_msg=obj.name)
        # The nearest surface of the marker, up to its radius, in front of its centre.
        nearest = out.depth[rows, cols].min()
        assert expected_depth - 0.15 - 0.01 < nearest < expected_depth


def test_semantic_map_holds_only_palette_ids_and_matches_instances(renderer):
    spec, state = _load_test_scene(renderer)
    class_of = {o.instance_id: CLASS_BY_NAME[o.class_name].id for o in [*spec.objects, *spec.entities]}
    class_of[0] = CLASS_BY_NAME[spec.background_class].id
    seen_classes = set()
    for cam in spec.cameras:
        out = renderer.render(_scene_view(spec, state, cam.name), LABELS, FAST)
        assert out.semantic.dtype == np.uint8 and out.instance.dtype == np.uint32
        ids = np.unique(out.instance)
        assert set(ids.tolist()) <= set(class_of), "instance ids that no object has"
        expected = np.vectorize(class_of.get)(out.instance).astype(np.uint8)
        np.testing.assert_array_equal(out.semantic, expected)
        assert set(np.unique(out.semantic).tolist()) <= set(range(len(PALETTE_RGB)))
        seen_classes |= set(np.unique(out.semantic).tolist())
        sky = out.instance == 0
        assert np.all(np.isinf(out.depth[sky])) and np.all(np.isfinite(out.depth[~sky]))
    assert len(seen_classes) >= 6


def test_an_object_has_the_same_instance_id_in_every_camera(renderer):
    spec, state = _load_test_scene(renderer)
    bus = spec.entity("bus")
    centre = state.entities["bus"].world_from_entity[:3, 3] + [0, 0, 1.8]
    views = [
        _view("west", centre + [-18, 4, 2], centre, w=48, h=32),
        _view("east", centre + [16, -6, 3], centre, w=48, h=32),
    ]
    for view in views:
        out = renderer.render(view, frozenset({RenderPass.INSTANCE}), FAST)
        centre = out.instance[16, 24]
        assert centre == bus.instance_id, view.name


def test_label_colours_are_exact_for_ids_across_all_24_bits(renderer):
    ids = [1, 2, 254, 255, 256, 257, 65_535, 65_536, 1_000_003, 8_421_504, 16_777_214, 16_777_215]
    tiles = [
        SceneObject(name=f"t{i}", shape=Plane(size_m=(0.9, 0.9)), class_name="other", instance_id=i, position_m=(k % 4 - 1.5, k // 4 - 1.0, 0.0))
        for k, i in enumerate(ids)
    ]
    renderer.load_scene(SceneSpec(name="tiles", description="", objects=tiles))
    view = CameraView(name="above", width_px=64, height_px=48, fov_deg=70.0,
                      world_from_camera=geometry.pose(geometry.rotation_from_pan_tilt_roll(90, -90), [0, 0, 3.0]))
    out = renderer.render(view, frozenset({RenderPass.INSTANCE}), FAST)
    seen = set(np.unique(out.instance).tolist())
    assert seen == set(ids) | {0}
    for tile in tiles:
        uv, _ = geometry.project_points(view.K, view.world_from_camera, [tile.position_m])
        u, v = np.round(uv[0]).astype(int)
        assert out.instance[v, u] == tile.instance_id


def test_only_the_passes_asked_for_are_rendered(renderer):
    spec, state = _load_test_scene(renderer)
    view = _scene_view(spec, state, "corner")
    before = renderer.render_calls
    rgb_only = renderer.render(view, frozenset({RenderPass.RGB}), FAST)
    assert renderer.render_calls == before + 1
    assert rgb_only.rgb is not None and (rgb_only.semantic, rgb_only.instance, rgb_only.depth) == (None, None, None)
    assert set(rgb_only.timings_ms) == {"rgb_render", "rgb_readback"}
    semantic_only = renderer.render(view, frozenset({RenderPass.SEMANTIC}), FAST)
    assert renderer.render_calls == before + 2
    assert semantic_only.rgb is None and semantic_only.instance is None and semantic_only.depth is None
    everything = renderer.render(view, ALL, FAST)
    assert renderer.render_calls == before + 4  # one beauty and one label render give all four
    assert set(everything.passes()) == ALL


def test_workbench_rgb_shows_the_sky_colour_and_the_scene(renderer):
    spec, state = _load_test_scene(renderer)
    out = renderer.render(_scene_view(spec, state, "street", 64, 48), frozenset({RenderPass.RGB, RenderPass.INSTANCE}), FAST)
    assert out.rgb.shape == (48, 64, 3) and out.rgb.dtype == np.uint8
    sky = out.instance == 0
    assert sky.any() and (~sky).any()
    np.testing.assert_allclose(out.rgb[sky].mean(axis=0), spec.lighting.sky_rgb, atol=3)
    assert out.rgb[~sky].std() > 10  # objects are drawn, not a flat fill


@pytest.mark.parametrize("denoise", [False, True])
def test_cycles_renders_on_cpu(renderer, denoise):
    spec, state = _load_test_scene(renderer)
    view = _scene_view(spec, state, "corner")
    out = renderer.render(view, frozenset({RenderPass.RGB, RenderPass.SEMANTIC}), RenderQuality(engine="cycles", samples=2, denoise=denoise))
    assert out.rgb.shape == (24, 32, 3)
    assert 20 < out.rgb.mean() < 250
    # Labels do not depend on the RGB engine.
    labels_alone = renderer.render(view, frozenset({RenderPass.SEMANTIC}), FAST)
    np.testing.assert_array_equal(out.semantic, labels_alone.semantic)


@pytest.mark.slow
def test_eevee_renders_headless(renderer):
    spec, state = _load_test_scene(renderer)
    out = renderer.render(_scene_view(spec, state, "corner"), frozenset({RenderPass.RGB}), RenderQuality(engine="eevee", samples=1))
    assert out.rgb.shape == (24, 32, 3)
    assert 20 < out.rgb.mean() < 250


def test_render_before_a_scene_is_an_error():
    from mss_server.blender import BlenderRenderer
    from mss_server.renderer import RenderError

    fresh = BlenderRenderer()
    try:
        with pytest.raises(RenderError, match="load_scene"):
            fresh.render(_view("x", [0, 0, 1], [1, 0, 1]), ALL, FAST)
    finally:
        fresh.close()


def test_entities_move_with_the_world_state(renderer):
    spec, state = _load_test_scene(renderer)
    world = World(spec)
    bus_id = spec.entity("bus").instance_id
    view = _view("side", [0, -9.5, 8], [0, -2.5, 1.5], w=64, h=48, fov=100.0)
    columns = []
    for t in (0.0, 0.5, 1.0):
        renderer.set_world_state(world.state_at(0, t))
        ids = renderer.render(view, frozenset({RenderPass.INSTANCE}), FAST).instance
        columns.append(np.nonzero((ids == bus_id).any(axis=0))[0].mean())
        roof = world.state_at(0, t).entities["bus"].world_from_entity @ [0, 0, 3.0, 1]
        (u, v), = np.round(geometry.project_points(view.K, view.world_from_camera, [roof[:3]])[0]).astype(int)
        assert ids[v, u] == bus_id  # the bus is drawn where the world says it is
    assert columns[0] < columns[1] < columns[2]  # driving towards +X: right across the image


def test_a_traffic_light_lamp_shows_its_signal_state(renderer):
    from scenes.spec import SignalLamp
    from mss_server.world import WorldState

    spec = SceneSpec(name="signal", description="", objects=[], signal_lamps=[SignalLamp(signal_id="J1", link_index=1, position_m=(0, 0, 3), yaw_deg=180)])
    renderer.load_scene(spec)
    # Looking at the lamp's face from 3 m in front of it (it faces -X: yaw 180°).
    view = _view("front", [-3, 0, 3], [0, 0, 3], w=48, h=48, fov=30.0)
    rows = {}
    for state, expected in (("rG", "green"), ("ry", "yellow"), ("Gr", "red"), ("GO", None)):
        renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}, signals={"J1": state}))
        out = renderer.render(view, frozenset({RenderPass.RGB, RenderPass.SEMANTIC}), FAST)
        lit = out.semantic == CLASS_BY_NAME["pole_sign"].id
        if expected is None:
            assert not lit.any()  # "off": no lamp lit
            continue
        rows[expected] = np.nonzero(lit)[0].mean()
        r, g, b = out.rgb[lit].mean(axis=0)
        assert {"red": r > g + 50, "yellow": r > b + 50 and g > b + 50, "green": g > r + 50}[expected]
    assert rows["red"] < rows["yellow"] < rows["green"]  # red on top, green at the bottom


def test_camera_churn_leaves_no_blender_data_behind(renderer):
    spec, state = _load_test_scene(renderer)
    before = (len(bpy.data.objects), len(bpy.data.cameras))
    for k in range(200):
        renderer.render(_view(f"churn_{k}", [0, -20, 5], [0, 0, 1], w=16, h=16), frozenset({RenderPass.INSTANCE}), FAST)
        renderer.drop_camera(f"churn_{k}")
    assert (len(bpy.data.objects), len(bpy.data.cameras)) == before


def test_fxaa_smooths_the_rgb_edges_and_never_the_labels(renderer):
    """The served default (``standard``: Workbench FXAA) blends the colours along a slanted
    edge, which no anti-aliasing leaves as a two-colour staircase; the label passes of the
    same render stay exact, and FXAA keeps the fast look (no Workbench shadows)."""
    from mss_server.blender import engines
    from mss_server.renderer import PRESETS

    assert engines.workbench_aa(PRESETS["standard"].samples) == "FXAA"
    assert engines.workbench_aa(1) == "OFF" and engines.workbench_aa(5) == "5"
    assert engines.workbench_look(PRESETS["standard"].samples) == engines.workbench_look(1)
    box = SceneObject(name="box", shape=Box(size_m=(2.0, 2.0, 2.0)), class_name="structure", color_rgb=(240, 240, 240),
                      rotation_deg=(0.0, 0.0, 20.0))
    spec = SceneSpec(name="edge", description="a white box on black", objects=[box],
                     lighting=Lighting(sky_rgb=(0, 0, 0)))
    renderer.load_scene(spec)
    view = _view("edge", [0.0, -8.0, 1.0], [0.0, 0.0, 0.0], w=64, h=48)
    off = renderer.render(view, ALL, PRESETS["preview"])
    fxaa = renderer.render(view, ALL, PRESETS["standard"])

    import cv2

    inside = fxaa.instance > 0
    kernel = np.ones((3, 3), np.uint8)
    edge = cv2.dilate(inside.astype(np.uint8), kernel) > cv2.erode(inside.astype(np.uint8), kernel)
    far = ~(cv2.dilate(edge.astype(np.uint8), kernel, iterations=2) > 0)
    change = np.abs(fxaa.rgb.astype(float) - off.rgb.astype(float)).mean(axis=2)
    assert edge.sum() > 50 and change[edge].mean() > 3  # the staircase along the silhouette blends
    assert change[far].mean() < 0.5  # flat areas stay as they are (measured 6.2 and 0.01)
    for name in ("instance", "semantic", "depth"):
        np.testing.assert_array_equal(getattr(fxaa, name), getattr(off, name))
