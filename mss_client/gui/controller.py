"""The camera controller (the seed's MSScam_control): one camera's live frames in a window,
keys to move, turn and zoom it within what its type permits, RGB / semantic / overlay views,
switching between cameras, and a HUD with fps, simulation time and the camera's pose.

Pure parts, tested without a window: :class:`ControllerState`, :func:`handle_key` (a key →
the client request it stands for, or a change of view) and :func:`draw` (frame + state →
the image shown). :func:`run` is the window loop.
"""

from __future__ import annotations

import collections
import logging
import math
import signal
import time
from dataclasses import dataclass, field

import numpy as np

from mss_client import geometry
from mss_client import protocol as p
from mss_client.errors import MSSError, ServerError
from mss_client.gui import drawing
from mss_client.semantics import PALETTE_RGB

log = logging.getLogger(__name__)

WINDOW = "MSS control"
VIEW_MODES = ("rgb", "semantic", "overlay")
MIN_DISPLAY_WIDTH_PX = 640  # small frames are enlarged (by a whole factor) to at least this

# What each camera type accepts (the server enforces the same; the GUI offers no more).
PERMISSIONS: dict[str, frozenset[str]] = {
    "fixed": frozenset({"zoom"}),
    "ptz": frozenset({"rotate", "zoom"}),
    "mobile": frozenset({"move", "rotate", "zoom"}),
}

# key → (action, argument). move: (forward, left, up) in steps; rotate: (pan, tilt) in steps;
# zoom: +1 narrows the field of view (zooms in).
KEYS: dict[str, tuple[str, object]] = {
    "w": ("move", (1, 0, 0)), "s": ("move", (-1, 0, 0)), "a": ("move", (0, 1, 0)), "d": ("move", (0, -1, 0)),
    "r": ("move", (0, 0, 1)), "f": ("move", (0, 0, -1)),
    "j": ("rotate", (1, 0)), "l": ("rotate", (-1, 0)), "i": ("rotate", (0, 1)), "k": ("rotate", (0, -1)),
    "+": ("zoom", 1), "=": ("zoom", 1), "-": ("zoom", -1),
    "v": ("view", None), "1": ("view", "rgb"), "2": ("view", "semantic"), "3": ("view", "overlay"),
    "n": ("camera", 1), "\t": ("camera", 1), "p": ("camera", -1),
    "[": ("step", 0.5), "]": ("step", 2.0),
    "h": ("hints", None), "q": ("quit", None), "\x1b": ("quit", None),
}

_HINTS = {
    "move": [("w/s", "fwd/back"), ("a/d", "left/right"), ("r/f", "up/down")],
    "rotate": [("j/l", "pan"), ("i/k", "tilt")],
    "zoom": [("+/-", "zoom")],
}


@dataclass
class FpsMeter:
    """Frames per second over the last ``window_s`` seconds of arrivals."""

    window_s: float = 2.0
    arrivals: collections.deque = field(default_factory=lambda: collections.deque(maxlen=300))

    def tick(self, now_s: float) -> None:
        self.arrivals.append(now_s)
        while self.arrivals and now_s - self.arrivals[0] > self.window_s:
            self.arrivals.popleft()

    @property
    def fps(self) -> float:
        if len(self.arrivals) < 2:
            return 0.0
        span = self.arrivals[-1] - self.arrivals[0]
        return (len(self.arrivals) - 1) / span if span > 0 else 0.0


@dataclass
class ControllerState:
    cameras: list[str]  # the cameras to switch between; the first is shown first
    index: int = 0
    info: p.CameraInfo | None = None  # the shown camera, as the server last reported it
    view_mode: str = "overlay"
    overlay_alpha: float = 0.4  # weight of the label colours over the RGB
    move_step_m: float = 0.5
    turn_step_deg: float = 5.0
    zoom_step_deg: float = 5.0
    message: str = ""
    message_is_error: bool = False
    show_hints: bool = True
    quit: bool = False
    fps: FpsMeter = field(default_factory=FpsMeter)

    @property
    def camera(self) -> str:
        return self.cameras[self.index]

    @property
    def camera_type(self) -> str:
        return self.info.type if self.info is not None else "fixed"

    def allowed(self) -> frozenset[str]:
        return PERMISSIONS[self.camera_type]

    def say(self, text: str, error: bool = False) -> None:
        self.message, self.message_is_error = text, error

    def hints(self) -> list[tuple[str, str]]:
        """The keys that apply to the shown camera (none that its type forbids)."""
        out = [h for action in ("move", "rotate", "zoom") if action in self.allowed() for h in _HINTS[action]]
        out += [("v", f"view: {self.view_mode}"), ("[/]", "step")]
        if len(self.cameras) > 1:
            out.append(("n/p", "camera"))
        return out + [("h", "hints"), ("q", "quit")]


