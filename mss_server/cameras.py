"""Cameras as the server keeps them: parameters, pose, type permissions, PTZ dynamics and
capture schedule. Pure: no sockets, no Blender.

Permissions follow the seed's table (§5.2.2): a **fixed** camera accepts no pose change
after creation; a **mobile** one translates in X, Y, Z and rotates about X and Y (tilt and
pan); a **PTZ** one pans, tilts and zooms at bounded speeds and never translates; no type
rolls. Field of view, resolution, fps, encoding and passes can change on any camera.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from mss_client import geometry
from mss_client.protocol import MAX_FPS, CameraInfo, CameraParams, CameraSpec, CameraStats, PTZLimits
from mss_server.renderer import CameraView
from mss_server.world import WorldState
from scenes import extent
from scenes.spec import SceneCamera, SceneSpec

_EPS_S = 1e-9


class CameraError(Exception):
    """A request that the camera's type, kind or state does not allow."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def _step_towards(current: float, target: float, max_step: float) -> float:
    delta = target - current
    return target if abs(delta) <= max_step else current + math.copysign(max_step, delta)


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def fps_note(fps: float) -> tuple[float, list[str]]:
    """fps above 30 is set to 30 (the seed's behaviour), and the reply says so."""
    if fps > MAX_FPS:
        return MAX_FPS, [f"fps {fps:g} is above the maximum {MAX_FPS:g}: set to {MAX_FPS:g}"]
    return fps, []


