"""3-D models of the things that move: people, road vehicles (from :mod:`scenes.vehicles`), a drone, a helicopter.

Low-poly but recognisable: a person has a head, torso, arms and legs on hinges that the
world model swings while walking; vehicles have wheels, windows and lights. Frames: x
forward, y left, z up, origin on the ground under the centre.
"""

from __future__ import annotations

from scenes.spec import Box, Cylinder, EntityPart, EntityTemplate, Joint, MountPoint, Sphere
from scenes.vehicles import ROAD_VEHICLES, bicycle, bus, car, hatchback, motorbike, sedan, suv, taxi, truck, van  # noqa: F401 - re-exported

SKIN = ((224, 172, 140), (198, 134, 66), (141, 85, 36), (241, 194, 125))
SHIRTS = ((200, 50, 50), (40, 90, 170), (60, 140, 70), (230, 200, 60), (90, 90, 90), (240, 240, 240), (120, 60, 140))
TROUSERS = ((40, 40, 60), (70, 70, 70), (30, 50, 90), (110, 90, 60))
GLASS = (35, 45, 60)


def person() -> EntityTemplate:
    leg = Box(size_m=(0.16, 0.15, 0.85))
    arm = Box(size_m=(0.11, 0.1, 0.68))
    return EntityTemplate(
        name="person",
        class_name="person",
        joints=[
            Joint(name="left_hip", pivot_m=(0.0, 0.1, 0.9)),
            Joint(name="right_hip", pivot_m=(0.0, -0.1, 0.9)),
            Joint(name="left_shoulder", pivot_m=(0.0, 0.25, 1.42)),
            Joint(name="right_shoulder", pivot_m=(0.0, -0.25, 1.42)),
        ],
        parts=[
            EntityPart(shape=Box(size_m=(0.24, 0.4, 0.58)), offset_m=(0.0, 0.0, 1.17), color_choices=SHIRTS),
            EntityPart(shape=Sphere(radius_m=0.12, subdivisions=1), offset_m=(0.0, 0.0, 1.6), color_choices=SKIN),
            EntityPart(shape=Box(size_m=(0.2, 0.36, 0.06)), offset_m=(0.0, 0.0, 0.88), color_choices=TROUSERS),
            EntityPart(shape=leg, offset_m=(0.0, 0.0, -0.43), joint="left_hip", color_choices=TROUSERS),
            EntityPart(shape=leg, offset_m=(0.0, 0.0, -0.43), joint="right_hip", color_choices=TROUSERS),
            EntityPart(shape=arm, offset_m=(0.0, 0.02, -0.32), joint="left_shoulder", color_choices=SHIRTS),
            EntityPart(shape=arm, offset_m=(0.0, -0.02, -0.32), joint="right_shoulder", color_choices=SHIRTS),
        ],
        mounts=[MountPoint(name="eyes", offset_m=(0.14, 0.0, 1.62)), MountPoint(name="chest", offset_m=(0.14, 0.0, 1.3), tilt_deg=-10)],
    )


def drone() -> EntityTemplate:
    arm = Box(size_m=(0.9, 0.05, 0.03))
    rotor = Cylinder(radius_m=0.2, height_m=0.015, sections=12)
    return EntityTemplate(
        name="drone",
        class_name="aircraft",
        parts=[
            EntityPart(shape=Box(size_m=(0.3, 0.22, 0.12)), color_rgb=(30, 30, 30)),
            EntityPart(shape=arm, offset_m=(0.0, 0.0, 0.04), rotation_deg=(0.0, 0.0, 45.0), color_rgb=(50, 50, 50)),
            EntityPart(shape=arm, offset_m=(0.0, 0.0, 0.04), rotation_deg=(0.0, 0.0, -45.0), color_rgb=(50, 50, 50)),
            *[EntityPart(shape=rotor, offset_m=(x, y, 0.07), color_rgb=(120, 120, 120)) for x in (-0.32, 0.32) for y in (-0.32, 0.32)],
            EntityPart(shape=Sphere(radius_m=0.05, subdivisions=1), offset_m=(0.12, 0.0, -0.08), color_rgb=(10, 10, 10)),  # its camera
        ],
        mounts=[MountPoint(name="belly", offset_m=(0.12, 0.0, -0.15), tilt_deg=-60)],
    )


def helicopter() -> EntityTemplate:
    return EntityTemplate(
        name="helicopter",
        class_name="aircraft",
        parts=[
            EntityPart(shape=Sphere(radius_m=1.0, subdivisions=2), offset_m=(0.8, 0.0, 1.6), color_rgb=(200, 40, 40)),
            EntityPart(shape=Box(size_m=(3.0, 1.6, 1.5)), offset_m=(-0.4, 0.0, 1.6), color_rgb=(200, 40, 40)),
            EntityPart(shape=Sphere(radius_m=0.7, subdivisions=2), offset_m=(1.4, 0.0, 1.75), color_rgb=GLASS, roughness=0.05),
            EntityPart(shape=Box(size_m=(4.5, 0.3, 0.35)), offset_m=(-3.8, 0.0, 1.9), color_rgb=(200, 40, 40)),  # tail boom
            EntityPart(shape=Box(size_m=(0.6, 0.08, 1.0)), offset_m=(-6.0, 0.0, 2.3), color_rgb=(200, 40, 40)),  # fin
            EntityPart(shape=Box(size_m=(0.1, 1.4, 0.05)), offset_m=(-6.0, 0.2, 2.4), color_rgb=(40, 40, 40)),  # tail rotor
            EntityPart(shape=Box(size_m=(10.0, 0.3, 0.04)), offset_m=(0.0, 0.0, 2.65), rotation_deg=(0.0, 0.0, 30.0), color_rgb=(40, 40, 40)),
            EntityPart(shape=Box(size_m=(10.0, 0.3, 0.04)), offset_m=(0.0, 0.0, 2.65), rotation_deg=(0.0, 0.0, 120.0), color_rgb=(40, 40, 40)),
            EntityPart(shape=Cylinder(radius_m=0.15, height_m=0.4), offset_m=(0.0, 0.0, 2.45), color_rgb=(40, 40, 40)),
            *[EntityPart(shape=Box(size_m=(3.2, 0.08, 0.08)), offset_m=(0.2, y, 0.25), color_rgb=(60, 60, 60)) for y in (-0.8, 0.8)],  # skids
        ],
        mounts=[MountPoint(name="nose", offset_m=(2.0, 0.0, 1.2), tilt_deg=-35)],
    )


# Road vehicles live in scenes/vehicles.py (curved bodies, wheels on joints, lamps, plates).
ALL = (person, *ROAD_VEHICLES, drone, helicopter)
