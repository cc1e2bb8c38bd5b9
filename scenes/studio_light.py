"""Workbench's light, derived from the scene's own lighting.

Blender's default studio light follows the camera: a surface is shaded by where it faces in
the *view*, so the same wall, car or person changes brightness from one camera to the next,
the key light disagrees with the ground shadows (``planar_shadows.py``), and whatever faces
down (a hall's ceiling, seen from below) is near black. Here the lights are fixed in the
world instead, like real ones:

- **key**: towards the sun outdoors; indoors, the ceiling lamps (high above, at the sun's
  azimuth so that walls of different orientation differ, as lamps placed in rows make them);
- **sky**: a soft fill from straight up, tinted by the sky colour;
- **bounce**: light the ground or floor throws back up (the ceiling's and chins' light);
- **ambient**: what every surface gets.

Blender's studio-light file keeps directions in a frame whose x is the world's x, whose y is
the world's up and whose z the world's −y (measured: ``tests/blender/test_studio_light.py``).
Intensities are Workbench's diffuse factors (the default light's key is 0.52). Pure NumPy:
the Blender part is ``mss_server/blender/engines.py``.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from scenes.spec import Lighting


@dataclass(frozen=True)
class StudioLamp:
    direction_world: tuple[float, float, float]  # unit, from the surface towards the light
    diffuse_rgb: tuple[float, float, float]
    specular_rgb: tuple[float, float, float]
    smooth: float  # 0 = a hard terminator, 1 = light wrapping round the form

    def direction_studio(self) -> tuple[float, float, float]:
        """The direction in the studio-light file's frame (x, up, −y)."""
        x, y, z = self.direction_world
        return (x, z, -y)


@dataclass(frozen=True)
class StudioLight:
    ambient_rgb: tuple[float, float, float]
    lamps: tuple[StudioLamp, ...]  # Blender takes four at most

    def key(self) -> str:
        """A short stable name for this light (the studio-light file's name)."""
        numbers = [*self.ambient_rgb] + [v for lamp in self.lamps for v in (*lamp.direction_world, *lamp.diffuse_rgb, *lamp.specular_rgb, lamp.smooth)]
        return "mss_%08x" % zlib.crc32(repr([round(v, 4) for v in numbers]).encode())


def _unit(v) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float)
    return tuple(float(x) for x in a / np.linalg.norm(a))


def _tint(rgb, strength: float) -> tuple[float, float, float]:
    """``strength`` times a colour normalised to a mean of 1 (so tints do not change the level)."""
    c = np.asarray(rgb, dtype=float) + 1.0
    return tuple(float(x) for x in strength * c / c.mean())


# Levels chosen by eye, by the mean luma of the scene cameras' renders and by OpenCV's HOG
# people detector on 80 close-ups (benchmarks/people.py --faces-only, docs/scenes.md): a hard,
# specular sun over a low ambient gives bodies the shading that detectors key on (HOG recall
# 0.54 with a soft key and more sky, 0.68 so; Blender's camera-following light 0.83); the
# hall's fill is what lifts its ceiling from near black to the grey of a lit white ceiling.
KEY_OUTDOOR = 0.62
KEY_INDOOR = 0.42
OVERHEAD_ELEVATION_DEG = 62.0


def studio_light_for(lighting: Lighting) -> StudioLight:
    """The world-fixed Workbench light of a scene lit as ``lighting`` says."""
    warm = (255, 244, 229)
    if lighting.workbench_light == "overhead":
        el, az = math.radians(OVERHEAD_ELEVATION_DEG), math.radians(lighting.sun_azimuth_deg)
        key = _unit((math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)))
        lamps = (
            StudioLamp(key, _tint(warm, KEY_INDOOR), (0.25, 0.25, 0.25), 0.4),
            StudioLamp((0.0, 0.0, 1.0), _tint(warm, 0.12), (0.0, 0.0, 0.0), 1.0),
            StudioLamp((0.0, 0.0, -1.0), _tint((200, 195, 185), 0.17), (0.0, 0.0, 0.0), 1.0),
        )
        return StudioLight(_tint(warm, 0.12), lamps)
    sun = _unit(lighting.sun_direction())
    # A low sun lights less (the atmosphere) and warmer; the sky then carries more of the light.
    low = min(1.0, max(lighting.sun_elevation_deg, 1.0) / 25.0)
    sun_rgb = np.array([255.0, 244.0, 229.0]) * low + np.array([255.0, 190.0, 140.0]) * (1.0 - low)
    lamps = (
        StudioLamp(sun, _tint(sun_rgb, KEY_OUTDOOR * (0.6 + 0.4 * low)), (0.6, 0.6, 0.6), 0.0),
        StudioLamp((0.0, 0.0, 1.0), _tint(lighting.sky_rgb, 0.12), (0.0, 0.0, 0.0), 1.0),
        StudioLamp((0.0, 0.0, -1.0), _tint((120, 125, 110), 0.07), (0.0, 0.0, 0.0), 1.0),
    )
    return StudioLight(_tint(lighting.sky_rgb, 0.07), lamps)
