"""The server's camera registry and settings on disk, so a restart (even after SIGKILL) loses
no camera.

What is kept: every user camera with all its parameters, pose, PTZ targets, limits and
presets and its owner (the client id, which a client keeps across reconnects: a digest of
its socket identity's base, mss_server/access.py); for scene cameras, what clients changed (parameters, pose, presets); the
mode and real-time factor. What is not: the world (it starts again from its initial state,
so ``tick`` and every camera's ``seq`` start again at 0 — a seq lower than the last one seen
means the server restarted), frame buffers, and waiting frame requests (a waiting client
resends its request to the new server and waits again). Kept: each client's last answer, so
a request the old server carried out but whose reply was lost in the kill is answered again
when the client resends it, not carried out twice.

Writes are atomic: a temporary file in the same folder, then ``os.replace`` — a kill at any
moment leaves the old state or the new one, never half of one. A killed process loses nothing
the kernel already has; ``fsync`` (``mss serve --state-fsync``) also survives a power failure
or a kernel crash, at about ten times the cost of a write (docs/reliability.md), which the
request that made the change pays.

A state file that cannot be written refuses the start (:class:`StateFileError`); a write that
fails later leaves the change standing in memory, is reported (``status.state_error`` and a
``server/`` notice, see the service) and retried until one succeeds.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mss_client import protocol as p
from mss_server.access import client_id_of
from mss_server.cameras import Camera, CameraError

if TYPE_CHECKING:
    from mss_server.service import Service

log = logging.getLogger(__name__)

# 2: client ids are digests of the socket identity (1: its hex, which told anyone who listed
# cameras an identity to copy); a format 1 file is read and its ids converted.
FORMAT_VERSION = 2
DEFAULT_FILE_NAME = "mss_state.json"


class StateFileError(ValueError):
    """The state file cannot be written (or read): the server must not start on it."""


class StateStore:
    """One JSON file; ``path`` may name a folder, which then holds ``mss_state.json``."""

    def __init__(self, path: str | os.PathLike, fsync: bool = False) -> None:
        path = Path(path)
        self.path = path / DEFAULT_FILE_NAME if path.is_dir() else path
        self.fsync = fsync
        self.writes = 0

    def load(self) -> dict[str, Any] | None:
        try:
            text = self.path.read_text()
        except (FileNotFoundError, NotADirectoryError):  # no file yet (the write check says if one can be made)
            return None
        except OSError as exc:
            raise StateFileError(f"--state {self.path}: cannot read the state file ({exc.strerror or exc})") from exc
        data = json.loads(text)
        if data.get("format") == 1:
            return _from_format_1(data)
        if data.get("format") != FORMAT_VERSION:
            raise ValueError(f"{self.path}: state format {data.get('format')!r}, this server reads {FORMAT_VERSION} (and 1)")
        return data

    def probe(self) -> None:
        """Cheap early check (before Blender loads): the folder can be made and a temporary file
        created in it, and the path is not a folder; raise :class:`StateFileError` if not."""
        try:
            if self.path.is_dir():
                raise IsADirectoryError(21, "it is a folder")
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(prefix=f".{self.path.name}.", suffix=".probe", dir=self.path.parent):
                pass
        except OSError as exc:
            raise StateFileError(f"--state {self.path}: cannot write the state file ({exc.strerror or exc}): "
                                 "give a file or folder this process may write") from exc

    def check_writable(self, data: dict[str, Any]) -> None:
        """Write ``data`` once, as every later write will (temporary file, rename): raise
        :class:`StateFileError` naming the path and the reason if that fails."""
        try:
            self.save(data)
        except OSError as exc:
            raise StateFileError(f"--state {self.path}: cannot write the state file ({exc.strerror or exc}): "
                                 "give a file or folder this process may write") from exc

    def save(self, data: dict[str, Any]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(data, f, separators=(",", ":"))
                if self.fsync:
                    f.flush()
                    os.fsync(f.fileno())
            os.replace(tmp, self.path)
            if self.fsync:  # the rename itself, too
                dir_fd = os.open(self.path.parent, os.O_RDONLY)
                try:
                    os.fsync(dir_fd)
                finally:
                    os.close(dir_fd)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        self.writes += 1


def _migrated_id(client: str | None) -> str | None:
    """A format 1 client id (the identity in hex, CURVE key first) as the id it has now."""
    if client is None:
        return None
    key, _, identity_hex = client.rpartition(":")
    try:
        return client_id_of(bytes.fromhex(identity_hex), key or None)
    except ValueError:  # not an identity (a test's name): kept as it is
        return client


def _from_format_1(data: dict[str, Any]) -> dict[str, Any]:
    cameras = [{**c, "owner": _migrated_id(c.get("owner")), "charged_to": _migrated_id(c.get("charged_to"))}
               for c in data["cameras"]]
    replies = {_migrated_id(c): r for c, r in data.get("replies", {}).items()}
    return {**data, "format": FORMAT_VERSION, "cameras": cameras, "replies": replies}


def _camera_record(cam: Camera) -> dict[str, Any]:
    return {
        "name": cam.name, "kind": cam.kind, "type": cam.type, "owner": cam.owner, "parent": cam.parent, "mount": cam.mount,
        "params": cam.params.model_dump(), "ptz": cam.ptz.model_dump(),
        "position_m": cam.position_m.tolist(), "pan_deg": cam.pan_deg, "tilt_deg": cam.tilt_deg,
        "target_pan_deg": cam.target_pan_deg, "target_tilt_deg": cam.target_tilt_deg, "target_fov_deg": cam.target_fov_deg,
        "presets": {k: list(v) for k, v in cam.presets.items()},
        "charged_to": cam.charged_to,
    }


def snapshot(service: "Service") -> dict[str, Any]:
    return {
        "format": FORMAT_VERSION,
        "scene": service.spec.name,
        "mode": service.mode,
        "real_time_factor": service.real_time_factor,
        "cameras": [_camera_record(c) for c in service.cameras.values()],
        # Each client's last answer (request id, digest of its bytes, reply): the resend cache.
        "replies": {c: [rid, digest, o.reply.model_dump(mode="json")] for c, (rid, digest, o) in service._last_reply.items()
                    if not o.parts},
    }


def restore(service: "Service", data: dict[str, Any]) -> list[str]:
    """Put a snapshot's cameras and settings into a freshly started service (clock at 0).
    Returns one line per camera that could not come back (e.g. the scene lost its parent)."""
    if data["scene"] != service.spec.name:
        raise ValueError(f"the state file is of scene {data['scene']!r}, this server runs {service.spec.name!r}:"
                         " give another --state file or the same scene")
    service.mode = data["mode"]
    service.real_time_factor = float(data["real_time_factor"])
    problems = []
    for record in data["cameras"]:
        try:
            cam = _rebuild(service, record)
        except (CameraError, KeyError, ValueError) as exc:
            problems.append(f"camera {record.get('name')!r} not restored: {exc}")
            continue
        service.cameras[cam.name] = cam
    from mss_server.service import Outgoing

    for client, (rid, digest, reply) in data.get("replies", {}).items():
        if reply.get("type") in ("frame_done", "frame_reply"):
            continue  # names seqs of the run before: a resent frame request waits for a new instant instead
        try:
            service._last_reply[client] = (rid, digest, Outgoing(client, p.REPLY_ADAPTER.validate_python(reply)))
        except ValueError as exc:  # e.g. written by another version: only a resend would have needed it
            log.warning("client %s's last reply not restored: %s", client, exc)
    for line in problems:
        log.warning(line)
    return problems


def _rebuild(service: "Service", r: dict[str, Any]) -> Camera:
    params = p.CameraParams(**r["params"])
    if r["kind"] == "scene":
        cam = service.cameras.get(r["name"])
        if cam is None or cam.kind != "scene":
            raise KeyError(f"the scene has no camera {r['name']!r} any more")
    else:
        spec = p.CameraSpec(name=r["name"], type=r["type"], parent=r["parent"], mount=r["mount"], ptz=p.PTZLimits(**r["ptz"]),
                            **params.model_dump())
        cam, _ = Camera.from_spec(spec, "user", r["owner"], service.spec, 0.0)
    cam.params = params
    cam.position_m = np.asarray(r["position_m"], dtype=float)
    cam.pan_deg, cam.tilt_deg = float(r["pan_deg"]), float(r["tilt_deg"])
    cam.target_pan_deg, cam.target_tilt_deg, cam.target_fov_deg = (
        float(r["target_pan_deg"]), float(r["target_tilt_deg"]), float(r["target_fov_deg"]))
    cam.presets = {k: tuple(float(x) for x in v) for k, v in r["presets"].items()}
    cam.charged_to = r.get("charged_to")
    cam.reschedule(0.0)
    return cam
