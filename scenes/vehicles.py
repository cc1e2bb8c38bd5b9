"""3-D models of road vehicles: hatchback, sedan, SUV, van, taxi, bus, truck, motorbike and
bicycle (these two carry a rider, a person of their own seated on them: :data:`SADDLES`).

Bodies are a few closed convex meshes (``MeshShape(convex=True)``): each panel is the convex
hull of rounded cross-sections lofted along the vehicle (trimesh), so a car has a bonnet, a
raked windscreen, a roof and a boot rather than two boxes, and ground truth still rasterises
it as a handful of convex pieces. Wheels hang on joints: ``spin_<w>`` (axis y, the axle) and,
for the steered ones, ``steer_<w>`` (axis z) above it; :func:`wheel_rig` tells the world
which joints to drive. Lamps the traffic switches carry ``lamp=...``; plates ``plate=True``.

Frames: x forward, y left, z up, origin on the ground under the centre of the footprint.
"""

from __future__ import annotations

import math
import random
import zlib
from dataclasses import dataclass

import numpy as np
import trimesh

from scenes.spec import Box, Cylinder, EntityPart, EntityTemplate, Joint, MeshShape, MountPoint, Sphere

# Fourteen paints; cars wear them with a metallic flake under a clear coat (Cycles, EEVEE).
PAINT = (
    (200, 30, 30), (30, 60, 160), (235, 235, 235), (20, 20, 22), (150, 150, 155), (40, 110, 60), (230, 180, 30),
    (110, 20, 30), (90, 130, 170), (60, 60, 65), (200, 200, 190), (170, 90, 30), (20, 40, 80), (120, 140, 110),
)
BUS_PAINT = ((200, 40, 30), (240, 180, 20), (30, 110, 180), (40, 130, 80))
TRUCK_PAINT = ((235, 235, 235), (30, 60, 160), (200, 30, 30), (60, 60, 65), (230, 180, 30))
CARGO = ((230, 230, 230), (180, 60, 40), (60, 80, 120), (200, 200, 190))
TAXI_PAINT = ((240, 190, 20),)
GLASS = (28, 36, 48)
TYRE = (22, 22, 22)
RIM = (175, 178, 182)
TRIM = (30, 30, 32)  # bumpers, grilles, mirrors
CHROME = (200, 200, 205)
INTERIOR = (45, 44, 48)
HEAD = (250, 248, 235)
TAIL = (150, 12, 12)
AMBER = (200, 110, 10)

PAINT_METALLIC = 0.7
PAINT_ROUGHNESS = 0.25


# --------------------------------------------------------------------------- geometry


def hull(name: str, points) -> MeshShape:
    """The convex hull of ``points`` as a closed convex mesh named ``name``."""
    h = trimesh.convex.convex_hull(np.asarray(points, dtype=float))
    return MeshShape(name=name, vertices_m=tuple(map(tuple, h.vertices.tolist())),
                     faces=tuple(map(tuple, h.faces.tolist())), convex=True)


def section(x: float, half_bottom: float, half_top: float, z0: float, z1: float, r: float, n: int = 3) -> np.ndarray:
    """A rounded trapezoid across the vehicle at ``x``: ``half_bottom`` wide at ``z0``,
    ``half_top`` at ``z1``, corners of radius ``r`` (``n`` points each)."""
    r = min(r, (z1 - z0) / 2, half_top, half_bottom)
    corners = [((half_bottom - r, z0 + r), -math.pi / 2, 0.0), ((half_top - r, z1 - r), 0.0, math.pi / 2),
               ((-half_top + r, z1 - r), math.pi / 2, math.pi), ((-half_bottom + r, z0 + r), math.pi, 1.5 * math.pi)]
    pts = []
    for (cy, cz), a0, a1 in corners:
        for a in np.linspace(a0, a1, n):
            pts.append((x, cy + r * math.cos(a), cz + r * math.sin(a)))
    return np.array(pts)


def loft(name: str, stations) -> MeshShape:
    """The hull of sections ``(x, half_bottom, half_top, z0, z1, r)`` along the vehicle."""
    return hull(name, np.concatenate([section(*s) for s in stations]))