def handle_key(state: ControllerState, key: int, client) -> None:
    """Act on one key code (from cv2.waitKey): send the request it stands for through
    ``client`` (a :class:`~mss_client.client.Client` or anything with its methods), or
    change the view. A server error is shown in the window, never raised."""
    if not 0 <= key < 256:  # no key, or a special key's full code (arrows): none of ours
        return
    entry = KEYS.get(chr(key))
    if entry is None:
        return
    action, arg = entry
    if action == "quit":
        state.quit = True
    elif action == "hints":
        state.show_hints = not state.show_hints
    elif action == "view":
        state.view_mode = arg or VIEW_MODES[(VIEW_MODES.index(state.view_mode) + 1) % len(VIEW_MODES)]
    elif action == "step":
        state.move_step_m *= arg
        state.turn_step_deg *= arg
        state.zoom_step_deg *= arg
        state.say(f"steps: {state.move_step_m:g} m, {state.turn_step_deg:g}°, zoom {state.zoom_step_deg:g}°")
    elif action == "camera":
        if len(state.cameras) > 1:
            state.index = (state.index + arg) % len(state.cameras)
            state.info = None
            _request(state, lambda: client.get_camera(state.camera), f"camera {state.camera}")
    elif action not in state.allowed():
        verb = {"move": "move", "rotate": "turn", "zoom": "zoom"}[action]
        state.say(f"{state.camera} is a {state.camera_type} camera: it cannot {verb}", error=True)
    elif action == "move":
        forward, left, up = arg
        pan = math.radians(state.info.target_pan_deg)
        step = state.move_step_m
        # Forward and left along the camera's heading, in its parent's frame (the world, or
        # the entity it rides): relative moves are displacements in that frame.
        delta = (step * (forward * math.cos(pan) - left * math.sin(pan)), step * (forward * math.sin(pan) + left * math.cos(pan)), step * up)
        _request(state, lambda: client.move_camera(state.camera, delta, relative=True))
    elif action == "rotate":
        pan, tilt = arg
        if _request(state, lambda: client.rotate_camera(state.camera, pan_deg=pan * state.turn_step_deg,
                                                        tilt_deg=tilt * state.turn_step_deg, relative=True)):
            notes = getattr(client, "last_notes", None)  # e.g. the tilt was clipped at ±90°
            if notes:
                state.say("; ".join(notes))
    elif action == "zoom":
        _request(state, lambda: client.zoom_camera(state.camera, fov_deg=-arg * state.zoom_step_deg, relative=True))


def _request(state: ControllerState, call, success: str = "") -> bool:
    """Make one request; the camera's new state on success, the server's words on failure."""
    try:
        state.info = call()
    except ServerError as exc:
        state.say(exc.message, error=True)
        return False
    except MSSError as exc:  # no answer at all
        state.say(str(exc), error=True)
        return False
    state.say(success)
    return True


# -- drawing -----------------------------------------------------------------------------------


def display_scale(width_px: int) -> int:
    """The whole factor a frame is enlarged by (nearest neighbour: label colours stay exact)."""
    return max(1, math.ceil(MIN_DISPLAY_WIDTH_PX / width_px))


def compose_view(frame, view_mode: str, alpha: float) -> tuple[np.ndarray, str]:
    """The frame's picture in RGB for a view mode, and a note when the mode cannot be honoured."""
    rgb = frame.passes.get("rgb")
    semantic = frame.passes.get("semantic")
    if rgb is None and semantic is None:
        h = frame.header
        return np.zeros((h.height_px, h.width_px, 3), np.uint8), "the camera sends neither rgb nor semantic"
    if rgb is not None and (semantic is None or view_mode == "rgb"):
        return np.asarray(rgb), "" if view_mode == "rgb" else "no semantic pass: showing rgb"
    labels = label_colours(np.asarray(semantic))
    if view_mode == "semantic" or rgb is None:
        return labels, ""
    import cv2

    return cv2.addWeighted(np.ascontiguousarray(rgb), 1.0 - alpha, labels, alpha, 0.0), ""


