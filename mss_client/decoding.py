"""Frame parts → numpy. Raw passes are views on the received buffers (no copy)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mss_client.protocol import FrameHeader, PassInfo


@dataclass
class Frame:
    header: FrameHeader
    passes: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.passes[name]

    @property
    def K(self) -> np.ndarray:
        return np.asarray(self.header.K)

    @property
    def world_from_camera(self) -> np.ndarray:
        return np.asarray(self.header.world_from_camera)


def decode_pass(info: PassInfo, data) -> np.ndarray:
    if info.encoding == "raw":
        return np.frombuffer(data, dtype=np.dtype(info.dtype)).reshape(info.shape)
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("decoding JPEG/PNG frames needs OpenCV: pip install 'mss[cv]'") from exc
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ValueError(f"could not decode the {info.encoding} {info.name} pass")
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    if list(image.shape) != info.shape:
        raise ValueError(f"{info.name}: decoded shape {list(image.shape)} != header {info.shape}")
    return image


def decode_frame(header: FrameHeader, parts: list) -> Frame:
    if len(parts) != len(header.passes):
        raise ValueError(f"frame {header.camera}#{header.seq}: {len(parts)} parts for {len(header.passes)} passes")
    return Frame(header=header, passes={info.name: decode_pass(info, part) for info, part in zip(header.passes, parts)})