def rod(name: str, a, b, radius: float, sides: int = 6) -> MeshShape:
    """A straight tube (bicycle frame, forearm) from ``a`` to ``b``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = (b - a) / np.linalg.norm(b - a)
    u = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    ring = [radius * (math.cos(t) * u + math.sin(t) * v) for t in np.linspace(0, 2 * math.pi, sides, endpoint=False)]
    return hull(name, [p + q for p in (a, b) for q in ring])


def paint(shape, offset=(0.0, 0.0, 0.0), choices=PAINT, metallic=PAINT_METALLIC) -> EntityPart:
    return EntityPart(shape=shape, offset_m=offset, color_choices=choices, roughness=PAINT_ROUGHNESS, metallic=metallic)


def part(shape, rgb, offset=(0.0, 0.0, 0.0), roughness=0.5, **kw) -> EntityPart:
    return EntityPart(shape=shape, offset_m=offset, color_rgb=rgb, roughness=roughness, **kw)


def glass(shape, offset=(0.0, 0.0, 0.0)) -> EntityPart:
    return EntityPart(shape=shape, offset_m=offset, color_rgb=GLASS, roughness=0.05, glass=True)


# --------------------------------------------------------------------------- wheels and lamps


@dataclass(frozen=True)
class WheelRig:
    """Which joints of a template turn its wheels, as the world drives them."""

    spin: tuple[str, ...]  # axis y: the angle is distance travelled / radius_m
    steer: tuple[str, ...]  # axis z: the front wheels' steering angle
    radius_m: float
    wheelbase_m: float


def wheel_rig(template: EntityTemplate) -> WheelRig | None:
    """The wheels of ``template`` (joints named ``spin_*`` and ``steer_*``), or None."""
    spin = [j for j in template.joints if j.name.startswith("spin_")]
    if not spin:
        return None
    xs = [j.pivot_m[0] for j in spin]
    return WheelRig(tuple(j.name for j in spin), tuple(j.name for j in template.joints if j.name.startswith("steer_")),
                    float(spin[0].pivot_m[2]), float(max(xs) - min(xs)))


def _wheel_parts(name: str, radius: float, width: float, outward: float, joint: str, rim=RIM, spokes: int = 2) -> list[EntityPart]:
    """A tyre, a rim and spokes (so a turning wheel shows it turns), around the joint's pivot;
    ``outward`` is +1 for a wheel on the left side, -1 on the right."""
    tyre = Cylinder(radius_m=radius, height_m=width, sections=14)
    disc = Cylinder(radius_m=radius * 0.62, height_m=0.02, sections=10)
    spoke = Box(size_m=(radius * 1.1, 0.03, radius * 0.12))  # a bar across the hub: two spokes
    y_face = outward * (width / 2 + 0.005)
    parts = [part(tyre, TYRE, roughness=0.9, joint=joint, rotation_deg=(90.0, 0.0, 0.0)),
             part(disc, rim, (0.0, y_face, 0.0), roughness=0.3, metallic=0.8, joint=joint, rotation_deg=(90.0, 0.0, 0.0))]
    for k in range(spokes):
        a = math.pi * k / spokes
        parts.append(part(spoke, TRIM, (0.0, y_face + outward * 0.012, 0.0), roughness=0.4, joint=joint, rotation_deg=(0.0, -math.degrees(a), 0.0)))
    return parts


def wheels(xs_steered, xs_fixed, half_track: float, radius: float, width: float, **kw) -> tuple[list[Joint], list[EntityPart]]:
    """Wheel joints and parts: the axles at ``xs_steered`` steer, those at ``xs_fixed`` do not."""
    joints, parts = [], []
    for k, x in enumerate([*xs_steered, *xs_fixed]):
        for side, y in (("l", half_track), ("r", -half_track)):
            w = f"{k}{side}"
            pivot = (float(x), float(y), float(radius))
            if k < len(xs_steered):
                joints.append(Joint(name=f"steer_{w}", pivot_m=pivot, axis="z"))
                joints.append(Joint(name=f"spin_{w}", pivot_m=pivot, axis="y", parent=f"steer_{w}"))
            else:
                joints.append(Joint(name=f"spin_{w}", pivot_m=pivot, axis="y"))
            parts += _wheel_parts(w, radius, width, 1.0 if side == "l" else -1.0, f"spin_{w}", **kw)
    return joints, parts


def lamps(front_x: float, rear_x: float, half_w: float, z_front: float, z_rear: float, size=(0.05, 0.3, 0.12)) -> list[EntityPart]:
    """Headlights (glow at night), tail lights (glow at night, bright when braking) and
    indicators at the four corners (blink when the traffic says so)."""
    lamp = Box(size_m=size)
    blinker = Box(size_m=(size[0], 0.09, size[2]))
    out = []
    for y in (-half_w, half_w):
        side = "indicator_left" if y > 0 else "indicator_right"
        out.append(part(lamp, HEAD, (front_x, y, z_front), roughness=0.1, emissive=True))
        out.append(part(lamp, TAIL, (rear_x, y, z_rear), roughness=0.1, emissive=True, lamp="brake"))
        edge = y + math.copysign(size[1] / 2 + 0.05, y)
        out.append(part(blinker, AMBER, (front_x, edge, z_front), roughness=0.1, lamp=side))
        out.append(part(blinker, AMBER, (rear_x, edge, z_rear), roughness=0.1, lamp=side))
    return out


def plates(front_x: float, rear_x: float, z_front: float, z_rear: float) -> list[EntityPart]:
    """EU-size plates (0.52 × 0.11 m), each facing out of its end of the vehicle."""
    plate = Box(size_m=(0.012, 0.52, 0.11))
    return [part(plate, (240, 240, 235), (front_x, 0.0, z_front), roughness=0.4, plate=True),
            part(plate, (240, 240, 235), (rear_x, 0.0, z_rear), roughness=0.4, plate=True, rotation_deg=(0.0, 0.0, 180.0))]


def mirrors(name: str, x: float, half_w: float, z: float, choices) -> list[EntityPart]:
    shape = loft(f"{name}_mirror", [(x0, 0.06, 0.06, -0.07, 0.07, 0.03, 2) for x0 in (-0.05, 0.05)])
    return [paint(shape, (x, y, z), choices) for y in (-half_w - 0.06, half_w + 0.06)]


# --------------------------------------------------------------------------- cars


@dataclass(frozen=True)
class CarShape:
    """A car's profile, in metres along x (front +) and up z."""

    name: str
    length: float
    width: float
    belt: float  # top of the doors
    roof: float
    clearance: float
    nose_top: float  # top of the front bumper
    bonnet_x: float  # from the front: where the windscreen starts
    roof_front_x: float  # from the front: top of the windscreen
    roof_rear_x: float  # from the rear: top of the rear window
    rear_x: float  # from the rear: foot of the rear window (or the hatch)
    tail_top: float  # top of the rear bumper / boot
    wheel_r: float = 0.32
    wheel_inset: float = 0.8  # wheel centres from the bumpers
    round_r: float = 0.14
    tumble: float = 0.13  # how much narrower the roof is than the doors, per side


