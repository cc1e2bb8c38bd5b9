"""The GUI tools without a screen: a virtual X display (Xvfb) and screenshots of it.

Used by the window tests and to make the documentation's screenshots: the tool runs as its
own process on the virtual display and the picture is taken from outside, of the X server's
root window, with ``xwd`` (Debian: ``xvfb``, ``x11-apps``). The XWD file is read here with
numpy (its header is 25 big-endian 32-bit fields, then the window name, the colour map and
the pixels).
"""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np

_XWD_FIELDS = ("header_size", "file_version", "pixmap_format", "pixmap_depth", "pixmap_width", "pixmap_height", "xoffset",
               "byte_order", "bitmap_unit", "bitmap_bit_order", "bitmap_pad", "bits_per_pixel", "bytes_per_line", "visual_class",
               "red_mask", "green_mask", "blue_mask", "bits_per_rgb", "colormap_entries", "ncolors", "window_width",
               "window_height", "window_x", "window_y", "window_bdrwidth")
_ZPIXMAP = 2


def missing_tools() -> list[str]:
    """The programs this module needs that are not installed."""
    return [t for t in ("Xvfb", "xwd") if shutil.which(t) is None]


class VirtualDisplay:
    """An Xvfb server on a free display number (it picks one itself: ``-displayfd``)."""

    def __init__(self, width_px: int = 1024, height_px: int = 768) -> None:
        self.width_px, self.height_px = width_px, height_px
        self.display: str | None = None
        self._proc: subprocess.Popen | None = None

    def start(self) -> "VirtualDisplay":
        read_fd, write_fd = os.pipe()
        self._proc = subprocess.Popen(
            ["Xvfb", "-displayfd", str(write_fd), "-screen", "0", f"{self.width_px}x{self.height_px}x24", "-nolisten", "tcp"],
            pass_fds=(write_fd,), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        os.close(write_fd)
        with os.fdopen(read_fd) as pipe:
            number = pipe.readline().strip()  # written once the server accepts connections
        if not number:
            err = self._proc.stderr.read().decode(errors="replace") if self._proc.poll() is not None else ""
            self.stop()
            raise RuntimeError(f"Xvfb did not start: {err.strip()[-500:]}")
        self.display = f":{number}"
        return self

    def env(self) -> dict[str, str]:
        """This process's environment with DISPLAY set to the virtual display."""
        return {**os.environ, "DISPLAY": self.display}

    def screenshot(self) -> np.ndarray:
        """The whole screen, H×W×3 RGB uint8."""
        data = subprocess.run(["xwd", "-root", "-silent", "-display", self.display], capture_output=True, check=True, timeout=30).stdout
        return read_xwd(data)

    def stop(self) -> None:
        if self._proc is not None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
            self._proc = None

    def __enter__(self) -> "VirtualDisplay":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def read_xwd(data: bytes) -> np.ndarray:
    """A true-colour ZPixmap XWD image (what ``xwd`` writes of a 24-bit screen) as RGB."""
    header = dict(zip(_XWD_FIELDS, np.frombuffer(data[:100], dtype=">u4").tolist()))
    bpp = header["bits_per_pixel"]
    if header["file_version"] != 7 or header["pixmap_format"] != _ZPIXMAP or bpp not in (24, 32):
        raise ValueError(f"unsupported XWD image: version {header['file_version']}, format {header['pixmap_format']}, "
                         f"{bpp} bits per pixel (expected 7, ZPixmap, 24 or 32)")
    w, h, stride = header["pixmap_width"], header["pixmap_height"], header["bytes_per_line"]
    start = header["header_size"] + 12 * header["ncolors"]
    n = bpp // 8
    rows = np.frombuffer(data, dtype=np.uint8, count=h * stride, offset=start).reshape(h, stride)[:, : n * w].reshape(h, w, n)
    weights = 256 ** (np.arange(n) if header["byte_order"] == 0 else np.arange(n)[::-1])  # LSBFirst or MSBFirst
    pixels = (rows.astype(np.uint32) * weights.astype(np.uint32)).sum(axis=2, dtype=np.uint32)
    out = np.empty((h, w, 3), np.uint8)
    for i, mask in enumerate((header["red_mask"], header["green_mask"], header["blue_mask"])):
        shift = (mask & -mask).bit_length() - 1
        out[..., i] = (pixels & mask) >> shift
    return out
