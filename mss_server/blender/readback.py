"""Getting rendered pixels into numpy.

In background mode Blender keeps no pixels in ``Render Result`` and never produces the
compositor's Viewer image, so a render must be written to get it back. We write
uncompressed files to a RAM-backed scratch directory and read them with one copy:
8-bit passes as raw TGA (Blender's cheapest writer; see docs/benchmarks.md for the
measured alternatives), float depth as uncompressed EXR from the compositor.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("OPENCV_IO_ENABLE_OPENEXR", "1")  # read before cv2's first EXR use
import cv2  # noqa: E402

_TGA_HEADER_BYTES = 18


class ScratchDir:
    """A private directory in /dev/shm (RAM) when the machine has one."""

    def __init__(self) -> None:
        base = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
        self.path = Path(tempfile.mkdtemp(prefix="mss-render-", dir=base))

    def file(self, name: str) -> str:
        return str(self.path / name)

    def remove(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


@contextlib.contextmanager
def quiet_stdout():
    """Silence Blender's C-level 'Saved: …' lines on file descriptor 1 (stderr stays)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def read_tga_bgr(path: str) -> np.ndarray:
    """Uncompressed 24/32-bit TGA → H×W×C uint8 in BGR(A) order, top row first.

    Returns a view on the file's bytes where the file is already top-down, otherwise one
    flipped copy."""
    data = np.fromfile(path, dtype=np.uint8)
    id_length, image_type = int(data[0]), int(data[2])
    if image_type != 2:
        raise ValueError(f"{path}: TGA image type {image_type}, expected 2 (uncompressed true-colour)")
    width = int(data[12]) | int(data[13]) << 8
    height = int(data[14]) | int(data[15]) << 8
    channels = int(data[16]) // 8
    top_down = bool(data[17] & 0x20)
    start = _TGA_HEADER_BYTES + id_length
    pixels = data[start : start + width * height * channels].reshape(height, width, channels)
    return pixels if top_down else cv2.flip(pixels, 0)


def read_tga_rgb(path: str) -> np.ndarray:
    bgr = read_tga_bgr(path)
    return cv2.cvtColor(bgr, cv2.COLOR_BGRA2RGB if bgr.shape[2] == 4 else cv2.COLOR_BGR2RGB)


def instance_ids_from_bgr(bgr: np.ndarray) -> np.ndarray:
    """24-bit ids packed as R<<16 | G<<8 | B → uint32 H×W."""
    ids = bgr[..., 2].astype(np.uint32) << 16
    ids |= bgr[..., 1].astype(np.uint32) << 8
    ids |= bgr[..., 0]
    return ids


def read_exr_gray(path: str) -> np.ndarray:
    """Single-value float32 EXR (any channel layout: the first channel) → H×W float32."""
    image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise OSError(f"could not read EXR {path}")
    return np.ascontiguousarray(image if image.ndim == 2 else image[..., 0], dtype=np.float32)
