import numpy as np
import pytest
from pydantic import ValidationError

import scenes
from mss_server.renderer import PRESETS, RenderPass, RenderQuality


def test_pass_list_parsing():
    assert RenderPass.parse_list("rgb, depth") == {RenderPass.RGB, RenderPass.DEPTH}
    with pytest.raises(ValueError, match="unknown pass normals; choose from rgb, semantic, instance, depth"):
        RenderPass.parse_list("rgb,normals")
    with pytest.raises(ValueError, match="no passes"):
        RenderPass.parse_list(" , ")


def test_quality_is_validated():
    with pytest.raises(ValidationError, match="denoise applies to the cycles engine only"):
        RenderQuality(engine="workbench", denoise=True)
    with pytest.raises(ValidationError):
        RenderQuality(engine="povray")
    with pytest.raises(ValidationError):
        RenderQuality(samples=0)
    assert all(isinstance(q, RenderQuality) for q in PRESETS.values())


def test_scene_camera_view_at_another_size_and_on_a_moving_parent():
    from mss_server.cameras import scene_camera_view
    from mss_server.world import World

    spec = scenes.load("test")
    state = World(spec).state_at(0, 0.0)
    view = scene_camera_view(spec, spec.camera("corner"), state, width_px=64, height_px=48)
    assert (view.width_px, view.height_px) == (64, 48)
    assert view.K[0, 2] == pytest.approx(31.5)
    np.testing.assert_allclose(view.world_from_camera, spec.camera("corner").world_from_camera(), atol=1e-12)
    later = World(spec).state_at(1, 1.0)
    a = scene_camera_view(spec, spec.camera("bus_front"), state).world_from_camera
    b = scene_camera_view(spec, spec.camera("bus_front"), later).world_from_camera
    assert np.linalg.norm(b[:3, 3] - a[:3, 3]) == pytest.approx(8.0)  # the bus drives 8 m/s


def test_render_jobs_loops_where_a_renderer_has_no_batch_method_and_keeps_each_failure_in_place():
    from mss_client import geometry
    from mss_server.renderer import CameraView, render_jobs
    from mss_server.world import World
    from tests.fakes import FakeRenderer

    spec = scenes.load("test")
    fake = FakeRenderer(fail_for={"b"})
    fake.load_scene(spec)
    fake.set_world_state(World(spec).state_at(0, 0.0))
    views = [CameraView(name=n, width_px=8, height_px=6, fov_deg=60.0, world_from_camera=geometry.look_at([5, 0, 2], [0, 0, 0])) for n in "abc"]
    outs = render_jobs(fake, [(v, frozenset({RenderPass.RGB}), RenderQuality()) for v in views])
    assert [o.view.name for o in (outs[0], outs[2])] == ["a", "c"] and outs[0].rgb.shape == (6, 8, 3)
    assert isinstance(outs[1], RuntimeError) and "b" in str(outs[1])

    class Batching(FakeRenderer):
        def render_many(self, jobs):
            return ["batched"] * len(jobs)

    assert render_jobs(Batching(), [(v, frozenset({RenderPass.RGB}), RenderQuality()) for v in views]) == ["batched"] * 3


@pytest.mark.parametrize("argv, expected", [
    (["serve"], PRESETS["standard"]),  # Workbench with FXAA unless asked otherwise
    (["serve", "--samples", "1"], RenderQuality(engine="workbench", samples=1)),
    (["serve", "--quality", "preview"], PRESETS["preview"]),
    (["render", "--out", "o"], PRESETS["standard"]),
    (["render", "--out", "o", "--engine", "cycles"], RenderQuality(engine="cycles", samples=1)),
    (["serve", "--engine", "cycles", "--denoise"], RenderQuality(engine="cycles", samples=1, denoise=True)),
])
def test_the_cli_serves_fxaa_unless_told_otherwise(argv, expected):
    from mss_client.cli import _quality, build_parser

    assert _quality(build_parser().parse_args(argv)) == expected
