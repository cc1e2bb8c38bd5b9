"""`mss control` and `mss insert`: check that windows can open, connect, run the tool."""

from __future__ import annotations

import re
import sys

from mss_client.gui import GuiUnavailable, require_windows


def _client(args):
    from mss_client.client import Client

    return Client(args.connect, name=f"mss {args.command}", timeout_s=args.timeout)


def _exit_code(command: str, body) -> int:
    """Run a tool; its errors become one line on stderr and an exit code: 1 for what the
    server or a rig file said, 2 for what to fix on this side (OpenCV without windows, an option)."""
    from mss_client.errors import MSSError

    try:
        return body()
    except MSSError as exc:
        print(f"mss {command}: {exc}", file=sys.stderr)
        return 1
    except (GuiUnavailable, ValueError) as exc:
        print(f"mss {command}: {exc}", file=sys.stderr)
        return 2


def control(args) -> int:
    from mss_client.gui import controller

    def body() -> int:
        require_windows()  # before connecting: the fix is on this side
        with _client(args) as client:
            names = args.camera or []
            if getattr(args, "rig", None):  # the rig's cameras are this client's: deleted when it leaves
                made = [c.name for c in client.create_rig(args.rig)]
                names = names or made
            if not names:
                names = [c.name for c in client.list_cameras()]
            known = {c.name for c in client.list_cameras()}
            missing = [n for n in names if n not in known]
            if missing:
                print(f"mss control: no camera {', '.join(map(repr, missing))}; cameras: {', '.join(sorted(known)) or 'none'}", file=sys.stderr)
                return 1
            return controller.run(client, names)

    return _exit_code("control", body)


def insert(args) -> int:
    from mss_client.gui import inserter

    def body() -> int:
        size = re.fullmatch(r"(\d+)[x×](\d+)", args.size.strip())
        if size is None:
            raise ValueError(f"--size {args.size!r}: give the new cameras' image size as WxH, e.g. 640x480")
        require_windows()
        with _client(args) as client:
            return inserter.run(client, map_width_px=args.map_width, cut_height_m=args.cut_height,
                                camera_size_px=(int(size[1]), int(size[2])), fps=args.fps)

    return _exit_code("insert", body)
