"""Daylight (scenes/daylight.py): the physical sky's strength gives a clear sky's diffuse share
next to the sun lamp, and the white point is the colour of sun plus sky, at every sun
elevation including the extremes."""

import math

import numpy as np
import pytest

from scenes import daylight
from scenes.spec import Lighting

ELEVATIONS = [-30.0, 0.0, 0.5, 1.0, 4.0, 13.4, 37.4, 60.0, 89.9, 90.0]


def _share(lighting: Lighting) -> float:
    sky = daylight.REC709_LUMA @ daylight.sky_irradiance(lighting)
    sun = daylight.REC709_LUMA @ daylight.sun_irradiance(lighting)
    return float(sky / (sky + sun))


def test_the_clear_sky_diffuse_share_falls_as_the_sun_rises_and_stays_a_fraction():
    fractions = [daylight.clear_sky_diffuse_fraction(e) for e in np.linspace(-90, 90, 721)]
    assert all(0.1 < f < 0.85 for f in fractions)
    assert all(a >= b for a, b in zip(fractions, fractions[1:]))
    assert daylight.clear_sky_diffuse_fraction(50) == pytest.approx(0.11, abs=0.01)
    assert daylight.clear_sky_diffuse_fraction(5) == pytest.approx(0.5, abs=0.02)


@pytest.mark.parametrize("elevation", [e for e in ELEVATIONS if e > 0])
def test_the_physical_sky_gives_the_clear_sky_share_at_every_elevation(elevation):
    lighting = Lighting(sun_elevation_deg=elevation, sun_strength=3.0, physical_sky=True)
    assert _share(lighting) == pytest.approx(daylight.clear_sky_diffuse_fraction(elevation), rel=1e-9)
    # and sky_strength multiplies it: an overcast-ish sky twice as bright gives a larger share
    brighter = lighting.model_copy(update={"sky_strength": 2.0})
    assert daylight.physical_sky_strength(brighter) == pytest.approx(2 * daylight.physical_sky_strength(lighting))
    assert _share(brighter) > _share(lighting)


def test_the_sky_is_far_dimmer_next_to_the_sun_than_the_old_fixed_strength():
    # The old fixed 0.3 gave the sky 4.7 times the sun's irradiance at 50 degrees.
    lighting = Lighting(sun_elevation_deg=50.0, sun_strength=3.0, physical_sky=True)
    sky_at_old = daylight.REC709_LUMA @ (daylight.UNCALIBRATED_SKY_STRENGTH * daylight.sky_irradiance_per_strength(50.0))
    assert sky_at_old / (daylight.REC709_LUMA @ daylight.sun_irradiance(lighting)) == pytest.approx(1.8, abs=0.1)
    assert 0.01 < daylight.physical_sky_strength(lighting) < 0.05


@pytest.mark.parametrize("elevation", ELEVATIONS)
@pytest.mark.parametrize("sun_strength,sky_strength", [(3.0, 1.0), (0.0, 1.0), (3.0, 0.0), (100.0, 100.0), (1e-6, 1.0)])
def test_strength_and_white_point_are_finite_at_the_extremes(elevation, sun_strength, sky_strength):
    lighting = Lighting(sun_elevation_deg=elevation, sun_strength=sun_strength, sky_strength=sky_strength, physical_sky=True)
    strength = daylight.physical_sky_strength(lighting)
    assert math.isfinite(strength) and strength >= 0
    white = daylight.white_point(lighting)
    if white is None:  # no light at all: no sun above the horizon and no sky
        assert sky_strength == 0.0 and (sun_strength == 0.0 or elevation <= 0)
    else:
        assert all(math.isfinite(c) and c > 0 for c in white)
        assert float(daylight.REC709_LUMA @ np.asarray(white)) == pytest.approx(1.0)


def test_the_white_point_is_the_suns_colour_without_sky_and_bluer_with_it():
    sun_only = Lighting(sun_elevation_deg=40.0, sun_strength=3.0, sky_strength=0.0, physical_sky=True)
    white = np.asarray(daylight.white_point(sun_only))
    sun = np.asarray(daylight.sun_lamp(sun_only)[0])
    assert white / white[0] == pytest.approx(sun / sun[0])
    with_sky = np.asarray(daylight.white_point(sun_only.model_copy(update={"sky_strength": 1.0})))
    assert with_sky[2] / with_sky[0] > white[2] / white[0]
    low_sun = np.asarray(daylight.white_point(sun_only.model_copy(update={"sky_strength": 1.0, "sun_elevation_deg": 5.0})))
    # The sky's share grows as the sun sinks, but the sun reddens faster: a low sun's daylight is warmer.
    assert low_sun[2] / low_sun[0] < with_sky[2] / with_sky[0]


def test_no_white_balance_at_night_and_a_flat_sky_counts_as_radiance_from_every_direction():
    assert daylight.white_point(Lighting.at_time_of_day(23.0)) is None
    flat = Lighting(sun_elevation_deg=40.0, sun_strength=0.0, sky_rgb=(255, 255, 255), sky_strength=1.0, physical_sky=False)
    assert daylight.sky_irradiance(flat) == pytest.approx([math.pi] * 3)
    assert daylight.white_point(flat) == pytest.approx((1.0, 1.0, 1.0))


def test_the_table_is_held_at_its_ends_and_interpolated_between():
    assert daylight.sky_irradiance_per_strength(-5.0) == pytest.approx(daylight.SKY_IRRADIANCE[1.0])
    assert daylight.sky_irradiance_per_strength(95.0) == pytest.approx(daylight.SKY_IRRADIANCE[90.0])
    mid = daylight.sky_irradiance_per_strength(45.0)
    assert mid == pytest.approx((np.asarray(daylight.SKY_IRRADIANCE[40.0]) + daylight.SKY_IRRADIANCE[50.0]) / 2)


def test_the_sun_warms_as_it_sinks_and_keeps_its_luminance():
    elevations = np.linspace(-90.0, 90.0, 361)
    lamps = [daylight.sun_lamp(Lighting(sun_elevation_deg=e, sun_strength=3.0)) for e in elevations]
    for (rgb, strength), e in zip(lamps, elevations):
        assert max(rgb) == pytest.approx(1.0) and min(rgb) >= 0.0 and math.isfinite(strength)
        assert float(daylight.REC709_LUMA @ np.asarray(rgb)) * strength == pytest.approx(3.0 * daylight.SUN_LUMA)
    blue_over_red = [rgb[2] / rgb[0] for rgb, _ in lamps]
    assert all(a <= b + 1e-12 for a, b in zip(blue_over_red, blue_over_red[1:]))  # bluer (whiter) as it rises
    assert daylight.sun_lamp(Lighting(sun_elevation_deg=60.0))[0] == pytest.approx((1.0, 0.94, 0.81), abs=0.01)
    assert daylight.sun_lamp(Lighting(sun_elevation_deg=5.0))[0] == pytest.approx((1.0, 0.58, 0.15), abs=0.01)
    assert daylight.air_mass(90.0) == pytest.approx(1.0, abs=1e-3) and 37 < daylight.air_mass(0.0) < 39
    assert daylight.sun_lamp(Lighting(sun_elevation_deg=30.0, sun_strength=0.05, night=True)) == (daylight.MOON_RGB, 0.05)
