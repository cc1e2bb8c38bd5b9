"""3-D models of the things that move: people, cars, buses, trucks, a drone, a helicopter.

Low-poly but recognisable: a person has a head, torso, arms and legs on hinges that the
world model swings while walking; vehicles have wheels, windows and lights. Frames: x
forward, y left, z up, origin on the ground under the centre.
"""

from __future__ import annotations

from scenes.spec import Box, Cylinder, EntityPart, EntityTemplate, Joint, MountPoint, Sphere

SKIN = ((224, 172, 140), (198, 134, 66), (141, 85, 36), (241, 194, 125))
SHIRTS = ((200, 50, 50), (40, 90, 170), (60, 140, 70), (230, 200, 60), (90, 90, 90), (240, 240, 240), (120, 60, 140))
TROUSERS = ((40, 40, 60), (70, 70, 70), (30, 50, 90), (110, 90, 60))
BUS_PAINT = ((200, 40, 30), (240, 180, 20), (30, 110, 180))
PAINT = ((200, 30, 30), (30, 60, 160), (235, 235, 235), (20, 20, 20), (150, 150, 155), (40, 110, 60), (230, 180, 30))
GLASS = (35, 45, 60)
TYRE = (20, 20, 20)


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


def _wheels(xs, half_track, radius=0.33, width=0.22):
    wheel = Cylinder(radius_m=radius, height_m=width, sections=14)
    return [EntityPart(shape=wheel, offset_m=(x, y, radius), rotation_deg=(90.0, 0.0, 0.0), color_rgb=TYRE) for x in xs for y in (-half_track, half_track)]


def _lights(front_x, back_x, half_width, z):
    lamp = Box(size_m=(0.05, 0.28, 0.12))
    return [
        *[EntityPart(shape=lamp, offset_m=(front_x, y, z), color_rgb=(255, 250, 225), emissive=True) for y in (-half_width, half_width)],
        *[EntityPart(shape=lamp, offset_m=(back_x, y, z), color_rgb=(220, 20, 20), emissive=True) for y in (-half_width, half_width)],
    ]


def car(length_m: float = 4.4, width_m: float = 1.8, name: str = "car", paint=PAINT) -> EntityTemplate:
    half_l, half_w = length_m / 2, width_m / 2
    extra = [EntityPart(shape=Box(size_m=(0.5, 0.15, 0.18)), offset_m=(-0.15, 0.0, 1.62), color_rgb=(250, 250, 250), emissive=True)] if name == "taxi" else []
    return EntityTemplate(
        name=name,
        class_name="car",
        parts=[
            *extra,
            EntityPart(shape=Box(size_m=(length_m, width_m, 0.7)), offset_m=(0.0, 0.0, 0.65), color_choices=paint, roughness=0.3),
            EntityPart(shape=Box(size_m=(length_m * 0.52, width_m * 0.9, 0.55)), offset_m=(-0.15, 0.0, 1.25), color_choices=paint, roughness=0.3),
            # Windows: a dark glass band around the cabin, slightly proud of it.
            EntityPart(shape=Box(size_m=(length_m * 0.5, width_m * 0.92, 0.38)), offset_m=(-0.15, 0.0, 1.27), color_rgb=GLASS, roughness=0.05),
            EntityPart(shape=Box(size_m=(0.04, width_m * 0.8, 0.36)), offset_m=(length_m * 0.11 + 0.02, 0.0, 1.25), color_rgb=GLASS, roughness=0.05),
            *_wheels((half_l - 0.8, -half_l + 0.8), half_w - 0.05),
            *_lights(half_l + 0.01, -half_l - 0.01, half_w - 0.25, 0.75),
        ],
        mounts=[MountPoint(name="dashboard", offset_m=(0.6, 0.35, 1.3), tilt_deg=-5), MountPoint(name="roof", offset_m=(0.0, 0.0, 1.6))],
    )