SEDAN = CarShape("sedan", 4.7, 1.82, 0.96, 1.45, 0.22, 0.70, 1.45, 2.25, 1.55, 0.95, 0.98)
HATCHBACK = CarShape("hatchback", 4.0, 1.76, 0.95, 1.48, 0.2, 0.68, 1.2, 1.95, 0.5, 0.12, 0.95, wheel_r=0.31, wheel_inset=0.7)
SUV = CarShape("suv", 4.7, 1.92, 1.1, 1.78, 0.38, 0.9, 1.35, 2.05, 0.55, 0.15, 1.1, wheel_r=0.37, wheel_inset=0.85, round_r=0.16, tumble=0.1)


def _car_body(s: CarShape, choices) -> list[EntityPart]:
    L, hw = s.length / 2, s.width / 2
    x_ws, x_rf = L - s.bonnet_x, L - s.roof_front_x
    x_rr, x_rw = -L + s.roof_rear_x, -L + s.rear_x
    b, top, r = s.belt, s.roof, s.round_r
    lower = loft(f"{s.name}_lower", [
        (L, hw - 0.12, hw - 0.16, s.clearance + 0.08, s.nose_top - 0.05, r),
        (L - 0.2, hw - 0.02, hw - 0.05, s.clearance, s.nose_top + 0.05, r),
        (L - 0.9, hw, hw - 0.03, s.clearance, b - 0.06, r),
        (x_ws, hw, hw - 0.03, s.clearance, b, r),
        (x_rw - 0.15 if s.rear_x > 0.5 else x_rw, hw, hw - 0.03, s.clearance, b + 0.02, r),
        (-L + 0.15, hw - 0.03, hw - 0.06, s.clearance, s.tail_top, r),
        (-L, hw - 0.1, hw - 0.14, s.clearance + 0.08, s.tail_top - 0.08, r),
    ])
    hw_top = hw - s.tumble
    cabin = loft(f"{s.name}_glass", [
        (x_ws, hw - 0.05, hw - 0.07, b - 0.05, b + 0.01, 0.02),
        (x_rf, hw - 0.06, hw_top, b - 0.05, top - 0.03, 0.1),
        (x_rr, hw - 0.06, hw_top, b - 0.05, top - 0.03, 0.1),
        (x_rw, hw - 0.05, hw - 0.07, b - 0.05, b + 0.01, 0.02),
    ])
    roof = loft(f"{s.name}_roof", [(x_rf + 0.06, hw_top + 0.01, hw_top - 0.04, top - 0.07, top, 0.05),
                                    (x_rr - 0.04, hw_top + 0.01, hw_top - 0.04, top - 0.07, top, 0.05)])
    parts = [paint(lower, choices=choices), glass(cabin), paint(roof, choices=choices)]
    for y in (1.0, -1.0):  # the pillars, just outside the glass
        a = rod(f"{s.name}_a{y:+.0f}", (x_ws - 0.02, y * (hw - 0.05), b), (x_rf + 0.04, y * hw_top, top - 0.05), 0.04)
        c_foot = (x_rw + 0.05, y * (hw - 0.05), b)
        c = hull(f"{s.name}_c{y:+.0f}", [c_foot, (x_rw + 0.35, y * (hw - 0.04), b), (x_rr - 0.03, y * (hw_top + 0.01), top - 0.05),
                                          (x_rr + 0.3, y * (hw_top + 0.01), top - 0.05), (x_rw + 0.2, y * (hw - 0.1), b),
                                          (x_rr + 0.1, y * (hw_top - 0.05), top - 0.05)])
        mid = (x_rf + x_rr) / 2 + 0.1
        bp = rod(f"{s.name}_b{y:+.0f}", (mid, y * (hw - 0.035), b), (mid - 0.02, y * (hw_top + 0.01), top - 0.05), 0.045)
        parts += [paint(a, choices=choices), paint(c, choices=choices), part(bp, TRIM, roughness=0.4)]
    bumper = Box(size_m=(0.12, s.width - 0.3, 0.18))
    grille = Box(size_m=(0.03, s.width * 0.45, 0.16))
    parts += [part(bumper, TRIM, (L - 0.03, 0.0, s.clearance + 0.12), roughness=0.6),
              part(bumper, TRIM, (-L + 0.04, 0.0, s.clearance + 0.12), roughness=0.6),
              part(grille, TRIM, (L - 0.06, 0.0, s.nose_top - 0.12), roughness=0.5)]
    parts += mirrors(s.name, x_ws - 0.15, hw, b + 0.06, choices)
    # Seen through the glass: the seats' backs and the dashboard, inside the glass (so ground
    # truth drops them as pieces: they never change a silhouette).
    rake = (x_ws - x_rf) / (top - b)
    parts += [part(Box(size_m=(0.3, s.width - 0.5, 0.12)), INTERIOR, (x_ws - 0.12 * rake - 0.25, 0.0, b + 0.04), roughness=0.8)]
    parts += [part(Box(size_m=(0.14, s.width - 0.6, 0.4)), INTERIOR, (x, 0.0, b + 0.18), roughness=0.8)
              for x in (x_rf - 0.7, x_rr + 0.1) if x > x_rw + 0.3]
    return parts


