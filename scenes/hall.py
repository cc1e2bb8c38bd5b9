"""The EPS hall (Lite and Full): the entrance hall of a university building, built on the same
polygons the crowd walks in (``scenes.crowd_spec.eps_hall_crowd``): tiled floor, walls with
the doors cut out, a staircase, reception desk, desks with benches, pillars, vending
machines, a notice board, ceiling lights."""

from __future__ import annotations

from shapely.geometry import Polygon
from shapely.geometry import box as rect
from shapely.ops import unary_union

from scenes import procedural as pg
from scenes import templates
from scenes.crowd_spec import CrowdSpec, eps_hall_crowd
from scenes.spec import Lighting, PointLight, SceneCamera, SceneSpec

WALL_HEIGHT_M = 6.0
WALL_THICKNESS_M = 0.3
DOOR_HEIGHT_M = 2.6


def _walls(crowd: CrowdSpec):
    floor = Polygon(crowd.walkable_m)
    ring = floor.buffer(WALL_THICKNESS_M, join_style="mitre").difference(floor)
    doors = unary_union([Polygon(a.polygon_m).buffer(0.35, join_style="mitre") for a in [*crowd.entrances, *crowd.exits]])
    openings = ring.intersection(doors)
    solid = ring.difference(doors)
    walls = [pg.prism(p, 0.0, WALL_HEIGHT_M) for p in getattr(solid, "geoms", [solid]) if p.area > 0.01]
    lintels = [pg.prism(p, DOOR_HEIGHT_M, WALL_HEIGHT_M) for p in getattr(openings, "geoms", [openings]) if p.area > 0.01]
    return walls + lintels, openings


def _stairs(area: Polygon, first_step_x: float, steps: int = 16, rise_m: float = 0.18):
    """Steps climbing west from ``first_step_x`` inside the staircase footprint."""
    x0, y0, x1, y1 = area.bounds
    run = (first_step_x - x0) / (steps + 2)
    meshes = []
    for k in range(steps):
        xa = first_step_x - (k + 1) * run
        meshes.append(pg.prism(rect(x0, y0, xa + run, y1), 0.0, (k + 1) * rise_m))
    return meshes


