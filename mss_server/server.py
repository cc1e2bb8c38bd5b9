"""The ZeroMQ server: moves bytes between sockets and the service. Owns bpy (main thread).

ROUTER socket for control (one reply per request, matched by id), PUB socket for frames
(fed by the publisher thread). Stops on SIGINT/SIGTERM or :meth:`Server.stop`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import logging
import signal
import socket
import threading
import time

import zmq

import mss_client
from mss_client import protocol as p
from mss_server.access import client_id_of
from mss_server.publisher import Publisher
from mss_server.renderer import Renderer
from mss_server.security import CurveServer
from mss_server.service import Outgoing, Service, ServiceSettings
from mss_server.service import _best_effort_id as best_effort_id
from scenes.spec import SceneSpec

log = logging.getLogger(__name__)

MAX_REQUEST_BYTES = 1 << 20
_POLL_MAX_S = 0.05
_CLOSE_LINGER_MS = 500
# ZMTP heartbeats: a connection whose peer answers nothing for this long is closed, so a dead
# (half-open) connection does not hold a fixed socket identity for ever.
_HEARTBEAT_IVL_MS = 2_000
_HEARTBEAT_TIMEOUT_MS = 10_000
RELEASE_MEMORY_EVERY_S = 30.0


def release_free_memory() -> bool:
    """Give the C heap's free pages back to the system (glibc ``malloc_trim``); False where
    there is no glibc. Renders allocate and free large buffers (Blender's render result,
    read-back files, label maps); glibc keeps what was freed for reuse, which shows as slowly
    growing resident memory under camera churn although the memory in use stays flat
    (docs/reliability.md, benchmarks/churn.py). A trim takes a few milliseconds."""
    global _malloc_trim
    if _malloc_trim is None:
        name = ctypes.util.find_library("c")
        libc = ctypes.CDLL(name) if name else None
        _malloc_trim = getattr(libc, "malloc_trim", False)
    if not _malloc_trim:
        return False
    _malloc_trim(0)
    return True


_malloc_trim = None



def default_publish_endpoint(bind: str) -> str:
    """tcp://host:N → tcp://host:N+1; ipc://path → ipc://path.pub."""
    if bind.startswith("tcp://"):
        host, _, port = bind[6:].rpartition(":")
        return f"tcp://{host}:{'*' if port == '*' else int(port) + 1}"
    return bind + ".pub"


def announced_endpoint(endpoint: str) -> str:
    """What clients should connect to: a wildcard bind is announced with this host's name
    (clients also substitute the host they reached the control socket on)."""
    if endpoint.startswith("tcp://"):
        host, _, port = endpoint[6:].rpartition(":")
        if host in ("*", "0.0.0.0", "[::]", "::"):
            return f"tcp://{socket.gethostname()}:{port}"
    return endpoint


