"""Daylight for Cycles and EEVEE: how bright Blender's physical sky is next to the sun, and
the white point a camera balanced for that light would use.

Blender's sky texture (multiple scattering, no sun disc: the sun is its own lamp) lit a
level surface with far more than a clear sky does next to our sun lamp: at the old fixed
strength 0.3 and the sun at 50° (3 W/m²), 1.8× the sun's irradiance, where a clear sky gives
about 0.12×. Shade was lit almost like sunlight and everything took the sky's blue (a grey
floor rendered (165, 170, 175)). A clear sky gives a level surface a diffuse share of
roughly a tenth of the total with the sun high, rising to most of it at the horizon
(:func:`clear_sky_diffuse_fraction`). :func:`physical_sky_strength` sets the sky's strength
so that the share holds at the scene's sun elevation, from :data:`SKY_IRRADIANCE`, the sky
texture's irradiance on a level surface per unit strength, measured in Blender
(``python -m benchmarks.sky_irradiance`` remeasures it; tests/blender/test_daylight.py
checks it). ``Lighting.sky_strength`` stays a multiplier on top (1 = a clear sky).

:func:`white_point` is the colour of the sun plus sky on a level white surface: mapped to
white by the view transform (Blender's white balance), a white wall in the sun renders
white and one in the shade of a clear sky bluish, as a camera set to daylight shows them.
"""

from __future__ import annotations

import math

import numpy as np

from scenes.colour import srgb_decode
from scenes.spec import Lighting

MOON_RGB = (0.6, 0.7, 1.0)
REC709_LUMA = np.array([0.2126, 0.7152, 0.0722])
# The sun through the air (sun_rgb): Rayleigh optical depth 0.0088·λ^-4.05 and a clear rural
# aerosol 0.07·λ^-1.3 (Ångström; λ in µm) at the wavelengths that stand for R, G and B.
_WAVELENGTH_UM = np.array([0.61, 0.55, 0.465])
_OPTICAL_DEPTH = 0.0088 * _WAVELENGTH_UM ** -4.05 + 0.07 * _WAVELENGTH_UM ** -1.3
SUN_LUMA = 0.9555  # the luminance of (1, 0.95, 0.88), the sun lamp's one colour before sun_lamp
UNCALIBRATED_SKY_STRENGTH = 0.3  # a physical sky without a sun to scale it by (sun strength 0)

# The sky texture's irradiance on a level surface (linear RGB, strength 1, Blender 5.0's
# MULTIPLE_SCATTERING defaults) by sun elevation in degrees: an equirectangular Cycles
# render of the world alone, 128 × 64 px, 16 samples, weighted by cos(zenith angle).
SKY_IRRADIANCE = {
    1.0: (1.7298, 1.9694, 2.7405),
    2.0: (2.1953, 2.6983, 3.7198),
    3.0: (2.6133, 3.4316, 4.8006),
    5.0: (3.3259, 4.7937, 7.0658),
    7.0: (3.9059, 5.9612, 9.2366),
    10.0: (4.5924, 7.3556, 11.9794),
    15.0: (5.4224, 8.9912, 15.178),
    20.0: (6.0292, 10.1459, 17.3695),
    30.0: (6.9202, 11.8109, 20.5078),
    40.0: (7.5808, 13.0467, 22.8486),
    50.0: (8.0973, 14.0179, 24.6924),
    60.0: (8.4955, 14.7697, 26.1263),
    75.0: (8.8861, 15.5057, 27.5307),
    90.0: (9.0294, 15.7655, 28.0152),
}
_ELEVATIONS = np.array(list(SKY_IRRADIANCE))
_IRRADIANCE = np.array(list(SKY_IRRADIANCE.values()))


def sky_irradiance_per_strength(sun_elevation_deg: float) -> np.ndarray:
    """Linear RGB irradiance on a level surface from the physical sky at strength 1
    (interpolated in :data:`SKY_IRRADIANCE`; held at its ends below 1° and above 90°)."""
    el = float(np.clip(sun_elevation_deg, _ELEVATIONS[0], _ELEVATIONS[-1]))
    return np.array([np.interp(el, _ELEVATIONS, _IRRADIANCE[:, c]) for c in range(3)])


