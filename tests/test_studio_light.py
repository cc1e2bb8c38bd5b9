"""The Workbench light derived from a scene's Lighting (scenes/studio_light.py), without Blender."""

from __future__ import annotations

import numpy as np
import pytest

from scenes.spec import Lighting
from scenes.studio_light import studio_light_for


@pytest.mark.parametrize("elevation_deg", [-90.0, 0.0, 1.0, 45.0, 90.0])
@pytest.mark.parametrize("kind", ["sun", "overhead"])
def test_lights_are_finite_unit_and_at_most_four(elevation_deg, kind):
    light = studio_light_for(Lighting(sun_elevation_deg=elevation_deg, sun_azimuth_deg=123.0, workbench_light=kind))
    assert 1 <= len(light.lamps) <= 4  # Blender's studio light holds four
    for lamp in light.lamps:
        assert np.linalg.norm(lamp.direction_world) == pytest.approx(1.0)
        assert np.all(np.isfinite(lamp.diffuse_rgb)) and min(lamp.diffuse_rgb) >= 0.0
    assert np.all(np.asarray(light.ambient_rgb) > 0.0)


def test_the_key_points_at_the_sun_and_the_file_frame_is_x_up_minus_y():
    lighting = Lighting(sun_elevation_deg=30.0, sun_azimuth_deg=90.0)
    key = studio_light_for(lighting).lamps[0]
    np.testing.assert_allclose(key.direction_world, lighting.sun_direction(), atol=1e-12)
    x, y, z = key.direction_world
    assert key.direction_studio() == (x, z, -y)


def test_a_low_sun_is_weaker_and_warmer_than_a_high_one():
    low = studio_light_for(Lighting(sun_elevation_deg=3.0)).lamps[0].diffuse_rgb
    high = studio_light_for(Lighting(sun_elevation_deg=60.0)).lamps[0].diffuse_rgb
    assert sum(low) < sum(high)
    assert low[0] / low[2] > high[0] / high[2]


def test_the_name_follows_the_light():
    a, b = studio_light_for(Lighting(sun_elevation_deg=30.0)), studio_light_for(Lighting(sun_elevation_deg=31.0))
    assert a.key() == studio_light_for(Lighting(sun_elevation_deg=30.0)).key() != b.key()
