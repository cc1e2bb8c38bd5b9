"""Declarative scene descriptions: pure, validated data.

A :class:`SceneSpec` says what a scene holds — shapes, where they stand, their semantic
class and colour, the scene's cameras and light — and nothing about how a renderer builds
it. Every object carries a stable ``instance_id`` (1 … 2**24 - 1; 0 means "no object"),
which is the id of its pixels in every camera's instance map.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from mss_client import geometry
from mss_client.semantics import CLASS_BY_NAME

MAX_INSTANCE_ID = 2**24 - 1  # the label render encodes ids in 24-bit colour

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Vec3 = tuple[FiniteFloat, FiniteFloat, FiniteFloat]
RGB = tuple[Annotated[int, Field(ge=0, le=255)], Annotated[int, Field(ge=0, le=255)], Annotated[int, Field(ge=0, le=255)]]


class StrictModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Box(StrictModel):
    shape: Literal["box"] = "box"
    size_m: tuple[PositiveFloat, PositiveFloat, PositiveFloat]


class Sphere(StrictModel):
    shape: Literal["sphere"] = "sphere"
    radius_m: PositiveFloat
    subdivisions: Annotated[int, Field(ge=0, le=6)] = 3


class Cylinder(StrictModel):
    """Upright cylinder centred on its position (axis along the object's Z)."""

    shape: Literal["cylinder"] = "cylinder"
    radius_m: PositiveFloat
    height_m: PositiveFloat
    sections: Annotated[int, Field(ge=3, le=256)] = 24


class Plane(StrictModel):
    """A flat rectangle in the object's XY plane, facing +Z."""

    shape: Literal["plane"] = "plane"
    size_m: tuple[PositiveFloat, PositiveFloat]


Shape = Annotated[Union[Box, Sphere, Cylinder, Plane], Field(discriminator="shape")]


class SceneObject(StrictModel):
    name: Annotated[str, Field(min_length=1, max_length=63)]
    shape: Shape
    class_name: str
    position_m: Vec3 = (0.0, 0.0, 0.0)
    # Euler XYZ in degrees, applied X then Y then Z (Blender's default order).
    rotation_deg: Vec3 = (0.0, 0.0, 0.0)
    color_rgb: RGB = (180, 180, 180)
    roughness: Annotated[float, Field(ge=0, le=1)] = 0.6
    instance_id: Annotated[int, Field(ge=1, le=MAX_INSTANCE_ID)] | None = None

    @model_validator(mode="after")
    def _known_class(self) -> "SceneObject":
        if self.class_name not in CLASS_BY_NAME:
            raise ValueError(
                f"object {self.name!r}: unknown class {self.class_name!r}; valid: {', '.join(CLASS_BY_NAME)}"
            )
        return self


class SceneCamera(StrictModel):
    """A pre-installed camera. Aim it with ``look_at_m`` or with pan/tilt/roll."""

    name: Annotated[str, Field(min_length=1, max_length=63)]
    position_m: Vec3
    look_at_m: Vec3 | None = None
    pan_deg: FiniteFloat = 0.0
    tilt_deg: Annotated[float, Field(ge=-90, le=90)] = 0.0
    roll_deg: FiniteFloat = 0.0
    width_px: Annotated[int, Field(ge=16, le=3840)] = 640
    height_px: Annotated[int, Field(ge=16, le=2160)] = 480
    fov_deg: Annotated[float, Field(ge=1, le=170)] = 60.0
    near_m: PositiveFloat = 0.05
    far_m: PositiveFloat = 2000.0

    @model_validator(mode="after")
    def _clip_order(self) -> "SceneCamera":
        if self.far_m <= self.near_m:
            raise ValueError(f"camera {self.name!r}: far_m ({self.far_m}) must exceed near_m ({self.near_m})")
        if self.look_at_m is not None and np.allclose(self.look_at_m, self.position_m):
            raise ValueError(f"camera {self.name!r}: look_at_m equals position_m")
        return self

    def world_from_camera(self) -> np.ndarray:
        if self.look_at_m is not None:
            return geometry.look_at(self.position_m, self.look_at_m, roll_deg=self.roll_deg)
        R = geometry.rotation_from_pan_tilt_roll(self.pan_deg, self.tilt_deg, self.roll_deg)
        return geometry.pose(R, self.position_m)


class Lighting(StrictModel):
    sun_elevation_deg: Annotated[float, Field(ge=-90, le=90)] = 50.0
    sun_azimuth_deg: FiniteFloat = 135.0  # counter-clockwise from world +X
    sun_strength: Annotated[float, Field(ge=0, le=100)] = 3.0  # W/m² (Blender's sun units)
    sky_rgb: RGB = (150, 185, 225)
    sky_strength: Annotated[float, Field(ge=0, le=100)] = 1.0

    def sun_direction(self) -> np.ndarray:
        """Unit vector from the scene towards the sun."""
        el, az = math.radians(self.sun_elevation_deg), math.radians(self.sun_azimuth_deg)
        return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


class SceneSpec(StrictModel):
    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    description: str
    objects: list[SceneObject]
    cameras: list[SceneCamera] = []
    lighting: Lighting = Lighting()
    # Class of pixels that show no object (the world background).
    background_class: str = "sky"

    @model_validator(mode="before")
    @classmethod
    def _number_instances(cls, data):
        """Give every object without an explicit ``instance_id`` the next free one, in order."""
        if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
            return data

        def explicit_id(item):
            return item.get("instance_id") if isinstance(item, dict) else getattr(item, "instance_id", None)

        taken = {i for i in map(explicit_id, data["objects"]) if isinstance(i, int)}
        next_id, numbered = 1, []
        for item in data["objects"]:
            if explicit_id(item) is None:
                while next_id in taken:
                    next_id += 1
                taken.add(next_id)
                if isinstance(item, SceneObject):
                    item = item.model_copy(update={"instance_id": next_id})
                elif isinstance(item, dict):
                    item = {**item, "instance_id": next_id}
            numbered.append(item)
        return {**data, "objects": numbered}

    @model_validator(mode="after")
    def _consistent(self) -> "SceneSpec":
        for what, names in (("object", [o.name for o in self.objects]), ("camera", [c.name for c in self.cameras])):
            dupes = sorted({n for n in names if names.count(n) > 1})
            if dupes:
                raise ValueError(f"duplicate {what} names: {', '.join(dupes)}")
        ids = [o.instance_id for o in self.objects]
        if len(set(ids)) != len(ids):
            dupes = sorted({i for i in ids if ids.count(i) > 1})
            raise ValueError(f"duplicate instance ids: {dupes}")
        if self.background_class not in CLASS_BY_NAME:
            raise ValueError(f"unknown background_class {self.background_class!r}")
        return self

    def camera(self, name: str) -> SceneCamera:
        for cam in self.cameras:
            if cam.name == name:
                return cam
        raise KeyError(f"scene {self.name!r} has no camera {name!r}; it has: {', '.join(c.name for c in self.cameras)}")
