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

_FACE = {k for k, name in enumerate(COCO_KEYPOINTS) if name in ("nose", "left_eye", "right_eye", "left_ear", "right_ear")}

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
    out = []
    for k in range(len(keypoints)):
        if not in_front[k] or not np.isfinite(uv[k]).all():
            out.append((0.0, 0.0, 0))
            continue
        u, v = float(uv[k, 0]), float(uv[k, 1])
        col, row = int(round(u)), int(round(v))
        seen = 0 <= col < W and 0 <= row < H and int(instance[row, col]) == entity.instance_id
        if seen and k in _FACE:  # on the camera's side of the head, and no helmet over it?
            seen = not helmet and float(np.dot(keypoints[k] - head, camera_centre_m - head)) > 0.0
        out.append((u, v, 2 if seen else 1))
    return out, [tuple(j) for j in joints.tolist()]