_LUT = np.zeros((256, 1, 3), np.uint8)
_LUT[: len(PALETTE_RGB), 0] = PALETTE_RGB


def label_colours(semantic: np.ndarray) -> np.ndarray:
    """The palette image of a semantic map, as :func:`~mss_client.semantics.colorize` makes it
    (checked the same way), through OpenCV's table lookup: 15× faster at VGA."""
    import cv2

    if semantic.dtype != np.uint8:
        raise TypeError(f"semantic map must be uint8 class ids, got {semantic.dtype}")
    if semantic.size and int(semantic.max()) >= len(PALETTE_RGB):
        raise ValueError(f"semantic map holds id {int(semantic.max())}, not a class id")
    return cv2.LUT(cv2.merge([semantic, semantic, semantic]), _LUT)


def hud_lines(frame, state: ControllerState) -> list[tuple[str, tuple]]:
    h = frame.header
    position = frame.world_from_camera[:3, 3]
    pan, tilt, _ = geometry.pan_tilt_roll_from_rotation(frame.world_from_camera[:3, :3])
    kind = f"{state.camera_type}" + (f" on {state.info.parent}" if state.info is not None and state.info.parent else "")
    return [
        (f"{h.camera} ({kind})  {state.fps.fps:4.1f} fps  t = {h.sim_time_s:.2f} s  #{h.seq}  {h.width_px}x{h.height_px}", drawing.TEXT_BGR),
        (f"pos ({position[0]:.2f}, {position[1]:.2f}, {position[2]:.2f}) m  pan {pan:.1f}  tilt {tilt:.1f}  fov {h.fov_deg:.1f} deg"
         + sensor_text(h, state.info.params if state.info is not None else None), drawing.TEXT_BGR),
    ]


def sensor_text(h, params) -> str:
    """The camera as a sensor (docs/sensor.md), only what it has: lens, exposure, motion blur
    (on the HUD's second line, which keeps the frame where frame_rect says)."""
    parts = []
    if h.lens_model != "pinhole":
        parts.append(f"lens {h.lens_model} [{' '.join(f'{c:.3g}' for c in h.dist_coeffs)}]")
    if h.exposure_s is not None:
        parts.append(f"exposure {h.exposure_s * 1000:.2f} ms  ISO {h.iso:.0f}" + ("  auto" if params is not None and params.sensor and params.sensor.auto_exposure else ""))
    if params is not None and params.motion_blur:
        parts.append(f"blur {params.motion_blur.shutter_s * 1000:.1f} ms x{params.motion_blur.subframes}")
    if params is not None and params.rolling_shutter:
        parts.append(f"rolling {params.rolling_shutter.readout_s * 1000:.1f} ms /{params.rolling_shutter.bands}")
    return "".join(f"  {part}" for part in parts)


def frame_rect(frame_width_px: int, frame_height_px: int) -> tuple[int, int, int, int]:
    """(x, y, w, h) of the frame inside the image :func:`draw` makes."""
    s = display_scale(frame_width_px)
    return 0, 2 * drawing.LINE_PX + 2 * drawing.PAD_PX, frame_width_px * s, frame_height_px * s


def draw(frame, state: ControllerState) -> np.ndarray:
    """The window's image (BGR, as cv2.imshow wants it): HUD band, the frame enlarged, hints bar."""
    import cv2

    picture, note = compose_view(frame, state.view_mode, state.overlay_alpha)
    s = display_scale(picture.shape[1])
    big = cv2.cvtColor(np.ascontiguousarray(picture), cv2.COLOR_RGB2BGR)
    if s > 1:  # each pixel becomes an s × s block
        big = cv2.resize(big, (big.shape[1] * s, big.shape[0] * s), interpolation=cv2.INTER_NEAREST_EXACT)
    width = big.shape[1]
    hud = drawing.text_band(width, hud_lines(frame, state))
    message, color = state.message, (drawing.ERROR_BGR if state.message_is_error else drawing.NOTE_BGR)
    if note and not message:
        message, color = note, drawing.NOTE_BGR
    hints = drawing.hints_band(width, state.hints() if state.show_hints else [("h", "hints")], message, color)
    return np.vstack([hud, big, hints])