def build(full: bool, seed: int = 0) -> SceneSpec:
    crowd = eps_hall_crowd(full, seed)
    floor = Polygon(crowd.walkable_m)
    areas = {a.name: Polygon(a.polygon_m) for a in crowd.obstacles}
    walls, openings = _walls(crowd)
    x0, y0, x1, y1 = floor.bounds
    structure, furniture, glass = [], [], []
    for name, poly in areas.items():
        if name.startswith("pillar"):
            structure.append(pg.prism(poly, 0.0, WALL_HEIGHT_M))
        elif name == "main_stairs":
            structure += _stairs(poly, poly.bounds[2])
        elif name == "reception_desk":
            furniture.append(pg.prism(poly, 0.0, 1.1))
        elif name.startswith("bench_row"):
            bx0, by0, bx1, by1 = poly.bounds
            furniture.append(pg.prism(rect(bx0, by0, bx1, by1), 0.7, 0.76))  # desk top
            for px in (bx0 + 0.1, bx1 - 0.15):
                furniture.append(pg.prism(rect(px, by0 + 0.05, px + 0.05, by1 - 0.05), 0.0, 0.7))
            furniture.append(pg.prism(rect(bx0, by1 - 0.25, bx1, by1), 0.0, 0.45))  # the bench
        elif name == "vending_machines":
            furniture.append(pg.prism(poly, 0.0, 1.9))
            glass.append(pg.prism(rect(poly.bounds[0] + 0.2, poly.bounds[3] - 0.02, poly.bounds[2] - 0.2, poly.bounds[3] + 0.01), 0.8, 1.7))
    # The notice board on the west wall, and glass over the door openings above head height.
    furniture.append(pg.box((0.04, 3.0, 1.2), (0.02, (y0 + y1) / 2 - 2.0, 1.6)))
    for p in getattr(openings, "geoms", [openings]):
        if p.area > 0.01:
            glass.append(pg.prism(p.buffer(-0.12), DOOR_HEIGHT_M - 0.05, DOOR_HEIGHT_M))
    lights, panels = [], []
    for gx in range(int((x1 - x0) // 6)):
        for gy in range(int((y1 - y0) // 6)):
            x, y = x0 + 3 + gx * 6, y0 + 3 + gy * 6
            if floor.buffer(-1.0).contains(Polygon([(x - 0.6, y - 0.6), (x + 0.6, y - 0.6), (x + 0.6, y + 0.6), (x - 0.6, y + 0.6)])):
                panels.append(pg.box((1.2, 1.2, 0.05), (x, y, WALL_HEIGHT_M - 0.03)))
                lights.append(PointLight(position_m=(x, y, WALL_HEIGHT_M - 0.4), power_w=900.0, color_rgb=(255, 244, 229), night_only=False))
    outside = rect(x0 - 30, y0 - 40, x1 + 30, y0 - WALL_THICKNESS_M)  # the forecourt seen through the doors
    objects = [
        pg.merged_object("floor", [pg.flat(floor, 0.0)], "structure", color_rgb=(200, 195, 185), roughness=0.35, texture="tiles", texture_scale_m=0.6),
        pg.merged_object("ceiling", [pg.flat(floor, WALL_HEIGHT_M)], "structure", color_rgb=(235, 235, 232), roughness=0.9),
        pg.merged_object("walls", walls, "structure", color_rgb=(225, 220, 205), roughness=0.8, texture="noise", texture_scale_m=2.0),
        pg.merged_object("stairs_and_pillars", structure, "structure", color_rgb=(170, 165, 160), roughness=0.6, texture="noise", texture_scale_m=1.0),
        pg.merged_object("furniture", furniture, "other", color_rgb=(150, 105, 65), roughness=0.5, texture="noise", texture_scale_m=0.4),
        pg.merged_object("glass", glass, "structure", color_rgb=(90, 120, 140), roughness=0.05),
        pg.merged_object("light_panels", panels, "structure", color_rgb=(255, 250, 240), roughness=0.3, emissive=True),
        pg.merged_object("forecourt", [pg.flat(outside, -0.01)], "sidewalk", color_rgb=(160, 155, 150), roughness=0.8, texture="tiles", texture_scale_m=1.2),
    ]
    h = WALL_HEIGHT_M - 0.6
    door = next(a for a in crowd.entrances if a.name == "main_door")
    dx = sum(p[0] for p in door.polygon_m) / len(door.polygon_m)
    cameras = [
        SceneCamera(name="corner_sw", position_m=(x0 + 0.5, y0 + 0.5, h), look_at_m=((x0 + x1) / 2, (y0 + y1) / 2, 0.8), fov_deg=80.0),
        SceneCamera(name="corner_ne", position_m=(x1 - 0.5 if not full else 23.5, y1 - 0.5, h), look_at_m=((x0 + x1) / 2, (y0 + y1) / 2, 0.8), fov_deg=80.0),
        SceneCamera(name="entrance_ptz", type="ptz", position_m=(dx, y0 + 0.6, DOOR_HEIGHT_M + 0.6), look_at_m=(dx, (y0 + y1) / 2, 1.0), fov_deg=70.0),
        SceneCamera(name="stairs", position_m=(x0 + 0.5, y1 - 0.5, h), look_at_m=(x0 + (x1 - x0) * 0.45, y1 - 3.0, 1.0), fov_deg=70.0),
        SceneCamera(name="overview", type="mobile", position_m=((x0 + x1) / 2, (y0 + y1) / 2, WALL_HEIGHT_M - 0.3), pan_deg=90.0, tilt_deg=-90.0, fov_deg=110.0),
    ]
    return SceneSpec(
        name="eps_full" if full else "eps_lite",
        description=("EPS hall, full: ~600 m² L-shaped entrance hall with stairs, reception, desks, 60 people walking (JuPedSim)" if full
                     else "EPS hall, lite: 250 m² entrance hall with stairs and reception, 30 people walking (JuPedSim)"),
        objects=[o for o in objects if o is not None],
        templates=[templates.person()],
        cameras=cameras,
        lighting=Lighting(sun_elevation_deg=40.0, sun_azimuth_deg=-70.0, sun_strength=2.0, sky_rgb=(170, 195, 225), physical_sky=True),
        lights=lights,
        background_class="sky",
        crowd=crowd,
    )