def car_template(s: CarShape, name: str | None = None, choices=PAINT, extra=()) -> EntityTemplate:
    L, hw = s.length / 2, s.width / 2
    joints, wheel_parts = wheels((L - s.wheel_inset,), (-L + s.wheel_inset,), hw - 0.12, s.wheel_r, 0.22)
    return EntityTemplate(
        name=name or s.name,
        class_name="car",
        joints=joints,
        parts=[*_car_body(s, choices), *extra, *wheel_parts,
               *lamps(L - 0.01, -L + 0.01, hw - 0.3, s.nose_top - 0.1, s.tail_top - 0.12),
               *plates(L + 0.035, -L - 0.02, s.clearance + 0.22, s.clearance + 0.34)],
        mounts=[MountPoint(name="dashboard", offset_m=(L - s.bonnet_x - 0.3, 0.35, s.belt + 0.3), tilt_deg=-5),
                MountPoint(name="roof", offset_m=(0.0, 0.0, s.roof + 0.1))],
    )


def sedan(name: str = "sedan") -> EntityTemplate:
    return car_template(SEDAN, name)


def hatchback() -> EntityTemplate:
    return car_template(HATCHBACK)


def suv() -> EntityTemplate:
    return car_template(SUV)


def taxi() -> EntityTemplate:
    sign = hull("taxi_sign", np.concatenate([section(x, 0.22, 0.17, 0.0, 0.16, 0.03, 2) for x in (-0.17, 0.17)]))
    return car_template(SEDAN, "taxi", TAXI_PAINT, extra=[part(sign, (250, 250, 240), (-0.3, 0.0, SEDAN.roof - 0.01), roughness=0.3, emissive=True)])


def van() -> EntityTemplate:
    L, W, hw = 2.6, 2.0, 1.0
    r = 0.16
    body = loft("van_body", [
        (L - 1.5, hw, hw - 0.05, 0.3, 2.1, r), (-L + 0.02, hw, hw - 0.05, 0.3, 2.1, r), (-L, hw - 0.04, hw - 0.09, 0.34, 2.06, r),
    ])
    nose = loft("van_nose", [(L, hw - 0.12, hw - 0.16, 0.36, 0.9, r), (L - 0.25, hw - 0.02, hw - 0.05, 0.3, 1.05, r),
                             (L - 0.65, hw, hw - 0.04, 0.3, 1.12, r), (L - 1.5, hw, hw - 0.04, 0.3, 1.12, r)])
    cab_glass = loft("van_glass", [(L - 0.7, hw - 0.04, hw - 0.07, 1.08, 1.14, 0.02), (L - 1.45, hw - 0.04, hw - 0.1, 1.08, 2.0, 0.1),
                                   (L - 1.52, hw - 0.04, hw - 0.1, 1.08, 2.0, 0.1)])
    joints, wheel_parts = wheels((L - 0.9,), (-L + 1.0,), hw - 0.13, 0.34, 0.22)
    parts = [paint(body, choices=PAINT, metallic=0.2), paint(nose, choices=PAINT, metallic=0.2), glass(cab_glass)]
    for y in (1.0, -1.0):
        parts.append(paint(rod(f"van_a{y:+.0f}", (L - 0.72, y * (hw - 0.05), 1.12), (L - 1.43, y * (hw - 0.1), 1.98), 0.045), choices=PAINT, metallic=0.2))
        parts.append(glass(Box(size_m=(0.9, 0.02, 0.6)), (L - 2.2, y * (hw + 0.005), 1.55)))  # side windows behind the cab
    parts += [part(Box(size_m=(0.12, W - 0.3, 0.2)), TRIM, (L - 0.03, 0.0, 0.45), roughness=0.6),
              part(Box(size_m=(0.12, W - 0.2, 0.2)), TRIM, (-L + 0.02, 0.0, 0.45), roughness=0.6),
              part(Box(size_m=(0.02, 0.02, 1.5)), TRIM, (L - 2.9, -hw - 0.005, 1.15)),  # the sliding door's seam
              *mirrors("van", L - 0.75, hw, 1.25, PAINT), *wheel_parts,
              *lamps(L - 0.08, -L + 0.02, hw - 0.25, 0.85, 1.0), *plates(L + 0.035, -L - 0.03, 0.55, 0.62)]
    return EntityTemplate(name="van", class_name="car", joints=joints, parts=parts,
                          mounts=[MountPoint(name="dashboard", offset_m=(L - 1.0, 0.4, 1.5), tilt_deg=-5),
                                  MountPoint(name="roof", offset_m=(0.0, 0.0, 2.2))])


def car() -> EntityTemplate:
    """The generic ``car`` template that scenes and tests name: a sedan."""
    return sedan("car")


# --------------------------------------------------------------------------- bus and truck


# The cabin, as city buses are lined: light plastic panels, moquette on cushioned seats,
# yellow grab poles (seen by a camera inside, and through the windows).
CABIN_LINING = (196, 194, 186)
CABIN_FLOOR = (78, 82, 88)  # grey vinyl
SEAT_SHELL = (70, 72, 78)
MOQUETTE = ((38, 52, 104), (104, 34, 44), (44, 46, 54), (30, 86, 92))
HANDRAIL = (232, 184, 22)
CEILING_LAMP = (250, 248, 236)


