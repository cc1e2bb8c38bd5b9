"""Each scene renders, with the classes a person would expect to see in it."""

import bpy
import numpy as np
import pytest

import scenes
from mss_client.semantics import CLASS_BY_NAME
from mss_server.cameras import scene_camera_view
from mss_server.renderer import RenderPass, RenderQuality
from mss_server.world import state_at_once

pytestmark = [pytest.mark.blender, pytest.mark.slow]


@pytest.mark.parametrize(
    "name, camera, expected",
    [
        ("eps_lite", "corner_sw", {"structure", "person"}),
        ("city_day", "street_level", {"road", "sidewalk", "building", "sky", "vegetation"}),
        ("city_night", "overview", {"road", "building"}),
    ],
)
def test_a_scene_camera_sees_its_scene(renderer, name, camera, expected):
    spec = scenes.load(name)
    state = state_at_once(spec)
    renderer.load_scene(spec)
    renderer.set_world_state(state)
    view = scene_camera_view(spec, spec.camera(camera), state, 64, 48)
    out = renderer.render(view, frozenset({RenderPass.RGB, RenderPass.SEMANTIC, RenderPass.INSTANCE}), RenderQuality())
    seen = {c for c, k in CLASS_BY_NAME.items() if np.any(out.semantic == k.id)}
    assert expected <= seen, seen
    assert out.rgb.std() > 5
    lamps = [o for o in bpy.data.objects if o.type == "LIGHT" and o.data.type == "POINT"]
    assert bool(lamps) == (spec.lighting.night or any(not l.night_only for l in spec.lights))
