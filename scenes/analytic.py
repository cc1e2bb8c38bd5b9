"""The built-in test scene: a street corner made of primitives, one of every common class.

Small and fast on purpose: it is the default scene until the real hall and city land, and
render tests build their own even smaller analytic scenes from the same spec types.
"""

from __future__ import annotations

from scenes.spec import (
    Box,
    Cylinder,
    EntityPart,
    Lighting,
    MountPoint,
    PathMotion,
    Plane,
    SceneCamera,
    SceneEntity,
    SceneObject,
    SceneSpec,
    Sphere,
)

_WHEEL = Cylinder(radius_m=0.5, height_m=0.3, sections=16)


def _bus() -> SceneEntity:
    wheels = [EntityPart(shape=_WHEEL, offset_m=(x, y, 0.5), rotation_deg=(90.0, 0.0, 0.0), color_rgb=(25, 25, 25)) for x in (-3.8, 3.8) for y in (-1.1, 1.1)]
    return SceneEntity(
        name="bus",
        class_name="bus_truck",
        parts=[
            EntityPart(shape=Box(size_m=(11.0, 2.5, 2.4)), offset_m=(0.0, 0.0, 1.8), color_rgb=(200, 40, 30)),
            EntityPart(shape=Box(size_m=(10.0, 2.56, 0.8)), offset_m=(-0.3, 0.0, 2.3), color_rgb=(40, 50, 65), roughness=0.1),
            EntityPart(shape=Box(size_m=(0.06, 2.2, 1.0)), offset_m=(5.5, 0.0, 2.2), color_rgb=(40, 50, 65), roughness=0.1),
            *wheels,
        ],
        # Up the street on one side, back on the other: a U-turn at each end.
        motion=PathMotion(waypoints_m=[(-5.0, -2.5, 0.0), (30.0, -2.5, 0.0), (30.0, 2.5, 0.0), (-30.0, 2.5, 0.0), (-30.0, -2.5, 0.0)], speed_mps=8.0, turn_distance_m=5.0),
        mounts=[MountPoint(name="front", offset_m=(5.7, 0.0, 2.6), tilt_deg=-8.0)],  # just ahead of the windscreen
    )


def _walker() -> SceneEntity:
    return SceneEntity(
        name="walker",
        class_name="person",
        parts=[
            EntityPart(shape=Cylinder(radius_m=0.22, height_m=1.45, sections=16), offset_m=(0.0, 0.0, 0.725), color_rgb=(200, 60, 60)),
            EntityPart(shape=Sphere(radius_m=0.12, subdivisions=2), offset_m=(0.0, 0.0, 1.62), color_rgb=(224, 172, 140)),
        ],
        motion=PathMotion(waypoints_m=[(-20.0, 6.5, 0.15), (12.0, 6.5, 0.15)], speed_mps=1.4, loop=False, turn_distance_m=0.5),
        mounts=[MountPoint(name="eyes", offset_m=(0.15, 0.0, 1.62))],
    )


def _drone() -> SceneEntity:
    rotors = [EntityPart(shape=Cylinder(radius_m=0.18, height_m=0.02, sections=12), offset_m=(x, y, 0.08), color_rgb=(90, 90, 90)) for x in (-0.3, 0.3) for y in (-0.3, 0.3)]
    return SceneEntity(
        name="drone",
        class_name="aircraft",
        parts=[EntityPart(shape=Box(size_m=(0.5, 0.5, 0.12)), color_rgb=(20, 20, 20)), *rotors],
        motion=PathMotion(waypoints_m=[(-15.0, -10.0, 12.0), (15.0, -10.0, 12.0), (15.0, 10.0, 14.0), (-15.0, 10.0, 14.0)], speed_mps=5.0, turn_distance_m=6.0),
        mounts=[MountPoint(name="belly", offset_m=(0.0, 0.0, -0.1), tilt_deg=-60.0)],
    )


