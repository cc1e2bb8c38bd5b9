"""The camera inserter (the seed's MSScam_insert): a top-down map of the scene, rendered by
the server (``get_map``); click to place a camera, drag to aim it, keys for its height,
tilt, field of view and type; Enter creates it on the server. The cameras already in the
scene are drawn on the map with their fields of view.

Pure parts, tested without a window: :class:`InserterState` (window pixel ↔ world through
the map's grid, click and drag → a :class:`~mss_client.protocol.CameraSpec`) and
:func:`draw`. :func:`run` is the window loop with its mouse callback.

A user camera belongs to the client that made it and goes when that client leaves, so
the inserter can open the controller on the camera it made (key ``o``) with its own
connection.
"""

from __future__ import annotations

import logging
import math
import signal
import time
from dataclasses import dataclass, field

import numpy as np

from mss_client import geometry
from mss_client import protocol as p
from mss_client.errors import MSSError, NameTaken, ServerError
from mss_client.gui import drawing
from mss_client.minimap import MapGrid
from mss_client.semantics import colorize

log = logging.getLogger(__name__)

WINDOW = "MSS insert"
CAMERA_TYPES = ("mobile", "ptz", "fixed")
DRAG_MIN_PX = 4  # a press and release closer than this is a click (placement only)
FRUSTUM_M = 15.0  # how far the drawn view reaches over the ground, in metres (at least 25 px)

PENDING_BGR = (0, 215, 255)
MINE_BGR = (80, 255, 80)
OTHER_BGR = (255, 190, 90)


@dataclass
class Placement:
    """The camera being placed: where, how high, where it looks."""

    x_m: float
    y_m: float
    height_m: float
    pan_deg: float
    tilt_deg: float
    fov_deg: float
    type: str

    def spec(self, name: str, width_px: int, height_px: int, fps: float) -> p.CameraSpec:
        return p.CameraSpec(name=name, type=self.type, position_m=(self.x_m, self.y_m, self.height_m), pan_deg=self.pan_deg,
                            tilt_deg=self.tilt_deg, fov_deg=self.fov_deg, width_px=width_px, height_px=height_px, fps=fps,
                            passes=["rgb", "semantic"])


