"""A person's 2-D keypoints and 3-D joints in one camera frame, from the posed model.

Keypoints are COCO's 17 (:data:`scenes.people.COCO_KEYPOINTS`), projected by the camera's
own projection (a pinhole, or its lens: pass ``project``), each with COCO's visibility flag
decided by the same instance pass that gives the masks:

- 2: the keypoint's pixel shows this person (and, for the eyes, ears and nose, the point
  faces the camera: the back of a head hides the face; and no full-face helmet covers it);
- 1: in front of the camera but outside the image, or its pixel shows something else;
- 0: behind the camera (then u = v = 0, as COCO writes unlabelled points).

Joints are every bone's pivot and the chain ends (:data:`scenes.people.JOINTS_3D`), in world
metres.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from mss_server.world import EntityState
from scenes.people import COCO_KEYPOINTS, JOINTS_3D, PersonModel

_FACE_MASK = np.array([name in ("nose", "left_eye", "right_eye", "left_ear", "right_ear") for name in COCO_KEYPOINTS])

Projector = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # world N×3 → (pixels N×2, in front N)


def _world(entity: EntityState, local: np.ndarray) -> np.ndarray:
    T = entity.world_from_entity
    return local @ T[:3, :3].T + T[:3, 3]


def person_points(model: PersonModel, entity: EntityState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """COCO keypoints (17×3), 3-D joints (J×3), both in world metres, and the head's centre."""
    joints = model.joint_positions(entity.joints)
    keypoints = model.coco_keypoints(entity.joints, joints)
    head = 0.5 * (joints["head"] + joints["head_top"])
    return _world(entity, keypoints), _world(entity, np.stack([joints[n] for n in JOINTS_3D])), _world(entity, head[None])[0]


def keypoints_px(model: PersonModel, entity: EntityState, instance: np.ndarray, project: Projector,
                 camera_centre_m: np.ndarray) -> tuple[list[tuple[float, float, int]], list[tuple[float, float, float]]]:
    """(17 × (u, v, visibility)) and the 3-D joints of ``entity`` in one frame."""
    keypoints, joints, head = person_points(model, entity)
    uv, in_front = project(keypoints)
    H, W = instance.shape
    helmet = "helmet" in model.identity.accessories  # its shell hides the face's points (they lie inside it)
    # All 17 at once (a loop over them was a quarter of the ground truth's time in the hall).
    placed = np.asarray(in_front, dtype=bool) & np.isfinite(uv).all(axis=1)
    uv = np.where(placed[:, None], uv, 0.0)
    # The nearest pixel (half to even, as round()); clipped first so that far-off points stay off the image as integers.
    col = np.rint(np.clip(uv[:, 0], -1.0, W)).astype(np.intp)
    row = np.rint(np.clip(uv[:, 1], -1.0, H)).astype(np.intp)
    inside = placed & (col >= 0) & (col < W) & (row >= 0) & (row < H)
    seen = np.zeros(len(uv), dtype=bool)
    seen[inside] = instance[row[inside], col[inside]] == entity.instance_id
    # A face's point is seen on the camera's side of the head, and with no helmet over it.
    facing = (not helmet) & (((keypoints - head) * (camera_centre_m - head)).sum(axis=1) > 0.0)
    seen &= ~_FACE_MASK | facing
    flag = np.where(placed, np.where(seen, 2, 1), 0)
    out = [(u, v, f) for (u, v), f in zip(uv.tolist(), flag.tolist())]
    return out, [tuple(j) for j in joints.tolist()]
