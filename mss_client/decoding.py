"""Frame parts → numpy. Raw passes are views on the received buffers (no copy)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mss_client.minimap import MapGrid
from mss_client.protocol import FrameHeader, MapImage, ObjectTruth, PassInfo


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

    @property
    def dist_coeffs(self) -> np.ndarray:
        """OpenCV's (k1, k2, p1, p2, k3): pass with ``K`` to cv2.projectPoints, cv2.undistort."""
        return np.asarray(self.header.dist_coeffs, dtype=float)

    @property
    def camera_from_world(self) -> np.ndarray:
        """The inverse of ``world_from_camera``: OpenCV's extrinsics, ``rvec, _ =
        cv2.Rodrigues(T[:3, :3])`` and ``tvec = T[:3, 3]``."""
        from mss_client.geometry import invert_pose

        return invert_pose(self.world_from_camera)

    @property
    def objects(self) -> list[ObjectTruth]:
        """Ground truth of every entity in view (see :class:`ObjectTruth`)."""
        return self.header.objects

    def object(self, instance_id: int) -> ObjectTruth | None:
        """The ground truth of one instance id in this frame, or None when it is not in view."""
        return next((o for o in self.header.objects if o.instance_id == instance_id), None)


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


def _decode_passes(infos: list[PassInfo], parts: list, what: str) -> dict[str, np.ndarray]:
    if len(parts) != len(infos):
        raise ValueError(f"{what}: {len(parts)} parts for {len(infos)} passes")
    return {info.name: decode_pass(info, part) for info, part in zip(infos, parts)}


def decode_frame(header: FrameHeader, parts: list) -> Frame:
    return Frame(header=header, passes=_decode_passes(header.passes, parts, f"frame {header.camera}#{header.seq}"))


@dataclass
class Map:
    """A top-down map of the scene (``get_map``): its passes and the grid placing each pixel."""

    reply: MapImage
    passes: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.passes[name]

    @property
    def grid(self) -> MapGrid:
        x0, y0, x1, y1 = self.reply.bounds_m
        return MapGrid(x0, y0, x1, y1, self.reply.width_px, self.reply.height_px)


def decode_map(reply: MapImage, parts: list) -> Map:
    return Map(reply=reply, passes=_decode_passes(reply.passes, parts, "map"))
