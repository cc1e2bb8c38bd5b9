"""Encoding and broadcasting frames off the bpy thread.

The render loop hands each frame to :meth:`Publisher.submit` and goes on rendering; a
thread encodes it, stores it in the camera's ring buffer and sends it on the PUB socket,
which that thread alone owns (ZeroMQ sockets are not thread-safe).
"""

from __future__ import annotations

import logging
import queue
import threading

import zmq

from mss_client.protocol import CameraParams, FrameHeader, frame_topic
from mss_server.frames import FrameBuffer, encode_frame
from mss_server.renderer import RenderOutput

log = logging.getLogger(__name__)

SERVER_TOPIC = b"server/"


class Publisher:
    def __init__(self, context: zmq.Context | None, endpoint: str | None, queue_size: int = 64, threaded: bool = True) -> None:
        """With ``endpoint`` None nothing is sent (frames are only encoded and buffered);
        with ``threaded`` False everything happens inside :meth:`submit` (tests)."""
        self.buffer = FrameBuffer()
        self.sent = 0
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
        sock.setsockopt(zmq.SNDHWM, 64)  # a slow subscriber loses frames (seq shows gaps), never stalls us
        sock.bind(self._endpoint)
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
    def submit(self, header: FrameHeader, out: RenderOutput, params: CameraParams) -> None:
        if self._thread is None:
            self._publish(header, out, params)
        else:
            self._queue.put(("frame", header, out, params))

    def get(self, camera: str, seq: int | None):
        return self.buffer.get(camera, seq)

    def drop(self, camera: str) -> None:
        """Forget a camera's buffer — after the frames already queued for it, so a deleted
        camera's last frames cannot come back under a new camera of the same name."""
        if self._thread is None:
            self.buffer.drop(camera)
        else:
            self._queue.put(("drop", camera))

    # -- control -------------------------------------------------------------------------------
    def announce(self, payload: bytes) -> None:
        """A server message (e.g. goodbye) to every subscriber of ``server/``."""
        message = [SERVER_TOPIC, payload]
        if self._thread is None:
            self._send(message)
        else:
            self._queue.put(("raw", message))

    def flush(self) -> None:
        """Wait until every submitted frame is buffered and sent."""
        if self._thread is not None:
            self._queue.join()

    def close(self) -> None:
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(timeout=5)
        if self._socket is not None:
            self._socket.close(linger=0)
