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


# -- lenses ---------------------------------------------------------------------------------
# OpenCV's camera models, exactly as cv2 reads K and ``dist_coeffs``:
#
# * ``pinhole``: no distortion (``dist_coeffs`` empty or all zero).
# * ``brown_conrady``: cv2.projectPoints' model, coefficients (k1, k2, p1, p2, k3) or
#   (k1, k2, p1, p2, k3, k4, k5, k6) (the rational model); ``fov_deg`` sets K as for a
#   pinhole (fx = (W/2) / tan(fov/2)), so the distorted image's field of view differs.
# * ``fisheye``: cv2.fisheye's equidistant model, (k1, k2, k3, k4): a ray θ off the axis lands
#   at radius fx·θ_d with θ_d = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸); ``fov_deg`` sets K for the
#   ideal equidistant lens (fx = (W/2) / (fov/2 in radians)), so with zero coefficients the
#   image spans ``fov_deg`` across its width (170° across a 4:3 image is 212° across its
#   diagonal). Rays up to FISHEYE_MAX_THETA_DEG off the axis are imaged (beyond 90° too,
#   where cv2.fisheye.projectPoints itself cannot go); pixels beyond are outside the lens's
#   image circle.
LENS_MODELS = ("pinhole", "brown_conrady", "fisheye")
FISHEYE_MAX_THETA_DEG = 120.0
_INVERSE_TOLERANCE_PX = 1e-3


def lens_intrinsics(width_px: int, height_px: int, fov_deg: float, lens_model: str = "pinhole") -> np.ndarray:
    """K of a camera with this lens model (see the lens notes above)."""
    if lens_model != "fisheye":
        return intrinsics_from_fov(width_px, height_px, fov_deg)
    _check_fov(fov_deg)
    f = (width_px / 2.0) / (math.radians(fov_deg) / 2.0)
    return np.array([[f, 0.0, (width_px - 1) / 2.0], [0.0, f, (height_px - 1) / 2.0], [0.0, 0.0, 1.0]])


def full_dist_coeffs(lens_model: str, dist_coeffs) -> np.ndarray:
    """The coefficients as OpenCV takes them: 5 or 8 for brown_conrady (4 padded with k3 = 0),
    4 for fisheye, 5 zeros for a pinhole."""
    d = np.asarray([] if dist_coeffs is None else list(dist_coeffs), dtype=float)
    if lens_model == "pinhole":
        return np.zeros(5)
    if lens_model == "brown_conrady":
        return np.concatenate([d, np.zeros(1)]) if len(d) == 4 else d
    return d


