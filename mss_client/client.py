"""The client: control requests over a DEALER socket, frames from the PUB broadcast.

Requests follow ZeroMQ's "Lazy Pirate" pattern: wait for the reply with a timeout; on
silence, close the socket, reconnect (same identity base, new tag) and resend the same request
(the server answers a resent id with the answer it already gave), a bounded number of
times, then raise :class:`~mss_client.errors.TransportError`. The same retries carry a
client across a server restart (its identity base, hence its cameras' ownership, stays).

With ``curve_server_public_key`` and ``curve_client_keys`` both sockets use CURVE
(encryption, and the server admits only known client keys; see mss_client/security.py).

The first request (hello) is tried once: when nothing answers within ``timeout_s`` the
constructor raises :class:`~mss_client.errors.ConnectionFailed` naming the endpoint. A
mistake in a request's fields raises :class:`~mss_client.errors.InvalidArgument` naming the
field before anything is sent.

Ownership: the server knows a client by its socket identity's base (``BASE#TAG``; every
reconnect uses a new TAG). Two clients given the same ``owner_key`` share that base, so
they own the same cameras: ``mss record --owner-key K`` records the cameras a program made
with ``Client(..., owner_key=K)``. Each starts its request ids at a random offset, so their
requests never look like resends of each other's.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import random
import re
import time
import uuid

import zmq
from pydantic import ValidationError

from mss_client import protocol as p
from mss_client.camera import Camera
from mss_client.decoding import Frame, Map, decode_frame, decode_map
from mss_client.errors import ConnectionFailed, InvalidArgument, InvalidEndpoint, ServerError, TransportError, error_for
from mss_client.security import KeyPair, configure_client, load_key_pair, load_public_key


def _substitute_host(endpoint: str, control_endpoint: str) -> str:
    """Reach the publisher on the host we reached the control socket on."""
    if not (endpoint.startswith("tcp://") and control_endpoint.startswith("tcp://")):
        return endpoint
    host = control_endpoint[6:].rpartition(":")[0]
    port = endpoint[6:].rpartition(":")[2]
    return f"tcp://{host}:{port}"


_ENDPOINT = re.compile(r"^(tcp://(\[[^\]]+\]|[^:/\s]+):(\d{1,5})|ipc://\S+|inproc://\S+)$")


def check_endpoint(endpoint: str) -> str:
    """``endpoint`` if ZeroMQ can connect to it (``tcp://HOST:PORT``, ``ipc://PATH``,
    ``inproc://NAME``), else :class:`InvalidEndpoint` saying what it should look like."""
    m = _ENDPOINT.match(endpoint) if isinstance(endpoint, str) else None
    if m is None or (m.group(3) is not None and not 0 < int(m.group(3)) < 65536):
        hint = f" (did you mean tcp://{endpoint}?)" if isinstance(endpoint, str) and re.fullmatch(r"[^:/\s]+:\d+", endpoint) else ""
        raise InvalidEndpoint(f"endpoint {endpoint!r} is not tcp://HOST:PORT, ipc://PATH or inproc://NAME{hint}", field="endpoint")
    return endpoint


def build(model, **fields):
    """``model(**fields)``, a pydantic error turned into :class:`InvalidArgument` naming the field."""
    try:
        return model(**fields)
    except ValidationError as exc:
        raise invalid_argument(exc, model.__name__) from exc


def invalid_argument(exc: ValidationError, what: str) -> InvalidArgument:
    details = exc.errors(include_url=False, include_input=False)
    problems = []
    for d in details[:5]:
        loc = ".".join(str(x) for x in d.get("loc", ()))
        problems.append(f"{loc}: {d.get('msg')}" if loc else str(d.get("msg")))
    more = f" (+{len(details) - 5} more)" if len(details) > 5 else ""
    field = ".".join(str(x) for x in details[0].get("loc", ())) if details else None
    return InvalidArgument(f"invalid {what}: " + "; ".join(problems) + more, field=field or None,
                           details=json.loads(json.dumps(details, default=str)))


class Subscriber:
    """Frames of some cameras, as they are broadcast. A gap in ``seq`` is a lost frame."""

    def __init__(self, context: zmq.Context, endpoint: str, cameras: list[str], curve: tuple[bytes, KeyPair] | None = None) -> None:
        self.endpoint = endpoint
        self.cameras = list(cameras)
        self.events: list[dict] = []  # server/ messages other than goodbye, e.g. {"type": "render_error", ...}
        self._socket = context.socket(zmq.SUB)
        self._socket.setsockopt(zmq.LINGER, 0)
        if curve is not None:
            configure_client(self._socket, *curve)
        self._socket.setsockopt(zmq.RCVHWM, 256)
        for name in cameras:
            self._socket.setsockopt(zmq.SUBSCRIBE, p.frame_topic(name))
        self._socket.setsockopt(zmq.SUBSCRIBE, b"server/")
        self._socket.connect(endpoint)
        self.server_gone = False

    def recv(self, timeout_s: float = 5.0) -> Frame | None:
        """The next frame, or None after ``timeout_s`` (or once the server said goodbye)."""
        deadline = time.monotonic() + timeout_s
        while not self.server_gone:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not self._socket.poll(remaining * 1000.0):
                return None
            message = self._socket.recv_multipart(copy=False)
            topic = message[0].bytes
            if topic == b"server/":
                event = json.loads(message[1].bytes)
                self.server_gone = event.get("type") == "server_goodbye"
                if not self.server_gone:
                    self.events = [*self.events[-99:], event]
                continue
            header = p.FrameHeader.model_validate_json(message[1].bytes)
            return decode_frame(header, [m.buffer for m in message[2:]])
        return None

    def close(self) -> None:
        self._socket.close(linger=0)


class Client:
    def __init__(self, endpoint: str = "tcp://127.0.0.1:5555", *, name: str = "", timeout_s: float = 5.0,
                 retries: int = 3, context: zmq.Context | None = None,
                 curve_server_public_key: bytes | str | None = None, curve_client_keys: KeyPair | str | None = None,
                 owner_key: str | None = None, goodbye_on_close: bool = True) -> None:
        check_endpoint(endpoint)
        if (curve_server_public_key is None) != (curve_client_keys is None):
            raise InvalidArgument("CURVE needs both curve_server_public_key and curve_client_keys",
                                  field="curve_client_keys" if curve_client_keys is None else "curve_server_public_key")
        if owner_key is not None and not owner_key:
            raise InvalidArgument("owner_key must not be empty", field="owner_key")
        self._curve = None
        if curve_server_public_key is not None:
            self._curve = (load_public_key(curve_server_public_key), load_key_pair(curve_client_keys))
        self.endpoint = endpoint
        self.timeout_s = timeout_s
        self.retries = retries
        # The process's shared context unless one is given: a Client that is never closed must
        # not leave its own Context to the garbage collector, whose term() can then hang for
        # ever (weak references to the sockets are cleared first, so they are never closed).
        self.context = context or zmq.Context.instance()
        # BASE#TAG: the server's client id (ownership, resends) comes from BASE, which is never
        # shown to anyone; TAG changes on every reconnect, so a retry never waits for the server
        # to let go of the old connection (it hands no live identity over).
        self._connections = itertools.count()
        if owner_key is None:
            self._identity_base = b"mss-" + uuid.uuid4().hex.encode()
            self._ids = itertools.count(1)
        else:  # shared with other clients of the same key: ids that cannot meet theirs
            self._identity_base = b"mss-key-" + hashlib.blake2b(owner_key.encode(), digest_size=16).hexdigest().encode()
            self._ids = itertools.count(random.SystemRandom().randrange(1, 2**52))
            self._connections = itertools.count(random.SystemRandom().randrange(2**40))  # tags of its own
        self.goodbye_on_close = goodbye_on_close
        self.reconnects = 0  # Lazy Pirate retries so far
        self.stale_replies = 0  # replies to an abandoned try, discarded
        self._socket = self._connect()
        self._subscribers: list[Subscriber] = []
        self.last_notes: list[str] = []
        try:
            self.server: p.HelloReply = self.call(build(p.Hello, id=0, client_name=name), retries=0)[0]
        except TransportError as exc:
            self._socket.close(linger=0)
            raise ConnectionFailed(f"no MSS server answered at {endpoint} within {timeout_s:g} s: check that `mss serve` runs "
                                   "there and the host and port (the control port, e.g. --bind tcp://HOST:5555)") from exc
        self.publish_endpoint = _substitute_host(self.server.publish_endpoint, endpoint)

    # -- transport -----------------------------------------------------------------------------
    def _connect(self) -> zmq.Socket:
        sock = self.context.socket(zmq.DEALER)
        sock.setsockopt(zmq.IDENTITY, self._identity_base + b"#%d" % next(self._connections))
        sock.setsockopt(zmq.LINGER, 0)
        if self._curve is not None:
            configure_client(sock, *self._curve)
        try:
            sock.connect(self.endpoint)
        except zmq.ZMQError as exc:
            sock.close(linger=0)
            raise InvalidEndpoint(f"cannot connect to {self.endpoint!r}: {exc}", field="endpoint") from exc
        return sock

    def call(self, request: p.Request, timeout_s: float | None = None, retries: int | None = None) -> tuple[p.Reply, list]:
        """Send a request, return (reply, binary parts); raise the matching ServerError for an
        error reply and TransportError when the server stays silent."""
        request = request.model_copy(update={"id": next(self._ids)})
        payload = request.model_dump_json().encode()
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        retries = self.retries if retries is None else retries
        for attempt in range(retries + 1):
            if attempt:
                self.reconnects += 1
            self._socket.send(payload)
            deadline = time.monotonic() + timeout_s
            while (remaining := deadline - time.monotonic()) > 0 and self._socket.poll(remaining * 1000.0):
                frames = self._socket.recv_multipart(copy=False)
                try:
                    reply = p.REPLY_ADAPTER.validate_json(frames[0].bytes)
                except ValidationError as exc:
                    raise TransportError(f"{self.endpoint} answered {request.type} with something that is not an MSS reply:"
                                         " is this the server's control port?") from exc
                if reply.id != request.id:
                    self.stale_replies += 1
                    continue  # a late answer to an earlier, abandoned try
                if isinstance(reply, p.ErrorReply):
                    raise error_for(reply.code, reply.message, reply.details)
                return reply, [f.buffer for f in frames[1:]]
            self._socket.close(linger=0)
            self._socket = self._connect()
        raise TransportError(f"no reply from {self.endpoint} to {request.type} after {retries + 1} tries of {timeout_s:g} s:"
                             " check that the server still runs there (host and port) and is not stuck")

    # -- requests ------------------------------------------------------------------------------
    def create_camera(self, name: str, **fields) -> Camera:
        """Create a user camera (owned by this client; deleted when it says goodbye). The
        fields are those of :class:`~mss_client.protocol.CameraSpec`."""
        return self.create_from_spec(build(p.CameraSpec, name=name, **fields))

    def create_from_spec(self, spec: p.CameraSpec) -> Camera:
        reply, _ = self.call(p.CreateCamera(id=0, camera=spec))
        self.last_notes = reply.notes
        cam = Camera(self, reply.camera)
        cam.notes = list(reply.notes)  # e.g. "fps 60 is above 30: set to 30", on the camera it concerns
        return cam

    def create_rig(self, rig) -> list[Camera]:
        """Create every camera of a rig (a file path or a list of CameraSpec) in one call:
        all of them, or — when one is refused — none (those already made are deleted)."""
        from mss_client.rig import load_rig

        specs = load_rig(rig) if not isinstance(rig, list) else rig
        made: list[Camera] = []
        try:
            for spec in specs:
                made.append(self.create_from_spec(spec))
        except Exception:
            for cam in made:
                try:
                    cam.delete()
                except (TransportError, ServerError):
                    pass
            raise
        return made

    def camera(self, name: str) -> Camera:
        """A handle on an existing camera (a scene camera, or one created earlier)."""
        return Camera(self, self.get_camera(name))

    def delete_camera(self, name: str) -> None:
        self.call(p.DeleteCamera(id=0, name=name))

    def list_cameras(self) -> list[p.CameraInfo]:
        return self.call(p.ListCameras(id=0))[0].cameras

    def get_camera(self, name: str) -> p.CameraInfo:
        return self._camera_state(p.GetCamera(id=0, name=name))

    def _camera_state(self, request: p.Request) -> p.CameraInfo:
        reply, _ = self.call(request)
        self.last_notes = reply.notes  # adjustments the server made, e.g. a clipped tilt
        return reply.camera

    def set_camera(self, name: str, **changes) -> p.CameraInfo:
        return self._camera_state(p.SetCamera(id=0, name=name, changes=build(p.CameraChanges, **changes)))

    def move_camera(self, name: str, position_m, relative: bool = False) -> p.CameraInfo:
        return self._camera_state(build(p.MoveCamera, id=0, name=name, position_m=tuple(position_m), relative=relative))

    def rotate_camera(self, name: str, pan_deg: float = 0.0, tilt_deg: float = 0.0, relative: bool = False) -> p.CameraInfo:
        return self._camera_state(build(p.RotateCamera, id=0, name=name, pan_deg=pan_deg, tilt_deg=tilt_deg, relative=relative))

    def zoom_camera(self, name: str, fov_deg: float, relative: bool = False) -> p.CameraInfo:
        return self._camera_state(build(p.ZoomCamera, id=0, name=name, fov_deg=fov_deg, relative=relative))

    def save_preset(self, name: str, preset: str) -> p.CameraInfo:
        return self._camera_state(build(p.SavePreset, id=0, name=name, preset=preset))

    def goto_preset(self, name: str, preset: str) -> p.CameraInfo:
        return self._camera_state(build(p.GotoPreset, id=0, name=name, preset=preset))

    def set_mode(self, mode: p.Mode, real_time_factor: float | None = None) -> p.ModeSet:
        return self.call(build(p.SetMode, id=0, mode=mode, real_time_factor=real_time_factor))[0]

    def request_frame(self, timeout_s: float = 60.0) -> p.FrameDone:
        """On demand: advance the world one capture instant; returns when its frames are out."""
        return self.call(p.RequestFrame(id=0), timeout_s=timeout_s)[0]

    def step(self, timeout_s: float = 60.0) -> p.FrameDone:
        """On demand: advance the world by one capture instant (the seed's frame-on-demand step)."""
        return self.request_frame(timeout_s)

    def get_frame(self, name: str, seq: int | None = None) -> Frame:
        reply, parts = self.call(build(p.GetFrame, id=0, name=name, seq=seq))
        return decode_frame(reply.header, parts)

    def get_map(self, width_px: int = 512, height_px: int | None = None, passes=("rgb", "semantic"), margin_m: float = 2.0,
                cut_height_m: float | None = None, timeout_s: float = 60.0) -> Map:
        """The scene seen from straight above, north up, with its pixel↔world grid (``Map.grid``)."""
        reply, parts = self.call(build(p.GetMap, id=0, width_px=width_px, height_px=height_px, passes=list(passes), margin_m=margin_m,
                                       cut_height_m=cut_height_m), timeout_s=timeout_s)
        return decode_map(reply, parts)

    def status(self) -> p.Status:
        return self.call(p.GetStatus(id=0))[0]

    def subscribe(self, *cameras: str) -> Subscriber:
        sub = Subscriber(self.context, self.publish_endpoint, list(cameras), curve=self._curve)
        self._subscribers.append(sub)
        return sub

    def next_frames(self, subscriber: Subscriber, timeout_s: float = 60.0) -> dict[str, Frame]:
        """On demand, losing nothing: request the next instant, then take its frames from the
        broadcast, fetching any the broadcast missed from the cameras' buffers."""
        done = self.request_frame(timeout_s)
        self.last_frame_done = done  # the instant's tick, time and world events
        wanted = {(f.camera, f.seq) for f in done.frames if f.camera in subscriber.cameras}
        got: dict[str, Frame] = {}
        deadline = time.monotonic() + 1.0
        while len(got) < len(wanted) and (remaining := deadline - time.monotonic()) > 0:
            frame = subscriber.recv(remaining)
            if frame is None:
                break
            if (frame.header.camera, frame.header.seq) in wanted:
                got[frame.header.camera] = frame
        for camera, seq in wanted:
            if camera not in got:
                got[camera] = self.get_frame(camera, seq)
        return got

    def close(self) -> None:
        """Say goodbye (the server deletes this client's cameras; not with ``goodbye_on_close``
        False, e.g. a client sharing another's ``owner_key``) and close the sockets."""
        if self.goodbye_on_close:
            try:
                self.call(p.Goodbye(id=0), timeout_s=min(self.timeout_s, 2.0))
            except (TransportError, ServerError):
                pass
        for sub in self._subscribers:
            sub.close()
        self._socket.close(linger=0)

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
