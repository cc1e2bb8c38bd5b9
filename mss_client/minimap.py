"""The geometry of a top-down map: which world point each map pixel shows.

A map is an orthographic image looking straight down (world Z down into the image), north
up: image right is world +X, image up is world +Y. Pixels are square, ``metres_per_px`` on a
side, and follow the OpenCV convention of :mod:`mss_client.geometry` (the centre of pixel
(u, v) at integer coordinates), so pixel (0, 0) covers the square whose top-left corner is
(x_min, y_max) and its centre is (x_min + m/2, y_max - m/2).

The server renders the map (request ``get_map``) and sends this grid with it; the camera
inserter uses it to turn clicks into world positions. Both use this one module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# A camera looking straight down, north up, in OpenCV axes: x right = +X, y down = -Y,
# z forward = -Z (a right-handed frame: x × y = z).
_WORLD_FROM_MAP_CAMERA = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True)
class MapGrid:
    """The area a map image covers and its pixel grid."""

    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float
    width_px: int
    height_px: int

    def __post_init__(self) -> None:
        if self.width_px < 1 or self.height_px < 1:
            raise ValueError(f"map size must be positive, got {self.width_px}×{self.height_px}")
        sx = (self.x_max_m - self.x_min_m) / self.width_px
        sy = (self.y_max_m - self.y_min_m) / self.height_px
        if not (sx > 0 and math.isfinite(sx)) or not math.isclose(sx, sy, rel_tol=1e-9):
            raise ValueError(f"map pixels must be square and non-empty: {sx:g} × {sy:g} m")

    @classmethod
    def fit(cls, bounds_xy_m, width_px: int, height_px: int | None = None, margin_m: float = 0.0) -> "MapGrid":
        """The grid over ``bounds_xy_m`` = (x_min, y_min, x_max, y_max), grown by ``margin_m``
        on every side. Without ``height_px`` the height follows the area's aspect ratio;
        otherwise the area is widened along one axis (centred) so pixels stay square."""
        x0, y0, x1, y1 = (float(v) for v in bounds_xy_m)
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"map bounds must have x_max > x_min and y_max > y_min, got {bounds_xy_m}")
        x0, y0, x1, y1 = x0 - margin_m, y0 - margin_m, x1 + margin_m, y1 + margin_m
        if height_px is None:
            height_px = max(1, round(width_px * (y1 - y0) / (x1 - x0)))
        m = max((x1 - x0) / width_px, (y1 - y0) / height_px)
        cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
        half_w, half_h = width_px * m / 2.0, height_px * m / 2.0
        return cls(cx - half_w, cy - half_h, cx + half_w, cy + half_h, width_px, height_px)

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        return (self.x_min_m, self.y_min_m, self.x_max_m, self.y_max_m)

    @property
    def metres_per_px(self) -> float:
        return (self.x_max_m - self.x_min_m) / self.width_px

    @property
    def centre_xy_m(self) -> tuple[float, float]:
        return ((self.x_min_m + self.x_max_m) / 2.0, (self.y_min_m + self.y_max_m) / 2.0)

    @property
    def world_from_pixel(self) -> np.ndarray:
        """3×3 affine map: (x, y, 1) = M @ (u, v, 1)."""
        m = self.metres_per_px
        return np.array([[m, 0.0, self.x_min_m + m / 2.0], [0.0, -m, self.y_max_m - m / 2.0], [0.0, 0.0, 1.0]])

    def world_from_pixels(self, uv_px) -> np.ndarray:
        """World (x, y) of N×2 pixel coordinates (fractional pixels allowed)."""
        uv = np.atleast_2d(np.asarray(uv_px, dtype=float))
        return uv @ self.world_from_pixel[:2, :2].T + self.world_from_pixel[:2, 2]

    def pixels_from_world(self, xy_m) -> np.ndarray:
        """Pixel (u, v) of N×2 (or N×3, Z ignored) world points."""
        xy = np.atleast_2d(np.asarray(xy_m, dtype=float))[:, :2]
        m = self.metres_per_px
        return np.column_stack([(xy[:, 0] - self.x_min_m) / m - 0.5, (self.y_max_m - xy[:, 1]) / m - 0.5])

    def world_from_camera(self, height_m: float) -> np.ndarray:
        """4×4 pose (OpenCV axes) of the orthographic camera that renders this map from ``height_m``."""
        T = np.eye(4)
        T[:3, :3] = _WORLD_FROM_MAP_CAMERA
        T[:3, 3] = (*self.centre_xy_m, height_m)
        return T

    @property
    def ortho_width_m(self) -> float:
        """The width of the orthographic view (the image spans it horizontally)."""
        return self.x_max_m - self.x_min_m
