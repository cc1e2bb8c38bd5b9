"""A handle on one server camera: its parameters as properties, its motions as methods,
its frames as an iterator.

    cam = client.create_camera("gate", type="ptz", position_m=(0, -8, 6), fps=10)
    cam.fps = 15                      # one set_camera request; applies from the next frame
    cam.set(width_px=320, height_px=240, encoding="jpeg")   # several at once
    cam.rotate(pan_deg=30, relative=True)
    for frame in cam.frames(limit=10):   # continuous: the broadcast; on demand: steps the world
        frame["rgb"], frame.K, frame.objects

Reads come from the camera's state in the server's last answer (``refresh()`` asks again);
every write is one request and updates it. The server decides what a camera type permits
(:data:`mss_client.protocol.CAMERA_MOTIONS`); a refused motion raises
:class:`~mss_client.errors.NotPermitted` with the server's reason.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np

from mss_client import protocol as p
from mss_client.decoding import Frame

if TYPE_CHECKING:
    from mss_client.client import Client, Subscriber


def _param(field: str, doc: str) -> property:
    def get(self: "Camera"):
        return getattr(self._info.params, field)

    def set_(self: "Camera", value) -> None:
        self.set(**{field: value})

    return property(get, set_, doc=doc)


def _state(field: str, doc: str) -> property:
    return property(lambda self: getattr(self._info, field), doc=doc)


class Camera:
    """One camera on the server (a user camera or a scene camera)."""

    def __init__(self, client: "Client", info: p.CameraInfo) -> None:
        self._client = client
        self._info = info
        self.name = info.name
        self._subscriber: Subscriber | None = None
        self.notes: list[str] = []  # adjustments the server made on the last change

    # -- state ---------------------------------------------------------------------------------
    @property
    def info(self) -> p.CameraInfo:
        """The camera as of the server's last answer."""
        return self._info

    def refresh(self) -> "Camera":
        self._info = self._client.get_camera(self.name)
        return self

    def _update(self, info: p.CameraInfo) -> "Camera":
        self._info = info
        self.notes = list(self._client.last_notes)
        return self

    width_px = _param("width_px", "image width in pixels (16…3840)")
    height_px = _param("height_px", "image height in pixels (16…2160)")
    fps = _param("fps", "frames per second (1…30; above 30 the server sets 30 and says so in `notes`)")
    fov_deg = _param("fov_deg", "horizontal field of view in degrees (a PTZ head zooms there at its zoom speed)")
    encoding = _param("encoding", "raw, jpeg or png")
    jpeg_quality = _param("jpeg_quality", "1…100")
    png_level = _param("png_level", "0…9")
    passes = _param("passes", "the passes sent with each frame: rgb, semantic, instance, depth")
    streaming = _param("streaming", "whether the camera captures frames")
    buffer_frames = _param("buffer_frames", "how many recent frames the server keeps for get_frame")
    lens_model = _param("lens_model", "pinhole, brown_conrady or fisheye (OpenCV's models; docs/sensor.md)")
    dist_coeffs = _param("dist_coeffs", "the lens's OpenCV coefficients: k1 k2 p1 p2 [k3 [k4 k5 k6]], or a fisheye's k1…k4")
    sensor = _param("sensor", "noise and exposure (SensorModel), None when off; set False to turn it off")
    motion_blur = _param("motion_blur", "motion blur (MotionBlur: shutter_s, subframes), None when off; set False to turn it off")
    rolling_shutter = _param("rolling_shutter", "rolling shutter (RollingShutter: readout_s, bands), None when off; set False to turn it off")
    near_m = _param("near_m", "near clipping plane in metres, None for the default 0.05 m; set False to go back to it")
    far_m = _param("far_m", "far clipping plane in metres, None for the scene's extent; set False to go back to it")

    type = _state("type", "fixed, mobile or ptz")
    kind = _state("kind", "user (created by a client) or scene (pre-installed)")
    owner = _state("owner", "the client id that created it; None for scene cameras")
    parent = _state("parent", "the entity it rides, if any")
    mount = _state("mount", "the entity's mount point it sits on, if any")
    pan_deg = _state("pan_deg", "current pan in degrees (a PTZ head may still be turning towards target_pan_deg)")
    tilt_deg = _state("tilt_deg", "current tilt in degrees")
    presets = _state("presets", "names of saved PTZ presets")
    params = _state("params", "all changeable parameters at once (CameraParams)")

    @property
    def resolution(self) -> tuple[int, int]:
        return self._info.params.width_px, self._info.params.height_px

    @resolution.setter
    def resolution(self, size: tuple[int, int]) -> None:
        self.set(width_px=int(size[0]), height_px=int(size[1]))

    @property
    def position_m(self) -> np.ndarray:
        """Position in the parent frame (the world, or the entity it rides)."""
        return np.asarray(self._info.position_m, dtype=float)

    @property
    def K(self) -> np.ndarray:
        return np.asarray(self._info.K, dtype=float)

    def set_lens(self, lens_model: str, dist_coeffs=()) -> "Camera":
        """Change the lens in one request (model and coefficients must agree: a pinhole has none)."""
        return self.set(lens_model=lens_model, dist_coeffs=[float(c) for c in dist_coeffs])

    @property
    def world_from_camera(self) -> np.ndarray | None:
        """4×4 pose in OpenCV axes (x right, y down, z forward); None while its parent is away."""
        m = self._info.world_from_camera
        return None if m is None else np.asarray(m, dtype=float)

    def can(self, motion: str) -> bool:
        """Whether this camera's type permits ``motion`` (move, rotate, zoom, presets)."""
        return motion in p.CAMERA_MOTIONS[self._info.type]

    # -- changes -------------------------------------------------------------------------------
    def set(self, **changes) -> "Camera":
        """Change several parameters in one request (see :class:`~mss_client.protocol.CameraChanges`)."""
        return self._update(self._client.set_camera(self.name, **changes))

    def start(self) -> "Camera":
        return self.set(streaming=True)

    def stop(self) -> "Camera":
        return self.set(streaming=False)

    def move(self, position_m, relative: bool = False) -> "Camera":
        """Translate (mobile cameras); ``relative``: a displacement in the parent frame."""
        return self._update(self._client.move_camera(self.name, position_m, relative=relative))

    def rotate(self, pan_deg: float = 0.0, tilt_deg: float = 0.0, relative: bool = False) -> "Camera":
        """Pan and tilt (mobile and PTZ cameras; a PTZ head turns at its maximum speed)."""
        return self._update(self._client.rotate_camera(self.name, pan_deg, tilt_deg, relative=relative))

    def zoom(self, fov_deg: float, relative: bool = False) -> "Camera":
        return self._update(self._client.zoom_camera(self.name, fov_deg, relative=relative))

    def save_preset(self, preset: str) -> "Camera":
        return self._update(self._client.save_preset(self.name, preset))

    def goto_preset(self, preset: str) -> "Camera":
        return self._update(self._client.goto_preset(self.name, preset))

    # -- frames --------------------------------------------------------------------------------
    def latest(self) -> Frame:
        """The newest frame in the server's buffer for this camera."""
        return self._client.get_frame(self.name)

    def get_frame(self, seq: int) -> Frame:
        """A buffered frame by sequence number (the server keeps the last ``buffer_frames``)."""
        return self._client.get_frame(self.name, seq)

    def frames(self, limit: int | None = None, timeout_s: float = 10.0) -> Iterator[Frame]:
        """This camera's frames, decoded, oldest first. In continuous mode they come from the
        broadcast (a gap in ``seq`` is a frame the subscriber missed); on demand each one is
        requested, so none is lost and the world waits between them. Ends after ``limit``
        frames, or when nothing arrives for ``timeout_s``."""
        if self._subscriber is None:
            self._subscriber = self._client.subscribe(self.name)
        n = 0
        while limit is None or n < limit:
            if self._client.status().mode == "on_demand":
                got = self._client.next_frames(self._subscriber, timeout_s)
                frame = got.get(self.name)
                if frame is None:
                    continue  # other cameras were due at this instant, not this one
            else:
                frame = self._subscriber.recv(timeout_s)
                if frame is None:
                    return
            n += 1
            yield frame

    # -- lifetime ------------------------------------------------------------------------------
    def delete(self) -> None:
        """Delete the camera on the server (user cameras; scene cameras can only be stopped)."""
        self.close_stream()
        self._client.delete_camera(self.name)

    def close_stream(self) -> None:
        if self._subscriber is not None:
            self._subscriber.close()
            self._subscriber = None

    def close(self) -> None:
        """Done with it: a camera this client owns is deleted; a scene camera, or another
        client's, is left as it is."""
        if self._info.kind == "user" and self._info.owner == self._client.server.client_id:
            self.delete()
        else:
            self.close_stream()

    def __enter__(self) -> "Camera":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        i = self._info
        return (f"Camera({self.name!r}, {i.kind} {i.type}, {i.params.width_px}×{i.params.height_px} @ {i.params.fps:g} fps, "
                f"{i.params.encoding}, passes={i.params.passes})")
