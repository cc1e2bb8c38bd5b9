"""A painted sky for Workbench: a day sky's gradient and fair-weather clouds in perspective,
as an image over (azimuth, elevation), composited behind a Workbench RGB render where it
shows the background (its alpha), each pixel by its own ray (:func:`sky_along`).

Workbench shows the world as one flat colour; a real sky is lighter towards the horizon
(more air to look through) and brighter around the sun, and carries clouds that shrink
towards the horizon. Clouds lie on a layer ``CLOUD_BASE_M`` up: a texel at elevation e and
azimuth a sees the layer ``CLOUD_BASE_M / tan(e)`` away in direction a, where it samples one
periodic fractal noise field (scenes.textures.fbm), so their perspective is right. Seeded,
numpy and OpenCV only. Cycles and EEVEE use Blender's physical sky instead.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from scenes.textures import _smooth_step as smooth_step
from scenes.textures import fbm

WIDTH_PX, HEIGHT_PX = 1024, 256  # azimuth 0…360°, elevation MIN_ELEVATION_DEG…90°
MIN_ELEVATION_DEG = -20.0  # below the horizon: haze, behind the scene's far ground
CLOUD_BASE_M = 1500.0
CLOUD_TILE_M = 6000.0  # the noise field's period on the cloud layer
HORIZON_RGB = (226, 232, 238)  # the haze the sky fades into at the horizon


def elevation_deg(rows: np.ndarray) -> np.ndarray:
    """The elevation of image rows (row 0 at the zenith, the last at MIN_ELEVATION_DEG)."""
    return 90.0 - (rows + 0.5) / HEIGHT_PX * (90.0 - MIN_ELEVATION_DEG)


@lru_cache(maxsize=8)
def sky_image(sky_rgb: tuple[int, int, int], sun_azimuth_deg: float, sun_elevation_deg: float, cover: float = 0.35,
              seed: int = 0) -> np.ndarray:
    """HEIGHT_PX × WIDTH_PX × 3 uint8 sRGB: column u at azimuth u/W·360° (counter-clockwise
    from +X), row 0 at the zenith. ``cover``: the fraction of the sky the clouds take."""
    if not 0.0 <= cover <= 1.0:
        raise ValueError(f"cloud cover {cover} is not within 0…1")
    rows, cols = np.mgrid[0:HEIGHT_PX, 0:WIDTH_PX].astype(np.float64)
    el = np.radians(elevation_deg(rows))
    az = (cols + 0.5) / WIDTH_PX * 2 * math.pi
    # The blue deepens with elevation; the last 15° above the horizon fade into haze.
    zenith = np.asarray(sky_rgb, np.float64) * 0.82
    haze = np.asarray(HORIZON_RGB, np.float64)
    t = np.clip(np.degrees(el) / 15.0, 0.0, 1.0) ** 0.6
    sky = haze + (zenith - haze) * t[..., None]
    # A glow around the sun (angular distance from it).
    sa, se = math.radians(sun_azimuth_deg), math.radians(sun_elevation_deg)
    sun = np.array([math.cos(se) * math.cos(sa), math.cos(se) * math.sin(sa), math.sin(se)])
    view = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    near_sun = np.clip(view @ sun, -1.0, 1.0)
    sky = sky + (255.0 - sky) * (0.35 * np.exp((near_sun - 1.0) / 0.04))[..., None]
    # Clouds on their layer, in perspective; none below 2° (the layer is beyond the haze there).
    rng = np.random.default_rng(seed)
    field = fbm(rng, 512, beta=3.2, low_cut=2.0)
    detail = fbm(rng, 512, beta=2.0, low_cut=8.0)
    up = el > math.radians(2.0)
    dist = np.where(up, CLOUD_BASE_M / np.tan(np.maximum(el, math.radians(2.0))), 0.0)
    px = ((dist * np.cos(az)) % CLOUD_TILE_M) / CLOUD_TILE_M * 512
    py = ((dist * np.sin(az)) % CLOUD_TILE_M) / CLOUD_TILE_M * 512
    sample = lambda f: cv2.remap(f.astype(np.float32), px.astype(np.float32), py.astype(np.float32), cv2.INTER_LINEAR,  # noqa: E731
                                 borderMode=cv2.BORDER_WRAP)
    density = sample(field) + 0.35 * sample(detail)
    threshold = float(np.quantile(field + 0.35 * detail, 1.0 - cover)) if cover > 0 else np.inf
    cloud = np.clip((density - threshold) / 0.8, 0.0, 1.0) * up
    # Thinning into the haze below 15°, where the layer's detail would be finer than a texel.
    cloud *= smooth_step(np.degrees(el), 3.0, 15.0)
    shade = 0.82 + 0.18 * np.clip((density - threshold) / 1.5, 0.0, 1.0)  # thicker clouds lit brighter on top
    white = np.stack([248.0 * shade, 248.0 * shade, 250.0 * shade], axis=-1)
    sky = sky + (white - sky) * cloud[..., None] ** 0.8
    return np.clip(np.rint(sky), 0, 255).astype(np.uint8)


def sky_along(image: np.ndarray, rays_world: np.ndarray) -> np.ndarray:
    """The sky ``image`` (sky_image's layout) seen along N×3 world rays: N×3 float32 sRGB
    levels, bilinear, wrapping in azimuth."""
    d = np.asarray(rays_world, np.float64)
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    az = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * math.pi)
    el = np.degrees(np.arcsin(np.clip(d[:, 2], -1.0, 1.0)))
    u = az / (2 * math.pi) * WIDTH_PX - 0.5
    v = (90.0 - np.maximum(el, MIN_ELEVATION_DEG)) / (90.0 - MIN_ELEVATION_DEG) * HEIGHT_PX - 0.5
    # Wrap the seam by padding a column on each side; the rays go in rows of 1,024 (OpenCV's
    # maps must stay under 32,767 on a side).
    padded = np.concatenate([image[:, -1:], image, image[:, :1]], axis=1).astype(np.float32)
    n = len(d)
    rows = max(1, -(-n // 1024))
    mu, mv = np.zeros(rows * 1024, np.float32), np.zeros(rows * 1024, np.float32)
    mu[:n], mv[:n] = u + 1, np.clip(v, 0, HEIGHT_PX - 1)
    out = cv2.remap(padded, mu.reshape(rows, 1024), mv.reshape(rows, 1024), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1, 3)[:n]
