"""The EPS hall (Lite and Full): the entrance hall of a university building, built on the same
polygons the crowd walks in (``scenes.crowd_spec.eps_hall_crowd``): tiled floor, walls with
the doors cut out, a staircase, reception desk, desks with benches, pillars, vending
machines, a notice board, ceiling lights."""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import LineString, Polygon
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
    """Steps climbing west from ``first_step_x`` inside the staircase footprint: one column
    per step (the last one the landing, to the west wall). Columns side by side, not nested
    prisms: nested ones had coplanar overlapping side faces, black in Cycles and striped
    (moiré) in Workbench."""
    x0, y0, x1, y1 = area.bounds
    run = (first_step_x - x0) / (steps + 2)
    meshes = []
    for k in range(steps):
        xa = first_step_x - (k + 1) * run
        meshes.append(pg.prism(rect(x0 if k == steps - 1 else xa, y0, xa + run, y1), 0.0, (k + 1) * rise_m))
    return meshes


STREET_LANE_M = 3.2
# AgX exposure for Cycles/EEVEE, measured with benchmarks/exposure.py (mean luma, clipped pixels per camera).
HALL_EXPOSURE_EV = -3.0


def _outside(floor: Polygon, openings, seed: int) -> list:
    """What the doors open onto: a paved forecourt and a threshold under each door (no sky
    gaps), a street with lane markings in front of the hall, buildings across it and beside
    the hall, a corridor behind the east door, street trees and lamps (night only)."""
    import random

    rng = random.Random(seed)
    x0, y0, x1, y1 = floor.bounds
    yk = y0 - WALL_THICKNESS_M - 8.0  # the kerb between the forecourt and the street
    road = rect(x0 - 80, yk - 4 * STREET_LANE_M, x1 + 80, yk)
    walk = rect(x0 - 80, road.bounds[1] - 4.0, x1 + 80, road.bounds[1])
    forecourt = rect(x0 - 80, yk, x1 + 80, y0 + 0.01).difference(floor.buffer(WALL_THICKNESS_M - 0.01, join_style="mitre"))
    thresholds = [pg.flat(p, 0.0) for p in getattr(openings, "geoms", [openings]) if p.area > 0.01]
    walk_top, walk_kerb = pg.prism_top_and_sides(walk, -0.05, 0.15)
    fore_top, fore_kerb = pg.prism_top_and_sides(rect(x0 - 80, yk, x1 + 80, y0 - WALL_THICKNESS_M), -0.05, 0.0)
    marks = [pg.strip(np.array([[x0 - 80, yk - 2 * STREET_LANE_M], [x1 + 80, yk - 2 * STREET_LANE_M]]), 0.12, 0.01)]
    for lane in (1, 3):
        marks += [pg.strip(piece, 0.12, 0.01) for piece in pg.dashes(np.array([[x0 - 80, yk - lane * STREET_LANE_M], [x1 + 80, yk - lane * STREET_LANE_M]]), 3.0, 6.0)]
    # Buildings across the street (with side streets between them) and on either side of the hall.
    across, y_back = [], walk.bounds[1] - 1.0
    x = x0 - 80
    while x < x1 + 70:
        w = rng.uniform(14, 28)
        across.append((rect(x, y_back - rng.uniform(12, 20), x + w, y_back), rng.choice([9.6, 12.8, 16.0, 19.2])))
        x += w + (rng.uniform(8, 12) if rng.random() < 0.3 else 0.5)
    beside = [(rect(x0 - 40, yk + 2.0, x0 - 6.0, y1 + 20.0), 12.8), (rect(x1 + 12.0, yk + 2.0, x1 + 40, y1 + 20.0), 16.0)]
    facades: dict[int, list] = {}
    windows = []
    for footprint, height in across + beside:
        facades.setdefault(rng.randrange(3), []).append(pg.prism(footprint, 0.0, height))
        fx0, fy0, fx1, fy1 = footprint.bounds
        if footprint in [f for f, _ in across]:  # windows on the street side
            for k in range(int((fx1 - fx0) // 3.0)):
                for f in range(int((height - 1.0) // 3.2)):
                    windows.append(pg.facade_quad(1.4, 1.5, (fx0 + 1.5 + 3.0 * k, fy1 + 0.03, f * 3.2 + 1.6), 0.0))
    looks = [((165, 92, 72), "brick"), ((196, 192, 182), "concrete"), ((222, 214, 196), "plaster")]
    trunks, crowns = [], []
    for k, xt in enumerate(np.arange(x0 - 70, x1 + 70, 12.0)):
        trunks.append(pg.cylinder(0.18, 3.0, (xt, yk + 1.0, 0.0), 8))
        crowns.append(pg.crown(rng.uniform(1.6, 2.2), (xt, yk + 1.0, 4.6)))
    # The corridor behind the east opening: floor, two walls, an end wall and a ceiling at door height.
    corridor: dict[str, list] = {"floor": [], "ceiling": [], "walls": []}
    for p in getattr(openings, "geoms", [openings]):
        bx0, by0, bx1, by1 = p.bounds
        if p.area > 0.01 and bx0 >= x1 - 0.5:
            far = bx1 + 10.0
            corridor["floor"].append(pg.flat(rect(bx1 - 0.01, by0, far, by1), 0.0))
            corridor["ceiling"].append(pg.flat(rect(bx1 - 0.01, by0, far, by1), DOOR_HEIGHT_M))
            corridor["walls"] += [pg.prism(rect(bx1 - 0.01, by0 - 0.2, far, by0), 0.0, DOOR_HEIGHT_M),
                                  pg.prism(rect(bx1 - 0.01, by1, far, by1 + 0.2), 0.0, DOOR_HEIGHT_M), pg.prism(rect(far, by0, far + 0.2, by1), 0.0, DOOR_HEIGHT_M)]
    objects = [
        pg.merged_object("forecourt", [pg.flat(p, -0.005) for p in getattr(forecourt, "geoms", [forecourt]) if p.area > 0.01] + [fore_top, walk_top],
                         "sidewalk", color_rgb=(178, 172, 162), roughness=0.8, texture="paving"),
        pg.merged_object("kerbs", [fore_kerb, walk_kerb], "sidewalk", color_rgb=(165, 162, 155), roughness=0.8, texture="kerb"),
        pg.merged_object("street", [pg.flat(road, -0.05)], "road", color_rgb=(62, 62, 66), roughness=0.8, texture="asphalt"),
        pg.merged_object("street_markings", [m for m in marks if m is not None], "road", color_rgb=(235, 235, 230), roughness=0.6),
        pg.merged_object("ground", [pg.flat(rect(x0 - 400, y0 - 400, x1 + 400, y1 + 400), -0.1)], "vegetation", color_rgb=(80, 125, 55),
                         roughness=0.95, texture="grass"),
        pg.merged_object("street_trees", trunks, "vegetation", casts_shadow=True, color_rgb=(95, 72, 50), roughness=0.95, texture="bark"),
        pg.merged_object("street_crowns", crowns, "vegetation", casts_shadow=True, color_rgb=(70, 125, 55), roughness=0.8, texture="foliage", texture_scale_m=1.5),
        pg.merged_object("windows_across", windows, "building", color_rgb=(55, 70, 85), roughness=0.05),
    ]
    objects += [pg.merged_object(f"buildings_across_{c}", meshes, "building", casts_shadow=True, color_rgb=looks[c][0], roughness=0.9,
                                 texture=looks[c][1], texture_seed=c) for c, meshes in sorted(facades.items())]
    # The thresholds and the corridor's floor, ceiling and walls join the hall's own objects (one object less each).
    return objects, thresholds, corridor


def _wall_runs(floor: Polygon, openings) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The hall's walls seen from inside, door openings cut out: (start, unit direction,
    length) of each straight run, the room on the run's left."""
    ring = np.asarray(floor.exterior.coords)
    if not floor.exterior.is_ccw:
        ring = ring[::-1]
    gaps = openings.buffer(0.05)
    runs = []
    for a, b in zip(ring[:-1], ring[1:]):
        edge = LineString([a, b]).difference(gaps)
        for piece in getattr(edge, "geoms", [edge]):
            if piece.length > 1.0:
                p, q = np.asarray(piece.coords[0]), np.asarray(piece.coords[-1])
                runs.append((p, (q - p) / piece.length, piece.length))
    return runs


PANE_VIEW_V = (0.08, 0.95)  # the part of the window view's height (textures.WINDOW_VIEW_HORIZON) a pane shows


def _pane_uv(offset: float, width_m: float, height_m: float) -> np.ndarray:
    """A pane's texture coordinates (pg.facade_quad's corner order) in the window view: its
    height's share of the panorama, as wide as the pane's proportions, from ``offset``."""
    v0, v1 = PANE_VIEW_V
    u1 = offset + (v1 - v0) * width_m / height_m
    return pg.quad_uv(offset, v0, u1, v1)


def _wall_dressing(floor: Polygon, openings, seed: int) -> list:
    """What makes a wall a hall's wall: a skirting board, wood panelling to 1.2 m, tall windows
    high up, closed doors, posters and exit signs over the door openings."""
    import random

    rng = random.Random(seed + 7)
    skirting, panelling, panes, frames, doors, door_frames, posters, signs = [], [], [], [], [], [], [], []
    pane_uv, view_rng = [], random.Random(seed + 11)  # its own stream: doors and posters stay where they were
    for start, direction, length in _wall_runs(floor, openings):
        inward = np.array([-direction[1], direction[0]])
        yaw = math.atan2(direction[1], direction[0])

        def on_wall(s_m: float, depth_m: float) -> tuple[float, float]:
            x, y = start + direction * s_m + inward * depth_m
            return float(x), float(y)

        skirting.append(pg.facade_quad(length, 0.12, (*on_wall(length / 2, 0.012), 0.06), yaw))
        panelling.append(pg.facade_quad(length, 1.08, (*on_wall(length / 2, 0.008), 0.66), yaw))
        # Windows between 3.4 and 5.4 m, 1.8 m wide, one per 3 m of wall, with mullions.
        windows = int((length - 1.0) // 3.0)
        for k in range(windows):
            s_m = (length - (windows - 1) * 3.0) / 2 + 3.0 * k
            x, y = on_wall(s_m, 0.01)
            panes.append(pg.facade_quad(1.8, 2.0, (x, y, 4.4), yaw))
            pane_uv.append(_pane_uv(view_rng.random(), 1.8, 2.0))
            fx, fy = on_wall(s_m, 0.03)
            # Flat frames and mullions just in front of the pane: two triangles each (boxes cost 17 ms a frame).
            frames += [pg.facade_quad(1.9, 0.08, (fx, fy, z), yaw) for z in (3.38, 5.42)]
            frames += [pg.facade_quad(0.06, 2.0, (*on_wall(s_m + ds, 0.03), 4.4), yaw) for ds in (-0.93, 0.0, 0.93)]
        # Closed doors (offices, toilets) on long runs, away from the corners.
        if length > 8.0:
            for s_m in sorted(rng.sample([float(v) for v in np.arange(2.0, length - 2.0, 2.5)], k=min(2, int(length // 8)))):
                doors.append(pg.box((1.0, 0.05, 2.1), (*on_wall(s_m, 0.025), 1.05), yaw))
                door_frames.append(pg.facade_quad(1.2, 2.2, (*on_wall(s_m, 0.015), 1.1), yaw))
        # Posters at eye height.
        for s_m in np.arange(1.5, length - 1.0, 4.0):
            if rng.random() < 0.45:
                w, h = rng.choice([(0.6, 0.85), (0.85, 0.6), (0.42, 0.6)])
                posters.append(pg.facade_quad(w, h, (*on_wall(float(s_m) + 0.9, 0.02), 1.65), yaw))
    for p in getattr(openings, "geoms", [openings]):
        if p.area > 0.01:
            c = p.centroid
            inside = np.array(floor.exterior.interpolate(floor.exterior.project(c)).coords[0])
            signs.append(pg.box((0.4, 0.05, 0.15), (float(inside[0]), float(inside[1]), DOOR_HEIGHT_M + 0.3)))
    objects = [
        pg.merged_object("skirting", skirting, "wall", color_rgb=(70, 66, 62), roughness=0.5),
        pg.merged_object("wall_panelling", panelling, "wall", color_rgb=(168, 124, 82), roughness=0.5, texture="wood", texture_seed=3),
        pg.merged_object("windows", panes, "window", uv=pane_uv, color_rgb=(196, 214, 232), roughness=0.05, texture="window_view"),
        pg.merged_object("window_frames", frames, "window", color_rgb=(60, 64, 70), roughness=0.4, texture="metal"),
        pg.merged_object("doors", doors, "door", color_rgb=(120, 84, 56), roughness=0.5, texture="wood", texture_seed=5),
        pg.merged_object("door_frames", door_frames, "door", color_rgb=(200, 200, 196), roughness=0.4),
        pg.merged_object("exit_signs", signs, "pole_sign", color_rgb=(30, 170, 80), roughness=0.3, emissive=True),
    ]
    # Posters in a few colours, one object each (a material per colour).
    palette = [(200, 60, 50), (40, 90, 170), (235, 190, 40), (250, 250, 245), (60, 140, 90), (120, 60, 140)]
    for k, colour in enumerate(palette):
        objects.append(pg.merged_object(f"posters_{k}", posters[k::len(palette)], "other", color_rgb=colour, roughness=0.6))
    return objects


def build(full: bool, seed: int = 0) -> SceneSpec:
    crowd = eps_hall_crowd(full, seed)
    floor = Polygon(crowd.walkable_m)
    areas = {a.name: Polygon(a.polygon_m) for a in crowd.obstacles}
    walls, openings = _walls(crowd)
    x0, y0, x1, y1 = floor.bounds
    pillars, stairs, furniture, glass, vending_glass = [], [], [], [], []
    for name, poly in areas.items():
        if name.startswith("pillar"):
            pillars.append(pg.prism(poly, 0.0, WALL_HEIGHT_M))
        elif name == "main_stairs":
            stairs += _stairs(poly, poly.bounds[2])
        elif name == "reception_desk":
            furniture.append(pg.prism(poly, 0.0, 1.1))
        elif name.startswith("bench_row"):
            bx0, by0, bx1, by1 = poly.bounds
            # A desk, and its bench along the north edge, open above so people sit on it
            # (crowd_spec's seats) with their knees under the desk top.
            furniture.append(pg.prism(rect(bx0, by0, bx1, by1 - 0.3), 0.7, 0.76))  # desk top
            for px in (bx0 + 0.1, bx1 - 0.15):
                furniture.append(pg.prism(rect(px, by0 + 0.05, px + 0.05, by1 - 0.35), 0.0, 0.7))
            furniture.append(pg.prism(rect(bx0, by1 - 0.25, bx1, by1), 0.0, 0.45))  # the bench
        elif name == "vending_machines":
            furniture.append(pg.prism(poly, 0.0, 1.9))
            vending_glass.append(pg.prism(rect(poly.bounds[0] + 0.2, poly.bounds[3] - 0.02, poly.bounds[2] - 0.2, poly.bounds[3] + 0.01), 0.8, 1.7))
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
    outside, thresholds, corridor = _outside(floor, openings, seed)
    objects = [
        pg.merged_object("floor", [pg.flat(floor, 0.0), *thresholds, *corridor["floor"]], "floor", color_rgb=(200, 195, 185), roughness=0.35, texture="floor_tiles"),
        pg.merged_object("ceiling", [pg.flat(floor, WALL_HEIGHT_M), *corridor["ceiling"]], "ceiling", color_rgb=(214, 213, 206), roughness=0.9, texture="ceiling_tiles"),
        pg.merged_object("walls", walls + corridor["walls"], "wall", color_rgb=(225, 220, 205), roughness=0.8, texture="plaster"),
        pg.merged_object("stairs", stairs, "stairs", color_rgb=(170, 165, 160), roughness=0.6, texture="concrete"),
        pg.merged_object("pillars", pillars, "structure", color_rgb=(170, 165, 160), roughness=0.6, texture="concrete"),
        pg.merged_object("furniture", furniture, "furniture", casts_shadow=True, color_rgb=(150, 105, 65), roughness=0.5, texture="wood"),
        pg.merged_object("glass", glass, "window", color_rgb=(90, 120, 140), roughness=0.05),
        pg.merged_object("vending_glass", vending_glass, "furniture", color_rgb=(90, 120, 140), roughness=0.05),
        pg.merged_object("light_panels", panels, "ceiling", color_rgb=(255, 250, 240), roughness=0.3, emissive=True),
    ]
    objects += outside + _wall_dressing(floor, openings, seed)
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
        lighting=Lighting(sun_elevation_deg=40.0, sun_azimuth_deg=-70.0, sun_strength=2.0, sky_rgb=(170, 195, 225), physical_sky=True,
                          exposure_ev=HALL_EXPOSURE_EV, planar_shadows="overhead", planar_shadow_opacity=0.4,
                          workbench_light="overhead"),
        lights=lights,
        background_class="sky",
        crowd=crowd,
    )
