"""The GUI tools: a camera controller (``mss control``) and a camera inserter (``mss insert``).

Their state and drawing are pure (numpy + OpenCV drawing, no window) and tested without a
display; each has a thin window loop over ``cv2.imshow``/``cv2.waitKey``. Windows need the
windowed OpenCV wheel (the ``gui`` extra); the server's headless wheel has no window
functions, and the two must not share an environment: :func:`require_windows` says so.
"""

from __future__ import annotations

import os
import sys

GUI_FIX = ("the GUI tools need OpenCV with window support: use a separate environment, "
           "e.g. python3.11 -m venv .venv-gui && .venv-gui/bin/pip install -e '.[gui]' "
           "(the 'gui' extra, opencv-contrib-python; never beside the server's headless OpenCV)")


class GuiUnavailable(RuntimeError):
    """No window can be opened here; the message says how to fix it."""


def gui_backend(cv2_module) -> str | None:
    """The highgui backend OpenCV was built with (e.g. "QT5"), or None for a headless build."""
    info = cv2_module.getBuildInformation()
    start = info.find("GUI:")
    if start < 0:
        return None
    value = info[start + 4:].splitlines()[0].strip()
    return None if value in ("", "NONE", "NO") else value


def require_windows():
    """cv2, checked to be able to open a window here; else :class:`GuiUnavailable`."""
    try:
        import cv2
    except ImportError as exc:
        raise GuiUnavailable(f"OpenCV is not installed: {GUI_FIX}") from exc
    if gui_backend(cv2) is None:
        raise GuiUnavailable(f"this OpenCV ({cv2.__version__}, {os.path.dirname(cv2.__file__)}) is a headless build: {GUI_FIX}")
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise GuiUnavailable("no display: set DISPLAY, or run without a screen under a virtual X server (xvfb-run -a mss ...)")
    return cv2
