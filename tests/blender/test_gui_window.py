"""The GUI tools for real: `mss serve --scene test`, then `mss control` and `mss insert` from
the GUI environment (.venv-gui, windowed OpenCV) on a virtual X display; a screenshot of the
display, taken from outside the tool, must show the camera's frame with its semantic overlay
(and the HUD), and the scene's map.

In CI (CI set) a missing Xvfb/xwd or .venv-gui is a failure; elsewhere the tests skip.
With MSS_SCREENSHOT_DIR set the screenshots are also written there (docs/images/ holds them).
"""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from mss_client.client import Client
from mss_client.errors import NotFound
from mss_client.gui import controller, drawing, inserter
from mss_client.gui.xvfb import VirtualDisplay, missing_tools
from tests.ports import free_port_run

pytestmark = [pytest.mark.blender, pytest.mark.slow]  # a server, a virtual display and a GUI process each

REPO = Path(__file__).resolve().parents[2]
GUI_PYTHON = REPO / ".venv-gui" / "bin" / "python"


def _unavailable(reason: str):
    if os.environ.get("CI"):
        pytest.fail(f"{reason} (in CI the GUI window tests must run: bash bootstrap.sh test sets them up)")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def gui_env():
    missing = missing_tools()
    if missing:
        _unavailable(f"no {', '.join(missing)}: apt-get install xvfb x11-apps")
    if not GUI_PYTHON.exists():
        _unavailable(f"no {GUI_PYTHON}: python3.11 -m venv .venv-gui && .venv-gui/bin/pip install -e '.[gui]'")
    check = subprocess.run([str(GUI_PYTHON), "-c", "import cv2, mss_client.gui as g; assert g.gui_backend(cv2), 'headless'"],
                           capture_output=True, text=True, cwd=REPO)
    if check.returncode != 0:
        _unavailable(f".venv-gui has no windowed OpenCV: {check.stderr.strip()[-300:]}")
    with VirtualDisplay(1024, 900) as display:
        yield display


