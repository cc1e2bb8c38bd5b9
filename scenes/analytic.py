"""The built-in test scene: a street corner made of primitives, one of every common class.

Small and fast on purpose: it is the default scene until the real hall and city land, and
render tests build their own even smaller analytic scenes from the same spec types.
"""

from __future__ import annotations

from scenes.spec import Box, Cylinder, Lighting, Plane, SceneCamera, SceneObject, SceneSpec, Sphere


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
        SceneObject(name="bus", shape=Box(size_m=(11.0, 2.5, 3.0)), position_m=(8.0, 2.5, 1.7), class_name="bus_truck", color_rgb=(200, 40, 30)),
        SceneObject(name="lamp_pole", shape=Cylinder(radius_m=0.08, height_m=6.0, sections=12), position_m=(-6.0, 5.5, 3.0), class_name="pole_sign", color_rgb=(60, 60, 60)),
        SceneObject(name="drone", shape=Box(size_m=(0.6, 0.6, 0.15)), position_m=(0.0, 0.0, 9.0), class_name="aircraft", color_rgb=(20, 20, 20)),
        SceneObject(name="bench", shape=Box(size_m=(1.8, 0.5, 0.45)), position_m=(-14.0, 7.5, 0.375), class_name="other", color_rgb=(120, 80, 50)),
        *_person("walker_1", -4.0, 6.5, (200, 60, 60)),
        *_person("walker_2", 3.0, -6.8, (60, 160, 90)),
    ]
    cameras = [
        SceneCamera(name="corner", position_m=(-24.0, -18.0, 7.0), look_at_m=(0.0, 2.0, 2.0), fov_deg=60.0),
        SceneCamera(name="street", position_m=(22.0, -4.5, 1.6), look_at_m=(-5.0, 0.0, 2.0), fov_deg=70.0),
        SceneCamera(name="top", position_m=(0.0, 0.0, 45.0), pan_deg=90.0, tilt_deg=-90.0, fov_deg=60.0),
    ]
    return SceneSpec(
        name="test",
        description="built-in test scene: a street corner of primitives with one object of each class",
        objects=objects,
        cameras=cameras,
        lighting=Lighting(sun_elevation_deg=55.0, sun_azimuth_deg=-120.0),
    )
