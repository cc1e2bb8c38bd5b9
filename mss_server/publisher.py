"""Encoding and broadcasting frames off the bpy thread.

The render loop hands each frame to :meth:`Publisher.submit` and goes on rendering; a
thread encodes it, stores it in the camera's ring buffer and sends it on the PUB socket,
which that thread alone owns (ZeroMQ sockets are not thread-safe).

Nothing downstream can stall rendering: the queue to the thread is bounded and a frame that
finds it full is dropped and counted for its camera (``dropped_frames``, reported in
`status`); the PUB socket's high-water mark is bounded too, and ZeroMQ drops what a slow
subscriber cannot take (that subscriber sees a gap in ``seq``; the others get everything).
"""

from __future__ import annotations

import collections
import logging
import queue
import threading
from typing import Callable

import zmq

from mss_client.protocol import CameraParams, FrameHeader, frame_topic
from mss_server.frames import FrameBuffer, encode_frame
from mss_server.renderer import RenderOutput

log = logging.getLogger(__name__)

SERVER_TOPIC = b"server/"
SNDHWM_MESSAGES = 64  # per subscriber
_CLOSE_LINGER_MS = 1000  # time for the goodbye to leave at close


class Publisher:
    def __init__(self, context: zmq.Context | None, endpoint: str | None, queue_size: int = 64, threaded: bool = True,
                 configure: Callable[[zmq.Socket], None] | None = None) -> None:
        """With ``endpoint`` None nothing is sent (frames are only encoded and buffered);
        with ``threaded`` False everything happens inside :meth:`submit` (tests).
        ``configure`` sets options on the PUB socket before it binds (e.g. CURVE)."""
        self.buffer = FrameBuffer()
        self.sent = 0
        self._configure = configure
        self._dropped: collections.Counter = collections.Counter()  # per camera; written by the submitting thread only
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._context, self._endpoint = context, endpoint
        self.endpoint = endpoint
        self._socket = None
        self._thread = None
        if threaded:
            ready, self._error = threading.Event(), None
            self._thread = threading.Thread(target=self._run, args=(ready,), name="mss-publisher", daemon=True)
            self._thread.start()
            ready.wait()
            if self._error is not None:
                raise self._error
        elif endpoint is not None:
            self._socket = self._open()

    def _open(self):
        sock = self._context.socket(zmq.PUB)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.SNDHWM, SNDHWM_MESSAGES)  # a slow subscriber loses frames (seq shows gaps), never stalls us
        try:
            if self._configure is not None:
                self._configure(sock)
            sock.bind(self._endpoint)
        except BaseException:  # an open socket would block the context's term()
            sock.close(linger=0)
            raise
        self.endpoint = sock.getsockopt_string(zmq.LAST_ENDPOINT)  # the real port when bound to *
        return sock

    def _run(self, ready: threading.Event) -> None:
        try:
            if self._endpoint is not None:
                self._socket = self._open()
        except Exception as exc:  # surfaced to the constructor
            self._error = exc
            ready.set()
            return
        ready.set()
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                if item[0] == "raw":
                    self._send(item[1])
                elif item[0] == "drop":
                    self.buffer.drop(item[1])
                else:
                    self._publish(*item[1:])
            except Exception:
                log.exception("publishing failed")
            finally:
                self._queue.task_done()

    def _send(self, message: list) -> None:
        if self._socket is not None:
            self._socket.send_multipart(message, copy=False)

    def _publish(self, header: FrameHeader, out: RenderOutput, params: CameraParams) -> None:
        header, parts = encode_frame(header, out, params)
        self.buffer.put(header, parts, params.buffer_frames)
        self._send([frame_topic(header.camera), header.model_dump_json().encode(), *parts])
        self.sent += 1

    # -- FrameSink -----------------------------------------------------------------------------
    def submit(self, header: FrameHeader, out: RenderOutput, params: CameraParams, block: bool = False) -> None:
        """Queue a frame for encoding and publishing. ``block``: wait for room instead of
        dropping it (on demand there is no wall clock to keep up with, and a frame named in a
        frame_done must be buffered)."""
        if self._thread is None:
            self._publish(header, out, params)
            return
        if block:
            self._queue.put(("frame", header, out, params))
            return
        try:
            self._queue.put_nowait(("frame", header, out, params))
        except queue.Full:  # encoding or sending fell behind: drop this frame, never block rendering
            self._dropped[header.camera] += 1
            if self._dropped[header.camera] in (1, 10, 100) or self._dropped[header.camera] % 1000 == 0:
                log.warning("publisher queue full: dropped frame %d of camera %s (%d dropped so far)",
                            header.seq, header.camera, self._dropped[header.camera])

    def dropped_frames(self, camera: str) -> int:
        """Frames of ``camera`` dropped because the publisher's queue was full."""
        return self._dropped.get(camera, 0)

    def get(self, camera: str, seq: int | None):
        return self.buffer.get(camera, seq)

    def drop(self, camera: str) -> None:
        """Forget a camera's buffer — after the frames already queued for it, so a deleted
        camera's last frames cannot come back under a new camera of the same name."""
        self._dropped.pop(camera, None)
        if self._thread is None:
            self.buffer.drop(camera)
        else:
            self._queue.put(("drop", camera))

    # -- control -------------------------------------------------------------------------------
    def announce(self, payload: bytes, block: bool = True) -> None:
        """A server message (e.g. goodbye) to every subscriber of ``server/``. With ``block``
        False (events from the render loop) it is dropped rather than waited for when the
        queue is full."""
        message = [SERVER_TOPIC, payload]
        if self._thread is None:
            self._send(message)
            return
        try:
            self._queue.put(("raw", message), block=block)
        except queue.Full:
            log.warning("publisher queue full: server event dropped: %s", payload[:200])

    def flush(self) -> None:
        """Wait until every submitted frame is buffered and sent."""
        if self._thread is not None:
            self._queue.join()

    def close(self) -> None:
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(timeout=5)
        if self._socket is not None:
            self._socket.close(linger=_CLOSE_LINGER_MS)