def _bus_seat(x: float, y: float, floor_top: float, k: int) -> list[EntityPart]:
    """A double seat facing forward at (x, y): a cushion and a raked backrest in moquette on a
    plastic shell, a leg on the aisle side."""
    w = 0.86
    cushion_top = floor_top + 0.45
    back = [(x - 0.2 + dx - dz * 0.2, y + dy * w / 2, cushion_top + dz * 0.62) for dz in (0.0, 1.0) for dx in (0.0, -0.07) for dy in (-1, 1)]
    aisle = y - math.copysign(w / 2 - 0.06, y)
    inside = dict(interior=True)
    return [
        EntityPart(shape=Box(size_m=(0.44, w, 0.09)), offset_m=(x, y, cushion_top - 0.045), color_choices=MOQUETTE, roughness=0.9, **inside),
        EntityPart(shape=hull(f"bus_seat_back_{k}", back), color_choices=MOQUETTE, roughness=0.9, **inside),
        part(Box(size_m=(0.42, w - 0.02, 0.05)), SEAT_SHELL, (x - 0.01, y, cushion_top - 0.115), roughness=0.6, **inside),
        part(Box(size_m=(0.06, 0.06, 0.38)), SEAT_SHELL, (x, aisle, floor_top + 0.19), roughness=0.4, metallic=0.5, **inside),
    ]


def bus(length_m: float = 12.0, width_m: float = 2.55) -> EntityTemplate:
    L, hw = length_m / 2, width_m / 2
    wall = 0.08
    floor_z = 0.55
    floor_top = floor_z + 0.075
    ceiling_z = 2.92
    inner = hw - wall  # the walls' inside face
    r_w = 0.5
    joints, wheel_parts = wheels((L - 2.5,), (-L + 3.2,), hw - 0.14, r_w, 0.3)
    bp = dict(choices=BUS_PAINT, metallic=0.15)
    housings = (L - 2.5, -L + 3.2)
    doors = (L - 1.1, -0.6)  # on the kerb side (right, y < 0)
    # The shell is closed (its pieces overlap), so nothing inside it ever widens the bus's
    # silhouette: ground truth skips the parts marked interior (tests/test_vehicles.py).
    parts = [
        part(Box(size_m=(length_m - 0.2, width_m - 0.1, 0.15)), CABIN_FLOOR, (0.0, 0.0, floor_z), roughness=0.8),
        paint(loft("bus_roof", [(L - 0.05, hw - 0.02, hw - 0.2, 2.95, 3.2, 0.2), (-L + 0.05, hw - 0.02, hw - 0.2, 2.95, 3.2, 0.2)]), **bp),
        *[paint(Box(size_m=(length_m - 0.1, wall, 1.35)), (0.0, y * (hw - wall / 2), 1.05), **bp) for y in (1.0, -1.0)],
        # The windows' rubber seal along the sill, over the waist panels' top.
        *[part(Box(size_m=(length_m - 0.1, wall + 0.04, 0.03)), TRIM, (0.0, y * (hw - wall / 2 - 0.01), 1.73), roughness=0.7) for y in (1.0, -1.0)],
        # Rain gutters along the roof's edges, closing the cabin under the roof's rounded corners.
        *[paint(Box(size_m=(length_m - 0.1, wall, 0.2)), (0.0, y * (hw - wall / 2), 3.0), **bp) for y in (1.0, -1.0)],
        # The side windows, from the waist panels' top into the roof, back into the rear wall.
        *[glass(Box(size_m=(length_m - 0.2, wall * 0.6, 1.24)), (0.0, y * (hw - wall / 2), 2.34)) for y in (1.0, -1.0)],
        # Window posts between the panes.
        *[part(Box(size_m=(0.1, wall + 0.02, 1.22)), TRIM, (x, y * (hw - wall / 2), 2.34)) for x in np.linspace(-L + 1.2, L - 1.6, 8) for y in (1.0, -1.0)],
        # The front: a raked windscreen over a rounded panel, a header over it carrying the destination display.
        paint(loft("bus_front", [(L, hw - 0.1, hw - 0.08, 0.35, 1.7, 0.12), (L - 0.25, hw, hw, 0.3, 1.75, 0.1)]), **bp),
        glass(loft("bus_screen", [(L - 0.02, hw - 0.04, hw - 0.06, 1.72, 1.78, 0.02), (L - 0.16, hw - 0.04, hw - 0.06, 2.6, 2.66, 0.02),
                                  (L - 0.26, hw - 0.04, hw - 0.06, 1.72, 2.66, 0.02)])),
        paint(Box(size_m=(0.25, width_m - 0.05, 0.37)), (L - 0.375, 0.0, 2.785), **bp),
        part(Box(size_m=(0.2, width_m - 0.3, 0.26)), (255, 150, 20), (L - 0.2, 0.0, 2.8), roughness=0.2, emissive=True),
        paint(Box(size_m=(0.12, width_m - 0.05, 2.6)), (-L + 0.06, 0.0, 1.65), **bp),
        glass(Box(size_m=(0.03, width_m * 0.7, 0.8)), (-L - 0.005, 0.0, 2.3)),
        # Doors on the kerb side (right): glass leaves in dark frames.
        *[glass(Box(size_m=(1.1, 0.03, 1.9)), (x, -hw - 0.01, 1.5)) for x in doors],
        *[part(Box(size_m=(1.2, 0.02, 0.08)), TRIM, (x, -hw - 0.025, 2.47)) for x in doors],
        part(Box(size_m=(0.14, width_m - 0.2, 0.22)), TRIM, (L + 0.01, 0.0, 0.42), roughness=0.6),
        part(Box(size_m=(0.14, width_m - 0.2, 0.22)), TRIM, (-L - 0.01, 0.0, 0.42), roughness=0.6),
        *mirrors("bus", L - 0.1, hw, 2.3, BUS_PAINT),
        *wheel_parts,
        *lamps(L + 0.01, -L - 0.01, hw - 0.35, 0.7, 0.8, size=(0.05, 0.32, 0.16)),
        *plates(L + 0.08, -L - 0.02, 0.6, 0.95),
    ]
    inside = dict(interior=True)
    # The lining: a ceiling, coves over the windows with the lamp strips, waist panels, the rear wall.
    parts += [
        part(Box(size_m=(length_m - 0.45, 2 * inner - 0.02, 0.03)), CABIN_LINING, (-0.1, 0.0, ceiling_z), roughness=0.6, **inside),
        *[part(Box(size_m=(length_m - 0.6, 0.22, 0.1)), CABIN_LINING, (-0.15, y * (inner - 0.12), ceiling_z - 0.07), roughness=0.6, **inside)
          for y in (1.0, -1.0)],
        *[part(Box(size_m=(length_m - 1.4, 0.1, 0.015)), CEILING_LAMP, (-0.3, y * (inner - 0.18), ceiling_z - 0.1275), roughness=0.2, emissive=True, **inside)
          for y in (1.0, -1.0)],
        *[part(Box(size_m=(length_m - 0.4, 0.02, 1.08)), CABIN_LINING, (-0.05, y * (inner - 0.011), floor_top + 0.55), roughness=0.6, **inside)
          for y in (1.0, -1.0)],
        part(Box(size_m=(0.02, 2 * inner - 0.02, ceiling_z - floor_top - 0.02)), CABIN_LINING, (-L + 0.131, 0.0, (ceiling_z + floor_top) / 2), roughness=0.6, **inside),
    ]
    # Over each wheel a raised platform to the aisle, boxing in the wheel housing, two double seats on it.
    raise_m, aisle_m = 0.5, 0.28
    parts += [part(Box(size_m=(1.35, inner - aisle_m, raise_m)), SEAT_SHELL, (x, y * (inner + aisle_m) / 2, floor_top + raise_m / 2), roughness=0.7, **inside)
              for x in housings for y in (1.0, -1.0)]
    raised = [(x + dx, y * 0.72) for x in housings for dx in (-0.35, 0.45) for y in (1.0, -1.0)]
    for k, (x, y) in enumerate(raised):
        parts += _bus_seat(float(x), y, floor_top + raise_m, 100 + k)
    # Seats in rows 0.8 m apart, none over the wheel housings nor in the middle door's way, the driver's place left free.
    seats = [(x, y * 0.72) for x in np.arange(-L + 0.7, L - 3.0, 0.8) for y in (1.0, -1.0)
             if all(abs(x - h) > 0.85 for h in housings) and not (y < 0 and abs(x - doors[1]) < 1.0)]
    for k, (x, y) in enumerate(seats):
        parts += _bus_seat(float(x), y, floor_top, k)
    # Yellow grab poles on the aisle, floor to ceiling, at every other row and beside the doors; two rails under the ceiling.
    poles = [(x + 0.4, math.copysign(0.25, y)) for x, y in seats[::4]] + [(x + dx, -inner + 0.12) for x in doors for dx in (-0.65, 0.65)]
    parts += [part(rod(f"bus_pole_{k}", (x, y, floor_top), (x, y, ceiling_z - 0.015), 0.018), HANDRAIL, roughness=0.3, metallic=0.6, **inside)
              for k, (x, y) in enumerate(poles)]
    parts += [part(rod(f"bus_rail_{y:+.0f}", (-L + 0.5, y * 0.42, 2.5), (L - 1.0, y * 0.42, 2.5), 0.016), HANDRAIL, roughness=0.3, metallic=0.6, **inside)
              for y in (1.0, -1.0)]
    return EntityTemplate(
        name="bus", class_name="bus_truck", joints=joints, parts=parts,
        # Just ahead of the windscreen looking forward, and a CCTV camera inside at the front looking back.
        mounts=[MountPoint(name="front", offset_m=(L + 0.2, 0.0, 2.6), tilt_deg=-8),
                MountPoint(name="inside", offset_m=(L - 0.6, hw - 0.4, 2.7), pan_deg=180, tilt_deg=-20)],
    )