@dataclass
class InserterState:
    grid: MapGrid  # the map's pixel grid
    scale: float = 1.0  # window pixels per map pixel
    ground_z_m: float = 0.0  # where the drawn views meet the ground
    height_m: float = 3.0
    tilt_deg: float = -20.0
    fov_deg: float = 60.0
    type: str = "mobile"
    width_px: int = 640
    height_px: int = 480
    fps: float = 10.0
    pending: Placement | None = None
    drag_from_px: tuple[int, int] | None = None
    cameras: list = field(default_factory=list)  # CameraInfo of every camera, as last listed
    mine: list[str] = field(default_factory=list)  # the cameras this inserter created
    view_mode: str = "rgb"
    message: str = ""
    message_is_error: bool = False
    name_prefix: str = "user"
    quit: bool = False
    open_controller: str | None = None  # set by key o: the loop opens the controller on it

    # -- window pixels ↔ world -------------------------------------------------------------
    def world_from_window(self, x_px: float, y_px: float) -> tuple[float, float]:
        """The world (x, y) under window pixel (x, y) (window pixel centres at integers)."""
        u = (x_px + 0.5) / self.scale - 0.5
        v = (y_px + 0.5) / self.scale - 0.5
        x, y = self.grid.world_from_pixels([[u, v]])[0]
        return float(x), float(y)

    def window_from_world(self, xy_m) -> np.ndarray:
        uv = self.grid.pixels_from_world(xy_m)
        return (uv + 0.5) * self.scale - 0.5

    # -- mouse -------------------------------------------------------------------------------
    def press(self, x_px: int, y_px: int) -> None:
        """Place the camera at the clicked point (keeping the aim of the last one)."""
        x, y = self.world_from_window(x_px, y_px)
        pan = self.pending.pan_deg if self.pending is not None else 0.0
        self.pending = Placement(x, y, self.height_m, pan, self.tilt_deg, self.fov_deg, self.type)
        self.drag_from_px = (x_px, y_px)

    def drag(self, x_px: int, y_px: int) -> None:
        """Aim along the drag: pan is the direction of the drag vector on the map."""
        if self.drag_from_px is None or self.pending is None:
            return
        x0, y0 = self.drag_from_px
        if math.hypot(x_px - x0, y_px - y0) < DRAG_MIN_PX:
            return
        # Image y points south: the world vector is (dx, -dy).
        self.pending.pan_deg = math.degrees(math.atan2(-(y_px - y0), x_px - x0))

    def release(self, x_px: int, y_px: int) -> None:
        self.drag(x_px, y_px)
        self.drag_from_px = None

    # -- keys ------------------------------------------------------------------------------
    def _set(self, attr: str, value) -> None:
        setattr(self, attr, value)
        if self.pending is not None:
            setattr(self.pending, {"height_m": "height_m", "tilt_deg": "tilt_deg", "fov_deg": "fov_deg", "type": "type"}[attr], value)

    def key(self, key: int, client) -> None:
        """Act on one key code from cv2.waitKey; Enter creates the placed camera via ``client``."""
        if not 0 <= key < 256:
            return
        c = chr(key)
        if c in ("q", "\x1b"):
            self.quit = True
        elif c == "r":
            self._set("height_m", round(self.height_m + 0.5, 3))
        elif c == "f":
            self._set("height_m", round(max(0.1, self.height_m - 0.5), 3))
        elif c == "i":
            self._set("tilt_deg", min(90.0, self.tilt_deg + 5.0))
        elif c == "k":
            self._set("tilt_deg", max(-90.0, self.tilt_deg - 5.0))
        elif c in ("+", "="):
            self._set("fov_deg", max(5.0, self.fov_deg - 5.0))
        elif c == "-":
            self._set("fov_deg", min(150.0, self.fov_deg + 5.0))
        elif c == "t":
            self._set("type", CAMERA_TYPES[(CAMERA_TYPES.index(self.type) + 1) % len(CAMERA_TYPES)])
        elif c == "m":
            self.view_mode = "semantic" if self.view_mode == "rgb" else "rgb"
        elif c == "x":
            self.pending = None
        elif c in ("\r", "\n", "c"):
            self.create(client)
        elif c == "o":
            if self.mine:
                self.open_controller = self.mine[-1]
            else:
                self.say("no camera of yours yet: place one and press Enter", error=True)

    def say(self, text: str, error: bool = False) -> None:
        self.message, self.message_is_error = text, error

    def next_name(self) -> str:
        taken = {c.name for c in self.cameras} | set(self.mine)
        k = 1
        while f"{self.name_prefix}_{k}" in taken:
            k += 1
        return f"{self.name_prefix}_{k}"

    def create(self, client) -> p.CameraInfo | None:
        """Create the placed camera on the server (under the next free name)."""
        if self.pending is None:
            self.say("click on the map to place a camera first", error=True)
            return None
        for _ in range(20):
            name = self.next_name()
            spec = self.pending.spec(name, self.width_px, self.height_px, self.fps)
            try:
                info = client.create_camera(name, **spec.model_dump(exclude={"name"}))
            except NameTaken:  # made by someone since we last listed: try the next name
                self.cameras.append(_Named(name))
                continue
            except ServerError as exc:
                self.say(exc.message, error=True)
                return None
            except MSSError as exc:
                self.say(str(exc), error=True)
                return None
            self.mine.append(info.name)
            self.cameras = [c for c in self.cameras if c.name != info.name] + [info]
            notes = getattr(client, "last_notes", None)
            self.say(f"created {info.name} ({info.type}) at ({self.pending.x_m:.1f}, {self.pending.y_m:.1f}, {self.pending.height_m:.1f}) m"
                     + (f"; {'; '.join(notes)}" if notes else "") + "; o: control it")
            self.pending = None
            return info
        self.say("no free camera name found", error=True)
        return None

    def hints(self) -> list[tuple[str, str]]:
        return [("click", "place"), ("drag", "aim"), ("r/f", f"height {self.height_m:g} m"), ("i/k", f"tilt {self.tilt_deg:g}"),
                ("+/-", f"fov {self.fov_deg:g}"), ("t", f"type {self.type}"), ("Enter", "create"), ("x", "cancel"),
                ("o", "control it"), ("m", f"map: {self.view_mode}"), ("q", "quit")]


