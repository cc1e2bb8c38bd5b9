"""Declarative city traffic: a grid of streets and the vehicles and people that use it.

Pure, validated data; :mod:`mss_server.world.traffic` turns it into a SUMO network and a
running simulation. Units are in the names; speeds are m/s, the SUMO step is seconds.
"""

from __future__ import annotations

import re
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from scenes.spec import FiniteFloat, PositiveFloat, StrictModel

# Sidewalks stand this high above the road: the city draws its kerbs so, and the world lifts
# SUMO's pedestrians (who walk at z = 0) onto them.
KERB_HEIGHT_M = 0.12

# SUMO keeps time in whole milliseconds, so a step shorter than 1 ms cannot exist.
MIN_STEP_S = 0.001
MAX_STEP_S = 1.0

SumoVehicleClass = Literal["passenger", "taxi", "bus", "coach", "truck", "trailer", "delivery", "motorcycle", "bicycle"]


class VehicleClassSpec(StrictModel):
    """One kind of vehicle and how many of it drive around the city at once."""

    # Vehicle ids are "<name>.<k>", so the name must not contain the dot.
    name: Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_-]{0,31}$")]
    class_name: Literal["car", "bus_truck"]  # the MSS semantic class of its pixels
    template: Annotated[str, Field(min_length=1, max_length=63)]  # the renderer's 3-D model
    sumo_vclass: SumoVehicleClass = "passenger"  # which lanes SUMO lets it use
    count: Annotated[int, Field(ge=0, le=20_000)]
    length_m: PositiveFloat = 4.5
    width_m: PositiveFloat = 1.8
    height_m: PositiveFloat = 1.5
    max_speed_mps: Annotated[float, Field(gt=0, le=70)] = 50.0
    accel_mps2: Annotated[float, Field(gt=0, le=10)] = 2.6
    decel_mps2: Annotated[float, Field(gt=0, le=10)] = 4.5
    # Each vehicle draws its own multiplier of the lane's speed limit from a normal
    # distribution (cut to SUMO's 0.2–2), so some drive faster and overtake others.
    speed_factor: Annotated[float, Field(gt=0.2, lt=2.0)] = 1.0
    speed_dev: Annotated[float, Field(ge=0, le=1)] = 0.1
    min_gap_m: Annotated[float, Field(ge=0, le=20)] = 2.5  # bumper to bumper when standing
    # Krauss's sigma: random dawdling, which makes traffic look alive; 0 drives perfectly
    # (and deterministically whatever the step, which a step study needs).
    imperfection: Annotated[float, Field(ge=0, le=1)] = 0.5


def _default_vehicles() -> list[VehicleClassSpec]:
    # Each class drives one body (scenes/vehicles.py), with SUMO's length the body's length.
    return [
        VehicleClassSpec(name="car", class_name="car", template="sedan", count=16, length_m=4.7),
        VehicleClassSpec(name="car_fast", class_name="car", template="hatchback", count=10, length_m=4.0, width_m=1.76,
                         accel_mps2=3.2, speed_factor=1.2),
        VehicleClassSpec(name="car_slow", class_name="car", template="van", sumo_vclass="delivery", count=7, length_m=5.2, width_m=2.0,
                         height_m=2.1, accel_mps2=2.0, speed_factor=0.8),
        VehicleClassSpec(name="hatchback", class_name="car", template="hatchback", count=12, length_m=4.0, width_m=1.76),
        VehicleClassSpec(name="suv", class_name="car", template="suv", count=10, length_m=4.7, width_m=1.92, height_m=1.8, accel_mps2=2.4),
        VehicleClassSpec(name="taxi", class_name="car", template="taxi", sumo_vclass="taxi", count=8, length_m=4.7, speed_factor=1.05),
        VehicleClassSpec(
            name="bus", class_name="bus_truck", template="bus", sumo_vclass="bus", count=4,
            length_m=12.0, width_m=2.55, height_m=3.2, max_speed_mps=25.0, accel_mps2=1.2, decel_mps2=4.0,
            speed_factor=0.9, speed_dev=0.05, min_gap_m=3.0,
        ),
        VehicleClassSpec(
            name="truck", class_name="bus_truck", template="truck", sumo_vclass="truck", count=5,
            length_m=8.0, width_m=2.5, height_m=3.4, max_speed_mps=25.0, accel_mps2=1.3, decel_mps2=4.0,
            speed_factor=0.85, speed_dev=0.05, min_gap_m=3.0,
        ),
        # Two wheels with a rider: class car, like every road vehicle that is not a bus or a truck.
        VehicleClassSpec(name="motorbike", class_name="car", template="motorbike", sumo_vclass="motorcycle", count=4,
                         length_m=2.1, width_m=0.8, height_m=1.8, accel_mps2=3.5, speed_factor=1.1, min_gap_m=2.0),
        VehicleClassSpec(name="bicycle", class_name="car", template="bicycle", sumo_vclass="bicycle", count=5,
                         length_m=1.8, width_m=0.65, height_m=1.75, max_speed_mps=5.5, accel_mps2=1.2, decel_mps2=3.0,
                         speed_dev=0.15, min_gap_m=1.5),
    ]


