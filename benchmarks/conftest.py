"""Fixtures of the pytest-benchmark suite (`pytest benchmarks -m bench`); not part of `pytest`'s default run."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def test_scene():
    import scenes

    return scenes.load("test")


@pytest.fixture(scope="session")
def renderer(test_scene):
    """A Blender renderer with the small `test` scene built and posed at t = 0."""
    pytest.importorskip("bpy", reason="the render benchmarks need the server extra (bpy)")
    from mss_server.blender import BlenderRenderer
    from mss_server.world import state_at_once

    r = BlenderRenderer()
    r.load_scene(test_scene)
    r.set_world_state(state_at_once(test_scene))
    yield r
    r.close()


@pytest.fixture(scope="session")
def qvga_view(test_scene):
    from mss_server.cameras import scene_camera_view
    from mss_server.world import state_at_once

    return scene_camera_view(test_scene, test_scene.camera("corner"), state_at_once(test_scene), 320, 240)


@pytest.fixture(scope="session")
def qvga_frame(renderer, qvga_view):
    """A rendered 320×240 RGB frame (encoding cost depends on the content, so not noise)."""
    from mss_server.renderer import RenderPass, RenderQuality

    return renderer.render(qvga_view, frozenset({RenderPass.RGB}), RenderQuality()).rgb
