"""The city (day and night): streets, sidewalks, crossings and traffic lights built from the
same SUMO network the traffic drives on, blocks of buildings with windows, parks, trees,
street lights and furniture. About 65,000 m² inside the street grid."""

from __future__ import annotations

import math
import random
import zlib

import numpy as np
from shapely.geometry import LineString, Polygon, box as rect
from shapely.ops import unary_union

from mss_client.protocol import SensorModel
from scenes import procedural as pg
from scenes import templates, textures
from scenes.spec import (
    Lighting, PointLight, SceneCamera, SceneEntity, SceneObject, SceneSpec, SignalLamp, SplineMotion, TrafficMotion, Weather,
)
from scenes.traffic_spec import KERB_HEIGHT_M, TrafficSpec

SIDEWALK_HEIGHT_M = KERB_HEIGHT_M
FACADES = [((165, 92, 72), "brick"), ((196, 192, 182), "concrete"), ((92, 98, 110), "glass_facade"), ((140, 95, 80), "brick"), ((222, 214, 196), "plaster")]


def _lane_polygon(lane) -> Polygon:
    return LineString(lane.shape_m).buffer(lane.width_m / 2, cap_style="flat", join_style="mitre")


def _left_normals(line: np.ndarray) -> np.ndarray:
    d = np.diff(line, axis=0)
    d = np.vstack([d, d[-1:]])
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    return np.column_stack([-d[:, 1], d[:, 0]])


def _streets(net, holes: list) -> tuple[list[SceneObject], list]:
    roads = [_lane_polygon(l) for l in net.lanes if l.kind == "road"]
    roads += [Polygon(j.polygon_m) for j in net.junctions if len(j.polygon_m) >= 3]
    road_area = unary_union([p.buffer(0) for p in roads if p.is_valid or p.buffer(0).is_valid])
    walks = unary_union([_lane_polygon(l) for l in net.lanes if l.kind == "sidewalk"]).difference(road_area.buffer(-0.01))
    holes += [road_area, walks]
    meshes_road = [pg.flat(p, 0.0) for p in getattr(road_area, "geoms", [road_area]) if p.area > 0]
    walk_parts = [pg.prism_top_and_sides(p, -0.05, SIDEWALK_HEIGHT_M) for p in getattr(walks, "geoms", [walks]) if p.area > 0.5]
    meshes_walk, meshes_kerb = [t for t, _ in walk_parts], [k for _, k in walk_parts]
    marks = []
    by_edge: dict[str, list] = {}
    for lane in net.lanes:
        if lane.kind == "road":
            by_edge.setdefault(lane.edge_id, []).append(lane)
    for lanes in by_edge.values():
        lanes.sort(key=lambda l: l.index)
        for a, b in zip(lanes, lanes[1:]):  # dashed lines between lanes of one direction
            if len(a.shape_m) == len(b.shape_m):
                for piece in pg.dashes((a.shape_m + b.shape_m) / 2, 3.0, 6.0):
                    marks.append(pg.strip(piece, 0.12, 0.01))
        left = lanes[-1]  # the centre line, on the left edge of the leftmost lane
        centre = left.shape_m + _left_normals(left.shape_m) * (left.width_m / 2 - 0.1)
        marks.append(pg.strip(centre, 0.12, 0.012))
    for lane in net.lanes:
        if lane.kind == "crossing":  # zebra stripes across the crossing
            line = LineString(lane.shape_m)
            for s in np.arange(0.4, line.length - 0.4, 1.0):
                a, b = line.interpolate(s), line.interpolate(min(s + 0.5, line.length))
                marks.append(pg.strip(np.array([[a.x, a.y], [b.x, b.y]]), lane.width_m, 0.013))
    objects = [
        pg.merged_object("roads", meshes_road, "road", color_rgb=(58, 58, 62), roughness=0.8, texture="asphalt", texture_scale_m=1.0),
        pg.merged_object("road_markings", [m for m in marks if m is not None], "road", color_rgb=(235, 235, 230), roughness=0.6),
        pg.merged_object("sidewalks", meshes_walk, "sidewalk", color_rgb=(175, 170, 160), roughness=0.8, texture="paving", texture_scale_m=1.0),
        pg.merged_object("kerbs", meshes_kerb, "sidewalk", color_rgb=(165, 162, 155), roughness=0.8, texture="kerb"),
    ]
    return [o for o in objects if o is not None], [l for l in net.lanes if l.kind == "sidewalk"]


SHOP_SIGN_RGB = [(180, 40, 40), (30, 80, 160), (230, 180, 30), (40, 130, 70), (235, 235, 230), (30, 30, 34)]


