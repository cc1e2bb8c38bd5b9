"""Camera math, once, in numpy.

Conventions (used by server, client and GUI alike):

* World: right-handed, Z up, metres.
* Camera: OpenCV axes — x right, y down, z forward (the optical axis).
* Pose: ``world_from_camera`` is the 4×4 matrix that maps camera coordinates to world
  coordinates (``p_world = world_from_camera @ p_camera``); its columns are the camera's
  x, y, z axes and its centre, in world coordinates.
* Pixels: OpenCV convention, the centre of pixel (u, v) = (column, row) is at integer
  coordinates, so an image of width W spans u ∈ [-0.5, W - 0.5] and its optical axis,
  for a symmetric frustum, sits at cx = (W - 1) / 2.
* Field of view: ``fov_deg`` is always the *horizontal* angle across the full image width.
  Pixels are square (fx == fy).
* Pan, tilt, roll (degrees): pan 0 looks along world +X and turns counter-clockwise seen
  from above (towards +Y); tilt > 0 looks up; roll > 0 turns the image clockwise as the
  viewer sees it (the camera rotates about +z). At tilt ±90° pan and roll describe the same
  rotation; there all of it is reported as pan and roll is 0.
"""

from __future__ import annotations

import math

import numpy as np

MIN_FOV_DEG = 1e-3
MAX_FOV_DEG = 179.0