def truck(length_m: float = 8.0, width_m: float = 2.5) -> EntityTemplate:
    L, hw = length_m / 2, width_m / 2
    cab = 2.1
    x_cab = L - cab  # back of the cab
    joints, wheel_parts = wheels((L - 1.15,), (-L + 1.5, -L + 2.75), hw - 0.16, 0.5, 0.3)
    tp = dict(choices=TRUCK_PAINT, metallic=0.15)
    cab_body = loft("truck_cab", [(L, hw - 0.1, hw - 0.15, 0.55, 1.55, 0.15), (L - 0.15, hw - 0.02, hw - 0.06, 0.5, 1.6, 0.12),
                                  (x_cab + 0.05, hw - 0.02, hw - 0.06, 0.5, 1.6, 0.12)])
    upper = loft("truck_upper", [(L - 0.35, hw - 0.05, hw - 0.15, 2.55, 3.1, 0.2), (x_cab + 0.05, hw - 0.04, hw - 0.12, 1.55, 3.1, 0.2),
                                 (L - 0.2, hw - 0.05, hw - 0.1, 1.55, 1.6, 0.02)])
    screen = loft("truck_screen", [(L - 0.13, hw - 0.12, hw - 0.14, 1.6, 1.66, 0.02), (L - 0.32, hw - 0.14, hw - 0.18, 2.5, 2.56, 0.02),
                                   (L - 0.5, hw - 0.14, hw - 0.18, 1.6, 2.56, 0.02)])
    parts = [
        paint(cab_body, **tp), paint(upper, **tp), glass(screen),
        *[glass(Box(size_m=(0.9, 0.02, 0.75)), (L - 0.95, y * (hw - 0.045), 2.05)) for y in (1.0, -1.0)],  # side windows
        part(Box(size_m=(0.04, width_m * 0.6, 0.5)), TRIM, (L + 0.005, 0.0, 1.05), roughness=0.5),  # grille
        part(Box(size_m=(0.18, width_m - 0.1, 0.3)), TRIM, (L + 0.02, 0.0, 0.55), roughness=0.6),  # bumper
        part(Box(size_m=(length_m - 0.3, 0.9, 0.3)), (40, 40, 42), (-0.15, 0.0, 0.75)),  # chassis
        EntityPart(shape=Box(size_m=(length_m - cab - 0.25, width_m, 2.45)), offset_m=((x_cab - L) / 2 - 0.05, 0.0, 2.2), color_choices=CARGO, roughness=0.5),
        part(Box(size_m=(0.03, width_m - 0.1, 0.05)), TRIM, (-L - 0.06, 0.0, 1.0)),  # rear underrun guard
        *mirrors("truck", L - 0.3, hw, 2.2, TRUCK_PAINT),
        *wheel_parts,
        *lamps(L + 0.04, -L - 0.07, hw - 0.3, 0.75, 1.05, size=(0.05, 0.3, 0.15)),
        *plates(L + 0.12, -L - 0.09, 0.82, 0.8),
    ]
    return EntityTemplate(name="truck", class_name="bus_truck", joints=joints, parts=parts,
                          mounts=[MountPoint(name="cab", offset_m=(L + 0.1, 0.0, 2.5), tilt_deg=-5)])