def _person(name: str, x: float, y: float, shirt: tuple[int, int, int]) -> list[SceneObject]:
    body = dict(class_name="person", color_rgb=shirt)
    return [
        SceneObject(name=f"{name}_body", shape=Cylinder(radius_m=0.22, height_m=1.45, sections=16), position_m=(x, y, 0.725), **body),
        SceneObject(name=f"{name}_head", shape=Sphere(radius_m=0.12, subdivisions=2), position_m=(x, y, 1.62), class_name="person", color_rgb=(224, 172, 140)),
    ]


def build() -> SceneSpec:
    objects = [
        SceneObject(name="ground", shape=Plane(size_m=(80.0, 80.0)), class_name="road", color_rgb=(72, 72, 78)),
        SceneObject(name="sidewalk_north", shape=Box(size_m=(80.0, 4.0, 0.15)), position_m=(0.0, 7.0, 0.075), class_name="sidewalk", color_rgb=(170, 165, 155)),
        SceneObject(name="sidewalk_south", shape=Box(size_m=(80.0, 4.0, 0.15)), position_m=(0.0, -7.0, 0.075), class_name="sidewalk", color_rgb=(170, 165, 155)),
        SceneObject(name="building_a", shape=Box(size_m=(12.0, 10.0, 14.0)), position_m=(-10.0, 15.0, 7.0), class_name="building", color_rgb=(196, 160, 120)),
        SceneObject(name="building_b", shape=Box(size_m=(10.0, 10.0, 22.0)), position_m=(6.0, 15.0, 11.0), class_name="building", color_rgb=(150, 160, 175)),
        SceneObject(name="building_c", shape=Box(size_m=(14.0, 9.0, 9.0)), position_m=(2.0, -14.5, 4.5), class_name="building", color_rgb=(205, 200, 190)),
        SceneObject(name="tree_trunk", shape=Cylinder(radius_m=0.2, height_m=3.0), position_m=(16.0, 7.0, 1.5), class_name="vegetation", color_rgb=(100, 70, 40)),
        SceneObject(name="tree_crown", shape=Sphere(radius_m=2.0, subdivisions=2), position_m=(16.0, 7.0, 4.5), class_name="vegetation", color_rgb=(60, 120, 50)),
        SceneObject(name="car_body", shape=Box(size_m=(4.3, 1.8, 0.9)), position_m=(-2.0, -2.0, 0.75), class_name="car", color_rgb=(30, 70, 170)),
        SceneObject(name="car_cabin", shape=Box(size_m=(2.2, 1.6, 0.6)), position_m=(-2.3, -2.0, 1.5), class_name="car", color_rgb=(40, 50, 60)),
        SceneObject(name="lamp_pole", shape=Cylinder(radius_m=0.08, height_m=6.0, sections=12), position_m=(-6.0, 5.5, 3.0), class_name="pole_sign", color_rgb=(60, 60, 60)),
        SceneObject(name="bench", shape=Box(size_m=(1.8, 0.5, 0.45)), position_m=(-14.0, 7.5, 0.375), class_name="other", color_rgb=(120, 80, 50)),
        *_person("standing_person", 3.0, -6.8, (60, 160, 90)),
    ]
    cameras = [
        SceneCamera(name="corner", position_m=(-24.0, -18.0, 7.0), look_at_m=(0.0, 2.0, 2.0), fov_deg=60.0),
        SceneCamera(name="street", type="ptz", position_m=(22.0, -4.5, 4.0), look_at_m=(-5.0, 0.0, 1.5), fov_deg=70.0),
        SceneCamera(name="top", type="mobile", position_m=(0.0, 0.0, 45.0), pan_deg=90.0, tilt_deg=-90.0, fov_deg=60.0),
        SceneCamera(name="bus_front", parent="bus", mount="front", fov_deg=90.0),
        SceneCamera(name="drone_down", parent="drone", mount="belly", fov_deg=80.0),
    ]
    return SceneSpec(
        name="test",
        description="built-in test scene: a street corner of primitives with a bus, a walker and a drone moving",
        objects=objects,
        entities=[_bus(), _walker(), _drone()],
        cameras=cameras,
        lighting=Lighting(sun_elevation_deg=55.0, sun_azimuth_deg=-120.0),
    )
