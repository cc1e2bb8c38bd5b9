"""The GUI tools without a window: key handling → client requests (through the real service,
so the server's permission rules answer), the images the windows show, the inserter's map
geometry and placement."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import scenes
from mss_client import protocol as p
from mss_client.decoding import Frame
from mss_client.errors import NameTaken, NotPermitted, error_for
from mss_client.gui import GUI_FIX, GuiUnavailable, controller, drawing, gui_backend, inserter, require_windows
from mss_client.minimap import MapGrid
from mss_client.semantics import PALETTE_RGB, colorize
from mss_server.publisher import Publisher
from mss_server.service import Service, ServiceSettings
from tests.fakes import FakeRenderer


class ServiceClient:
    """The client methods the GUI uses, recorded and answered by a real Service."""

    def __init__(self, svc: Service, client_id: str = "gui") -> None:
        self.svc, self.client_id = svc, client_id
        self.calls: list[tuple] = []
        self.last_notes: list[str] = []
        self._ids = iter(range(1, 10**6))

    def _ask(self, request):
        out = self.svc.handle(self.client_id, request.model_copy(update={"id": next(self._ids)}).model_dump_json().encode(), 0.0)
        reply = out[0].reply
        if isinstance(reply, p.ErrorReply):
            raise error_for(reply.code, reply.message, reply.details)
        self.last_notes = getattr(reply, "notes", [])
        return reply

    def get_camera(self, name):
        self.calls.append(("get_camera", name))
        return self._ask(p.GetCamera(id=0, name=name)).camera

    def move_camera(self, name, position_m, relative=False):
        self.calls.append(("move_camera", name, tuple(position_m), relative))
        return self._ask(p.MoveCamera(id=0, name=name, position_m=tuple(position_m), relative=relative)).camera

    def rotate_camera(self, name, pan_deg=0.0, tilt_deg=0.0, relative=False):
        self.calls.append(("rotate_camera", name, pan_deg, tilt_deg, relative))
        return self._ask(p.RotateCamera(id=0, name=name, pan_deg=pan_deg, tilt_deg=tilt_deg, relative=relative)).camera

    def zoom_camera(self, name, fov_deg, relative=False):
        self.calls.append(("zoom_camera", name, fov_deg, relative))
        return self._ask(p.ZoomCamera(id=0, name=name, fov_deg=fov_deg, relative=relative)).camera

    def create_camera(self, name, **fields):
        self.calls.append(("create_camera", name, fields))
        return self._ask(p.CreateCamera(id=0, camera=p.CameraSpec(name=name, **fields))).camera


@pytest.fixture
def svc():
    return Service(scenes.load("test"), FakeRenderer(), Publisher(None, None, threaded=False), ServiceSettings(mode="on_demand"), 0.0)


def _controller(svc, cam_type, client_id="gui", **fields):
    client = ServiceClient(svc, client_id)
    ServiceClient(svc, client_id).create_camera(f"cam_{cam_type}", type=cam_type, position_m=(1.0, 2.0, 3.0), pan_deg=90.0,
                                                 width_px=32, height_px=24, **fields)
    state = controller.ControllerState(cameras=[f"cam_{cam_type}"])
    state.info = client.get_camera(state.camera)
    client.calls.clear()
    return state, client


def _press(state, client, keys):
    for k in keys:
        controller.handle_key(state, ord(k), client)


# -- controller: keys → requests ---------------------------------------------------------------


def test_mobile_camera_moves_along_its_heading_turns_and_zooms(svc):
    state, client = _controller(svc, "mobile")  # looks along +Y (pan 90)
    _press(state, client, "wadrf")
    moves = [c[2] for c in client.calls]
    assert all(c[0] == "move_camera" and c[3] is True for c in client.calls)
    assert np.allclose(moves, [(0, 0.5, 0), (-0.5, 0, 0), (0.5, 0, 0), (0, 0, 0.5), (0, 0, -0.5)], atol=1e-12)
    assert np.allclose(svc.cameras["cam_mobile"].position_m, (1.0, 2.5, 3.0))  # the server moved it
    client.calls.clear()
    _press(state, client, "jik+-")
    assert client.calls == [("rotate_camera", "cam_mobile", 5.0, 0.0, True), ("rotate_camera", "cam_mobile", 0.0, 5.0, True),
                            ("rotate_camera", "cam_mobile", 0.0, -5.0, True), ("zoom_camera", "cam_mobile", -5.0, True),
                            ("zoom_camera", "cam_mobile", 5.0, True)]
    assert state.info.pan_deg == pytest.approx(95.0) and state.info.params.fov_deg == pytest.approx(60.0)
    _press(state, client, "w")  # forward now follows the new heading (95°)
    assert np.allclose(client.calls[-1][2], (0.5 * math.cos(math.radians(95)), 0.5 * math.sin(math.radians(95)), 0))
    assert not state.message_is_error


def test_ptz_camera_turns_and_zooms_but_is_never_asked_to_move(svc):
    state, client = _controller(svc, "ptz")
    _press(state, client, "wasdrf")
    assert client.calls == [] and state.message_is_error and "ptz camera: it cannot move" in state.message
    _press(state, client, "l+")
    assert [c[0] for c in client.calls] == ["rotate_camera", "zoom_camera"]
    assert state.info.target_pan_deg == pytest.approx(85.0)
    keys = [k for k, _ in state.hints()]
    assert "j/l" in keys and "+/-" in keys and "w/s" not in keys and "r/f" not in keys


def test_fixed_camera_only_zooms(svc):
    state, client = _controller(svc, "fixed")
    _press(state, client, "wjik")
    assert client.calls == [] and "fixed camera: it cannot" in state.message
    _press(state, client, "+")
    assert client.calls == [("zoom_camera", "cam_fixed", -5.0, True)]
    assert [k for k, _ in state.hints()][:1] == ["+/-"] and "j/l" not in dict(state.hints())


def test_server_errors_are_shown_not_raised(svc):
    # Another client's camera: the server refuses to let us steer it.
    state, client = _controller(svc, "mobile", client_id="owner")
    client.client_id = "gui"
    _press(state, client, "w")
    assert client.calls and state.message_is_error and "belongs to client owner" in state.message
    # The server's own notes (a tilt clipped at 90°) are shown as notes.
    state, client = _controller(svc, "ptz", tilt_deg=88.0)
    _press(state, client, "i")
    assert not state.message_is_error and "outside -90…90°" in state.message


def test_view_switching_steps_cameras_and_quit(svc):
    state, client = _controller(svc, "mobile")
    state.cameras.append("street")  # a scene PTZ camera
    assert state.view_mode == "overlay"
    _press(state, client, "v")
    assert state.view_mode == "rgb"
    _press(state, client, "2")
    assert state.view_mode == "semantic"
    _press(state, client, "n")
    assert state.camera == "street" and state.camera_type == "ptz" and client.calls[-1] == ("get_camera", "street")
    _press(state, client, "p")
    assert state.camera == "cam_mobile"
    _press(state, client, "]")
    assert state.move_step_m == 1.0 and state.turn_step_deg == 10.0
    controller.handle_key(state, 0x260052, client)  # an arrow key's full code: not "r"
    controller.handle_key(state, -1, client)  # no key
    assert state.camera == "cam_mobile" and not state.quit
    _press(state, client, "h")
    assert not state.show_hints
    controller.handle_key(state, 27, client)
    assert state.quit


# -- controller: the image ---------------------------------------------------------------------


def _frame(w=32, h=24, passes=("rgb", "semantic")):
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[..., 0] = np.linspace(0, 255, w, dtype=np.uint8)[None, :]
    rgb[..., 1] = 90
    semantic = np.zeros((h, w), np.uint8)
    semantic[h // 2:, : w // 2] = 6  # person
    semantic[h // 2:, w // 2:] = 3  # building
    T = np.eye(4)
    T[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # pan 0, tilt 0
    T[:3, 3] = (1.5, -2.25, 4.0)
    header = p.FrameHeader(camera="cam", seq=7, tick=8, sim_time_s=12.34, wall_time_s=0.0, width_px=w, height_px=h, fov_deg=60.0,
                           K=np.eye(3).tolist(), world_from_camera=T.tolist(), passes=[])
    all_passes = {"rgb": rgb, "semantic": semantic}
    return Frame(header=header, passes={k: all_passes[k] for k in passes})


def _frame_region(image, frame):
    x, y, w, h = controller.frame_rect(frame.header.width_px, frame.header.height_px)
    return image[y:y + h, x:x + w, ::-1]  # back to RGB


def _enlarge(a, s):
    return np.repeat(np.repeat(a, s, axis=0), s, axis=1)


def test_draw_shows_the_frame_enlarged_and_the_overlay():
    frame = _frame()
    state = controller.ControllerState(cameras=["cam"], view_mode="rgb")
    s = controller.display_scale(32)
    assert s == 20
    image = controller.draw(frame, state)
    assert image.dtype == np.uint8 and image.shape[1] == 640
    assert np.array_equal(_frame_region(image, frame), _enlarge(frame["rgb"], s))
    state.view_mode = "overlay"
    overlay = _frame_region(controller.draw(frame, state), frame)
    a = state.overlay_alpha
    expected = frame["rgb"] * (1 - a) + colorize(frame["semantic"]) * a
    assert np.abs(overlay.astype(float) - _enlarge(expected, s)).max() <= 0.5 + 1e-6  # the blend, rounded
    differs = np.any(overlay != _enlarge(frame["rgb"], s), axis=2)
    labelled = _enlarge(frame["semantic"], s) != 0
    assert differs[labelled].all()
    state.view_mode = "semantic"
    semantic = _frame_region(controller.draw(frame, state), frame)
    assert {tuple(c) for c in semantic.reshape(-1, 3)} == {tuple(PALETTE_RGB[i]) for i in (0, 3, 6)}


def test_draw_has_hud_and_hints_bands():
    frame = _frame()
    state = controller.ControllerState(cameras=["cam"])
    image = controller.draw(frame, state)
    x, y, w, h = controller.frame_rect(32, 24)
    hud, hints = image[:y], image[y + h:]
    band = np.array(drawing.BAND_BGR)
    assert (np.abs(hud.astype(int) - band).sum(axis=2) > 100).sum() > 200  # text drawn on the HUD
    amber = np.all(np.abs(hints.astype(int) - drawing.KEY_BGR) < 40, axis=2)
    assert amber.sum() > 50  # the key names in the hints
    lines = " ".join(t for t, _ in controller.hud_lines(frame, state))
    for part in ("cam (fixed)", "t = 12.34 s", "#7", "pos (1.50, -2.25, 4.00) m", "pan 0.0", "tilt 0.0", "fov 60.0"):
        assert part in lines, part
    state.say("camera 'cam' is fixed", error=True)
    with_error = controller.draw(frame, state)[y + h:]
    red = np.all(np.abs(with_error.astype(int) - drawing.ERROR_BGR) < 40, axis=2)
    assert red.sum() > 30 and with_error.shape[0] > hints.shape[0]


def test_label_colours_are_the_palette():
    semantic = np.random.default_rng(1).integers(0, len(PALETTE_RGB), (37, 53)).astype(np.uint8)
    assert np.array_equal(controller.label_colours(semantic), colorize(semantic))
    with pytest.raises(ValueError, match="not a class id"):
        controller.label_colours(np.full((2, 2), len(PALETTE_RGB), np.uint8))


def test_fps_meter_and_missing_passes():
    meter = controller.FpsMeter(window_s=2.0)
    for i in range(21):
        meter.tick(100.0 + i * 0.1)
    assert meter.fps == pytest.approx(10.0)
    frame = _frame(passes=("rgb",))
    picture, note = controller.compose_view(frame, "overlay", 0.5)
    assert np.array_equal(picture, frame["rgb"]) and "no semantic pass" in note
    picture, note = controller.compose_view(_frame(passes=("semantic",)), "rgb", 0.5)  # rgb asked, only labels sent
    assert np.array_equal(picture, colorize(_frame()["semantic"])) and note == ""
    depth_only = _frame(passes=())
    picture, note = controller.compose_view(depth_only, "overlay", 0.5)
    assert picture.shape == (24, 32, 3) and not picture.any() and "neither" in note
    assert controller.draw(depth_only, controller.ControllerState(cameras=["cam"])).shape[1] == 640
    waiting = controller.draw_waiting(controller.ControllerState(cameras=["cam"]))
    assert waiting.shape[1] == 640


def test_windows_need_the_gui_build(monkeypatch):
    class Headless:
        __version__, __file__ = "4.11", "/x/cv2/__init__.py"

        @staticmethod
        def getBuildInformation():
            return "  GUI:                           NONE\n    VTK support:  NO\n"

    class Qt(Headless):
        @staticmethod
        def getBuildInformation():
            return "  GUI:                           QT5\n    QT:   YES\n"

    assert gui_backend(Headless) is None and gui_backend(Qt) == "QT5"
    import cv2

    if gui_backend(cv2) is None:  # this environment's OpenCV is the headless one
        with pytest.raises(GuiUnavailable, match=r"\.venv-gui"):
            require_windows()
    monkeypatch.setitem(sys.modules, "cv2", Qt)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(GuiUnavailable, match="xvfb-run"):
        require_windows()
    assert "pip install -e '.[gui]'" in GUI_FIX


# -- inserter ------------------------------------------------------------------------------------


def _inserter(scale=2.0):
    grid = MapGrid(-40.0, -40.0, 40.0, 40.0, 160, 160)  # 0.5 m per map pixel, 0.25 per window pixel
    return inserter.InserterState(grid=grid, scale=scale)


def test_inserter_window_pixels_and_world():
    state = _inserter()
    assert state.world_from_window(0, 0) == pytest.approx((-39.875, 39.875))  # window pixel 0 spans -40…-39.75
    assert state.world_from_window(319, 319) == pytest.approx((39.875, -39.875))
    xy = np.array([[10.0, 5.0], [-33.3, 21.7]])
    win = state.window_from_world(xy)
    back = [state.world_from_window(*w) for w in win]
    assert np.allclose(back, xy)
    assert inserter.fit_scale(state.grid, 720) == 4.5


def test_click_places_and_drag_aims():
    state = _inserter()
    x, y = state.window_from_world([[10.0, 5.0]])[0]
    state.press(round(x), round(y))
    assert (state.pending.x_m, state.pending.y_m) == pytest.approx((10.0, 5.0), abs=0.125)
    assert state.pending.height_m == 3.0 and state.pending.fov_deg == 60.0 and state.pending.type == "mobile"
    state.drag(round(x) + 2, round(y) - 1)  # a twitch is no aim
    assert state.pending.pan_deg == 0.0
    state.drag(round(x) + 20, round(y) - 20)  # up and right on the map: north-east
    assert state.pending.pan_deg == pytest.approx(45.0)
    state.release(round(x) - 30, round(y))  # released to the west
    assert state.pending.pan_deg == pytest.approx(180.0) and state.drag_from_px is None
    state.drag(round(x), round(y) + 50)  # no button held: nothing
    assert state.pending.pan_deg == pytest.approx(180.0)
    state.press(round(x), round(y) + 40)  # a new click keeps the aim, moves the camera 10 m south
    assert state.pending.y_m == pytest.approx(-5.0, abs=0.125) and state.pending.pan_deg == pytest.approx(180.0)


def test_keys_set_height_tilt_fov_type_and_enter_creates(svc):
    state = _inserter()
    client = ServiceClient(svc, "ins")
    state.press(200, 100)
    for k in "rrf++ikt":
        state.key(ord(k), client)
    pl = state.pending
    assert (pl.height_m, pl.fov_deg, pl.tilt_deg, pl.type) == (3.5, 50.0, -20.0, "ptz")
    assert (state.height_m, state.fov_deg, state.type) == (3.5, 50.0, "ptz")  # the next placement starts from them
    state.cameras = [svc.cameras["corner"].info(svc.state)] + [type("C", (), {"name": "user_1", "world_from_camera": None})()]
    state.key(13, client)  # Enter
    name, fields = client.calls[-1][1:]
    assert name == "user_2"  # user_1 is taken
    assert fields["position_m"] == pytest.approx((pl.x_m, pl.y_m, 3.5)) and fields["pan_deg"] == 0.0
    assert fields["type"] == "ptz" and fields["fov_deg"] == 50.0 and fields["tilt_deg"] == -20.0
    cam = svc.cameras["user_2"]
    assert cam.type == "ptz" and np.allclose(cam.position_m, (pl.x_m, pl.y_m, 3.5)) and cam.params.fov_deg == 50.0
    assert state.pending is None and state.mine == ["user_2"] and "created user_2" in state.message
    state.key(ord("o"), client)
    assert state.open_controller == "user_2"
    state.key(13, client)  # nothing placed
    assert state.message_is_error and "click on the map" in state.message


def test_create_retries_a_taken_name_and_shows_refusals(svc):
    class Flaky(ServiceClient):
        def create_camera(self, name, **fields):
            if name == "user_1":
                raise NameTaken("name_taken", "taken")
            if fields["fov_deg"] < 10:
                raise NotPermitted("not_permitted", "no, thanks")
            return super().create_camera(name, **fields)

    state = _inserter()
    client = Flaky(svc, "ins")
    state.press(10, 10)
    info = state.create(client)
    assert info.name == "user_2"
    state.press(10, 10)
    state.pending.fov_deg = 5.0
    assert state.create(client) is None and state.message == "no, thanks" and state.message_is_error


def test_inserter_draws_the_map_and_the_fields_of_view(svc):
    state = _inserter(scale=2.0)
    map_rgb = np.full((160, 160, 3), 100, np.uint8)
    image = inserter.draw(map_rgb, state)
    x, y, w, h = inserter.map_rect(state)
    assert (w, h) == (320, 320)
    assert np.all(image[y:y + h, x:x + w] == 100)  # nothing placed: the map, enlarged
    state.press(160, 160)
    state.drag(200, 160)  # aim east
    state.cameras = [svc.cameras["corner"].info(svc.state)]
    image = inserter.draw(map_rgb, state)
    region = image[y:y + h, x:x + w].astype(int)
    pending = np.all(np.abs(region - inserter.PENDING_BGR) < 30, axis=2)
    other = np.all(np.abs(region - inserter.OTHER_BGR) < 30, axis=2)
    assert pending.sum() > 50 and other.sum() > 20
    # The new camera's frustum opens to the east of its apex.
    cols = np.nonzero(pending)[1]
    assert np.median(cols) > 160
    semantic = np.full((160, 160), 5, np.uint8)
    state.view_mode = "semantic"
    image = inserter.draw(map_rgb, state, semantic)
    assert tuple(image[y + 5, x + 5][::-1]) == tuple(PALETTE_RGB[5])


def test_view_on_the_ground_of_a_camera_looking_down_and_ahead():
    from mss_client import geometry

    down = geometry.pose(geometry.rotation_from_pan_tilt_roll(0.0, -90.0), (3.0, 4.0, 10.0))
    ground = inserter.view_on_ground_xy(down, 90.0, 100, 100, reach_m=100.0)  # 90°: as wide as it is high
    assert {tuple(np.round(g, 6)) for g in ground} == {(13.0, 14.0), (13.0, -6.0), (-7.0, 14.0), (-7.0, -6.0)}
    ahead = geometry.pose(geometry.rotation_from_pan_tilt_roll(90.0, 0.0), (0.0, 0.0, 2.0))  # looking north, level
    top_left, top_right, bottom_right, bottom_left = inserter.view_on_ground_xy(ahead, 90.0, 100, 100, reach_m=15.0)
    assert np.hypot(*top_left) == pytest.approx(15.0) and np.hypot(*top_right) == pytest.approx(15.0)  # above the horizon
    assert top_left[0] < 0 < top_right[0] and bottom_left[1] > 0
    # The bottom corners' rays go down 1 m per metre ahead: they meet the ground 2 m ahead of the camera.
    assert bottom_left[1] == pytest.approx(2.0) and bottom_right[1] == pytest.approx(2.0)


def test_the_commands_name_the_fix_without_window_support():
    """From an environment with the headless OpenCV (the server's) the tools say what to install."""
    import cv2

    if gui_backend(cv2) is not None:
        pytest.skip("this environment's OpenCV has windows")
    for tool in ("control", "insert"):
        result = subprocess.run([sys.executable, "-m", "mss_client.cli", tool, "--connect", "tcp://127.0.0.1:1"], capture_output=True,
                                text=True, timeout=60, env={**os.environ, "DISPLAY": ":0"})
        assert result.returncode == 2 and ".venv-gui" in result.stderr and "Traceback" not in result.stderr, result.stderr
    result = subprocess.run([sys.executable, "-m", "mss_client.cli", "insert", "--size", "big"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "WxH, e.g. 640x480" in result.stderr and "Traceback" not in result.stderr


def test_sigterm_reaches_the_controller_and_the_inserter_under_it():
    import signal

    before = signal.getsignal(signal.SIGTERM)
    outer, inner = [], []
    try:
        first = controller.stop_on_sigterm(outer)  # the inserter
        second = controller.stop_on_sigterm(inner)  # the controller it opened
        signal.raise_signal(signal.SIGTERM)
        assert inner == [True] and outer == [True]
        signal.signal(signal.SIGTERM, second)  # the controller closes: the inserter's handler again
        signal.raise_signal(signal.SIGTERM)
        assert inner == [True] and outer == [True, True]
        assert first is before
    finally:
        signal.signal(signal.SIGTERM, before)