@pytest.fixture(scope="module")
def server():
    port = free_port_run()
    endpoint = f"tcp://127.0.0.1:{port}"
    proc = subprocess.Popen([sys.executable, "-m", "mss_client.cli", "serve", "--scene", "test", "--bind", endpoint],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        Client(endpoint, timeout_s=30.0).close()  # waits for Blender to build the scene
        yield endpoint
    finally:
        proc.kill()
        proc.wait(timeout=10)


def _gui(display, *args):
    return subprocess.Popen([str(GUI_PYTHON), "-m", "mss_client.cli", *args], env=display.env(), cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _locate(screen: np.ndarray, template: np.ndarray) -> tuple[int, int]:
    """Where ``template`` sits in ``screen`` (top-left x, y): coarse match at 1/4 size, then
    the exact offset nearby by the least mean absolute difference."""
    f = 4
    small = cv2.resize(screen, None, fx=1 / f, fy=1 / f, interpolation=cv2.INTER_AREA)
    tmpl = cv2.resize(template, None, fx=1 / f, fy=1 / f, interpolation=cv2.INTER_AREA)
    _, _, (x0, y0), _ = cv2.minMaxLoc(cv2.matchTemplate(small, tmpl, cv2.TM_SQDIFF))
    h, w = template.shape[:2]
    best = None
    for y in range(max(0, y0 * f - f), min(screen.shape[0] - h, y0 * f + f) + 1):
        for x in range(max(0, x0 * f - f), min(screen.shape[1] - w, x0 * f + f) + 1):
            d = _mad(screen[y:y + h, x:x + w], template)
            if best is None or d < best[0]:
                best = (d, x, y)
    return best[1], best[2]


def _mad(a, b) -> float:
    return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean())


def _wait_for(display, proc, predicate, timeout_s=60.0):
    """Screenshots until ``predicate(screen)`` holds; that screenshot."""
    deadline = time.monotonic() + timeout_s
    while True:
        if proc.poll() is not None:
            pytest.fail(f"the GUI exited early ({proc.returncode}): {proc.stderr.read()[-2000:]}")
        screen = display.screenshot()
        if predicate(screen):
            return screen
        if time.monotonic() > deadline:
            proc.terminate()
            _, err = proc.communicate(timeout=20)
            pytest.fail(f"the screen did not show it within {timeout_s:g} s; the tool said: {err[-2000:]}")
        time.sleep(0.5)


def _stop(proc) -> None:
    proc.send_signal(signal.SIGTERM)  # the tools stop cleanly on SIGTERM
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0 and "Traceback" not in err, err


def _save(screen, name):
    target = os.environ.get("MSS_SCREENSHOT_DIR")
    if target:
        cv2.imwrite(str(Path(target) / name), cv2.cvtColor(screen, cv2.COLOR_RGB2BGR))


def test_control_window_shows_the_frame_with_its_overlay_and_hud(gui_env, server, tmp_path):
    with Client(server, timeout_s=20.0) as c:
        c.create_camera("gui_cam", type="mobile", position_m=(-20, -12, 5), look_at_m=(0, 0, 1), width_px=64, height_px=48, fps=5,
                        passes=["rgb", "semantic"])
        deadline = time.monotonic() + 60.0  # bounds a failing test only
        while True:
            try:
                frame = c.get_frame("gui_cam")
                break
            except NotFound:  # nothing buffered yet
                assert time.monotonic() < deadline, "the camera published no frame"
                time.sleep(0.1)
        scale = controller.display_scale(64)
        big = lambda a: np.repeat(np.repeat(a, scale, axis=0), scale, axis=1)  # noqa: E731
        overlay = big(controller.compose_view(frame, "overlay", controller.ControllerState(cameras=["x"]).overlay_alpha)[0])
        plain = big(frame["rgb"])
        proc = _gui(gui_env, "control", "--connect", server, "--camera", "gui_cam")
        try:
            def shows_overlay(screen):
                x, y = _locate(screen, overlay)
                return _mad(screen[y:y + overlay.shape[0], x:x + overlay.shape[1]], overlay) < 12

            screen = _wait_for(gui_env, proc, shows_overlay)
            cv2.imwrite(str(tmp_path / "control.png"), cv2.cvtColor(screen, cv2.COLOR_RGB2BGR))
            x, y = _locate(screen, overlay)
            shown = screen[y:y + overlay.shape[0], x:x + overlay.shape[1]]
            # The frame is there with the overlay, not the plain RGB (things move a little
            # between our frame and the one on screen, so not to the pixel).
            to_overlay, to_plain = _mad(shown, overlay), _mad(shown, plain)
            assert to_overlay < 12 and to_overlay < 0.5 * to_plain, (to_overlay, to_plain)
            # The HUD band above it and the hints bar below it carry text.
            hud = screen[max(0, y - controller.frame_rect(64, 48)[1]):y, x:x + overlay.shape[1]]
            hints = screen[y + overlay.shape[0]:y + overlay.shape[0] + 40, x:x + overlay.shape[1]]
            band = np.array(drawing.BAND_BGR[::-1])
            assert hud.size and (np.abs(hud.astype(int) - band).sum(axis=2) > 100).sum() > 200
            assert (np.abs(hints.astype(int) - drawing.KEY_BGR[::-1]) < 40).all(axis=2).sum() > 50
            _save(screen[: y + overlay.shape[0] + 80, : x + overlay.shape[1]], "gui_control.png")
        finally:
            if proc.poll() is None:
                _stop(proc)


def test_insert_window_shows_the_map_and_a_click_places_a_camera(gui_env, server, tmp_path):
    with Client(server, timeout_s=20.0) as c:
        the_map = c.get_map(width_px=256)
    state = inserter.InserterState(grid=the_map.grid, scale=inserter.fit_scale(the_map.grid, 720))
    _, _, w, h = inserter.map_rect(state)
    expected = cv2.resize(the_map["rgb"], (w, h), interpolation=cv2.INTER_NEAREST)
    proc = _gui(gui_env, "insert", "--connect", server, "--map-width", "256")
    try:
        closest = []

        def shows_map(screen):
            x, y = _locate(screen, expected)
            closest.append(_mad(screen[y:y + h, x:x + w], expected))
            return closest[-1] < 10

        try:
            # 120 s bounds a failing run only; one CI run timed out at 60 s (cause unknown:
            # the same clone passed three times after), so a failure now says how close it came.
            screen = _wait_for(gui_env, proc, shows_map, timeout_s=120.0)
        except BaseException:
            print(f"closest match to the map, mean absolute difference: first {closest[:1]}, best {min(closest, default=None)}")
            raise
        cv2.imwrite(str(tmp_path / "insert.png"), cv2.cvtColor(screen, cv2.COLOR_RGB2BGR))
        x, y = _locate(screen, expected)
        shown = screen[y:y + h, x:x + w]
        assert _mad(shown, expected) < 10  # the map (the scene cameras' frusta are drawn over it)
        assert _mad(shown, np.zeros_like(shown)) > 30 and shown.std() > 10
        if shutil.which("xdotool") is None:
            _unavailable("no xdotool (to click into the window): apt-get install xdotool")
        # Click on the world point (10, 5), drag 40 px east (aim east), Enter: the server has
        # the camera there, 3 m up, looking east.
        (u, v), = np.round(state.window_from_world([[10.0, 5.0]])).astype(int)
        cx, cy = x + u, y + v
        env = gui_env.env()
        window = subprocess.run(["xdotool", "search", "--sync", "--name", f"^{inserter.WINDOW}$"], env=env, capture_output=True,
                                text=True, timeout=30).stdout.split()[0]
        subprocess.run(["xdotool", "windowfocus", "--sync", window], env=env, check=True, timeout=30)
        for step in (["mousemove", str(cx), str(cy)], ["mousedown", "1"], ["mousemove", str(cx + 20), str(cy)],
                     ["mousemove", str(cx + 40), str(cy)], ["mouseup", "1"], ["key", "Return"]):
            subprocess.run(["xdotool", *step], env=env, check=True, timeout=30)
            time.sleep(0.2)
        with Client(server, timeout_s=20.0) as c:
            deadline = time.monotonic() + 20
            while "user_1" not in {cam.name for cam in c.list_cameras()}:
                assert time.monotonic() < deadline, "the click and Enter created no camera"
                time.sleep(0.2)
            cam = c.get_camera("user_1")
        tolerance_m = 1.0 * state.grid.metres_per_px / state.scale  # a window pixel
        assert np.allclose(cam.position_m, (10.0, 5.0, 3.0), atol=tolerance_m), cam.position_m
        assert cam.pan_deg == pytest.approx(0.0, abs=1.0) and cam.type == "mobile" and cam.params.fov_deg == 60.0
        time.sleep(1.0)  # the new camera drawn on the map
        _save(_wait_for(gui_env, proc, lambda screen: True)[: y + h + 80, : x + w], "gui_insert.png")
    finally:
        if proc.poll() is None:
            _stop(proc)


def _type(display, window_name, key, applied=None, timeout_s=20.0):
    """Type ``key`` into the tool's window (xdotool: focus it, send the key), then wait until
    ``applied()`` holds. One key at a time: cv2.waitKey keeps only the last key pressed
    between two calls, so keys typed while the tool waits on a request would be lost."""
    found = subprocess.run(["xdotool", "search", "--sync", "--name", f"^{window_name}$"], env=display.env(), capture_output=True,
                           text=True, timeout=30)
    window = found.stdout.split()[0]
    subprocess.run(["xdotool", "windowfocus", "--sync", window], env=display.env(), check=True, timeout=30)
    subprocess.run(["xdotool", "key", key], env=display.env(), check=True, timeout=30)
    deadline = time.monotonic() + timeout_s
    while applied is not None and not applied():
        assert time.monotonic() < deadline, f"key {key!r} had no effect within {timeout_s:g} s"
        time.sleep(0.1)
    if applied is None:
        time.sleep(1.0)  # nothing to watch on the server: give the tool time to take it


def test_keys_typed_into_the_control_window_steer_the_cameras(gui_env, server):
    if shutil.which("xdotool") is None:
        _unavailable("no xdotool (to type into the window): apt-get install xdotool")
    with Client(server, timeout_s=20.0) as c:
        top0, street0 = c.get_camera("top"), c.get_camera("street")  # scene cameras: mobile and PTZ, anyone may steer them
        proc = _gui(gui_env, "control", "--connect", server, "--camera", "top", "--camera", "street")
        win = controller.WINDOW
        top = lambda: np.subtract(c.get_camera("top").position_m, top0.position_m)  # noqa: E731
        street = lambda: c.get_camera("street")  # noqa: E731
        turned = lambda deg: abs((street().target_pan_deg - street0.target_pan_deg - deg + 180) % 360 - 180) < 1e-6  # noqa: E731
        try:
            _wait_for(gui_env, proc, lambda screen: c.get_camera("top").params.streaming)  # the controller started it
            # top looks north (pan 90): w goes 0.5 m north, r 0.5 m up, a 0.5 m west.
            _type(gui_env, win, "w", lambda: np.allclose(top(), (0, 0.5, 0), atol=1e-9))
            _type(gui_env, win, "r", lambda: np.allclose(top(), (0, 0.5, 0.5), atol=1e-9))
            _type(gui_env, win, "a", lambda: np.allclose(top(), (-0.5, 0.5, 0.5), atol=1e-9))
            _type(gui_env, win, "n")  # to street, a PTZ head
            _type(gui_env, win, "j", lambda: turned(5.0))
            _type(gui_env, win, "j", lambda: turned(10.0))
            _type(gui_env, win, "plus", lambda: street().target_fov_deg == pytest.approx(street0.target_fov_deg - 5.0))
            # A PTZ head never moves: `w` is not even sent; the refusal is shown in red in the
            # bar under the frame (the window sits at the display's top-left corner: the tool
            # puts it there and Xvfb has no window manager).
            _, y, _, h = controller.frame_rect(street0.params.width_px, street0.params.height_px)

            def refusal_shown():
                r, g, b = np.moveaxis(gui_env.screenshot()[y + h:y + h + 60].astype(int), 2, 0)
                return ((r > 150) & (r > g + 80) & (r > b + 80)).sum() > 30  # red text (the key names are amber)

            assert not refusal_shown()
            for attempt in range(3):  # a key typed while the tool waits on the server can be lost (cv2.waitKey)
                try:
                    _type(gui_env, win, "w", refusal_shown, timeout_s=5.0)
                    break
                except AssertionError:
                    if attempt == 2:
                        raise
            assert street().position_m == street0.position_m and np.allclose(top(), (-0.5, 0.5, 0.5), atol=1e-9)
        finally:
            if proc.poll() is None:
                _stop(proc)
        # It let go of the cameras as it found them: stopped again.
        assert not c.get_camera("top").params.streaming and not c.get_camera("street").params.streaming
