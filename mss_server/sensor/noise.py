"""A physically based image sensor (``mss_client.protocol.SensorModel``), in numpy.

The rendered RGB (8-bit sRGB, linearised), times ``scene_light``, is read as the scene's linear
radiance at the reference exposure (``REFERENCE_EXPOSURE_S`` at ISO 100: linear 1.0 fills the
well). Per pixel and
channel, in electrons:

    mean_e = render × scene_light × vignetting(u, v) × white_balance[c] × full_well_e × exposure_s / REFERENCE_EXPOSURE_S
    e      = min(Poisson(mean_e), full_well_e) + Normal(0, read_noise_e)
    level  = clip(e × (iso / 100) / full_well_e, 0, 1)           (linear, then sRGB-encoded to 8 bits)

so the photon transfer curve in linear levels is var = g·mean + (g·read_noise_e)² with
g = (iso / 100) / full_well_e, below saturation. Shot noise is drawn from the Poisson law
where the mean is under ``_POISSON_BELOW_E`` electrons and from the normal law of the same
mean and variance above (indistinguishable there, and 3× cheaper). ``vignetting`` is the
relative illumination at the image corners, falling off with the squared distance from the
principal point. Auto-exposure meters each frame and sets the next one's exposure (time
first, up to ``max_exposure_s``, then ISO up to ``max_iso``) towards ``target_level``, by at
most ``ae_rate_ev_per_s`` stops per second of simulation time.

Noise is drawn from ``numpy.random.default_rng((seed, crc32(camera), tick))``: the same
camera at the same world tick gets the same noise, in a replay too.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from mss_client.protocol import REFERENCE_EXPOSURE_S, SensorModel

_POISSON_BELOW_E = 50.0
_SRGB_TO_LINEAR = np.array([(c / 255 / 12.92) if c / 255 <= 0.04045 else ((c / 255 + 0.055) / 1.055) ** 2.4 for c in range(256)],
                           dtype=np.float32)
_ENCODE_LEVELS = 4096
_LINEAR_TO_SRGB = np.array([round(255 * (12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055))
                            for x in np.linspace(0.0, 1.0, _ENCODE_LEVELS)], dtype=np.uint8)


def srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    return _SRGB_TO_LINEAR[rgb]


def linear_to_srgb(level: np.ndarray) -> np.ndarray:
    """8-bit sRGB of linear levels in [0, 1] (through a 4096-entry table)."""
    index = np.multiply(level, np.float32(_ENCODE_LEVELS - 1), dtype=np.float32)
    np.clip(index, 0, _ENCODE_LEVELS - 1, out=index)
    index += np.float32(0.5)  # round half up (non-negative)
    return _LINEAR_TO_SRGB[index.astype(np.int16)]


@dataclass
class Exposure:
    """The settings a frame was exposed with (auto-exposure changes them frame to frame)."""

    exposure_s: float
    iso: float


def rng_for(seed: int, camera: str, tick: int) -> np.random.Generator:
    return np.random.default_rng((seed, zlib.crc32(camera.encode()), tick & 0xFFFFFFFF))


def vignetting_map(width_px: int, height_px: int, corner_level: float) -> np.ndarray | None:
    if corner_level >= 1.0:
        return None
    v, u = np.mgrid[0:height_px, 0:width_px].astype(np.float32)
    cx, cy = (width_px - 1) / 2, (height_px - 1) / 2
    r2 = ((u - cx) ** 2 + (v - cy) ** 2) / (cx ** 2 + cy ** 2)
    return (1.0 - (1.0 - corner_level) * r2).astype(np.float32)


def expose_linear(radiance: np.ndarray, model: SensorModel, exposure: Exposure, rng: np.random.Generator,
                  vignette: np.ndarray | None = None) -> np.ndarray:
    """Linear levels (float32, clipped to [0, 1]) of an H×W×3 linear radiance image."""
    gain_e = model.scene_light * model.full_well_e * exposure.exposure_s / REFERENCE_EXPOSURE_S
    mean_e = radiance.astype(np.float32) * np.asarray(model.white_balance, np.float32) * np.float32(gain_e)
    if vignette is not None:
        mean_e *= vignette[..., None]
    electrons = rng.standard_normal(mean_e.shape, dtype=np.float32)
    electrons *= np.sqrt(mean_e)
    electrons += mean_e
    low = np.nonzero((mean_e < _POISSON_BELOW_E).reshape(-1))[0]
    if len(low):
        electrons.reshape(-1)[low] = rng.poisson(mean_e.reshape(-1)[low])
    np.minimum(electrons, np.float32(model.full_well_e), out=electrons)
    if model.read_noise_e > 0:
        electrons += np.float32(model.read_noise_e) * rng.standard_normal(electrons.shape, dtype=np.float32)
    level = electrons * np.float32(exposure.iso / 100.0 / model.full_well_e)
    return np.clip(level, 0.0, 1.0, out=level)


class SensorState:
    """One camera's sensor between frames: its exposure (auto-exposure's memory)."""

    def __init__(self, model: SensorModel) -> None:
        self.model = model
        self.exposure = Exposure(model.exposure_s, model.iso)
        self.last_time_s: float | None = None
        self._vignette: tuple[tuple[int, int, float], np.ndarray | None] | None = None

    def develop(self, rgb: np.ndarray, camera: str, tick: int, sim_time_s: float) -> tuple[np.ndarray, Exposure]:
        """The sensor's 8-bit sRGB image of a render, and the exposure it was taken with."""
        model = self.model
        H, W = rgb.shape[:2]
        key = (W, H, model.vignetting)
        if self._vignette is None or self._vignette[0] != key:
            self._vignette = (key, vignetting_map(W, H, model.vignetting))
        used = Exposure(self.exposure.exposure_s, self.exposure.iso)
        level = expose_linear(srgb_to_linear(rgb), model, used, rng_for(model.seed, camera, tick), self._vignette[1])
        if model.auto_exposure:
            self._adapt(float(level.mean()), sim_time_s)
        return linear_to_srgb(level), used

    def _adapt(self, mean_level: float, sim_time_s: float) -> None:
        m = self.model
        dt = 0.0 if self.last_time_s is None else max(0.0, sim_time_s - self.last_time_s)
        self.last_time_s = sim_time_s
        want = math.log2(m.target_level / max(mean_level, 1e-6))
        step = max(-m.ae_rate_ev_per_s * dt, min(m.ae_rate_ev_per_s * dt, want))
        # Total exposure in stops: time first, then gain.
        total = self.exposure.exposure_s * self.exposure.iso * 2.0 ** step
        min_iso = min(m.iso, m.max_iso)
        t = min(m.max_exposure_s, total / min_iso)
        iso = min(m.max_iso, max(min_iso, total / t))
        self.exposure = Exposure(max(1e-6, t), iso)
