"""Who may do what to which camera, and how much each client may use. Pure: no sockets.

Ownership: a user camera belongs to the client that created it (``Camera.owner``, the
client id). Only its owner may change, steer or delete it, unless the server was started
with ``allow_foreign_control``. Scene cameras belong to the scene, not to a client: any
client may start, stop, steer and reconfigure them (the seed's CameraScene is shared by
everyone who connects), and none may delete them. A user camera whose client went silent
for long and was forgotten (no goodbye: killed, say) is an orphan (owner None): any client
may take it over by changing or deleting it.

Quotas, per client: at most ``max_cameras`` user cameras, and at most ``max_pixel_rate``
pixels per second (width × height × fps) summed over the streaming cameras it pays for: its
own user cameras (whoever changed them), and the scene cameras it started or last changed
while streaming (``Camera.charged_to``). A request that would go over a limit fails with
``quota_exceeded`` and changes nothing; the message names the limit, the use and what to do.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Iterable

from mss_client.protocol import CameraParams
from mss_server.cameras import Camera, CameraError

DEFAULT_MAX_CAMERAS = 32
# Eight 1080p cameras at 30 fps: far beyond what one CPU render server delivers, so the
# default only stops runaway clients; operators sharing a server set it lower.
DEFAULT_MAX_PIXEL_RATE = 8 * 1920 * 1080 * 30


def client_id_of(identity: bytes, curve_key: str | None = None) -> str:
    """A client's id (camera ``owner``, ``hello_reply.client_id``) from its socket identity:
    a one-way digest, so what anyone may read never tells a socket identity to copy. An
    identity ``BASE#TAG`` counts by its BASE: a client that changes TAG on every reconnect
    (the Python ``Client`` does) keeps its id and never needs the old connection handed over.
    With CURVE the id is prefixed by the client's authenticated public key."""
    stable = identity.rpartition(b"#")[0] or identity
    digest = hashlib.sha256(b"mss client id\0" + stable).hexdigest()[:32]
    return digest if curve_key is None else f"{curve_key}:{digest}"


@dataclass
class AccessPolicy:
    allow_foreign_control: bool = False
    max_cameras: int = DEFAULT_MAX_CAMERAS  # user cameras per client
    max_pixel_rate: float = DEFAULT_MAX_PIXEL_RATE  # pixels per second per client, streaming cameras

    def check_control(self, client: str, cam: Camera, action: str) -> None:
        """Raise ``not_owner`` when ``client`` may not ``action`` (e.g. "delete") ``cam``."""
        if cam.kind == "scene" or cam.owner in (client, None) or self.allow_foreign_control:
            return  # owner None: an orphan, its client left without a goodbye
        raise CameraError(
            "not_owner",
            f"camera {cam.name!r} belongs to client {cam.owner}; only its owner may {action} it"
            " (the server allows it to everyone when started with --allow-foreign-control)",
        )

    def check_new_camera(self, client: str, cameras: Iterable[Camera], params: CameraParams) -> None:
        cameras = list(cameras)
        mine = [c for c in cameras if c.kind == "user" and c.owner == client]
        if len(mine) + 1 > self.max_cameras:
            raise CameraError(
                "quota_exceeded",
                f"client {client} has {len(mine)} cameras, the limit is {self.max_cameras} per client:"
                " delete one first (or start the server with a larger --max-cameras)",
            )
        self._check_rate(client, [c for c in cameras if charged(c, client)], None, params)

    def check_new_params(self, client: str, cam: Camera, cameras: Iterable[Camera], params: CameraParams) -> None:
        """``client`` would give ``cam`` these ``params``: within the pixel rate of whoever pays
        for it (a user camera's owner; for a scene camera, ``client``)?"""
        payer = payer_of(client, cam)
        self._check_rate(payer, [c for c in cameras if charged(c, payer)], cam.name, params)

    def _check_rate(self, owner: str | None, mine: list[Camera], replacing: str | None, params: CameraParams) -> None:
        others = sum(pixel_rate(c.params) for c in mine if c.name != replacing)
        now = sum(pixel_rate(c.params) for c in mine)
        new = pixel_rate(params)
        # Over the limit and more than now: a change that lowers the use always passes (a
        # server restarted with a lower limit must not trap clients above it).
        if others + new > self.max_pixel_rate and others + new > now:
            raise CameraError(
                "quota_exceeded",
                f"client {owner} would stream {(others + new) / 1e6:.2f} Mpx/s ({others / 1e6:.2f} Mpx/s now"
                f" + {new / 1e6:.2f} Mpx/s for {params.width_px}×{params.height_px} at {params.fps:g} fps);"
                f" the limit is {self.max_pixel_rate / 1e6:.2f} Mpx/s per client: lower the size or fps, stop"
                " another camera (streaming=false), or start the server with a larger --max-pixel-rate",
            )


def payer_of(client: str, cam: Camera) -> str | None:
    """Who pays for ``cam``'s stream after ``client`` changes it."""
    return cam.owner if cam.kind == "user" else client


def charged(cam: Camera, client: str | None) -> bool:
    return cam.owner == client if cam.kind == "user" else cam.charged_to == client


def pixel_rate(params: CameraParams) -> float:
    """Pixels per second a camera asks for (0 when it is not streaming)."""
    return params.width_px * params.height_px * params.fps if params.streaming else 0.0