def clear_sky_diffuse_fraction(sun_elevation_deg: float) -> float:
    """The sky's share of a level surface's irradiance under a clear sky: ≈ 0.11 at 50°,
    0.19 at 20°, 0.31 at 10°, 0.5 at 5°, 0.84 at 1° (typical clear-sky values; a smooth fit,
    not a radiative-transfer model). Held at its 1° value below 1°."""
    el = max(float(sun_elevation_deg), 1.0)
    return 0.10 + 0.45 * math.exp(-el / 12.0) + 0.45 * math.exp(-el / 3.0)


def air_mass(sun_elevation_deg: float) -> float:
    """Relative optical air mass towards the sun (Kasten & Young 1989): 1 overhead, ~38 at
    the horizon; finite below it (held at 0°)."""
    el = max(float(sun_elevation_deg), 0.0)
    return 1.0 / (math.sin(math.radians(el)) + 0.50572 * (el + 6.07995) ** -1.6364)


def sun_lamp(lighting: Lighting) -> tuple[tuple[float, float, float], float]:
    """The sun lamp's linear RGB colour (largest channel 1) and its strength (W/m²).

    By day the colour is sunlight after the air's extinction along :func:`air_mass` (white
    above the air): about (1, 0.94, 0.81) at 60°, (1, 0.86, 0.58) at 20°, (1, 0.58, 0.15) at
    5° — warmer as the sun sinks, as a real low sun is orange. The strength is
    ``lighting.sun_strength`` scaled so that the lamp's luminance stays that of the colour
    (1, 0.95, 0.88) it had at every elevation before: how bright the sun is stays the
    lighting's to say (``Lighting.at_time_of_day`` dims a low sun). At night, the moon."""
    if lighting.night:
        return MOON_RGB, lighting.sun_strength
    t = np.exp(-air_mass(lighting.sun_elevation_deg) * _OPTICAL_DEPTH)
    rgb = t / t.max()
    return tuple(float(c) for c in rgb), lighting.sun_strength * SUN_LUMA / float(REC709_LUMA @ rgb)


def sun_irradiance(lighting: Lighting) -> np.ndarray:
    """The sun lamp's linear RGB irradiance on a level surface (0 with the sun down)."""
    rgb, strength = sun_lamp(lighting)
    return np.asarray(rgb) * strength * max(0.0, math.sin(math.radians(lighting.sun_elevation_deg)))


def physical_sky_strength(lighting: Lighting) -> float:
    """The physical sky's Background strength: the clear-sky diffuse share next to the sun
    lamp, times ``lighting.sky_strength``. A scene without sun keeps the uncalibrated
    strength (there is nothing to balance the sky against)."""
    sun = float(REC709_LUMA @ sun_irradiance(lighting))
    if sun <= 0.0:
        return UNCALIBRATED_SKY_STRENGTH * lighting.sky_strength
    kd = clear_sky_diffuse_fraction(lighting.sun_elevation_deg)
    sky_per_strength = float(REC709_LUMA @ sky_irradiance_per_strength(lighting.sun_elevation_deg))
    return kd / (1.0 - kd) * sun / sky_per_strength * lighting.sky_strength


def sky_irradiance(lighting: Lighting) -> np.ndarray:
    """The sky's linear RGB irradiance on a level surface as the scene is built: the
    physical sky at :func:`physical_sky_strength`, or the flat sky colour (radiance L from
    every direction gives π·L)."""
    if lighting.physical_sky:
        return physical_sky_strength(lighting) * sky_irradiance_per_strength(lighting.sun_elevation_deg)
    return math.pi * srgb_decode(np.asarray(lighting.sky_rgb, dtype=float) / 255.0) * lighting.sky_strength


def white_point(lighting: Lighting) -> tuple[float, float, float] | None:
    """The linear RGB colour of daylight (sun plus sky) on a level white surface, scaled to
    luminance 1: the colour the view transform maps to white. None at night (street lamps,
    windows and headlights, not the sky, light what a camera sees) and where there is no
    light at all."""
    if lighting.night:
        return None
    e = sun_irradiance(lighting) + sky_irradiance(lighting)
    luma = float(REC709_LUMA @ e)
    if not luma > 0.0:
        return None
    return tuple(float(x) for x in e / luma)