@dataclass
class _Named:
    """A name known to be taken (by a camera not listed yet)."""

    name: str
    position_m: tuple = (math.nan, math.nan, math.nan)
    pan_deg: float = 0.0
    world_from_camera: None = None


# -- drawing -----------------------------------------------------------------------------------


def fit_scale(grid: MapGrid, max_side_px: int = 720) -> float:
    """Window pixels per map pixel so the map's longer side is ``max_side_px``."""
    return max_side_px / max(grid.width_px, grid.height_px)


def view_on_ground_xy(world_from_camera: np.ndarray, fov_deg: float, width_px: int, height_px: int, ground_z_m: float = 0.0,
                      reach_m: float = FRUSTUM_M) -> np.ndarray:
    """Where the rays through the image's four corners meet the ground (4×2 world xy, in
    the order top-left, top-right, bottom-right, bottom-left); a ray that meets it no nearer
    than ``reach_m`` (or never: above the horizon) stops at ``reach_m`` horizontally."""
    K = geometry.intrinsics_from_fov(width_px, height_px, fov_deg)
    corners = [[-0.5, -0.5], [width_px - 0.5, -0.5], [width_px - 0.5, height_px - 0.5], [-0.5, height_px - 0.5]]
    rays = geometry.pixel_rays(K, corners) @ world_from_camera[:3, :3].T
    centre = world_from_camera[:3, 3]
    out = []
    for d in rays:
        horizontal = float(np.hypot(d[0], d[1]))
        t = (ground_z_m - centre[2]) / d[2] if d[2] < -1e-9 else math.inf
        if not math.isfinite(t) or t * horizontal > reach_m:
            t = reach_m / horizontal if horizontal > 1e-9 else 0.0
        out.append(centre[:2] + t * d[:2])
    return np.array(out)


def _pose_of(info) -> tuple[np.ndarray, float, int, int] | None:
    """(world_from_camera, fov, width, height) of a listed camera; None while it has no pose."""
    if getattr(info, "world_from_camera", None) is None:
        return None
    return np.asarray(info.world_from_camera), info.params.fov_deg, info.params.width_px, info.params.height_px


def placement_pose(pl: Placement) -> np.ndarray:
    return geometry.pose(geometry.rotation_from_pan_tilt_roll(pl.pan_deg, pl.tilt_deg), (pl.x_m, pl.y_m, pl.height_m))


def draw(map_rgb: np.ndarray, state: InserterState, map_semantic: np.ndarray | None = None) -> np.ndarray:
    """The window's image (BGR): the map with every camera's field of view and the one being
    placed, a HUD line and the hints bar."""
    import cv2

    picture = colorize(map_semantic) if state.view_mode == "semantic" and map_semantic is not None else map_rgb
    w, h = round(picture.shape[1] * state.scale), round(picture.shape[0] * state.scale)
    canvas = cv2.cvtColor(cv2.resize(np.ascontiguousarray(picture), (w, h), interpolation=cv2.INTER_NEAREST), cv2.COLOR_RGB2BGR)
    for info in state.cameras:
        pose = _pose_of(info)
        if pose is not None:
            color = MINE_BGR if info.name in state.mine else OTHER_BGR
            _draw_camera(canvas, state, *pose, color, info.name)
    if state.pending is not None:
        pl = state.pending
        _draw_camera(canvas, state, placement_pose(pl), pl.fov_deg, state.width_px, state.height_px, PENDING_BGR, "new", thick=2)
    hud = [(f"map {state.grid.width_px}x{state.grid.height_px} px, {state.grid.metres_per_px:.2f} m/px, "
            f"x {state.grid.x_min_m:.0f}..{state.grid.x_max_m:.0f}  y {state.grid.y_min_m:.0f}..{state.grid.y_max_m:.0f} m", drawing.TEXT_BGR)]
    if state.pending is not None:
        pl = state.pending
        hud.append((f"new {pl.type}: ({pl.x_m:.2f}, {pl.y_m:.2f}, {pl.height_m:.2f}) m  pan {pl.pan_deg:.1f}  tilt {pl.tilt_deg:.1f}  "
                    f"fov {pl.fov_deg:.1f}", PENDING_BGR))
    else:
        hud.append(("click on the map to place a camera, drag to aim it", drawing.TEXT_BGR))
    color = drawing.ERROR_BGR if state.message_is_error else drawing.NOTE_BGR
    return np.vstack([drawing.text_band(w, hud), canvas, drawing.hints_band(w, state.hints(), state.message, color)])


