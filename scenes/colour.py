"""The sRGB transfer function (IEC 61966-2-1), both ways, on values in 0..1 of any float
dtype (kept): the colours of scenes and textures are sRGB, Blender's materials and lights
linear."""

from __future__ import annotations

import numpy as np


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded values (0..1) → linear light."""
    c = np.asarray(encoded)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear light (0..1) → sRGB-encoded values."""
    x = np.asarray(linear)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