def draw_waiting(state: ControllerState, width_px: int = MIN_DISPLAY_WIDTH_PX) -> np.ndarray:
    """The window's image before the first frame arrives."""
    body = np.zeros((width_px * 3 // 4, width_px, 3), np.uint8)
    drawing.put_text(body, f"waiting for frames of {state.camera} ...", 20, body.shape[0] // 2)
    hud = drawing.text_band(width_px, [(f"{state.camera} ({state.camera_type})", drawing.TEXT_BGR), ("", drawing.TEXT_BGR)])
    hints = drawing.hints_band(width_px, state.hints(), state.message, drawing.ERROR_BGR if state.message_is_error else drawing.NOTE_BGR)
    return np.vstack([hud, body, hints])


# -- the window --------------------------------------------------------------------------------


class _Feed:
    """Frames of the shown camera; makes sure it streams its semantic pass, and puts back
    what it changed when it lets go."""

    def __init__(self, client, state: ControllerState) -> None:
        self.client, self.state = client, state
        self.name = state.camera
        self.restore: dict = {}
        self.on_demand = client.status().mode == "on_demand"
        info = client.get_camera(self.name)
        state.info = info
        changes = {}
        if not info.params.streaming:
            changes["streaming"] = True
        if "semantic" not in info.params.passes and len(info.params.passes) < 4:
            changes["passes"] = [*info.params.passes, "semantic"]
        if changes:
            try:
                state.info = client.set_camera(self.name, **changes)
                self.restore = {k: getattr(info.params, k) for k in changes}
            except ServerError as exc:
                state.say(f"cannot start {self.name}'s streams: {exc.message}", error=True)
        self.sub = client.subscribe(self.name)

    def newest(self, wait_s: float):
        """The newest frame that arrived (waiting up to ``wait_s`` for one), or None."""
        if self.on_demand:
            try:
                return self.client.next_frames(self.sub, timeout_s=10.0).get(self.name)
            except MSSError as exc:
                self.state.say(str(exc), error=True)
                return None
        newest = self.sub.recv(wait_s)
        while newest is not None:
            more = self.sub.recv(0.0)
            if more is None:
                break
            self.state.fps.tick(time.monotonic())
            newest = more
        return newest

    def close(self) -> None:
        self.sub.close()
        if self.restore:
            try:
                self.client.set_camera(self.name, **self.restore)
            except MSSError as exc:
                log.warning("could not restore %s: %s", self.name, exc)


def run(client, cameras: list[str]) -> int:
    """The controller window over ``client`` for ``cameras`` (the first shown first); returns
    when the user quits, closes the window or the process gets SIGTERM."""
    from mss_client.gui import require_windows

    cv2 = require_windows()
    state = ControllerState(cameras=list(cameras))
    stop = []
    previous = stop_on_sigterm(stop)
    cv2.namedWindow(WINDOW, cv2.WINDOW_AUTOSIZE | cv2.WINDOW_GUI_NORMAL)
    cv2.moveWindow(WINDOW, 0, 0)
    feed = _Feed(client, state)
    last = None
    try:
        while not (state.quit or stop):
            if feed.name != state.camera:
                feed.close()
                feed, last = _Feed(client, state), None
            frame = feed.newest(0.02)
            if frame is not None:
                state.fps.tick(time.monotonic())
                last = frame
            cv2.imshow(WINDOW, draw(last, state) if last is not None else draw_waiting(state))
            key = cv2.waitKey(10)
            if key >= 0:
                handle_key(state, key, client)
            if cv2.getWindowProperty(WINDOW, cv2.WND_PROP_VISIBLE) < 1:
                break
    finally:
        feed.close()
        cv2.destroyWindow(WINDOW)
        cv2.waitKey(1)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0


def stop_on_sigterm(stop: list):
    """SIGTERM appends to ``stop`` (the window loop then ends cleanly) and reaches the handler
    installed before (the inserter's, when it opened this controller); returns that handler,
    for putting it back. Signals can only be handled on the main thread: elsewhere, None."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    previous = signal.getsignal(signal.SIGTERM)

    def handler(signum, frame):
        stop.append(True)
        if callable(previous):
            previous(signum, frame)

    signal.signal(signal.SIGTERM, handler)
    return previous