def map_rect(state: InserterState) -> tuple[int, int, int, int]:
    """(x, y, w, h) of the map inside the image :func:`draw` makes."""
    return 0, 2 * drawing.LINE_PX + 2 * drawing.PAD_PX, round(state.grid.width_px * state.scale), round(state.grid.height_px * state.scale)


def _draw_camera(canvas, state, world_from_camera, fov_deg, width_px, height_px, color, label, thick=1) -> None:
    """The camera's centre and what it sees of the ground: lines to where its image corners meet it."""
    import cv2

    reach = max(FRUSTUM_M, 25.0 * state.grid.metres_per_px / state.scale)
    ground = view_on_ground_xy(world_from_camera, fov_deg, width_px, height_px, state.ground_z_m, reach)
    apex, *corners = np.round(state.window_from_world([world_from_camera[:2, 3], *ground])).astype(int)
    cv2.polylines(canvas, [np.array(corners, np.int32)], True, color, 1, cv2.LINE_AA)
    for c in corners:
        cv2.line(canvas, tuple(apex), tuple(c), color, thick, cv2.LINE_AA)
    cv2.circle(canvas, tuple(apex), 4, color, -1, cv2.LINE_AA)
    drawing.put_text(canvas, label, int(apex[0]) + 6, int(apex[1]) - 6, color)


# -- the window --------------------------------------------------------------------------------


def run(client, map_width_px: int = 512, cut_height_m: float | None = None, camera_size_px: tuple[int, int] = (640, 480),
        fps: float = 10.0) -> int:
    """The inserter window over ``client``; returns when the user quits or closes it."""
    from mss_client.gui import controller, require_windows

    cv2 = require_windows()
    the_map = client.get_map(width_px=map_width_px, cut_height_m=cut_height_m)
    state = InserterState(grid=the_map.grid, scale=fit_scale(the_map.grid), ground_z_m=the_map.reply.scene_bounds_m[2],
                          width_px=camera_size_px[0], height_px=camera_size_px[1], fps=fps)
    state.cameras = client.list_cameras()
    top = map_rect(state)[1]

    def on_mouse(event, x, y, flags, _param):
        y -= top  # window → map area
        if event == cv2.EVENT_LBUTTONDOWN:
            state.press(x, y)
        elif event == cv2.EVENT_MOUSEMOVE and flags & cv2.EVENT_FLAG_LBUTTON:
            state.drag(x, y)
        elif event == cv2.EVENT_LBUTTONUP:
            state.release(x, y)

    stop = []
    previous = controller.stop_on_sigterm(stop)
    cv2.namedWindow(WINDOW, cv2.WINDOW_AUTOSIZE | cv2.WINDOW_GUI_NORMAL)
    cv2.moveWindow(WINDOW, 0, 0)
    cv2.setMouseCallback(WINDOW, on_mouse)
    last_list = time.monotonic()
    try:
        while not (state.quit or stop):
            if time.monotonic() - last_list > 2.0:  # moving cameras (PTZ heads, riders) move on the map too
                try:
                    state.cameras = client.list_cameras()
                except MSSError as exc:
                    state.say(str(exc), error=True)
                last_list = time.monotonic()
            cv2.imshow(WINDOW, draw(the_map["rgb"], state, the_map.passes.get("semantic")))
            key = cv2.waitKey(20)
            if key >= 0:
                state.key(key, client)
            if state.open_controller is not None:
                name, state.open_controller = state.open_controller, None
                controller.run(client, [name])
            if cv2.getWindowProperty(WINDOW, cv2.WND_PROP_VISIBLE) < 1:
                break
    finally:
        cv2.destroyWindow(WINDOW)
        cv2.waitKey(1)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0