# Traffic anomalies (scenarios, docs/scenarios.md), each made through SUMO's own controls:
# - stalled_vehicle: the vehicle slows to a halt in its lane (setSpeed 0), hazard lights on, and stays;
# - sudden_stop: it brakes at emergency deceleration to a stop (slowDown, decel limit off) and then drives on;
# - speeding: it drives at ``speed_factor`` × the limit (setSpeedFactor);
# - red_light_runner: a vehicle waiting at a red light drives through it (speed mode without right of way);
# - jaywalker: a pedestrian waiting at a red crossing walks across on red (a person type with SUMO's
#   junction-model red-light tolerance, jmDriveAfterRedTime);
# - lane_violation: it weaves from lane to lane (lane change mode 0, changeLane every 2.5 s);
# - wrong_way: it crosses into the oncoming lane and stays there, facing the traffic;
# - illegal_u_turn: it turns round at the next junction (a route through its turnaround connection).
TrafficAnomalyType = Literal["stalled_vehicle", "sudden_stop", "speeding", "red_light_runner", "jaywalker",
                             "lane_violation", "wrong_way", "illegal_u_turn"]


class TrafficAnomaly(StrictModel):
    """One scripted anomaly: from ``start_s`` for ``duration_s`` (simulation clock), done by
    ``vehicle`` (a SUMO id such as ``car.3``, or ``person.7`` for a jaywalker) or, when None, by
    the first (in id order) that fits the anomaly from ``start_s`` on: a vehicle moving on a
    road for most, one waiting at a red light for a red-light runner, a pedestrian waiting at a
    red crossing for a jaywalker."""

    type: TrafficAnomalyType
    start_s: Annotated[float, Field(ge=0, le=86_400)]
    duration_s: Annotated[float, Field(gt=0, le=86_400)] = 20.0
    vehicle: Annotated[str, Field(min_length=1, max_length=63)] | None = None
    speed_factor: Annotated[float, Field(gt=1.0, lt=2.0)] = 1.8  # speeding: × the speed limit


# LC2013 defaults are lcSpeedGain 1, lcKeepRight 1, lcAssertive 1: a more eager speed gain
# and a weaker pull back to the right lane make faster drivers pass slower ones in town.
_DEFAULT_LANE_CHANGE_PARAMS = {"lcSpeedGain": 2.0, "lcKeepRight": 0.3, "lcAssertive": 1.2}


class TrafficSpec(StrictModel):
    """A ``grid_x`` × ``grid_y`` grid of junctions ``block_m`` apart, two-way streets.

    The defaults, 4 × 4 junctions 85 m apart, span 255 m × 255 m ≈ 65,000 m² between the
    outer junction centres."""

    grid_x: Annotated[int, Field(ge=2, le=50)] = 4
    grid_y: Annotated[int, Field(ge=2, le=50)] = 4
    block_m: Annotated[float, Field(ge=30, le=1000)] = 85.0
    lanes_per_direction: Annotated[int, Field(ge=1, le=4)] = 2
    lane_width_m: Annotated[float, Field(ge=2.5, le=5)] = 3.2
    speed_limit_mps: Annotated[float, Field(gt=0, le=40)] = 13.9
    traffic_lights: bool = True
    sidewalk_width_m: Annotated[float, Field(ge=0, le=10)] = 3.0  # 0: no sidewalks
    crossings: bool = True
    vehicles: list[VehicleClassSpec] = Field(default_factory=_default_vehicles)
    pedestrians: Annotated[int, Field(ge=0, le=20_000)] = 40
    # Each pedestrian is, with this probability (seeded per person), one who crosses on red
    # whenever a crossing shows red (a person type with SUMO's red-light tolerance, as the
    # scripted jaywalker); labelled "jaywalker" while on a crossing it stepped onto on red.
    jaywalk_probability: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    step_s: Annotated[float, Field(ge=MIN_STEP_S, le=MAX_STEP_S)] = 0.1
    seed: Annotated[int, Field(ge=0, le=2**31 - 1)] = 42
    lane_change_model: Literal["LC2013"] = "LC2013"
    lane_change_params: dict[str, FiniteFloat] = Field(default_factory=lambda: dict(_DEFAULT_LANE_CHANGE_PARAMS))
    # A lane change takes this long, moving the vehicle sideways continuously; 0 makes it
    # jump to the next lane in one step, which shows on camera as a 3 m hop.
    lane_change_duration_s: Annotated[float, Field(ge=0, le=10)] = 3.0
    # SUMO time run before t = 0 so the first state already has traffic in it.
    warmup_s: Annotated[float, Field(ge=0, le=3600)] = 60.0
    # A vehicle stuck this long (a gridlock) jumps ahead along its route; None: never, and
    # a gridlock then lasts for ever. 300 s is SUMO's own default.
    time_to_teleport_s: Annotated[float, Field(gt=0)] | None = 300.0
    anomalies: list[TrafficAnomaly] = []

    @field_validator("lane_change_params")
    @classmethod
    def _lane_change_param_names(cls, params: dict[str, float]) -> dict[str, float]:
        bad = [k for k in params if not re.fullmatch(r"lc[A-Z][A-Za-z]*", k)]
        if bad:
            raise ValueError(f"lane change parameters are SUMO's lc* attributes (e.g. lcSpeedGain); got {bad}")
        return params

    @model_validator(mode="after")
    def _check(self) -> "TrafficSpec":
        names = [v.name for v in self.vehicles]
        if len(set(names)) != len(names):
            raise ValueError(f"vehicle class names must be unique, got {names}")
        if self.sidewalk_width_m == 0 and self.pedestrians > 0:
            raise ValueError("pedestrians walk on sidewalks: give sidewalk_width_m > 0 or pedestrians = 0")
        if self.sidewalk_width_m == 0 and self.crossings:
            raise ValueError("crossings join sidewalks: give sidewalk_width_m > 0 or crossings = False")
        return self

    @property
    def vehicle_count(self) -> int:
        return sum(v.count for v in self.vehicles)

    def vehicle_class(self, name: str) -> VehicleClassSpec:
        for v in self.vehicles:
            if v.name == name:
                return v
        raise KeyError(f"no vehicle class {name!r}; the spec has: {', '.join(v.name for v in self.vehicles) or 'none'}")
