"""World state at any simulation time, for every entity of a scene."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mss_client import geometry
from mss_server.world.kinematics import PathFollower
from scenes.spec import SceneEntity, SceneSpec


@dataclass(frozen=True)
class EntityState:
    name: str
    instance_id: int
    class_name: str
    world_from_entity: np.ndarray  # 4×4; entity frame x forward, y left, z up
    velocity_mps: np.ndarray  # (3,) in the world
    template: str = ""  # the 3-D model that draws it (a scene template, or the entity's own parts)
    joints: dict[str, float] = field(default_factory=dict)  # joint name → angle in radians

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "instance_id": self.instance_id,
            "class_name": self.class_name,
            "world_from_entity": self.world_from_entity.tolist(),
            "velocity_mps": self.velocity_mps.tolist(),
        }


@dataclass(frozen=True)
class WorldState:
    tick: int
    sim_time_s: float
    entities: dict[str, EntityState]
    # Traffic-light states: signal id → SUMO state string (one character per link).
    signals: dict[str, str] = field(default_factory=dict)


def _yaw_pose(position: np.ndarray, yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return geometry.pose(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), position)


class World:
    """The entities of a scene on the simulation clock. Deterministic: the state depends
    on the scene and the time only."""

    def __init__(self, spec: SceneSpec) -> None:
        self.spec = spec
        self._entities: list[tuple[SceneEntity, PathFollower | None]] = [
            (e, PathFollower(e.motion) if e.motion is not None else None) for e in spec.entities
        ]

    def state_at(self, tick: int, sim_time_s: float) -> WorldState:
        states = {}
        for entity, follower in self._entities:
            if follower is None:
                pose = _yaw_pose(np.asarray(entity.position_m, dtype=float), math.radians(entity.yaw_deg))
                velocity = np.zeros(3)
            else:
                position, yaw, velocity = follower.state(sim_time_s)
                pose = _yaw_pose(position, yaw)
            states[entity.name] = EntityState(entity.name, entity.instance_id, entity.class_name, pose, velocity,
                                              template=entity.template or entity.name)
        return WorldState(tick=tick, sim_time_s=sim_time_s, entities=states)