# --------------------------------------------------------------------------- two wheels and a rider


@dataclass(frozen=True)
class Saddle:
    """Where a two-wheeler's rider sits, in the vehicle's frame: the hips' centre on the seat,
    the torso's lean forward, and whether the feet turn pedals (a bicycle) or rest on pegs.
    The rider is a person of their own (mss_server/world/world.py, ``gait.riding``)."""

    hip_m: tuple[float, float, float]
    hand_m: tuple[float, float, float]  # the handlebar's grips' centre: the arms reach for it
    lean_deg: float
    pedals: bool
    helmet: str = "none"  # "full_face", or "cycling" for a share of riders (people.identity.rider_identity)


def motorbike() -> EntityTemplate:
    r, wb = 0.31, 1.42
    xf, xr = wb / 2, -wb / 2
    joints = [Joint(name="steer_0", pivot_m=(xf, 0.0, r), axis="z"), Joint(name="spin_0", pivot_m=(xf, 0.0, r), axis="y", parent="steer_0"),
              Joint(name="spin_1", pivot_m=(xr, 0.0, r), axis="y")]
    tyre = Cylinder(radius_m=r, height_m=0.13, sections=16)
    disc = Cylinder(radius_m=r * 0.6, height_m=0.14, sections=10)
    spoke = Box(size_m=(r * 0.5, 0.15, 0.035))
    wheel = []
    for j in ("spin_0", "spin_1"):
        wheel += [part(tyre, TYRE, roughness=0.9, joint=j, rotation_deg=(90.0, 0.0, 0.0)),
                  part(disc, RIM, roughness=0.3, metallic=0.8, joint=j, rotation_deg=(90.0, 0.0, 0.0)),
                  *[part(spoke, TRIM, (math.cos(a) * r * 0.3, 0.0, math.sin(a) * r * 0.3), joint=j, rotation_deg=(0.0, -math.degrees(a), 0.0))
                    for a in np.linspace(0, 2 * math.pi, 3, endpoint=False)]]
    fork = [part(rod(f"moto_fork{y:+.1f}", (0.0, y, 0.0), (-0.22, y, 0.55), 0.025), CHROME, roughness=0.2, metallic=0.9, joint="steer_0")
            for y in (0.09, -0.09)]
    tank = hull("moto_tank", np.concatenate([section(x, 0.15, 0.12, z0, z1, 0.06, 2) for x, z0, z1 in ((0.35, 0.62, 0.95), (-0.05, 0.62, 0.98))]))
    engine = hull("moto_engine", np.concatenate([section(x, 0.17, 0.15, 0.22, 0.62, 0.06, 2) for x in (0.3, -0.2)]))
    seat = hull("moto_seat", np.concatenate([section(x, 0.13, 0.11, 0.78, z, 0.04, 2) for x, z in ((-0.05, 0.88), (-0.6, 0.9))]))
    tail = hull("moto_tail", np.concatenate([section(x, 0.1, 0.08, z0, z1, 0.04, 2) for x, z0, z1 in ((-0.4, 0.6, 0.85), (-0.85, 0.72, 0.86))]))
    parts = [
        *wheel, *fork,
        paint(tank), part(engine, (60, 60, 62), roughness=0.4, metallic=0.6), part(seat, (20, 20, 20), roughness=0.7), paint(tail),
        part(rod("moto_frame", (-0.15, 0.0, 0.5), (xr, 0.0, r), 0.04), (40, 40, 42), roughness=0.4),  # swingarm
        part(rod("moto_exhaust", (0.1, -0.2, 0.28), (-0.75, -0.2, 0.45), 0.05), CHROME, roughness=0.2, metallic=0.9),
        part(rod("moto_bar", (xf - 0.18, 0.36, 1.0), (xf - 0.18, -0.36, 1.0), 0.02), TRIM),
        part(Sphere(radius_m=0.09, subdivisions=1), HEAD, (xf - 0.08, 0.0, 0.85), roughness=0.1, emissive=True),
        part(Box(size_m=(0.04, 0.14, 0.06)), TAIL, (-0.86, 0.0, 0.8), roughness=0.1, emissive=True, lamp="brake"),
        *[part(Box(size_m=(0.05, 0.04, 0.04)), AMBER, (x, y, z), roughness=0.1, lamp="indicator_left" if y > 0 else "indicator_right")
          for x, z in ((xf - 0.1, 0.85), (-0.84, 0.8)) for y in (0.16, -0.16)],
        part(Box(size_m=(0.012, 0.2, 0.14)), (240, 240, 235), (-0.88, 0.0, 0.66), roughness=0.4, plate=True, rotation_deg=(0.0, 0.0, 180.0)),
    ]
    return EntityTemplate(name="motorbike", class_name="car", joints=joints, parts=parts,
                          mounts=[MountPoint(name="helmet", offset_m=(0.1, 0.0, 1.75), tilt_deg=-5)])