class Server:
    def __init__(self, spec: SceneSpec, renderer: Renderer, bind: str, publish: str | None = None,
                 settings: ServiceSettings | None = None, curve: tuple[str, str] | None = None) -> None:
        """``curve``: (the server's .key_secret file, a folder of allowed client .key files)
        turns on CURVE encryption and client authentication on both sockets."""
        self.context = zmq.Context()
        self.curve = self.router = self.publisher = None
        try:
            self._open(spec, renderer, bind, publish, settings, curve)
        except BaseException:  # a port taken, a bad key or state file: leave no thread or socket behind
            self._close_transport(linger_ms=0)
            raise
        self._stop = threading.Event()
        self._closed = False
        self._identities: dict[str, bytes] = {}  # client id → the socket identity it last used
        self._holders: dict[bytes, str] = {}  # socket identity → the client id that last used it

    def _open(self, spec, renderer, bind, publish, settings, curve) -> None:
        if curve is not None:
            self.curve = CurveServer(self.context, *curve)
        self.router = self.context.socket(zmq.ROUTER)
        self.router.setsockopt(zmq.LINGER, 0)
        self.router.setsockopt(zmq.ROUTER_MANDATORY, 0)
        # No handover: a second connection with an identity in use is ignored, so nobody can cut
        # a live client off by copying its identity. A Lazy Pirate retry needs no handover: its
        # old socket is closed, and the Python Client also reconnects under a new identity tag
        # (client_id_of); a dead connection's identity is freed by the heartbeat timeout.
        self.router.setsockopt(zmq.ROUTER_HANDOVER, 0)
        self.router.setsockopt(zmq.HEARTBEAT_IVL, _HEARTBEAT_IVL_MS)
        self.router.setsockopt(zmq.HEARTBEAT_TIMEOUT, _HEARTBEAT_TIMEOUT_MS)
        if self.curve is not None:
            self.curve.configure(self.router)
        self.router.bind(bind)
        self.bind = self.router.getsockopt_string(zmq.LAST_ENDPOINT)
        self.publisher = Publisher(self.context, publish or default_publish_endpoint(bind),
                                   configure=self.curve.configure if self.curve is not None else None)
        self.publish_endpoint = self.publisher.endpoint
        settings = settings or ServiceSettings()
        settings.publish_endpoint = announced_endpoint(self.publish_endpoint)
        settings.server_version = mss_client.__version__
        self.renderer = renderer
        self.service = Service(spec, renderer, self.publisher, settings, time.monotonic())

    def _close_transport(self, linger_ms: int) -> None:
        if self.publisher is not None:
            self.publisher.close()
        if self.router is not None:
            self.router.close(linger=linger_ms)
        if self.curve is not None:
            self.curve.close()
        self.context.term()

    def stop(self, *_signal_args) -> None:
        self._stop.set()

    def install_signal_handlers(self) -> None:
        signal.signal(signal.SIGINT, self.stop)
        signal.signal(signal.SIGTERM, self.stop)

    def _send(self, outgoing: list[Outgoing]) -> None:
        if any(isinstance(o.reply, p.FrameDone) for o in outgoing):
            self.publisher.flush()  # a client told "frame done" must find it published and buffered
        for o in outgoing:
            identity = self._identities.get(o.client)
            if identity is None or self._holders.get(identity) != o.client:
                continue  # gone, or its identity is now used under another CURVE key: never to them
            self.router.send_multipart([identity, o.reply.model_dump_json().encode(), *o.parts], copy=False)

    def _client_id(self, identity: bytes, curve_key: str | None = None) -> str:
        """See :func:`client_id_of`. Without CURVE a client chooses its identity, so ownership
        guards against mistakes, not malice; with CURVE the id carries the authenticated key,
        so a client cannot pass for another by copying its identity, and the replies of one
        key never go to a connection of another that took the identity over."""
        cid = client_id_of(identity, curve_key)
        self._identities[cid] = identity
        self._holders[identity] = cid
        return cid

    def _receive(self) -> None:
        """Handle the requests waiting (at most 100, so a flood cannot starve rendering); the
        state file is written once for all of them, before any of their answers leaves."""
        outgoing: list[Outgoing] = []
        for _ in range(100):
            try:
                parts = self.router.recv_multipart(zmq.NOBLOCK, copy=False)
            except zmq.Again:
                break
            frames = [f.bytes for f in parts]
            client = self._client_id(frames[0], parts[0].get("User-Id") if self.curve is not None else None)
            body = frames[1:]
            now = time.monotonic()
            if len(body) != 1 or len(body[0]) > MAX_REQUEST_BYTES:
                why = (f"a request is one frame of JSON, got {len(body)} frames" if len(body) != 1
                       else f"request of {len(body[0])} bytes exceeds {MAX_REQUEST_BYTES}")
                outgoing.append(Outgoing(client, p.ErrorReply(id=None, code="bad_request", message=why)))
                continue
            outgoing += self.service.handle(client, body[0], now, save_state=False)
        self.service.save_state()
        self._send(outgoing)

    def serve_forever(self) -> None:
        poller = zmq.Poller()
        poller.register(self.router, zmq.POLLIN)
        release_at = time.monotonic() + RELEASE_MEMORY_EVERY_S
        log.info("serving %s on %s, frames on %s", self.service.spec.name, self.bind, self.publish_endpoint)
        try:
            while not self._stop.is_set():
                wait = self.service.seconds_until_due(time.monotonic())
                wait = _POLL_MAX_S if wait is None else min(wait, _POLL_MAX_S)
                if dict(poller.poll(wait * 1000.0)).get(self.router):
                    self._receive()
                self._send(self.service.poll(time.monotonic()))
                if time.monotonic() >= release_at:
                    release_free_memory()
                    release_at = time.monotonic() + RELEASE_MEMORY_EVERY_S
                if len(self._identities) > len(self.service.clients) + 256:  # forgotten clients
                    self._identities = {c: i for c, i in self._identities.items() if c in self.service.clients}
                    self._holders = {i: c for i, c in self._holders.items() if c in self.service.clients}
        finally:
            self.close()

    def _refuse_unread(self) -> list[Outgoing]:
        """Requests that arrived while the server was stopping: each gets `shutting_down`."""
        out = []
        for _ in range(10_000):
            try:
                parts = self.router.recv_multipart(zmq.NOBLOCK, copy=False)
            except zmq.Again:
                break
            client = self._client_id(parts[0].bytes, parts[0].get("User-Id") if self.curve is not None else None)
            request_id = best_effort_id(parts[1].bytes) if len(parts) == 2 else None
            out.append(Outgoing(client, p.ErrorReply(id=request_id, code="shutting_down", message="the server is shutting down")))
        return out

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._send(self._refuse_unread())
            self._send(self.service.shutdown())
            self.publisher.announce(json.dumps({"type": "server_goodbye", "reason": "shutting down"}).encode())
            self.publisher.flush()
        finally:
            self._close_transport(linger_ms=_CLOSE_LINGER_MS)  # time for the last answers to leave
            self.service.close()
            self.renderer.close()