def _facade_bays(footprint: Polygon, out_m: float):
    """Each side of a rectangular footprint cut into bays of about 3 m: (yaw, bay width, the
    middle of each bay ``out_m`` in front of the wall)."""
    x0, y0, x1, y1 = footprint.bounds
    for (ax, ay), (bx, by), (nx, ny) in (((x0, y0), (x1, y0), (0, -1)), ((x1, y0), (x1, y1), (1, 0)), ((x1, y1), (x0, y1), (0, 1)), ((x0, y1), (x0, y0), (-1, 0))):
        length = math.hypot(bx - ax, by - ay)
        bays = int(length // 3.0)
        middles = [(ax + (bx - ax) * s / length + nx * out_m, ay + (by - ay) * s / length + ny * out_m)
                   for s in ((k + 0.5) * length / bays for k in range(bays))]
        yield math.atan2(by - ay, bx - ax), length / bays if bays else 0.0, middles


SIGN_HEIGHT_M = 0.55
SIGNAL_ARM_HEIGHT_M = 5.8  # the mast arm that holds an inner lane's signal head over its lane (heads hang 0.6 m under it)


def _sign_uv(row: int, bay: int, bays: int, bay_m: float, reads_along_yaw: bool) -> np.ndarray:
    """The texture coordinates of a sign's quad (pg.facade_quad's corner order) for its
    ``bay``-th of ``bays`` bays: the middle of band ``row``, as long as the whole sign keeps
    the letters' proportions (all of it for the longest); ``u`` runs against yaw when a
    passer-by facing the facade has yaw pointing to their left."""
    span = min(1.0, bays * bay_m / SIGN_HEIGHT_M / textures.SIGN_ROWS)
    u0, u1 = 0.5 - span / 2 + span * bay / bays, 0.5 - span / 2 + span * (bay + 1) / bays
    if not reads_along_yaw:
        u0, u1 = 1.0 - u0, 1.0 - u1
    v0, v1 = textures.sign_row_uv(row)
    return pg.quad_uv(u0, v0, u1, v1)


def _shop_window_uv(variant: int, reads_along_yaw: bool) -> np.ndarray:
    """A shop window's texture coordinates (pg.facade_quad's corner order): one interior of
    the shop-interior image, the right way round from the street (see _sign_uv)."""
    u0, v0, u1, v1 = textures.shop_window_uv(variant)
    if not reads_along_yaw:
        u0, u1 = u1, u0
    return pg.quad_uv(u0, v0, u1, v1)


def _shopfronts(footprint: Polygon, shops: dict) -> None:
    """The ground floor of a street: shop windows 2.4 m wide between piers, a door now and
    then, and a sign band above each shop with its name. Its own random streams (from the
    footprint), so the city's layout, drawn from the shared one, stays as it was."""
    x0, y0, _, _ = footprint.bounds
    rng = random.Random(int(x0 * 1000) * 7919 + int(y0 * 1000))
    names = random.Random(int(x0 * 1000) * 7919 + int(y0 * 1000) + 1)
    cx, cy = footprint.centroid.x, footprint.centroid.y
    for (yaw, bay_m, glass), (_, _, signs) in zip(_facade_bays(footprint, 0.03), _facade_bays(footprint, 0.05)):
        shop_bays = 0
        for k, ((px, py), (sx, sy)) in enumerate(zip(glass, signs)):
            if shop_bays == 0:  # a new shop: 2–4 bays under one sign
                shop_bays, sign = rng.randint(2, 4), rng.randrange(len(SHOP_SIGN_RGB))
                start, bays, row = k, min(shop_bays, len(signs) - k), names.randrange(textures.SIGN_ROWS)
            door = k == start and rng.random() < 0.6
            kind = "door" if door else ("lit" if rng.random() < 0.6 else "dark")
            shops[kind].append(pg.facade_quad(1.2 if door else 2.4, 2.2 if door else 2.3, (px, py, 1.1 if door else 1.45), yaw))
            shops.setdefault(f"sign_{sign}", []).append(pg.facade_quad(bay_m + 0.02, SIGN_HEIGHT_M, (sx, sy, 2.95), yaw))
            # Outward is the quad's normal (sin, −cos) when the sign stands on that side of the centre.
            outward = math.sin(yaw) * (sx - cx) - math.cos(yaw) * (sy - cy) > 0
            if kind != "door":  # what the shop sells shows through its windows
                shops[f"{kind}_uv"].append(_shop_window_uv(textures.SIGN_INTERIOR[textures.SIGN_NAMES[row]], outward))
            shops.setdefault(f"sign_uv_{sign}", []).append(_sign_uv(row, k - start, bays, bay_m, outward))
            shop_bays -= 1


def _room_uv(px: float, py: float, floor: int) -> np.ndarray:
    """A window's texture coordinates (pg.facade_quad's corner order): one room of the
    room-interior image, chosen by where the window is (not from the layout's random stream,
    so the city stays as it was)."""
    variant = zlib.crc32(f"{px:.2f},{py:.2f},{floor}".encode()) % textures.ROOM_VARIANTS
    u0, v0, u1, v1 = textures.room_uv(variant)
    return pg.quad_uv(u0, v0, u1, v1)


def _building(rng: random.Random, footprint: Polygon, height: float, facades: dict, windows_lit: list, windows_dark: list,
              shops: dict) -> None:
    color = rng.randrange(len(FACADES))
    facades.setdefault(color, []).append(pg.prism(footprint, 0.0, height))
    _shopfronts(footprint, shops)
    floors = int((height - 1.0) // 3.2)
    for yaw, _, middles in _facade_bays(footprint, 0.03):
        for px, py in middles:
            for f in range(1, floors):
                window = pg.facade_quad(1.4, 1.5, (px, py, f * 3.2 + 1.0), yaw)
                lit = rng.random() < 0.35
                (windows_lit if lit else windows_dark).append(window)
                shops["lit_room_uv" if lit else "dark_room_uv"].append(_room_uv(px, py, f))


PARAPET_M = (0.9, 0.3)  # a flat roof's parapet: height, thickness


def _roof_details(name: str, roofs) -> list[SceneObject]:
    """What stands on flat roofs (x0, y0, x1, y1, height): a parapet round the edge, and a
    stair housing and a few air-conditioning units back from it, laid out from each roof's
    place (not from the city's random stream, so its layout stays as it was)."""
    ph, pt = PARAPET_M
    parapets, housings, units = [], [], []  # (x0, y0, x1, y1, base, top) of each box
    for x0, y0, x1, y1, h in roofs:
        w, d = x1 - x0, y1 - y0
        if min(w, d) < 8.0:
            continue
        parapets += [(x0, y0, x1, y0 + pt, h, h + ph), (x0, y1 - pt, x1, y1, h, h + ph),
                     (x0, y0 + pt, x0 + pt, y1 - pt, h, h + ph), (x1 - pt, y0 + pt, x1, y1 - pt, h, h + ph)]
        r = random.Random(zlib.crc32(f"roof {x0:.2f},{y0:.2f},{h:.1f}".encode()))
        taken = []

        def place(sx: float, sy: float):
            for _ in range(12):  # 3 m clear of the edges (a rooftop camera stands there) and of each other
                cx, cy = r.uniform(x0 + 3 + sx / 2, x1 - 3 - sx / 2), r.uniform(y0 + 3 + sy / 2, y1 - 3 - sy / 2)
                if all(abs(cx - ox) > (sx + ow) / 2 + 1 or abs(cy - oy) > (sy + od) / 2 + 1 for ox, oy, ow, od in taken):
                    taken.append((cx, cy, sx, sy))
                    return cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2
            return None

        if r.random() < 0.7 and min(w, d) > 12 and (at := place(4.0, 3.2)):
            housings.append((*at, h, h + 2.8))
        for _ in range(r.randint(1, 4)):
            sx, sy, sz = r.uniform(1.2, 2.6), r.uniform(1.0, 2.0), r.uniform(1.0, 1.6)
            if at := place(sx, sy):
                units.append((*at, h, h + sz))

    def mesh(rows) -> list:
        a = np.array(rows, float).reshape(-1, 6)
        return [pg.boxes(a[:, :4], a[:, 5], a[:, 4])] if len(a) else []

    objects = [pg.merged_object(f"{name}_parapets", mesh(parapets), "building", casts_shadow=True, color_rgb=(150, 146, 138), roughness=0.9,
                                texture="concrete", texture_seed=7),
               pg.merged_object(f"{name}_housings", mesh(housings), "building", casts_shadow=True, color_rgb=(138, 134, 126), roughness=0.9,
                                texture="concrete", texture_seed=8),
               pg.merged_object(f"{name}_units", mesh(units), "building", casts_shadow=True, color_rgb=(176, 179, 182), roughness=0.4, texture="metal")]
    return [o for o in objects if o is not None]


def _blocks(spec: TrafficSpec, rng: random.Random, night: bool, holes: list):
    inset = spec.lanes_per_direction * spec.lane_width_m + spec.sidewalk_width_m + 1.5
    facades: dict[int, list] = {}
    lit, dark, plazas, grass, trunks, crowns, furniture = [], [], [], [], [], [], []
    roofs = []
    shops: dict[str, list] = {"lit": [], "dark": [], "door": [], "lit_uv": [], "dark_uv": [], "lit_room_uv": [], "dark_room_uv": []}
    for i in range(spec.grid_x - 1):
        for j in range(spec.grid_y - 1):
            block = rect(i * spec.block_m + inset, j * spec.block_m + inset, (i + 1) * spec.block_m - inset, (j + 1) * spec.block_m - inset)
            holes.append(block)
            if rng.random() < 0.2:  # a park
                grass.append(pg.flat(block, 0.02))
                x0, y0, x1, y1 = block.bounds
                for _ in range(14):
                    x, y = rng.uniform(x0 + 3, x1 - 3), rng.uniform(y0 + 3, y1 - 3)
                    trunks.append(pg.cylinder(0.25, 3.5, (x, y, 0.0), 8))
                    crowns.append(pg.crown(rng.uniform(2.0, 3.2), (x, y, 5.0)))
                for k in range(4):
                    furniture.append(pg.box((1.8, 0.5, 0.45), (x0 + 8 + k * 10, y0 + 4, 0.22)))
                continue
            plazas.append(pg.flat(block, 0.02))
            x0, y0, x1, y1 = block.bounds
            mx, my = (x0 + x1) / 2, (y0 + y1) / 2
            for bx0, by0, bx1, by1 in ((x0, y0, mx - 2, my - 2), (mx + 2, y0, x1, my - 2), (x0, my + 2, mx - 2, y1), (mx + 2, my + 2, x1, y1)):
                if rng.random() < 0.15:
                    continue  # an open lot
                height = rng.choice([9.6, 12.8, 16.0, 22.4, 28.8, 38.4])
                footprint = rect(bx0 + 1, by0 + 1, bx1 - 1, by1 - 1)
                _building(rng, footprint, height, facades, lit, dark, shops)
                fx0, fy0, fx1, fy1 = footprint.bounds
                roofs.append((footprint.centroid.x, footprint.centroid.y, height, fx1 - fx0, fy1 - fy0))
    split = {c: [pg.split_top(m) for m in meshes] for c, meshes in facades.items()}
    objects = [
        pg.merged_object(f"buildings_{c}", [sides for _, sides in parts], "building", casts_shadow=True, color_rgb=FACADES[c][0], roughness=0.9,
                         texture=FACADES[c][1], texture_seed=c)
        for c, parts in sorted(split.items())
    ]
    objects.append(pg.merged_object("roofs", [top for parts in split.values() for top, _ in parts], "building", casts_shadow=True, color_rgb=(120, 118, 112),
                                    roughness=0.9, texture="concrete", texture_seed=5))
    objects += [
        pg.merged_object("windows_lit", lit, "building", uv=shops["lit_room_uv"], color_rgb=(255, 225, 160) if night else (70, 90, 110),
                         roughness=0.05, emissive=True, texture="room_interior"),
        pg.merged_object("windows", dark, "building", uv=shops["dark_room_uv"], color_rgb=(55, 70, 85), roughness=0.05, texture="room_interior"),
        pg.merged_object("shop_windows_lit", shops["lit"], "building", uv=shops["lit_uv"], color_rgb=(255, 235, 190) if night else (75, 92, 108),
                         roughness=0.05, emissive=True, texture="shop_interior"),
        pg.merged_object("shop_windows", shops["dark"], "building", uv=shops["dark_uv"], color_rgb=(45, 55, 65), roughness=0.05,
                         texture="shop_interior"),
        pg.merged_object("shop_doors", shops["door"], "building", color_rgb=(60, 64, 70), roughness=0.3, texture="metal"),
        pg.merged_object("plazas", plazas, "sidewalk", color_rgb=(190, 185, 175), roughness=0.8, texture="paving", texture_scale_m=1.25, texture_seed=1),
        pg.merged_object("lawns", grass, "vegetation", color_rgb=(80, 130, 60), roughness=0.9, texture="grass", texture_scale_m=1.0),
        pg.merged_object("park_trunks", trunks, "vegetation", casts_shadow=True, color_rgb=(95, 72, 50), roughness=0.95, texture="bark"),
        pg.merged_object("park_crowns", crowns, "vegetation", casts_shadow=True, color_rgb=(60, 115, 50), roughness=0.8, texture="foliage", texture_scale_m=1.5),
        pg.merged_object("benches", furniture, "furniture", casts_shadow=True, color_rgb=(120, 85, 55), texture="wood"),
    ]
    objects += _roof_details("roof", [(x - w / 2, y - d / 2, x + w / 2, y + d / 2, h) for x, y, h, w, d in roofs])
    # Shop signs, one object per colour; lit at night.
    objects += [pg.merged_object(f"shop_signs_{k}", shops[f"sign_{k}"], "building", uv=shops[f"sign_uv_{k}"], color_rgb=rgb,
                                 roughness=0.4, emissive=True, texture="shop_signs")
                for k, rgb in enumerate(SHOP_SIGN_RGB) if shops.get(f"sign_{k}")]
    return [o for o in objects if o is not None], roofs


def _street_furniture(sidewalks, signals, night: bool, rng: random.Random):
    poles, heads, trunks, crowns, bins, lights = [], [], [], [], [], []
    for lane in sidewalks:
        for k, (p, heading) in enumerate(pg.along(lane.shape_m, 28.0, 8.0)):
            # Sidewalk lanes run along the right of the road: outward is the lane's right.
            out = np.array([math.sin(heading), -math.cos(heading)])
            base = p + out * (lane.width_m / 2 - 0.4)
            if k % 2 == 0:
                poles.append(pg.cylinder(0.09, 7.0, (*base, SIDEWALK_HEIGHT_M), 8))
                lamp = base - out * 1.2
                poles.append(pg.box((1.4, 0.1, 0.1), (*(base - out * 0.6), 7.0), heading + math.pi / 2))
                heads.append(pg.box((0.6, 0.3, 0.15), (*lamp, 6.9), heading))
                lights.append(PointLight(position_m=(float(lamp[0]), float(lamp[1]), 6.6), power_w=1500.0))
            else:
                trunks.append(pg.cylinder(0.18, 3.0, (*base, SIDEWALK_HEIGHT_M), 8))
                crowns.append(pg.crown(rng.uniform(1.6, 2.2), (*base, 4.6)))
            if k % 3 == 1:
                bins.append(pg.cylinder(0.25, 0.9, (*(base - out * 0.3 + np.array([math.cos(heading), math.sin(heading)]) * 2.0), SIDEWALK_HEIGHT_M), 10))
    seen, lamps, housings = set(), [], []
    pole_tops: dict[tuple, tuple[np.ndarray, float]] = {}  # each kerb's pole (by its base to 0.1 m): base, height
    for head in signals:
        key = (round(float(head.position_m[0]), 1), round(float(head.position_m[1]), 1))
        if key in seen:
            continue  # one head per stop-line position: the lanes there share a state
        seen.add(key)
        side = np.array([math.sin(head.heading_rad), -math.cos(head.heading_rad)])
        # The pole stands on the sidewalk, 1 m beyond the kerb, whichever lane the head controls
        # (it stood 1 m right of its own lane's edge: in the next lane, for an inner lane's head);
        # a crossing's, 1 m back from where the crossing leaves the kerb (it stood on the kerb line).
        forward = np.array([math.cos(head.heading_rad), math.sin(head.heading_rad)])
        base = np.asarray(head.kerb_m) + (-forward if head.pedestrian else side) * 1.0
        pole = (round(float(base[0]), 1), round(float(base[1]), 1))
        over_lane = float(np.linalg.norm(np.asarray(head.position_m) - head.kerb_m)) > 0.3
        if over_lane:  # an inner lane's head hangs over its lane's centre from a mast arm
            centre_xy = np.asarray(head.position_m) - side * (head.lane_width_m / 2)
            centre = (float(centre_xy[0]), float(centre_xy[1]), SIGNAL_ARM_HEIGHT_M - 0.6)
            reach = float(np.linalg.norm(centre_xy - base))
            mid = (base + centre_xy) / 2
            poles.append(pg.box((reach, 0.12, 0.12), (float(mid[0]), float(mid[1]), SIGNAL_ARM_HEIGHT_M), head.heading_rad + math.pi / 2))
            height = SIGNAL_ARM_HEIGHT_M + 0.1
        else:
            centre = (float(base[0]), float(base[1]), 3.7)
            height = 3.2
        pole_base, top = pole_tops.get(pole, (base, 0.0))
        pole_tops[pole] = (pole_base, max(top, height))
        # The housing faces the oncoming traffic (its back to the direction of travel).
        housings.append(pg.box((0.25, 0.35, 1.0), centre, head.heading_rad))
        lamps.append(SignalLamp(signal_id=head.tl_id, link_index=head.link_index,
                                position_m=(centre[0] - 0.14 * math.cos(head.heading_rad), centre[1] - 0.14 * math.sin(head.heading_rad), centre[2]),
                                yaw_deg=math.degrees(head.heading_rad)))
    for base, top in pole_tops.values():
        poles.append(pg.cylinder(0.1, top, (float(base[0]), float(base[1]), 0.0), 8))
    objects = [
        pg.merged_object("poles", poles, "pole_sign", casts_shadow=True, color_rgb=(110, 114, 118), roughness=0.4, texture="metal"),
        pg.merged_object("signal_housings", housings, "pole_sign", casts_shadow=True, color_rgb=(30, 30, 30), roughness=0.4),
        pg.merged_object("lamp_heads", heads, "pole_sign", casts_shadow=True, color_rgb=(255, 235, 200) if night else (200, 200, 200), emissive=True),
        pg.merged_object("street_trunks", trunks, "vegetation", casts_shadow=True, color_rgb=(95, 72, 50), roughness=0.95, texture="bark"),
        pg.merged_object("street_crowns", crowns, "vegetation", casts_shadow=True, color_rgb=(70, 125, 55), roughness=0.8, texture="foliage", texture_scale_m=1.5, texture_seed=1),
        pg.merged_object("bins", bins, "other", casts_shadow=True, color_rgb=(40, 90, 50), roughness=0.5, texture="metal", texture_seed=1),
    ]
    return [o for o in objects if o is not None], lamps, lights


# AgX exposure for Cycles/EEVEE, measured with benchmarks/exposure.py (mean luma, clipped pixels per camera).
DAY_EXPOSURE_EV = 0.5
NIGHT_EXPOSURE_EV = 0.5
OUTER_RINGS = 2  # blocks of static surroundings beyond the simulated grid, each side
# Beyond them, to the skyline, low-rise city: one building per block, a few parks (the
# overview, rooftop and helicopter cameras saw a lawn to the horizon).
FAR_RINGS = 10
FAR_HEIGHTS_M = [6.4, 9.6, 9.6, 12.8, 16.0, 22.4]
FAR_PARK_FRACTION = 0.12
SKYLINE_M = (650.0, 1150.0)  # distance of the skyline's towers from the centre
GROUND_M = 1800.0  # the ground reaches this far from the grid (within the cameras' far plane, the scene's extent)
OUTER_FACADES = [((92, 98, 110), "glass_facade"), ((150, 140, 122), "glass_facade"), ((110, 120, 118), "glass_facade")]


def _surroundings(spec: TrafficSpec, bounds, rng: random.Random, holes: list, night: bool = False) -> list[SceneObject]:
    """Static and cheap: the street grid continues ``OUTER_RINGS`` blocks beyond the simulated
    one (asphalt, paved blocks, buildings without separate windows: their facade texture has
    them), then ``FAR_RINGS`` of lower blocks with parks among them, and a skyline of towers on
    the horizon. At ``night`` their facades show lit and dark windows (``night_facade``,
    glowing), as the simulated blocks' own windows do."""
    b, g = spec.block_m, spec.grid_x
    road_w = 2 * spec.lanes_per_direction * spec.lane_width_m
    inset = road_w / 2 + spec.sidewalk_width_m + 1.5
    x0, y0, x1, y1 = bounds
    rings = OUTER_RINGS + FAR_RINGS
    lo, hi = -rings * b, (g - 1 + rings) * b
    lines = [rect(k * b - road_w / 2, lo - b / 2, k * b + road_w / 2, hi + b / 2) for k in range(-rings, g + rings)]
    lines += [rect(lo - b / 2, k * b - road_w / 2, hi + b / 2, k * b + road_w / 2) for k in range(-rings, spec.grid_y + rings)]
    inner = rect(x0, y0, x1, y1)
    roads = unary_union(lines).difference(inner)

    def ring(i: int, j: int) -> int:  # 0: the simulated grid, 1: the first outer ring, …
        return max(-i, i - (g - 2), -j, j - (spec.grid_y - 2), 0)

    cells = {(i, j): (i * b + inset, j * b + inset, (i + 1) * b - inset, (j + 1) * b - inset)
             for i in range(-rings, g - 1 + rings) for j in range(-rings, spec.grid_y - 1 + rings) if ring(i, j) > 0}
    near = [c for ij, c in cells.items() if ring(*ij) <= OUTER_RINGS]
    facades: dict[int, list] = {}
    near_roofs = []
    for footprint, height in pg.city_blocks(rng, near, [12.8, 16.0, 22.4, 28.8, 38.4, 48.0]):
        facades.setdefault(rng.randrange(len(OUTER_FACADES)), []).append(pg.prism(footprint, 0.0, height))
        near_roofs.append((*footprint.bounds, height))
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    towers = set()
    for k in range(28):  # the skyline: a tower within the far rings takes the block it stands in
        angle = 2 * math.pi * (k + rng.uniform(-0.3, 0.3)) / 28
        r = rng.uniform(*SKYLINE_M)
        w, d = rng.uniform(25, 45), rng.uniform(25, 45)
        px, py = cx + r * math.cos(angle), cy + r * math.sin(angle)
        ij = (math.floor(px / b), math.floor(py / b))
        if ij in cells and ring(*ij) > OUTER_RINGS:
            towers.add(ij)
            px, py = (ij[0] + 0.5) * b, (ij[1] + 0.5) * b
            cell_m = b - 2 * inset - 2.0  # within its block's paving, whatever the street widths
            w, d = min(w, cell_m), min(d, cell_m)
        facades.setdefault(rng.randrange(len(OUTER_FACADES)), []).append(pg.prism(rect(px - w / 2, py - d / 2, px + w / 2, py + d / 2), 0.0, rng.uniform(40, 140)))
    far = [c for ij, c in cells.items() if ring(*ij) > OUTER_RINGS and rng.random() >= FAR_PARK_FRACTION and ij not in towers]
    paved_towers = [cells[ij] for ij in sorted(towers)]
    far_boxes: dict[int, list] = {}  # facade → (footprint bounds, height) of the far blocks' buildings
    for footprint, height in pg.city_blocks(rng, far, FAR_HEIGHTS_M, split=False):
        far_boxes.setdefault(rng.randrange(len(OUTER_FACADES)), []).append((*footprint.bounds, height))
    grow = inset - road_w / 2

    def grown(cs):  # paved up to the roads' edges
        return np.array([(c[0] - grow, c[1] - grow, c[2] + grow, c[3] + grow) for c in cs]).reshape(-1, 4)

    paved_bounds = grown([*near, *far, *paved_towers])
    plazas = [pg.boxes_top_and_sides(paved_bounds, np.full(len(paved_bounds), 0.02))[0]]
    # What the ground leaves out: the near blocks one by one; the far rings in one piece, less
    # their parks (a hole per far block made the ground's boolean 15× slower).
    built = set(map(tuple, paved_bounds[len(near):]))
    parks = [rect(*p) for p in grown([c for ij, c in cells.items() if ring(*ij) > OUTER_RINGS]) if tuple(p) not in built]
    near_box = rect(-OUTER_RINGS * b, -OUTER_RINGS * b, (g - 1 + OUTER_RINGS) * b, (spec.grid_y - 1 + OUTER_RINGS) * b)
    far_zone = rect(lo - road_w / 2, lo - road_w / 2, hi + road_w / 2, (spec.grid_y - 1 + rings) * b + road_w / 2)
    holes += [roads, *[rect(*p) for p in paved_bounds[:len(near)]], far_zone.difference(near_box).difference(unary_union(parks))]
    objects = [
        pg.merged_object("outer_roads", [pg.flat(p, 0.0) for p in getattr(roads, "geoms", [roads]) if p.area > 1.0], "road",
                         color_rgb=(62, 62, 66), roughness=0.8, texture="asphalt", texture_seed=1),
        pg.merged_object("outer_plazas", plazas, "sidewalk", color_rgb=(178, 172, 162), roughness=0.8, texture="paving", texture_seed=2),
    ]
    split = {c: [pg.split_top(m) for m in meshes] for c, meshes in facades.items()}
    for c, rows in far_boxes.items():
        a = np.array(rows)
        split.setdefault(c, []).append(pg.boxes_top_and_sides(a[:, :4], a[:, 4]))
    objects += [pg.merged_object(f"outer_buildings_{c}", [sides for _, sides in parts], "building", casts_shadow=True, color_rgb=OUTER_FACADES[c][0],
                                 roughness=0.6, texture="night_facade" if night else OUTER_FACADES[c][1], emissive=night, texture_seed=10 + c)
                for c, parts in sorted(split.items())]
    objects.append(pg.merged_object("outer_roofs", [top for parts in split.values() for top, _ in parts], "building", casts_shadow=True,
                                    color_rgb=(120, 118, 112), roughness=0.9, texture="concrete", texture_seed=6))
    objects += _roof_details("outer_roof", near_roofs)
    return [o for o in objects if o is not None]


def _ground(bounds, holes: list) -> SceneObject:
    """The grass field, with holes where roads, sidewalks and blocks lie: flat layers a few
    centimetres apart fought in the depth buffer from afar (the overview camera's roads came
    out as grass in the labels)."""
    x0, y0, x1, y1 = bounds
    field = rect(x0 - GROUND_M, y0 - GROUND_M, x1 + GROUND_M, y1 + GROUND_M).difference(unary_union([h.buffer(-0.05) for h in holes]))
    return pg.merged_object("ground", [pg.flat(p, -0.03) for p in getattr(field, "geoms", [field]) if p.area > 0.01], "vegetation", color_rgb=(95, 125, 70), roughness=0.95, texture="grass", texture_scale_m=1.5, texture_seed=1)


def build(hour: float = 13.0, weather: Weather = Weather(), seed: int = 3, traffic: TrafficSpec | None = None) -> SceneSpec:
    from mss_server.world.traffic import build_network, read_network  # SUMO only for the city

    traffic = traffic or TrafficSpec()
    net = read_network(build_network(traffic))
    lighting = Lighting.at_time_of_day(hour)
    # Static shadows on the sidewalks' top: most of a building's shadow falls on walks and plazas.
    lighting = lighting.model_copy(update={"exposure_ev": NIGHT_EXPOSURE_EV if lighting.night else DAY_EXPOSURE_EV,
                                           "planar_shadow_ground_z_m": SIDEWALK_HEIGHT_M})
    rng = random.Random(seed)
    holes: list = []  # what the ground leaves out
    streets, sidewalks = _streets(net, holes)
    blocks, roofs = _blocks(traffic, rng, lighting.night, holes)
    furniture, lamps, lights = _street_furniture(sidewalks, net.signals, lighting.night, rng)
    surroundings = _surroundings(traffic, net.bounds_m, random.Random(seed + 1), holes, lighting.night)
    objects = [_ground(net.bounds_m, holes), *streets, *blocks, *furniture, *surroundings]
    x0, y0, x1, y1 = net.bounds_m
    cx, cy, b = (x0 + x1) / 2, (y0 + y1) / 2, traffic.block_m
    alt = [(cx - 1.2 * b, cy - 1.2 * b, 35.0), (cx + 1.2 * b, cy - 1.0 * b, 40.0), (cx + 1.0 * b, cy + 1.2 * b, 30.0), (cx - 1.1 * b, cy + 1.0 * b, 45.0)]
    entities = [
        # A bus on a fixed line through the grid, driven by SUMO among the other traffic.
        SceneEntity(name="bus_line", class_name="bus_truck", template="bus", motion=TrafficMotion(vehicle_class="bus")),
        SceneEntity(name="drone_1", class_name="aircraft", template="drone",
                    motion=SplineMotion(waypoints_m=alt, max_speed_mps=8.0, max_accel_mps2=2.0)),
        SceneEntity(name="drone_2", class_name="aircraft", template="drone",
                    motion=SplineMotion(waypoints_m=[(x0 + 20, cy, 20.0), (cx, cy - 0.5 * b, 25.0), (x1 - 20, cy, 20.0), (cx, cy + 0.5 * b, 28.0)],
                                        max_speed_mps=6.0, max_accel_mps2=1.5)),
        SceneEntity(name="helicopter", class_name="aircraft", template="helicopter",
                    motion=SplineMotion(waypoints_m=[(x0 - 60, y0 - 60, 90.0), (x1 + 60, y0 - 30, 95.0), (x1 + 40, y1 + 60, 85.0), (cx, cy, 70.0), (x0 - 40, y1 + 40, 90.0)],
                                        max_speed_mps=30.0, max_accel_mps2=3.0, hover_s=(0.0, 0.0, 0.0, 12.0, 0.0))),
    ]
    j = lambda i, k: (i * b, k * b)  # noqa: E731 - junction (i, k) of the grid (SUMO puts A0 at the origin)
    walk_y = traffic.lanes_per_direction * traffic.lane_width_m + traffic.sidewalk_width_m / 2
    cameras = [
        # On a pole at a corner of the junction (on the sidewalk, clear of the buildings), looking across it.
        SceneCamera(name=f"junction_{n}", position_m=(px + dx, py + dy, 6.0), look_at_m=(px - 2 * dx, py - 2 * dy, 0.0), fov_deg=75.0, fps=10)
        for n, ((px, py), (dx, dy)) in enumerate([(j(1, 1), (-8, -8)), (j(2, 1), (8, -8)), (j(1, 2), (-8, 8)), (j(2, 2), (8, 8))])
    ]
    tall = max(roofs, key=lambda r: r[2]) if roofs else (cx, cy, 30.0, 0.0, 0.0)
    # On the parapet at the roof's corner nearest the city centre, so neither the roof nor the
    # parapet fills the view.
    inset = PARAPET_M[1] / 2
    edge = (tall[0] + math.copysign(tall[3] / 2 - inset, cx - tall[0]), tall[1] + math.copysign(tall[4] / 2 - inset, cy - tall[1]))
    cameras += [
        SceneCamera(name="rooftop_ptz", type="ptz", position_m=(edge[0], edge[1], tall[2] + PARAPET_M[0] + 1.2), look_at_m=(cx, cy, 0.0), fov_deg=50.0),
        SceneCamera(name="overview", type="mobile", position_m=(x0 - 60, y0 - 60, 150.0), look_at_m=(cx, cy, 0.0), fov_deg=60.0),
        # On the sidewalk (outside the road's lanes, on the kerb), looking down the street.
        SceneCamera(name="street_level", position_m=(j(1, 1)[0] + b / 2, j(1, 1)[1] - walk_y, 1.8), look_at_m=(j(2, 1)[0] + 10, j(2, 1)[1] - 3, 1.2), fov_deg=70.0),
        SceneCamera(name="avenue", type="ptz", position_m=(j(0, 2)[0] - 9, j(0, 2)[1] + 9, 9.0), look_at_m=(j(3, 2)[0], j(3, 2)[1], 0.0), fov_deg=45.0),
        SceneCamera(name="bus_front", parent="bus_line", mount="front", fov_deg=90.0),
        # A cabin camera exposes for the cabin, as a real one does: 2 EV over the scene's
        # exposure to start (the seats were black against the street, mean luma 24), then
        # auto exposure as the bus drives between sun and shade.
        SceneCamera(name="bus_inside", parent="bus_line", mount="inside", fov_deg=100.0,
                    sensor=SensorModel(auto_exposure=True, exposure_s=1 / 30, iso=120.0, target_level=0.12)),
        SceneCamera(name="drone_down", parent="drone_1", mount="belly", fov_deg=80.0),
        SceneCamera(name="helicopter_nose", parent="helicopter", mount="nose", fov_deg=60.0),
    ]
    return SceneSpec(
        name="city_night" if lighting.night else "city_day",
        description=("city at night: street lights, lit windows and headlights on SUMO traffic" if lighting.night
                     else "city by day: 4×4 street grid (~65,000 m²) with SUMO traffic, pedestrians, drones and a helicopter"),
        objects=objects,
        templates=[f() for f in templates.ALL],
        entities=entities,
        cameras=cameras,
        lighting=lighting,
        weather=weather,
        lights=lights,
        signal_lamps=lamps,
        traffic=traffic,
    )