def bicycle() -> EntityTemplate:
    r, wb = 0.34, 1.05
    xf, xr = wb / 2, -wb / 2
    joints = [Joint(name="steer_0", pivot_m=(xf, 0.0, r), axis="z"), Joint(name="spin_0", pivot_m=(xf, 0.0, r), axis="y", parent="steer_0"),
              Joint(name="spin_1", pivot_m=(xr, 0.0, r), axis="y")]
    wheel = []
    rim = Box(size_m=(2 * math.pi * r / 12 + 0.01, 0.035, 0.04))
    spoke = Box(size_m=(2 * r - 0.06, 0.01, 0.01))
    for j in ("spin_0", "spin_1"):  # a tyre of 12 segments and 3 spokes across: the wheel is open
        wheel += [part(rim, TYRE, (math.cos(a) * (r - 0.02), 0.0, math.sin(a) * (r - 0.02)), roughness=0.9, joint=j,
                       rotation_deg=(0.0, -math.degrees(a) - 90.0, 0.0)) for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)]
        wheel += [part(spoke, RIM, (0.0, 0.0, 0.0), roughness=0.3, metallic=0.8, joint=j, rotation_deg=(0.0, -math.degrees(a), 0.0))
                  for a in np.linspace(0, math.pi, 3, endpoint=False)]
    bb = (0.0, 0.0, 0.3)  # bottom bracket
    seat_top = (-0.2, 0.0, 0.82)
    head_top = (xf - 0.12, 0.0, 0.85)
    tube = dict(choices=PAINT, metallic=0.5)
    parts = [
        *wheel,
        part(rod("bike_fork", (0.0, 0.0, 0.0), (head_top[0] - xf, 0.0, 0.5), 0.02), CHROME, roughness=0.2, metallic=0.9, joint="steer_0"),
        paint(rod("bike_down", bb, head_top, 0.025), **tube), paint(rod("bike_top", seat_top, head_top, 0.022), **tube),
        paint(rod("bike_seat", bb, seat_top, 0.022), **tube), paint(rod("bike_stay", bb, (xr, 0.0, r), 0.018), **tube),
        paint(rod("bike_stay2", seat_top, (xr, 0.0, r), 0.016), **tube),
        part(hull("bike_saddle", np.concatenate([section(x, 0.08, 0.06, 0.86, 0.9, 0.02, 2) for x in (-0.1, -0.32)])), (20, 20, 20), roughness=0.7),
        part(rod("bike_bar", (head_top[0] + 0.02, 0.3, 0.98), (head_top[0] + 0.02, -0.3, 0.98), 0.014), TRIM),
        part(rod("bike_stem", head_top, (head_top[0] + 0.02, 0.0, 0.98), 0.016), TRIM),
        part(Box(size_m=(0.02, 0.06, 0.03)), TAIL, (-0.42, 0.0, 0.8), roughness=0.1, emissive=True),  # rear reflector
    ]
    return EntityTemplate(name="bicycle", class_name="car", joints=joints, parts=parts,
                          mounts=[MountPoint(name="head", offset_m=(0.1, 0.0, 1.65), tilt_deg=-5)])


# The two-wheelers' riders: people seated on them (the hips 6 cm above the seat's top).
SADDLES = {"motorbike": Saddle(hip_m=(-0.18, 0.0, 0.96), hand_m=(0.53, 0.0, 1.0), lean_deg=26.0, pedals=False, helmet="full_face"),
           "bicycle": Saddle(hip_m=(-0.2, 0.0, 0.95), hand_m=(0.425, 0.0, 0.98), lean_deg=30.0, pedals=True, helmet="cycling")}

# `car` (a sedan under that name) stays for scenes and tests that name it; the city drives the others.
ROAD_VEHICLES = (sedan, hatchback, suv, van, taxi, bus, truck, motorbike, bicycle)


def appearance_key(entity_name: str) -> int:
    """What picks an entity's paint (or clothes) and registration: a CRC-32 of its name, which
    stays when a scene gains objects and the instance ids after them shift."""
    return zlib.crc32(entity_name.encode())


def plate_text(key: int, seed: int = 0) -> str:
    """A vehicle's registration, random but fixed by its :func:`appearance_key`: e.g. ``KX 472 BT``."""
    rng = random.Random(f"plate/{seed}/{key}")
    letters = "ABCDEFGHJKLMNPRSTUVWXYZ"  # no I, O, Q: they read as digits
    return f"{''.join(rng.choices(letters, k=2))} {rng.randrange(1, 1000):03d} {''.join(rng.choices(letters, k=2))}"