@dataclass
class Camera:
    name: str
    kind: str  # "user" | "scene"
    type: str  # "fixed" | "mobile" | "ptz"
    owner: str | None
    params: CameraParams
    ptz: PTZLimits
    position_m: np.ndarray  # in the parent's frame (the world, or the entity)
    pan_deg: float
    tilt_deg: float
    parent: str | None = None
    mount: str | None = None
    parent_from_mount: np.ndarray = field(default_factory=lambda: np.eye(4))
    target_pan_deg: float = 0.0
    target_tilt_deg: float = 0.0
    target_fov_deg: float = 60.0
    presets: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    next_seq: int = 0
    capture_index: int = 0  # the next capture is at capture_index / fps on the shared clock
    frames_sent: int = 0
    dropped: int = 0
    render_errors: int = 0
    last_error: str | None = None
    charged_to: str | None = None  # a scene camera's stream counts towards this client's quota (mss_server/access.py)
    publish_wall_times: collections.deque = field(default_factory=lambda: collections.deque(maxlen=64))
    scene_far_m: float = 2000.0  # the far plane when the params name none (scenes.extent.default_far_m)

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def from_spec(cls, spec: CameraSpec, kind: str, owner: str | None, scene: SceneSpec, now_s: float,
                  include_now: bool = True) -> tuple["Camera", list[str]]:
        fps, notes = fps_note(spec.fps)
        params = CameraParams(**{k: getattr(spec, k) for k in CameraParams.model_fields} | {"fps": fps})
        parent_from_mount = np.eye(4)
        if spec.parent is not None:
            try:
                scene.entity(spec.parent)
                if spec.mount is not None:
                    m = scene.mount(spec.parent, spec.mount)
                    parent_from_mount = geometry.pose(geometry.body_rotation(m.pan_deg, m.tilt_deg), m.offset_m)
            except KeyError as exc:
                raise CameraError("not_found", exc.args[0]) from None
        elif spec.mount is not None:
            raise CameraError("bad_request", "a mount needs a parent entity")
        pan, tilt = spec.pan_deg, spec.tilt_deg
        if spec.look_at_m is not None:
            if np.allclose(spec.look_at_m, spec.position_m):
                raise CameraError("bad_request", "look_at_m equals position_m")
            pan, tilt, _ = geometry.pan_tilt_roll_from_rotation(geometry.look_at(spec.position_m, spec.look_at_m)[:3, :3])
        cam = cls(
            name=spec.name, kind=kind, type=spec.type, owner=owner, params=params, ptz=spec.ptz,
            position_m=np.asarray(spec.position_m, dtype=float), pan_deg=_wrap_deg(pan), tilt_deg=tilt,
            parent=spec.parent, mount=spec.mount, parent_from_mount=parent_from_mount, scene_far_m=extent.default_far_m(scene),
        )
        cam._check_clip(params)
        cam.target_pan_deg, cam.target_tilt_deg, cam.target_fov_deg = cam.pan_deg, cam.tilt_deg, params.fov_deg
        cam.reschedule(now_s, include_now)
        return cam, notes

    @classmethod
    def from_scene_camera(cls, sc: SceneCamera, scene: SceneSpec, now_s: float) -> "Camera":
        """Scene cameras start stopped: clients start them (the seed's CameraScene)."""
        spec = CameraSpec(
            name=sc.name, type=sc.type, position_m=sc.position_m, pan_deg=sc.pan_tilt_deg()[0], tilt_deg=sc.pan_tilt_deg()[1],
            parent=sc.parent, mount=sc.mount, width_px=sc.width_px, height_px=sc.height_px, fov_deg=sc.fov_deg, fps=sc.fps,
            near_m=sc.near_m, far_m=sc.far_m, sensor=sc.sensor, streaming=False,
        )
        return cls.from_spec(spec, "scene", None, scene, now_s)[0]

    # -- schedule ----------------------------------------------------------------------------
    def reschedule(self, now_s: float, include_now: bool = True) -> None:
        """Next capture at the first k/fps from now on — strictly after now when the instant
        ``now_s`` was already rendered (``include_now`` False), so it is never rendered twice."""
        if include_now:
            self.capture_index = math.ceil(now_s * self.params.fps - _EPS_S)
        else:
            self.capture_index = math.floor(now_s * self.params.fps + _EPS_S) + 1

    def next_capture_s(self) -> float:
        return self.capture_index / self.params.fps

    def is_due(self, t_s: float) -> bool:
        return self.params.streaming and self.next_capture_s() <= t_s + _EPS_S

    # -- pose --------------------------------------------------------------------------------
    def parent_from_camera(self) -> np.ndarray:
        local = geometry.pose(geometry.rotation_from_pan_tilt_roll(self.pan_deg, self.tilt_deg), self.position_m)
        return self.parent_from_mount @ local

    def world_from_camera(self, world: WorldState) -> np.ndarray:
        if self.parent is None:
            return self.parent_from_camera()
        return world.entities[self.parent].world_from_entity @ self.parent_from_camera()

    def clip_m(self, params: CameraParams | None = None) -> tuple[float, float]:
        """(near, far) planes in metres: the camera's own, or the defaults."""
        params = params or self.params
        return (params.near_m or extent.DEFAULT_NEAR_M, params.far_m or self.scene_far_m)

    def _check_clip(self, params: CameraParams) -> None:
        near, far = self.clip_m(params)
        if not far > near:
            raise CameraError("bad_request", f"near_m {near:g} is not before the far plane {far:g} m (set far_m too)")

    def view(self, world: WorldState) -> CameraView:
        """What the renderer needs to draw this camera in ``world``."""
        near, far = self.clip_m()
        return CameraView(name=self.name, width_px=self.params.width_px, height_px=self.params.height_px,
                          fov_deg=self.params.fov_deg, world_from_camera=self.world_from_camera(world), near_m=near, far_m=far)

    def K(self) -> np.ndarray:
        return geometry.lens_intrinsics(self.params.width_px, self.params.height_px, self.params.fov_deg, self.params.lens_model)

    def is_moving(self) -> bool:
        """A PTZ head that has not reached its pan, tilt or zoom target yet."""
        return self.type == "ptz" and (abs(_wrap_deg(self.target_pan_deg - self.pan_deg)) > 1e-9
                                       or self.tilt_deg != self.target_tilt_deg or self.params.fov_deg != self.target_fov_deg)

    def advance(self, dt_s: float) -> None:
        """Move a PTZ head towards its targets for ``dt_s`` of simulation time."""
        if self.type != "ptz" or dt_s <= 0:
            return
        pan_error = _wrap_deg(self.target_pan_deg - self.pan_deg)
        self.pan_deg = _wrap_deg(self.pan_deg + _step_towards(0.0, pan_error, self.ptz.max_pan_dps * dt_s))
        self.tilt_deg = _step_towards(self.tilt_deg, self.target_tilt_deg, self.ptz.max_tilt_dps * dt_s)
        fov = _step_towards(self.params.fov_deg, self.target_fov_deg, self.ptz.max_zoom_dps * dt_s)
        if fov != self.params.fov_deg:
            self.params = self.params.model_copy(update={"fov_deg": fov})

    # -- requests ----------------------------------------------------------------------------
    def _refuse_pose_change(self) -> None:
        if self.type == "fixed":
            raise CameraError("not_permitted", f"camera {self.name!r} is fixed: it accepts no pose change after creation")

    def move(self, position_m, relative: bool) -> None:
        self._refuse_pose_change()
        if self.type == "ptz":
            raise CameraError("not_permitted", f"camera {self.name!r} is PTZ: it pans, tilts and zooms but never translates")
        p = np.asarray(position_m, dtype=float)
        self.position_m = self.position_m + p if relative else p

    def rotate(self, pan_deg: float, tilt_deg: float, relative: bool) -> list[str]:
        self._refuse_pose_change()
        base_pan, base_tilt = (self.target_pan_deg, self.target_tilt_deg) if relative else (0.0, 0.0)
        pan, tilt = _wrap_deg(base_pan + pan_deg), base_tilt + tilt_deg
        notes = []
        if not -90.0 <= tilt <= 90.0:
            clipped = float(np.clip(tilt, -90.0, 90.0))
            notes.append(f"tilt {tilt:g}° is outside -90…90°: set to {clipped:g}°")
            tilt = clipped
        self.target_pan_deg, self.target_tilt_deg = pan, tilt
        if self.type == "mobile":
            self.pan_deg, self.tilt_deg = pan, tilt
        return notes

    def _check_lens_at(self, fov_deg: float, what: str, params: CameraParams | None = None) -> None:
        """A lens (``params``', by default the camera's) that would fold over inside the image
        at ``fov_deg`` is refused before the camera changes (the renderer could not make its frames)."""
        prm = params or self.params
        if prm.lens_model != "pinhole" or prm.dist_coeffs:
            problem = geometry.lens_problem(prm.width_px, prm.height_px, fov_deg, prm.lens_model, prm.dist_coeffs)
            if problem:
                raise CameraError("bad_request", f"camera {self.name!r}: {what} {fov_deg:g}°: {problem}")

    def zoom(self, fov_deg: float, relative: bool) -> list[str]:
        fov = (self.target_fov_deg + fov_deg) if relative else fov_deg
        notes = []
        if not 1.0 <= fov <= 170.0:
            clipped = float(np.clip(fov, 1.0, 170.0))
            notes.append(f"fov {fov:g}° is outside 1…170°: set to {clipped:g}°")
            fov = clipped
        self._check_lens_at(fov, "zoom to")
        self.target_fov_deg = fov
        if self.type != "ptz":
            self.params = self.params.model_copy(update={"fov_deg": fov})
        return notes

    def save_preset(self, preset: str) -> None:
        self._require_ptz("presets")
        self.presets[preset] = (self.pan_deg, self.tilt_deg, self.params.fov_deg)

    def goto_preset(self, preset: str) -> None:
        self._require_ptz("presets")
        if preset not in self.presets:
            raise CameraError("not_found", f"camera {self.name!r} has no preset {preset!r}; it has: {', '.join(self.presets) or 'none'}")
        self._check_lens_at(self.presets[preset][2], f"preset {preset!r} zooms to")  # the lens may have changed since
        self.target_pan_deg, self.target_tilt_deg, self.target_fov_deg = self.presets[preset]

    def _require_ptz(self, what: str) -> None:
        if self.type != "ptz":
            raise CameraError("not_permitted", f"{what} are for PTZ cameras; {self.name!r} is {self.type}")

    def apply_changes(self, changes: dict, now_s: float, include_now: bool = True) -> list[str]:
        notes: list[str] = []
        if "fps" in changes:
            changes["fps"], notes = fps_note(changes["fps"])
        target_fov = changes.pop("fov_deg", None) if self.type == "ptz" else None
        off = ("sensor", "motion_blur", "rolling_shutter", "near_m", "far_m")
        merged = self.params.model_dump() | changes | {k: None for k in off if changes.get(k) is False}  # false: off, or the default
        params = CameraParams(**merged)  # validates the combination (e.g. unique passes, a lens that folds)
        self._check_clip(params)
        if self.type == "ptz":  # the head zooms on towards its target with the new lens
            self._check_lens_at(self.target_fov_deg if target_fov is None else target_fov, "the head zooms to", params)
        self.params = params
        if target_fov is not None:
            self.target_fov_deg = target_fov  # a PTZ head zooms there at its maximum zoom speed
        elif "fov_deg" in changes:
            self.target_fov_deg = self.params.fov_deg
        if "fps" in changes or changes.get("streaming"):
            self.reschedule(now_s, include_now)
        return notes

    # -- reporting ---------------------------------------------------------------------------
    def delivered_fps(self, now_wall_s: float) -> float:
        times = [t for t in self.publish_wall_times if now_wall_s - t <= 5.0]
        if len(times) < 2:
            return 0.0
        span = times[-1] - times[0]
        return (len(times) - 1) / span if span > 0 else 0.0

    def info(self, world: WorldState) -> CameraInfo:
        return CameraInfo(
            name=self.name, kind=self.kind, type=self.type, owner=self.owner, parent=self.parent, mount=self.mount,
            position_m=tuple(self.position_m.tolist()), pan_deg=self.pan_deg, tilt_deg=self.tilt_deg,
            target_pan_deg=self.target_pan_deg, target_tilt_deg=self.target_tilt_deg, target_fov_deg=self.target_fov_deg,
            params=self.params, ptz=self.ptz, presets=sorted(self.presets),
            world_from_camera=(self.world_from_camera(world).tolist() if self.parent is None or self.parent in world.entities else None),
            K=self.K().tolist(),
            frames_sent=self.frames_sent, next_seq=self.next_seq,
        )

    def stats(self, now_wall_s: float, publish_dropped: int = 0) -> CameraStats:
        return CameraStats(
            name=self.name, streaming=self.params.streaming, requested_fps=self.params.fps,
            delivered_fps=self.delivered_fps(now_wall_s), frames_sent=self.frames_sent, dropped=self.dropped,
            publish_dropped=publish_dropped, render_errors=self.render_errors, last_error=self.last_error,
        )


def scene_camera_view(spec: SceneSpec, cam: SceneCamera, world: WorldState, width_px: int | None = None,
                      height_px: int | None = None) -> CameraView:
    """A scene camera as it stands in ``world``, optionally at another resolution."""
    view = Camera.from_scene_camera(cam, spec, world.sim_time_s).view(world)
    return dataclasses.replace(view, width_px=width_px or view.width_px, height_px=height_px or view.height_px)
