"""Writing passes as image files, the same way everywhere (``mss render``, ``mss snapshot``,
recordings): RGB as PNG/JPEG; semantic as its palette colours; instance ids packed as
R·65536 + G·256 + B in an 8-bit RGB PNG; depth as uint16 millimetres (0 = no surface or
beyond 65.535 m) or float32 metres in EXR (inf = no surface)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mss_client.semantics import colorize


def depth_to_png_mm(depth_m: np.ndarray) -> np.ndarray:
    mm = np.where(np.isfinite(depth_m), np.round(depth_m * 1000.0), 0.0)
    return np.where(mm > 65535, 0, mm).astype(np.uint16)


def instance_to_rgb(instance: np.ndarray) -> np.ndarray:
    return np.stack([(instance >> 16) & 255, (instance >> 8) & 255, instance & 255], axis=-1).astype(np.uint8)


def rgb_from_instance_png(rgb: np.ndarray) -> np.ndarray:
    ids = rgb.astype(np.uint32)
    return ids[..., 0] << 16 | ids[..., 1] << 8 | ids[..., 2]


def write_pass(path: Path, name: str, array: np.ndarray) -> Path:
    """Write one pass to ``path`` (its suffix picks PNG, JPEG or, for depth, EXR)."""
    os.environ.setdefault("OPENCV_IO_ENABLE_OPENEXR", "1")
    import cv2

    path = Path(path)
    if name == "rgb":
        image = cv2.cvtColor(array, cv2.COLOR_RGB2BGR)
    elif name == "semantic":
        image = cv2.cvtColor(colorize(array), cv2.COLOR_RGB2BGR)
    elif name == "instance":
        image = cv2.cvtColor(instance_to_rgb(array), cv2.COLOR_RGB2BGR)
    elif name == "depth":
        image = np.ascontiguousarray(array, dtype=np.float32) if path.suffix.lower() == ".exr" else depth_to_png_mm(array)
    else:
        raise ValueError(f"unknown pass {name!r}")
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")
    return path