def distort_normalized(lens_model: str, dist_coeffs, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distorted normalised image coordinates (N×2, multiply by K) of camera-frame rays
    (N×3, any length), and which rays the lens images (in front for a pinhole or
    brown_conrady lens; within FISHEYE_MAX_THETA_DEG of the axis for a fisheye)."""
    P = np.atleast_2d(np.asarray(rays, dtype=float))
    X, Y, Z = P[:, 0], P[:, 1], P[:, 2]
    d = full_dist_coeffs(lens_model, dist_coeffs)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if lens_model == "fisheye":
            rxy = np.hypot(X, Y)
            theta = np.arctan2(rxy, Z)
            t2 = theta * theta
            theta_d = theta * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3]))))
            scale = np.where(rxy > 0, theta_d / np.where(rxy > 0, rxy, 1.0), 1.0 / np.where(Z > 0, Z, 1.0))
            xy = np.column_stack([X * scale, Y * scale])
            ok = (theta <= math.radians(FISHEYE_MAX_THETA_DEG)) & np.isfinite(theta) & (rxy + np.abs(Z) > 0)
        else:
            x, y = X / Z, Y / Z
            ok = Z > 0
            if lens_model == "pinhole" or not np.any(d):
                xy = np.column_stack([x, y])
            else:
                k1, k2, p1, p2, k3 = d[:5]
                k4, k5, k6 = d[5:8] if len(d) >= 8 else (0.0, 0.0, 0.0)
                r2 = x * x + y * y
                radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
                xy = np.column_stack([x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                                      y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y])
    ok &= np.all(np.isfinite(xy), axis=1)
    xy[~ok] = np.nan
    return xy, ok


def project_lens(K: np.ndarray, lens_model: str, dist_coeffs, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N×2) of camera-frame points through the lens, and which the lens images
    (others are NaN). Equal to cv2.projectPoints / cv2.fisheye.projectPoints where those apply."""
    xy, ok = distort_normalized(lens_model, dist_coeffs, points_cam)
    return xy @ K[:2, :2].T + K[:2, 2], ok


def lens_rays(K: np.ndarray, lens_model: str, dist_coeffs, uv_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit camera-frame rays (N×3) through pixels ``uv_px`` (N×2) of a camera with this lens,
    and which pixels have one (inside a fisheye's image circle; where the distortion is
    invertible). The inverse of :func:`project_lens` to within 0.001 px."""
    uv = np.atleast_2d(np.asarray(uv_px, dtype=float))
    xd = (uv[:, 0] - K[0, 2]) / K[0, 0]
    yd = (uv[:, 1] - K[1, 2]) / K[1, 1]
    d = full_dist_coeffs(lens_model, dist_coeffs)
    if lens_model == "fisheye":
        rho = np.hypot(xd, yd)
        theta_max = fisheye_theta_limit(d)
        table = np.linspace(0.0, theta_max, 20001)
        t2 = table * table
        table_d = table * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3]))))
        theta = np.interp(rho, table_d, table)
        for _ in range(3):  # Newton on θ_d(θ) = ρ
            t2 = theta * theta
            f = theta * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3])))) - rho
            df = 1 + t2 * (3 * d[0] + t2 * (5 * d[1] + t2 * (7 * d[2] + t2 * 9 * d[3])))
            theta = theta - f / df
        ok = rho <= table_d[-1]
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(rho > 0, np.sin(theta) / np.where(rho > 0, rho, 1.0), 1.0)
        rays = np.column_stack([xd * c, yd * c, np.cos(theta)])
    else:
        pts = np.column_stack([xd, yd])
        if lens_model != "pinhole" and np.any(d):
            import cv2

            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-12)
            pts = cv2.undistortPointsIter(pts.reshape(-1, 1, 2), np.eye(3), d, None, None, crit).reshape(-1, 2)
            target = np.column_stack([xd, yd])
            for _ in range(5):  # Newton steps polish cv2's fixed-point answer where it has not converged
                err = np.abs(distort_normalized(lens_model, d, np.column_stack([pts, np.ones(len(pts))]))[0] - target).max(axis=1)
                todo = ~(err * K[0, 0] < 1e-6)
                if not todo.any():
                    break
                pts[todo] = _newton_step(lens_model, d, pts[todo], target[todo])
        rays = np.column_stack([pts, np.ones(len(pts))])
        back, ok = distort_normalized(lens_model, d, rays)
        err = np.hypot(*((back - np.column_stack([xd, yd])) * K[[0, 1], [0, 1]]).T)
        ok &= err < _INVERSE_TOLERANCE_PX
        rays = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    ok &= np.all(np.isfinite(rays), axis=1)
    rays[~ok] = np.nan
    return rays, ok


def _newton_step(lens_model, d, pts, target, h=1e-7):
    def f(p):
        return distort_normalized(lens_model, d, np.column_stack([p, np.ones(len(p))]))[0]

    f0 = f(pts)
    jx = (f(pts + [h, 0.0]) - f0) / h
    jy = (f(pts + [0.0, h]) - f0) / h
    det = jx[:, 0] * jy[:, 1] - jy[:, 0] * jx[:, 1]
    r = target - f0
    with np.errstate(divide="ignore", invalid="ignore"):
        dx = (jy[:, 1] * r[:, 0] - jy[:, 0] * r[:, 1]) / det
        dy = (-jx[:, 1] * r[:, 0] + jx[:, 0] * r[:, 1]) / det
    step = np.column_stack([dx, dy])
    good = np.all(np.isfinite(step), axis=1)
    return np.where(good[:, None], pts + np.where(good[:, None], step, 0.0), pts)


def fisheye_theta_limit(dist_coeffs) -> float:
    """The largest angle off the axis (radians) the fisheye images: FISHEYE_MAX_THETA_DEG, or
    where θ_d(θ) stops increasing if that comes first."""
    d = np.asarray(dist_coeffs, dtype=float)
    theta = np.linspace(0.0, math.radians(FISHEYE_MAX_THETA_DEG), 4001)
    t2 = theta * theta
    slope = 1 + t2 * (3 * d[0] + t2 * (5 * d[1] + t2 * (7 * d[2] + t2 * 9 * d[3])))
    bad = np.nonzero(slope <= 0)[0]
    return float(theta[bad[0] - 1]) if len(bad) else float(theta[-1])


def lens_problem(width_px: int, height_px: int, fov_deg: float, lens_model: str, dist_coeffs) -> str | None:
    """Why this lens cannot make this image (None when it can): a coefficient count OpenCV
    would not read, or a distortion that is not monotonic (folds over) inside the image."""
    d = [] if dist_coeffs is None else [float(c) for c in dist_coeffs]
    if lens_model == "pinhole":
        return None if not any(d) else "a pinhole lens has no distortion: give lens_model brown_conrady or fisheye"
    if lens_model == "brown_conrady" and len(d) not in (4, 5, 8):
        return f"brown_conrady takes 4, 5 or 8 dist_coeffs (k1 k2 p1 p2 [k3 [k4 k5 k6]]), got {len(d)}"
    if lens_model == "fisheye" and len(d) != 4:
        return f"fisheye takes 4 dist_coeffs (k1 k2 k3 k4), got {len(d)}"
    K = lens_intrinsics(width_px, height_px, fov_deg, lens_model)
    full = full_dist_coeffs(lens_model, d)
    # The image's border (every pixel on it) and a coarse grid inside it.
    u = np.arange(width_px, dtype=float)
    v = np.arange(height_px, dtype=float)
    border = np.concatenate([np.column_stack([u, np.zeros_like(u)]), np.column_stack([u, np.full_like(u, height_px - 1)]),
                             np.column_stack([np.zeros_like(v), v]), np.column_stack([np.full_like(v, width_px - 1), v])])
    gu, gv = np.meshgrid(np.linspace(0, width_px - 1, 33), np.linspace(0, height_px - 1, 25))
    pix = np.concatenate([border, np.column_stack([gu.ravel(), gv.ravel()])])
    if lens_model == "fisheye":
        limit = fisheye_theta_limit(full)
        if limit < math.radians(FISHEYE_MAX_THETA_DEG):
            t = limit
            t2 = t * t
            rho_fold = t * (1 + t2 * (full[0] + t2 * (full[1] + t2 * (full[2] + t2 * full[3]))))
            rho = np.hypot((pix[:, 0] - K[0, 2]) / K[0, 0], (pix[:, 1] - K[1, 2]) / K[1, 1]).max()
            if rho > rho_fold:
                return (f"the fisheye distortion {d} is not monotonic inside the image: θ_d(θ) turns back at "
                        f"{math.degrees(limit):.1f}° off the axis, within the image (make k1…k4 less negative or fov_deg smaller)")
        return None
    rays, ok = lens_rays(K, lens_model, full, pix)
    if not ok.all():
        bad = pix[~ok][0]
        return (f"the brown_conrady distortion {d} is not monotonic inside the image: no ray reaches pixel "
                f"({bad[0]:.0f}, {bad[1]:.0f}) (the distortion folds over; make the coefficients smaller or fov_deg smaller)")
    # The radial function r·radial(r) must rise all the way out to the furthest ray, and the
    # map must keep its orientation (positive Jacobian) everywhere inside.
    xy = rays[:, :2] / rays[:, 2:3]
    r_max = float(np.hypot(xy[:, 0], xy[:, 1]).max())
    r = np.linspace(0.0, r_max * 1.001, 2001)
    rd = np.hypot(*distort_normalized(lens_model, full, np.column_stack([r, np.zeros_like(r), np.ones_like(r)]))[0].T)
    if np.any(np.diff(rd) <= 0):
        return (f"the brown_conrady distortion {d} is not monotonic inside the image (its radial function turns back "
                f"before the image border; make the coefficients smaller or fov_deg smaller)")
    h = 1e-6
    f0 = distort_normalized(lens_model, full, np.column_stack([xy, np.ones(len(xy))]))[0]
    fx = distort_normalized(lens_model, full, np.column_stack([xy + [h, 0], np.ones(len(xy))]))[0]
    fy = distort_normalized(lens_model, full, np.column_stack([xy + [0, h], np.ones(len(xy))]))[0]
    jac = ((fx[:, 0] - f0[:, 0]) * (fy[:, 1] - f0[:, 1]) - (fy[:, 0] - f0[:, 0]) * (fx[:, 1] - f0[:, 1])) / h / h
    if np.any(jac <= 0):
        return f"the brown_conrady distortion {d} folds the image over (its Jacobian changes sign inside the image)"
    return None
