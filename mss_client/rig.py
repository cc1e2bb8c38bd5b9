"""A camera rig in a TOML file (the original's PropertyFileReader): every camera with all
its parameters, created in one call with :meth:`Client.create_rig` or ``--rig FILE``.

    # rig.toml
    [defaults]                 # optional: every camera gets these unless it sets its own
    width_px = 320
    height_px = 240
    fps = 10

    [[camera]]
    name = "gate"
    type = "fixed"
    position_m = [-24, -18, 7]
    look_at_m = [0, 2, 2]

    [[camera]]
    name = "head"
    type = "ptz"
    position_m = [0, -8.5, 6]
    pan_deg = 90
    ptz = { max_pan_dps = 45 }

    [[camera]]
    name = "hall_fisheye"          # a lens, noise, motion blur and rolling shutter (docs/sensor.md)
    position_m = [0, 0, 6]
    tilt_deg = -90
    fov_deg = 170
    lens_model = "fisheye"
    dist_coeffs = [0.02, -0.01, 0.0, 0.0]
    sensor = { exposure_s = 0.02, iso = 1600, auto_exposure = true }
    motion_blur = { shutter_s = 0.02, subframes = 4 }
    rolling_shutter = { readout_s = 0.03, bands = 12 }

The fields are those of :class:`mss_client.protocol.CameraSpec` (docs/protocol.md). An
error names the file, the line and the field.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from pydantic import ValidationError

from mss_client.errors import MSSError
from mss_client.protocol import CameraSpec

_TOP_KEYS = {"defaults", "camera"}


class RigError(MSSError, ValueError):
    """A rig file that cannot be used; the message says where and why."""


def load_rig(path: str | Path) -> list[CameraSpec]:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RigError(f"{path}: cannot read the rig file: {exc.strerror or exc}") from exc
    return parse_rig(text, str(path))


def parse_rig(text: str, source: str = "<rig>") -> list[CameraSpec]:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # its message carries "(at line L, column C)"
        line = re.search(r"line (\d+)", str(exc))
        raise RigError(f"{source}:{line.group(1) if line else '?'}: not valid TOML: {exc}") from exc
    lines = text.splitlines()
    unknown = set(data) - _TOP_KEYS
    if unknown:
        key = sorted(unknown)[0]
        raise RigError(f"{source}:{_find_line(lines, 0, len(lines), key)}: unknown top-level key {key!r}; "
                       f"a rig has [defaults] and [[camera]] tables")
    defaults = data.get("defaults", {})
    cameras = data.get("camera", [])
    if not isinstance(defaults, dict) or not isinstance(cameras, list):
        raise RigError(f"{source}: [defaults] must be a table and the cameras [[camera]] tables")
    if not cameras:
        raise RigError(f"{source}: no cameras: add a [[camera]] table with at least a name")
    blocks = _camera_blocks(lines)
    specs, names = [], {}
    for index, fields in enumerate(cameras):
        start, end = blocks[index] if index < len(blocks) else (0, len(lines))
        try:
            spec = CameraSpec(**(defaults | fields))
        except ValidationError as exc:
            err = exc.errors(include_url=False)[0]
            lens = not err["loc"] and "distortion" in err["msg"]  # the lens check spans fields: point at the coefficients
            field = ".".join(str(x) for x in err["loc"]) or ("dist_coeffs" if lens else "?")
            key = str(err["loc"][-1]) if err["loc"] else ("dist_coeffs" if lens else "")
            where = _find_line(lines, start, end, key) if key in fields or _nested_in(fields, err["loc"]) else None
            if where is None and key in defaults:
                d0, d1 = _table_block(lines, "defaults")
                where = _find_line(lines, d0, d1, key)
            label = f"camera {fields.get('name')!r}" if isinstance(fields.get("name"), str) else f"camera #{index + 1}"
            raise RigError(f"{source}:{where or start + 1}: {label}, field {field}: {err['msg']}") from exc
        if spec.name in names:
            raise RigError(f"{source}:{_find_line(lines, start, end, 'name') or start + 1}: camera name {spec.name!r} repeats (first at line {names[spec.name]}); names are unique")
        names[spec.name] = start + 1
        specs.append(spec)
    return specs


def _nested_in(fields: dict, loc: tuple) -> bool:
    return bool(loc) and str(loc[0]) in fields


def _camera_blocks(lines: list[str]) -> list[tuple[int, int]]:
    """(first, end) line indices of each [[camera]] table, sub-tables included."""
    starts = [i for i, line in enumerate(lines) if re.match(r"\s*\[\[\s*camera\s*\]\]", line)]
    blocks = []
    for n, start in enumerate(starts):
        end = starts[n + 1] if n + 1 < len(starts) else len(lines)
        for i in range(start + 1, end):  # another top-level table ends the block
            if re.match(r"\s*\[(?!\[?\s*camera[\].])", lines[i]):
                end = i
                break
        blocks.append((start, end))
    return blocks


def _table_block(lines: list[str], name: str) -> tuple[int, int]:
    for i, line in enumerate(lines):
        if re.match(rf"\s*\[\s*{name}\s*\]", line):
            end = next((j for j in range(i + 1, len(lines)) if re.match(r"\s*\[", lines[j])), len(lines))
            return i, end
    return 0, 0


def _find_line(lines: list[str], start: int, end: int, key: str) -> int | None:
    """1-based number of the line in [start, end) that sets ``key`` (also inside an inline table)."""
    pattern = re.compile(rf"(^|[\s{{,]){re.escape(key)}\s*=")
    for i in range(start, end):
        if pattern.search(lines[i].split("#", 1)[0]):
            return i + 1
    return None