def bus(length_m: float = 12.0, width_m: float = 2.5) -> EntityTemplate:
    half_l, half_w = length_m / 2, width_m / 2
    return EntityTemplate(
        name="bus",
        class_name="bus_truck",
        # Hollow, so a camera inside sees seats and windows: floor, roof, walls, glass band.
        parts=[
            EntityPart(shape=Box(size_m=(length_m, width_m, 0.15)), offset_m=(0.0, 0.0, 0.5), color_rgb=(70, 70, 70)),
            EntityPart(shape=Box(size_m=(length_m, width_m, 0.2)), offset_m=(0.0, 0.0, 3.0), color_choices=BUS_PAINT, roughness=0.3),
            *[EntityPart(shape=Box(size_m=(length_m, 0.08, 1.2)), offset_m=(0.0, y, 1.15), color_choices=BUS_PAINT, roughness=0.3) for y in (-half_w + 0.04, half_w - 0.04)],
            *[EntityPart(shape=Box(size_m=(length_m * 0.95, 0.06, 1.15)), offset_m=(0.0, y, 2.33), color_rgb=GLASS, roughness=0.05) for y in (-half_w + 0.04, half_w - 0.04)],
            EntityPart(shape=Box(size_m=(0.1, width_m, 2.5)), offset_m=(-half_l + 0.05, 0.0, 1.75), color_choices=BUS_PAINT, roughness=0.3),
            EntityPart(shape=Box(size_m=(0.1, width_m, 1.25)), offset_m=(half_l - 0.05, 0.0, 1.15), color_choices=BUS_PAINT, roughness=0.3),
            EntityPart(shape=Box(size_m=(0.05, width_m * 0.95, 1.15)), offset_m=(half_l - 0.03, 0.0, 2.33), color_rgb=GLASS, roughness=0.05),
            *[EntityPart(shape=Box(size_m=(0.45, 0.9, 0.5)), offset_m=(x, y, 0.85), color_rgb=(40, 60, 120)) for x in (-4.5, -3.0, -1.5, 0.0, 1.5, 3.0) for y in (-0.7, 0.7)],
            EntityPart(shape=Box(size_m=(1.1, 0.05, 2.0)), offset_m=(half_l - 1.5, -half_w - 0.02, 1.45), color_rgb=(60, 60, 60)),  # door
            *_wheels((half_l - 2.3, -half_l + 2.6), half_w - 0.15, radius=0.5, width=0.3),
            *_lights(half_l + 0.01, -half_l - 0.01, half_w - 0.3, 0.8),
        ],
        # Just ahead of the windscreen looking forward, and a CCTV camera inside at the front looking back.
        mounts=[MountPoint(name="front", offset_m=(half_l + 0.2, 0.0, 2.6), tilt_deg=-8),
                MountPoint(name="inside", offset_m=(half_l - 0.6, half_w - 0.4, 2.7), pan_deg=180, tilt_deg=-20)],
    )


def truck(length_m: float = 9.0, width_m: float = 2.5) -> EntityTemplate:
    half_l, half_w = length_m / 2, width_m / 2
    cab = 2.2
    return EntityTemplate(
        name="truck",
        class_name="bus_truck",
        parts=[
            EntityPart(shape=Box(size_m=(cab, width_m, 2.2)), offset_m=(half_l - cab / 2, 0.0, 1.6), color_choices=PAINT, roughness=0.3),
            EntityPart(shape=Box(size_m=(0.05, width_m * 0.85, 0.8)), offset_m=(half_l + 0.01, 0.0, 2.1), color_rgb=GLASS, roughness=0.05),
            EntityPart(shape=Box(size_m=(length_m - cab - 0.2, width_m, 2.8)), offset_m=(-cab / 2 - 0.1, 0.0, 1.95), color_choices=((230, 230, 230), (180, 60, 40), (60, 80, 120))),
            *_wheels((half_l - 1.2, -half_l + 1.6, -half_l + 2.8), half_w - 0.15, radius=0.5, width=0.3),
            *_lights(half_l + 0.01, -half_l - 0.01, half_w - 0.3, 0.8),
        ],
        mounts=[MountPoint(name="cab", offset_m=(half_l + 0.1, 0.0, 2.5), tilt_deg=-5)],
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


def taxi() -> EntityTemplate:
    return car(name="taxi", paint=((240, 190, 20),))


ALL = (person, car, taxi, bus, truck, drone, helicopter)
