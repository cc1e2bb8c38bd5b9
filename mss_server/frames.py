"""Encoding rendered passes for the wire, and each camera's ring buffer of recent frames.

Encodings: ``rgb`` is sent as the camera asks — raw, JPEG or PNG. Labels and depth stay
exact whatever the camera's encoding: ``semantic`` is raw uint8, or PNG (lossless) when
the camera encodes; ``instance`` (uint32) and ``depth`` (float32 metres) are always raw.
"""

from __future__ import annotations

import collections
import threading

import numpy as np

from mss_client.protocol import CameraParams, FrameHeader, PassInfo
from mss_server.renderer import RenderOutput, RenderPass


class EncodeError(RuntimeError):
    pass


def _imencode(ext: str, image: np.ndarray, flags: list[int]) -> bytes:
    import cv2

    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(ext, image, flags)
    if not ok:
        raise EncodeError(f"OpenCV could not encode {ext}")
    return buf.tobytes()


def encode_pass(name: RenderPass, array: np.ndarray, params: CameraParams) -> tuple[PassInfo, bytes | memoryview]:
    import cv2

    encoding = "raw"
    if name is RenderPass.RGB and params.encoding == "jpeg":
        data, encoding = _imencode(".jpg", array, [cv2.IMWRITE_JPEG_QUALITY, params.jpeg_quality]), "jpeg"
    elif name in (RenderPass.RGB, RenderPass.SEMANTIC) and params.encoding != "raw":
        # OpenCV's own default is level 1 with the RLE strategy and no row filters: 6.7 ms at
        # VGA, against 15 ms when level 1 is asked for explicitly (which turns filtering on).
        flags = [] if params.png_level == 1 else [cv2.IMWRITE_PNG_COMPRESSION, params.png_level]
        data, encoding = _imencode(".png", array, flags), "png"
    else:
        data = memoryview(np.ascontiguousarray(array)).cast("B")
    info = PassInfo(name=name.value, encoding=encoding, dtype=str(array.dtype), shape=list(array.shape), nbytes=len(data))
    return info, data


def encode_frame(header: FrameHeader, out: RenderOutput, params: CameraParams) -> tuple[FrameHeader, list]:
    """The header with its pass list filled in, and one binary part per pass (request order)."""
    infos, parts = [], []
    for name in params.passes:
        array = getattr(out, name)
        if array is None:
            raise EncodeError(f"the renderer returned no {name} pass")
        info, data = encode_pass(RenderPass(name), array, params)
        infos.append(info)
        parts.append(data)
    return header.model_copy(update={"passes": infos}), parts


class FrameBuffer:
    """The last N encoded frames of each camera (the seed's per-camera buffer in main
    memory). Written by the publisher thread, read by the control loop."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._rings: dict[str, collections.deque] = {}

    def put(self, header: FrameHeader, parts: list, capacity: int) -> None:
        with self._lock:
            ring = self._rings.get(header.camera)
            if ring is None or ring.maxlen != capacity:
                ring = self._rings[header.camera] = collections.deque(ring or (), maxlen=capacity)
            ring.append((header, parts))

    def get(self, camera: str, seq: int | None = None):
        """(header, parts) of frame ``seq`` (the newest when None), or None."""
        with self._lock:
            ring = self._rings.get(camera)
            if not ring:
                return None
            if seq is None:
                return ring[-1]
            for header, parts in ring:
                if header.seq == seq:
                    return header, parts
            return None

    def seqs(self, camera: str) -> list[int]:
        with self._lock:
            return [h.seq for h, _ in self._rings.get(camera, ())]

    def drop(self, camera: str) -> None:
        with self._lock:
            self._rings.pop(camera, None)
