"""An object 10 km away is drawn by a camera whose far plane reaches it, with its depth right
to 0.1 %, and by no camera whose far plane stops short of it (issue 13)."""

from __future__ import annotations

import numpy as np
import pytest

from mss_client import geometry
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import WorldState
from scenes.spec import Box, SceneObject, SceneSpec

pytestmark = pytest.mark.blender

DISTANCE_M = 10_000.0
WALL = SceneObject(name="far_wall", shape=Box(size_m=(12_000.0, 10.0, 12_000.0)), position_m=(0.0, DISTANCE_M + 5.0, 0.0), class_name="building")


def _view(far_m: float, near_m: float) -> CameraView:
    return CameraView(name="c", width_px=32, height_px=24, fov_deg=40.0, near_m=near_m, far_m=far_m,
                      world_from_camera=geometry.look_at(eye_m=[0.0, 0.0, 0.0], target_m=[0.0, 1.0, 0.0]))


@pytest.mark.parametrize("near_m", [0.5, 5.0])
def test_a_wall_10_km_away_is_seen_with_its_depth_when_the_far_plane_reaches_it(renderer, near_m):
    spec = SceneSpec(name="far", description="a wall 10 km away", objects=[WALL])
    renderer.load_scene(spec)
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    passes = frozenset({RenderPass.INSTANCE, RenderPass.DEPTH})
    seen = renderer.render(_view(20_000.0, near_m), passes, RenderQuality(engine="workbench"))
    assert np.all(seen.instance == spec.objects[0].instance_id)  # the wall fills the view
    # Depth along the optical axis: the wall's face is a plane at y = 10 km, so every pixel's is 10 km.
    np.testing.assert_allclose(seen.depth, DISTANCE_M, rtol=1e-3)
    cut = renderer.render(_view(5_000.0, near_m), passes, RenderQuality(engine="workbench"))
    assert np.all(cut.instance == 0) and np.all(np.isinf(cut.depth))