# The camera's axes at pan = tilt = roll = 0, as columns in the world: x right = -Y,
# y down = -Z, z forward = +X.
_WORLD_FROM_CAMERA_AT_REST = np.array(
    [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
)


def _check_fov(fov_deg: float) -> None:
    if not (MIN_FOV_DEG <= fov_deg <= MAX_FOV_DEG) or not math.isfinite(fov_deg):
        raise ValueError(
            f"fov_deg must lie in [{MIN_FOV_DEG}, {MAX_FOV_DEG}] degrees, got {fov_deg!r}"
        )


def _check_size(width_px: int, height_px: int) -> None:
    if width_px < 1 or height_px < 1:
        raise ValueError(f"image size must be positive, got {width_px}×{height_px}")


def focal_px_from_fov(width_px: int, fov_deg: float) -> float:
    """Focal length in pixels that spans ``width_px`` with a horizontal ``fov_deg``."""
    _check_fov(fov_deg)
    return (width_px / 2.0) / math.tan(math.radians(fov_deg) / 2.0)


def intrinsics_from_fov(width_px: int, height_px: int, fov_deg: float) -> np.ndarray:
    """The 3×3 pinhole matrix K for a centred principal point and square pixels."""
    _check_size(width_px, height_px)
    f = focal_px_from_fov(width_px, fov_deg)
    return np.array(
        [[f, 0.0, (width_px - 1) / 2.0], [0.0, f, (height_px - 1) / 2.0], [0.0, 0.0, 1.0]]
    )


def fov_from_intrinsics(K: np.ndarray, width_px: int) -> float:
    """Horizontal field of view in degrees of K over an image ``width_px`` wide."""
    return math.degrees(2.0 * math.atan((width_px / 2.0) / float(K[0, 0])))


def vertical_fov_deg(width_px: int, height_px: int, fov_deg: float) -> float:
    """Vertical field of view for the horizontal ``fov_deg`` and square pixels."""
    f = focal_px_from_fov(width_px, fov_deg)
    return math.degrees(2.0 * math.atan((height_px / 2.0) / f))


def pose(rotation: np.ndarray, position_m: np.ndarray) -> np.ndarray:
    """A 4×4 rigid transform from a 3×3 rotation and a translation."""
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = np.asarray(position_m, dtype=float)
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (exact transpose, no general matrix inverse)."""
    R = T[:3, :3]
    return pose(R.T, -R.T @ T[:3, 3])


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_from_pan_tilt_roll(pan_deg: float, tilt_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """``world_from_camera`` rotation for pan about world Z, tilt about the camera's x, roll
    about its optical axis (applied in that order)."""
    pan, tilt, roll = (math.radians(a) for a in (pan_deg, tilt_deg, roll_deg))
    # A positive turn about x takes z towards -y, the image's up: that is tilting up.
    return _rot_z(pan) @ _WORLD_FROM_CAMERA_AT_REST @ _rot_x(tilt) @ _rot_z(roll)


def body_rotation(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Rotation of a body frame (x forward, y left, z up) turned by ``yaw_deg`` about Z and
    pitched up by ``pitch_deg``: a camera with pan/tilt 0 in that frame has the world
    rotation ``body_rotation(yaw, pitch) @ rotation_from_pan_tilt_roll(0, 0)``."""
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    c, s = math.cos(-pitch), math.sin(-pitch)
    pitch_up = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return _rot_z(yaw) @ pitch_up


def pan_tilt_roll_from_rotation(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`rotation_from_pan_tilt_roll`, in degrees; pan and roll in (-180, 180]."""
    forward = R[:, 2]
    tilt = math.asin(float(np.clip(forward[2], -1.0, 1.0)))
    horizontal = math.hypot(float(forward[0]), float(forward[1]))
    if horizontal > 1e-9:
        pan = math.atan2(float(forward[1]), float(forward[0]))
        unrolled = rotation_from_pan_tilt_roll(math.degrees(pan), math.degrees(tilt), 0.0)
        M = unrolled.T @ R  # the remaining turn about the optical axis
        roll = math.atan2(float(M[1, 0]), float(M[0, 0]))
    else:
        # Looking straight up or down: pan and roll turn about the same axis; report pan only.
        # With roll 0 the camera's x axis is (sin pan, -cos pan, 0).
        right = R[:, 0]
        pan = math.atan2(float(right[0]), float(-right[1]))
        roll = 0.0
    return math.degrees(pan), math.degrees(tilt), math.degrees(roll)


def look_at(
    eye_m: np.ndarray,
    target_m: np.ndarray,
    up: np.ndarray = (0.0, 0.0, 1.0),
    roll_deg: float = 0.0,
) -> np.ndarray:
    """``world_from_camera`` of a camera at ``eye_m`` looking at ``target_m``, with the
    image's up towards ``up``. Looking along ``up`` itself (straight up or down) is well
    defined: it equals pan 0 at tilt ±90°, i.e. the image's up points to world +X when
    looking down and to world -X when looking up."""
    eye = np.asarray(eye_m, dtype=float)
    forward = np.asarray(target_m, dtype=float) - eye
    distance = float(np.linalg.norm(forward))
    if not math.isfinite(distance) or distance <= 1e-12 * max(1.0, float(np.linalg.norm(eye))):
        raise ValueError("look_at needs a target distinct from the eye")
    forward /= distance
    up_v = np.asarray(up, dtype=float)
    up_v = up_v / np.linalg.norm(up_v)
    right = np.cross(forward, up_v)
    if np.linalg.norm(right) < 1e-9:
        tilt = 90.0 if float(forward @ up_v) > 0 else -90.0
        R = rotation_from_pan_tilt_roll(0.0, tilt, roll_deg)
        return pose(R, eye)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    R = np.column_stack([right, down, forward]) @ _rot_z(math.radians(roll_deg))
    return pose(R, eye)


def project_points(
    K: np.ndarray, world_from_camera: np.ndarray, points_world_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Project N×3 world points. Returns (uv N×2 in pixels, depth N in metres along the
    optical axis). Points with depth ≤ 0 are behind the camera; their uv is NaN."""
    P = np.atleast_2d(np.asarray(points_world_m, dtype=float))
    camera_from_world = invert_pose(world_from_camera)
    # Subtract the camera centre before rotating: keeps precision far from the origin.
    p_cam = (P - world_from_camera[:3, 3]) @ camera_from_world[:3, :3].T
    depth = p_cam[:, 2]
    in_front = depth > 0
    uv = np.full((len(P), 2), np.nan)
    xy = p_cam[in_front, :2] / depth[in_front, None]
    uv[in_front] = xy @ K[:2, :2].T + K[:2, 2]
    return uv, depth


def unproject_pixels(
    K: np.ndarray, world_from_camera: np.ndarray, uv_px: np.ndarray, depth_m: np.ndarray
) -> np.ndarray:
    """World points (N×3) seen at pixels ``uv_px`` (N×2) at ``depth_m`` along the optical axis."""
    uv = np.atleast_2d(np.asarray(uv_px, dtype=float))
    depth = np.asarray(depth_m, dtype=float).reshape(-1)
    rays = pixel_rays(K, uv)
    p_cam = rays * depth[:, None]
    return p_cam @ world_from_camera[:3, :3].T + world_from_camera[:3, 3]


def pixel_rays(K: np.ndarray, uv_px: np.ndarray) -> np.ndarray:
    """Camera-frame rays (x, y, 1) through pixels ``uv_px`` (N×2): a point at depth d along
    the optical axis on that ray is ``d * ray``."""
    uv = np.atleast_2d(np.asarray(uv_px, dtype=float))
    x = (uv[:, 0] - K[0, 2]) / K[0, 0]
    y = (uv[:, 1] - K[1, 2]) / K[1, 1]
    return np.column_stack([x, y, np.ones_like(x)])


def pixel_grid(width_px: int, height_px: int) -> np.ndarray:
    """(H·W)×2 pixel centres (u, v) in row-major order."""
    v, u = np.mgrid[0:height_px, 0:width_px]
    return np.column_stack([u.ravel(), v.ravel()]).astype(float)


def range_from_depth(K: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
    """Distance from the camera centre for an H×W depth map (depth along the optical axis)."""
    h, w = depth_m.shape
    norms = np.linalg.norm(pixel_rays(K, pixel_grid(w, h)), axis=1).reshape(h, w)
    return depth_m * norms
