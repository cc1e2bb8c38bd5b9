"""The painted sky (scenes/sky.py): a day's gradient, clouds in perspective, sampled by ray."""

import math

import numpy as np
import pytest

from scenes import sky

SKY_RGB = (150, 185, 225)


def test_the_sky_is_seeded_lighter_at_the_horizon_and_clouded_as_asked():
    a = sky.sky_image(SKY_RGB, -90.0, 60.0, cover=0.35, seed=3)
    assert a.shape == (sky.HEIGHT_PX, sky.WIDTH_PX, 3) and a.dtype == np.uint8
    assert np.array_equal(a, sky.sky_image(SKY_RGB, -90.0, 60.0, cover=0.35, seed=3).copy())
    assert not np.array_equal(a, sky.sky_image(SKY_RGB, -90.0, 60.0, cover=0.35, seed=4))
    clear = sky.sky_image(SKY_RGB, -90.0, 60.0, cover=0.0)
    rows = np.arange(sky.HEIGHT_PX)
    el = sky.elevation_deg(rows)
    horizon, high = clear[np.abs(el - 1.0).argmin()].mean(axis=0), clear[np.abs(el - 45.0).argmin()].mean(axis=0)
    assert horizon.mean() > high.mean() + 20 and high[2] > high[0] + 30  # hazy near the horizon, blue above
    # Clouds: white where the clear sky is blue, on about ``cover`` of the sky 30–80° up.
    band = (el > 30) & (el < 80)
    white = (a[band].min(axis=-1) > 200).mean()
    assert 0.1 < white < 0.5, white
    with pytest.raises(ValueError):
        sky.sky_image(SKY_RGB, 0.0, 45.0, cover=1.5)


def test_a_ray_sees_the_image_at_its_azimuth_and_elevation():
    image = sky.sky_image(SKY_RGB, 30.0, 40.0, cover=0.0)  # smooth: a texel and its neighbours agree
    for az_deg, el_deg in ((10.0, 20.0), (200.0, 55.0), (359.0, 5.0), (90.0, -10.0)):
        a, e = math.radians(az_deg), math.radians(el_deg)
        ray = np.array([[math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)]]) * 7.0  # any length
        got = sky.sky_along(image, ray)[0]
        col = int(az_deg / 360.0 * sky.WIDTH_PX)
        row = int(np.abs(sky.elevation_deg(np.arange(sky.HEIGHT_PX)) - el_deg).argmin())
        assert np.abs(got - image[row, col].astype(float)).max() < 3, (az_deg, el_deg, got, image[row, col])
    # The glow is where the sun is (azimuth 30°, elevation 40°), not opposite it.
    toward = lambda az, el: [[math.cos(math.radians(el)) * math.cos(math.radians(az)),  # noqa: E731
                              math.cos(math.radians(el)) * math.sin(math.radians(az)), math.sin(math.radians(el))]]
    assert sky.sky_along(image, np.array(toward(30.0, 40.0)))[0].mean() > sky.sky_along(image, np.array(toward(210.0, 40.0)))[0].mean() + 30
    # Below the image's lowest elevation: its last row (haze), never garbage; many rays at once.
    down = sky.sky_along(image, np.tile([[0.0, 0.0, -1.0]], (50_000, 1)))
    assert down.shape == (50_000, 3) and np.allclose(down, image[-1].mean(axis=0), atol=30)
