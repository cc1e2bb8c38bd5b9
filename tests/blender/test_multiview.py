"""Many cameras in one Blender call (multi-view): the same pixels as one render per camera
(labels and depth bit-identical; RGB within one level where Workbench's specular rounds apart)."""

import numpy as np
import pytest

import scenes
from mss_client import geometry
from mss_server.blender import renderer as blender_renderer
from mss_server.cameras import scene_camera_view
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import World

pytestmark = pytest.mark.blender

ALL = frozenset(RenderPass)
FAST = RenderQuality(engine="workbench", samples=1)


@pytest.fixture()
def test_scene(renderer):
    spec = scenes.load("test")
    renderer.load_scene(spec)
    state = World(spec).state_at(3, 0.4)  # entities away from their start
    renderer.set_world_state(state)
    return spec, state


def _views(spec, state, w=40, h=30):
    views = [scene_camera_view(spec, c, state, w, h) for c in spec.cameras]
    views.append(CameraView(name="wide", width_px=w, height_px=h, fov_deg=110.0, world_from_camera=geometry.look_at([9, -7, 3], [0, 0, 1])))
    views.append(CameraView(name="map", width_px=w, height_px=h, fov_deg=60.0, ortho_width_m=30.0,
                            world_from_camera=geometry.look_at([0, 0, 40], [0, 0.001, 0])))
    return views


def _assert_same(batch, single):
    for p in RenderPass:
        a, b = getattr(batch, p.value), getattr(single, p.value)
        if b is None:
            assert a is None, p
            continue
        assert a.dtype == b.dtype and a.shape == b.shape, p
        if p is RenderPass.RGB and not np.array_equal(a, b):
            # Workbench's view-dependent specular term may round apart in a few pixels of the
            # views after the first: one level with the default light's specular 0.3, two with
            # the scenes' sun at 0.6 (scenes/studio_light.py; measured; nothing else differs)
            diff = np.abs(a.astype(np.int16) - b)
            assert diff.max() <= 2 and (diff > 0).mean() < 0.01, f"{batch.view.name}: rgb differs by up to {diff.max()} in {(diff > 0).mean():.2%}"
            continue
        assert np.array_equal(a, b), f"{batch.view.name}: {p.value} differs in {(a != b).sum()} values"


def test_views_of_one_size_render_in_one_call_bit_identical_to_one_at_a_time(renderer, test_scene):
    spec, state = test_scene
    views = _views(spec, state)
    odd = CameraView(name="odd", width_px=24, height_px=18, fov_deg=70.0, world_from_camera=geometry.look_at([6, 6, 4], [0, 0, 1]))
    jobs = [(v, ALL, FAST) for v in [*views, odd]]
    singles = [renderer.render(v, ps, q) for v, ps, q in jobs]
    calls, batched = renderer.render_calls, renderer.batched_calls
    outs = renderer.render_many(jobs)
    # one RGB call and one label call for the views of one size, one of each for the odd one
    assert renderer.render_calls - calls == 4 and renderer.batched_calls - batched == 2
    assert len(views) >= 4
    for out, single, (view, _, _) in zip(outs, singles, jobs):
        assert out.view is view
        _assert_same(out, single)
    assert any((o.instance > 0).any() for o in outs) and len({o.rgb.tobytes() for o in outs}) == len(outs)


def test_each_job_gets_only_its_passes_and_depth_groups_apart(renderer, test_scene):
    spec, state = test_scene
    views = _views(spec, state)
    asked = [frozenset({RenderPass.RGB}), frozenset({RenderPass.SEMANTIC}), frozenset({RenderPass.INSTANCE, RenderPass.DEPTH}),
             frozenset({RenderPass.RGB, RenderPass.INSTANCE}), frozenset({RenderPass.DEPTH, RenderPass.SEMANTIC})]
    jobs = [(v, ps, FAST) for v, ps in zip(views, asked)]
    singles = [renderer.render(v, ps, q) for v, ps, q in jobs]
    calls = renderer.render_calls
    outs = renderer.render_many(jobs)
    # RGB: one call (2 views); labels without depth: one (2 views); with depth: one (2 views)
    assert renderer.render_calls - calls == 3
    for out, single in zip(outs, singles):
        _assert_same(out, single)


def test_engines_outside_the_batch_list_render_one_at_a_time(renderer, test_scene, monkeypatch):
    spec, state = test_scene
    views = _views(spec, state, 16, 12)[:3]
    monkeypatch.setattr(blender_renderer, "BATCH_ENGINES", frozenset())
    calls, batched = renderer.render_calls, renderer.batched_calls
    outs = renderer.render_many([(v, frozenset({RenderPass.RGB, RenderPass.INSTANCE}), FAST) for v in views])
    # RGB one call per view; the label pass (always Workbench) still one call for all
    assert renderer.render_calls - calls == 4 and renderer.batched_calls - batched == 1
    for out, v in zip(outs, views):
        _assert_same(out, renderer.render(v, frozenset({RenderPass.RGB, RenderPass.INSTANCE}), FAST))


def test_a_batch_renders_each_camera_once(renderer, test_scene):
    spec, state = test_scene
    view = _views(spec, state)[0]
    with pytest.raises(Exception, match="each camera once"):
        renderer.render_many([(view, ALL, FAST), (view, ALL, FAST)])


def test_without_the_specular_term_rgb_is_bit_identical_too(renderer, test_scene, monkeypatch):
    from mss_server.blender import engines

    spec, state = test_scene
    views = _views(spec, state)
    configure = engines.configure_rgb

    def no_specular(scene, quality, look=None):
        configure(scene, quality, look)
        scene.display.shading.show_specular_highlight = False

    monkeypatch.setattr(engines, "configure_rgb", no_specular)
    rgb = frozenset({RenderPass.RGB})
    singles = [renderer.render(v, rgb, FAST).rgb for v in views]
    for out, single in zip(renderer.render_many([(v, rgb, FAST) for v in views]), singles):
        assert np.array_equal(out.rgb, single), out.view.name
