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
from mss_client.protocol import SensorModel
from mss_client.semantics import CLASS_BY_NAME

MAX_INSTANCE_ID = 2**24 - 1  # the label render encodes ids in 24-bit colour

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Vec3 = tuple[FiniteFloat, FiniteFloat, FiniteFloat]
RGB = tuple[Annotated[int, Field(ge=0, le=255)], Annotated[int, Field(ge=0, le=255)], Annotated[int, Field(ge=0, le=255)]]


CameraType = Literal["fixed", "mobile", "ptz"]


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


class MeshShape(StrictModel):
    """An explicit triangle mesh (procedural geometry: extruded roads, walls, merged layers).
    ``name`` identifies it; equal names in one scene must be the same mesh."""

    shape: Literal["mesh"] = "mesh"
    name: Annotated[str, Field(min_length=1, max_length=63)]
    vertices_m: tuple[Vec3, ...]
    faces: tuple[tuple[int, int, int], ...]
    # A closed convex mesh (a vehicle's body panel): ground truth rasterises it as one convex
    # piece instead of triangle by triangle.
    convex: bool = False
    # Texture coordinates per vertex (0–1 over the image: a sign's lettering) instead of the
    # box projection in metres that textured surfaces get.
    uv: tuple[tuple[float, float], ...] | None = None

    @model_validator(mode="after")
    def _indices(self) -> "MeshShape":
        if self.uv is not None and len(self.uv) != len(self.vertices_m):
            raise ValueError(f"mesh {self.name!r}: {len(self.uv)} uv for {len(self.vertices_m)} vertices")
        if self.faces:
            top = max(max(f) for f in self.faces)
            if top >= len(self.vertices_m) or min(min(f) for f in self.faces) < 0:
                raise ValueError(f"mesh {self.name!r}: face index {top} outside its {len(self.vertices_m)} vertices")
        return self

    def __hash__(self) -> int:  # hashing every vertex would cost more than building the mesh
        return hash((self.name, len(self.vertices_m), len(self.faces)))


Shape = Annotated[Union[Box, Sphere, Cylinder, Plane, MeshShape], Field(discriminator="shape")]

# Procedural image textures (scenes/textures.py: tileable, seeded, tinted by the object's colour),
# shown by all three engines; "none": the flat colour.
Texture = Literal["none", "asphalt", "paving", "kerb", "brick", "concrete", "glass_facade", "night_facade", "grass", "bark", "foliage",
                  "floor_tiles", "plaster", "ceiling_tiles", "shop_signs", "shop_interior", "room_interior", "window_view", "wood", "metal"]


class SceneObject(StrictModel):
    name: Annotated[str, Field(min_length=1, max_length=63)]
    shape: Shape
    class_name: str
    position_m: Vec3 = (0.0, 0.0, 0.0)
    # Euler XYZ in degrees, applied X then Y then Z (Blender's default order).
    rotation_deg: Vec3 = (0.0, 0.0, 0.0)
    color_rgb: RGB = (180, 180, 180)
    roughness: Annotated[float, Field(ge=0, le=1)] = 0.6
    texture: Texture = "none"
    texture_scale_m: PositiveFloat = 1.0  # the texture's size on the surface: 1 = its natural size
    texture_seed: Annotated[int, Field(ge=0, le=2**31 - 1)] = 0
    # Glows at night (lit windows, lamp heads); an ordinary surface by day.
    emissive: bool = False
    # Casts a planar ground shadow in Workbench (buildings, trees, furniture; not the ground itself).
    casts_shadow: bool = False
    instance_id: Annotated[int, Field(ge=1, le=MAX_INSTANCE_ID)] | None = None

    @model_validator(mode="after")
    def _known_class(self) -> "SceneObject":
        if self.class_name not in CLASS_BY_NAME:
            raise ValueError(
                f"object {self.name!r}: unknown class {self.class_name!r}; valid: {', '.join(CLASS_BY_NAME)}"
            )
        return self


class EntityPart(StrictModel):
    """One rigid piece of an entity, placed in the entity's frame (x forward, y left, z up).
    A part on a ``joint`` is placed relative to the joint's pivot and turns with it."""

    shape: Shape
    offset_m: Vec3 = (0.0, 0.0, 0.0)
    rotation_deg: Vec3 = (0.0, 0.0, 0.0)
    color_rgb: RGB = (180, 180, 180)
    # Instances of a template pick one of these by their id (clothes, car paint); empty: color_rgb.
    color_choices: tuple[RGB, ...] = ()
    roughness: Annotated[float, Field(ge=0, le=1)] = 0.5
    joint: str | None = None
    emissive: bool = False  # head/tail lights: glow at night
    metallic: Annotated[float, Field(ge=0, le=1)] = 0.0  # car paint: metallic flakes under a clear coat (Cycles, EEVEE)
    # A vehicle lamp the world switches per instance (EntityState.lamps): lit when its name is on.
    lamp: Literal["brake", "indicator_left", "indicator_right"] | None = None
    plate: bool = False  # a licence plate: its own random registration per instance, facing the part's +x
    glass: bool = False  # a window: seen through in Cycles and EEVEE (its colour tints it; Workbench shows the colour)
    # Inside the entity's closed shell (a bus's seats and lining): seen only through its windows
    # or from within, it never widens the entity's silhouette, so ground truth skips it.
    interior: bool = False


class Joint(StrictModel):
    """A hinge the world model drives (legs and arms swinging while walking)."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,63}$")]
    pivot_m: Vec3
    axis: Literal["x", "y", "z"] = "y"
    # A joint on another joint (a wheel spinning on its steering knuckle) turns with it too.
    parent: str | None = None


class EntityTemplate(StrictModel):
    """The 3-D model of a kind of entity (a car, a person), instanced for every one of them."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,63}$")]
    class_name: str
    parts: Annotated[list[EntityPart], Field(min_length=1)]
    joints: list[Joint] = []
    mounts: list["MountPoint"] = []

    @model_validator(mode="after")
    def _check(self) -> "EntityTemplate":
        if self.class_name not in CLASS_BY_NAME:
            raise ValueError(f"template {self.name!r}: unknown class {self.class_name!r}; valid: {', '.join(CLASS_BY_NAME)}")
        joints = {j.name for j in self.joints}
        if all(part.interior for part in self.parts):
            raise ValueError(f"template {self.name!r}: every part is interior; interior parts lie inside a shell of the others")
        for part in self.parts:
            if part.joint is not None and part.joint not in joints:
                raise ValueError(f"template {self.name!r}: part on unknown joint {part.joint!r}; joints: {', '.join(sorted(joints)) or 'none'}")
        earlier: set[str] = set()
        for j in self.joints:  # parents come first, so the joints form a tree
            if j.parent is not None and j.parent not in earlier:
                raise ValueError(f"template {self.name!r}: joint {j.name!r} on {j.parent!r}, which is not a joint listed before it")
            earlier.add(j.name)
        return self


class PathMotion(StrictModel):
    """Follow a polyline at a constant speed, heading along it; loop or turn back at its end."""

    kind: Literal["path"] = "path"
    waypoints_m: Annotated[list[Vec3], Field(min_length=2)]
    speed_mps: Annotated[float, Field(gt=0, le=150)]
    loop: bool = True
    # Corners are rounded over this distance so the heading turns smoothly.
    turn_distance_m: Annotated[float, Field(ge=0, le=50)] = 2.0

    @model_validator(mode="after")
    def _no_zero_segments(self) -> "PathMotion":
        pts = np.asarray(self.waypoints_m)
        if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) < 1e-6):
            raise ValueError("path has two equal consecutive waypoints")
        if self.loop and np.linalg.norm(pts[-1] - pts[0]) < 1e-6:
            raise ValueError("a looping path closes itself: do not repeat the first waypoint at the end")
        return self


class SplineMotion(StrictModel):
    """Fly a smooth closed curve through the waypoints (centripetal Catmull-Rom) no faster
    than ``max_speed_mps``, with along-path and sideways acceleration each within
    ``max_accel_mps2``; optionally stopping to hover ``hover_s[i]`` seconds at waypoint i."""

    kind: Literal["spline"] = "spline"
    waypoints_m: Annotated[list[Vec3], Field(min_length=3)]
    max_speed_mps: Annotated[float, Field(gt=0, le=150)]
    max_accel_mps2: Annotated[float, Field(gt=0, le=50)]
    hover_s: tuple[Annotated[float, Field(ge=0, le=3600)], ...] = ()

    @model_validator(mode="after")
    def _check(self) -> "SplineMotion":
        pts = np.asarray(self.waypoints_m)
        if np.any(np.linalg.norm(pts - np.roll(pts, -1, axis=0), axis=1) < 1e-3):
            raise ValueError("spline has two equal consecutive waypoints")
        if self.hover_s and len(self.hover_s) != len(self.waypoints_m):
            raise ValueError(f"hover_s needs one value per waypoint ({len(self.waypoints_m)}), got {len(self.hover_s)}")
        return self


class TrafficMotion(StrictModel):
    """Driven by the traffic simulation: a vehicle of the scene's traffic that keeps this
    entity's name for the whole run (a bus line that cameras can ride)."""

    kind: Literal["traffic"] = "traffic"
    vehicle_class: str  # one of the traffic spec's vehicle class names


Motion = Annotated[Union[PathMotion, SplineMotion, TrafficMotion], Field(discriminator="kind")]


class MountPoint(StrictModel):
    """Where a camera can ride on an entity, in the entity's frame."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,63}$")]
    offset_m: Vec3
    pan_deg: FiniteFloat = 0.0
    tilt_deg: Annotated[float, Field(ge=-90, le=90)] = 0.0


class SceneEntity(StrictModel):
    """A scripted dynamic object: one instance id for all its parts, a motion, mount points.
    Its model is its own ``parts`` or a scene ``template``."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,63}$")]
    class_name: str
    parts: list[EntityPart] = []
    template: str | None = None
    # Start pose when there is no motion (or before it is applied).
    position_m: Vec3 = (0.0, 0.0, 0.0)
    yaw_deg: FiniteFloat = 0.0
    motion: Motion | None = None
    mounts: list[MountPoint] = []
    instance_id: Annotated[int, Field(ge=1, le=MAX_INSTANCE_ID)] | None = None

    @model_validator(mode="after")
    def _check(self) -> "SceneEntity":
        if bool(self.parts) == (self.template is not None):
            raise ValueError(f"entity {self.name!r}: give either parts or a template")
        if self.class_name not in CLASS_BY_NAME:
            raise ValueError(f"entity {self.name!r}: unknown class {self.class_name!r}; valid: {', '.join(CLASS_BY_NAME)}")
        names = [m.name for m in self.mounts]
        if len(set(names)) != len(names):
            raise ValueError(f"entity {self.name!r}: duplicate mount names")
        return self


class SceneCamera(StrictModel):
    """A pre-installed camera (the seed's CameraScene). Aim it with ``look_at_m`` or with
    pan/tilt. With ``parent`` it rides an entity: position and angles are then in the
    entity's frame (x forward, y left, z up), from the entity's ``mount`` if one is named."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,63}$")]
    type: CameraType = "fixed"
    position_m: Vec3 = (0.0, 0.0, 0.0)
    look_at_m: Vec3 | None = None
    pan_deg: FiniteFloat = 0.0
    tilt_deg: Annotated[float, Field(ge=-90, le=90)] = 0.0
    parent: str | None = None
    mount: str | None = None
    fps: Annotated[float, Field(ge=1, le=30)] = 10.0
    width_px: Annotated[int, Field(ge=16, le=3840)] = 640
    height_px: Annotated[int, Field(ge=16, le=2160)] = 480
    fov_deg: Annotated[float, Field(ge=1, le=170)] = 60.0
    near_m: PositiveFloat | None = None  # the clip planes; None: a client camera's defaults (scenes.extent)
    far_m: PositiveFloat | None = None
    # The camera as a sensor (exposure, noise, auto exposure: docs/sensor.md); None renders the
    # scene's own exposure. A camera inside a vehicle wants auto exposure, as a real one has.
    sensor: SensorModel | None = None

    @model_validator(mode="after")
    def _clip_order(self) -> "SceneCamera":
        if self.near_m is not None and self.far_m is not None and self.far_m <= self.near_m:
            raise ValueError(f"camera {self.name!r}: far_m ({self.far_m}) must exceed near_m ({self.near_m})")
        if self.look_at_m is not None and np.allclose(self.look_at_m, self.position_m):
            raise ValueError(f"camera {self.name!r}: look_at_m equals position_m")
        return self

    def pan_tilt_deg(self) -> tuple[float, float]:
        if self.look_at_m is None:
            return self.pan_deg, self.tilt_deg
        pan, tilt, _ = geometry.pan_tilt_roll_from_rotation(geometry.look_at(self.position_m, self.look_at_m)[:3, :3])
        return pan, tilt

    def world_from_camera(self) -> np.ndarray:
        """The pose for a camera without a parent (a parent's pose is the world model's)."""
        pan, tilt = self.pan_tilt_deg()
        return geometry.pose(geometry.rotation_from_pan_tilt_roll(pan, tilt), self.position_m)


NIGHT_WORKBENCH_EV = -1.6  # walls at a quarter of their day's linear level, lit windows still bright (docs/scenes.md)


class Lighting(StrictModel):
    sun_elevation_deg: Annotated[float, Field(ge=-90, le=90)] = 50.0
    sun_azimuth_deg: FiniteFloat = 135.0  # counter-clockwise from world +X
    sun_strength: Annotated[float, Field(ge=0, le=100)] = 3.0  # W/m² (Blender's sun units)
    sky_rgb: RGB = (150, 185, 225)
    sky_strength: Annotated[float, Field(ge=0, le=100)] = 1.0  # physical sky: times a clear sky next to the sun (scenes/daylight.py)
    # Blender's physical sky (Cycles/EEVEE) instead of the flat sky colour.
    physical_sky: bool = False
    night: bool = False  # emissive parts glow, headlights on
    # Cycles/EEVEE exposure (stops) under the AgX view transform, chosen per scene (benchmarks/exposure.py).
    exposure_ev: Annotated[float, Field(ge=-10, le=10)] = 0.0
    # Workbench's exposure (stops, Standard view transform): its studio light (scenes/studio_light.py)
    # has no notion of night, so a night scene is darkened here.
    workbench_exposure_ev: Annotated[float, Field(ge=-10, le=10)] = 0.0
    # Workbench's ground shadows (mss_server/blender/planar_shadows.py): cast along the sun,
    # straight down (a hall under ceiling lamps), or none. Cycles and EEVEE cast their own.
    planar_shadows: Literal["sun", "overhead", "off"] = "off"
    planar_shadow_opacity: Annotated[float, Field(ge=0, le=1)] = 0.5
    planar_shadow_ground_z_m: FiniteFloat = 0.0  # the plane of static casters' and aircraft's shadows
    # Where Workbench's key light comes from (scenes/studio_light.py): the sun, or lamps high
    # overhead (a hall); either way fixed in the world, not following the camera.
    workbench_light: Literal["sun", "overhead"] = "sun"

    def sun_direction(self) -> np.ndarray:
        """Unit vector from the scene towards the sun."""
        el, az = math.radians(self.sun_elevation_deg), math.radians(self.sun_azimuth_deg)
        return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])

    @classmethod
    def at_time_of_day(cls, hour: float, azimuth_noon_deg: float = -90.0) -> "Lighting":
        """A plausible sun for a mid-latitude summer day: up 06:00–20:00, 60° at 13:00;
        after dusk a dim bluish moon and a dark sky, and night lights on."""
        day_fraction = (hour - 6.0) / 14.0
        if 0.0 < day_fraction < 1.0:
            elevation = 60.0 * math.sin(math.pi * day_fraction)
            azimuth = azimuth_noon_deg + 180.0 * (day_fraction - 0.5) * 1.2
            warm = min(1.0, elevation / 20.0)
            sky = tuple(int(round(a + (b - a) * warm)) for a, b in zip((235, 160, 120), (150, 185, 225)))
            return cls(sun_elevation_deg=max(elevation, 1.0), sun_azimuth_deg=azimuth, sun_strength=1.0 + 3.0 * warm,
                       sky_rgb=sky, sky_strength=1.0, physical_sky=True, night=False, planar_shadows="sun")
        return cls(sun_elevation_deg=35.0, sun_azimuth_deg=azimuth_noon_deg + 40.0, sun_strength=0.05, sky_rgb=(12, 16, 32),
                   sky_strength=0.15, physical_sky=False, night=True, workbench_exposure_ev=NIGHT_WORKBENCH_EV)


class Weather(StrictModel):
    kind: Literal["clear", "fog", "rain"] = "clear"
    # Fog: visibility in metres (distance at which contrast falls to 5 %).
    visibility_m: Annotated[float, Field(gt=1, le=100_000)] = 150.0
    rain_mm_per_h: Annotated[float, Field(ge=0, le=200)] = 8.0


class PointLight(StrictModel):
    """A lamp (street light, ceiling light). Night-only lamps are left out of day scenes."""

    position_m: Vec3
    power_w: Annotated[float, Field(gt=0, le=1e6)] = 800.0
    color_rgb: RGB = (255, 214, 170)
    radius_m: PositiveFloat = 0.15
    night_only: bool = True


class SignalLamp(StrictModel):
    """A traffic-light lamp: it shows the state of link ``link_index`` of signal ``signal_id``,
    lit red, yellow or green in that slot of its housing (``position_m`` is the yellow slot;
    red is 0.3 m above, green 0.3 m below), facing ``yaw_deg``."""

    signal_id: str
    link_index: Annotated[int, Field(ge=0)]
    position_m: Vec3
    yaw_deg: FiniteFloat = 0.0


class BlendSource(StrictModel):
    """A user's .blend file as the scene's static world and animation. The renderer opens
    the file; its animation plays on the simulation clock (looping over the frame range).
    ``classes`` and ``instance_ids`` name every mesh object of the file."""

    path: str
    classes: dict[str, str]
    instance_ids: dict[str, int]
    fps: Annotated[float, Field(gt=0, le=1000)]
    frame_start: int
    frame_end: int
    # (min xyz, max xyz) of the file's mesh objects as Blender measured them (the map's extent).
    bounds_m: tuple[Vec3, Vec3] | None = None

    @model_validator(mode="after")
    def _check(self) -> "BlendSource":
        bad = {o: c for o, c in self.classes.items() if c not in CLASS_BY_NAME}
        if bad:
            raise ValueError(f"{self.path}: unknown classes {bad}; valid: {', '.join(CLASS_BY_NAME)}")
        if set(self.classes) != set(self.instance_ids):
            raise ValueError(f"{self.path}: every object needs both a class and an instance id")
        if self.frame_end < self.frame_start:
            raise ValueError(f"{self.path}: frame_end {self.frame_end} before frame_start {self.frame_start}")
        return self

    def frame_at(self, sim_time_s: float) -> float:
        """The (fractional) animation frame shown at ``sim_time_s``, looping over the range."""
        span = self.frame_end - self.frame_start + 1
        return self.frame_start + (sim_time_s * self.fps) % span


class SceneSpec(StrictModel):
    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    description: str
    objects: list[SceneObject]
    templates: list[EntityTemplate] = []
    entities: list[SceneEntity] = []
    cameras: list[SceneCamera] = []
    lighting: Lighting = Lighting()
    weather: Weather = Weather()
    lights: list[PointLight] = []
    # Traffic-light lamps: drawn as one object per colour, with one instance id for all.
    signal_lamps: list[SignalLamp] = []
    signal_lamps_instance_id: Annotated[int, Field(ge=1, le=MAX_INSTANCE_ID)] | None = None
    # The simulations a scene runs; None: the scene has no such thing (and never loads it).
    traffic: "TrafficSpec | None" = None
    crowd: "CrowdSpec | None" = None
    blend: BlendSource | None = None
    # Class of pixels that show no object (the world background).
    background_class: str = "sky"

    @model_validator(mode="before")
    @classmethod
    def _number_instances(cls, data):
        """Give every object and entity without an explicit ``instance_id`` the next free one,
        objects first, in order."""
        if not isinstance(data, dict):
            return data
        groups = {k: data[k] for k in ("objects", "entities") if isinstance(data.get(k), list)}
        if data.get("signal_lamps") and data.get("signal_lamps_instance_id") is None:
            groups["_lamps"] = [{"instance_id": None}]

        def explicit_id(item):
            return item.get("instance_id") if isinstance(item, dict) else getattr(item, "instance_id", None)

        taken = {i for items in groups.values() for i in map(explicit_id, items) if isinstance(i, int)}
        next_id, numbered = 1, {}
        for key, items in groups.items():
            numbered[key] = []
            for item in items:
                if explicit_id(item) is None:
                    while next_id in taken:
                        next_id += 1
                    taken.add(next_id)
                    if isinstance(item, BaseModel):
                        item = item.model_copy(update={"instance_id": next_id})
                    elif isinstance(item, dict):
                        item = {**item, "instance_id": next_id}
                numbered[key].append(item)
        lamps = numbered.pop("_lamps", None)
        if lamps:
            numbered["signal_lamps_instance_id"] = lamps[0]["instance_id"]
        return {**data, **numbered}

    @model_validator(mode="after")
    def _consistent(self) -> "SceneSpec":
        things = [o.name for o in self.objects] + [e.name for e in self.entities]
        for what, names in (("object", things), ("camera", [c.name for c in self.cameras])):
            dupes = sorted({n for n in names if names.count(n) > 1})
            if dupes:
                raise ValueError(f"duplicate {what} names: {', '.join(dupes)}")
        ids = [o.instance_id for o in self.objects] + [e.instance_id for e in self.entities]
        if self.signal_lamps_instance_id is not None:
            ids.append(self.signal_lamps_instance_id)
        if len(set(ids)) != len(ids):
            dupes = sorted({i for i in ids if ids.count(i) > 1})
            raise ValueError(f"duplicate instance ids: {dupes}")
        if self.background_class not in CLASS_BY_NAME:
            raise ValueError(f"unknown background_class {self.background_class!r}")
        templates = {t.name for t in self.templates}
        for e in self.entities:
            if e.template is not None and e.template not in templates:
                raise ValueError(f"entity {e.name!r}: unknown template {e.template!r}; templates: {', '.join(sorted(templates)) or 'none'}")
        entities = {e.name: e for e in self.entities}
        for cam in self.cameras:
            if cam.parent is not None and cam.parent not in entities:
                raise ValueError(f"camera {cam.name!r}: parent {cam.parent!r} is not an entity of this scene")
            if cam.mount is not None:
                if cam.parent is None:
                    raise ValueError(f"camera {cam.name!r}: a mount needs a parent")
                try:
                    self.mount(cam.parent, cam.mount)
                except KeyError as exc:
                    raise ValueError(f"camera {cam.name!r}: {exc.args[0]}") from None
        if self.traffic is not None:
            classes = {v.name for v in self.traffic.vehicles}
            for e in self.entities:
                if isinstance(e.motion, TrafficMotion) and e.motion.vehicle_class not in classes:
                    raise ValueError(f"entity {e.name!r}: no vehicle class {e.motion.vehicle_class!r} in the traffic spec")
        elif any(isinstance(e.motion, TrafficMotion) for e in self.entities):
            raise ValueError("an entity driven by traffic needs the scene's traffic spec")
        return self

    def template(self, name: str) -> EntityTemplate:
        for t in self.templates:
            if t.name == name:
                return t
        raise KeyError(f"scene {self.name!r} has no template {name!r}")

    def entity_model(self, entity: SceneEntity) -> tuple[list[EntityPart], list[Joint], list[MountPoint]]:
        """An entity's parts, joints and mounts: its own, or its template's."""
        if entity.template is None:
            return entity.parts, [], entity.mounts
        t = self.template(entity.template)
        return t.parts, t.joints, entity.mounts or t.mounts

    def mount(self, entity_name: str, mount_name: str) -> MountPoint:
        mounts = self.entity_model(self.entity(entity_name))[2]
        for m in mounts:
            if m.name == mount_name:
                return m
        raise KeyError(f"entity {entity_name!r} has no mount {mount_name!r}; it has: {', '.join(m.name for m in mounts) or 'none'}")

    def entity(self, name: str) -> SceneEntity:
        for e in self.entities:
            if e.name == name:
                return e
        raise KeyError(f"scene {self.name!r} has no entity {name!r}; it has: {', '.join(e.name for e in self.entities) or 'none'}")

    def camera(self, name: str) -> SceneCamera:
        for cam in self.cameras:
            if cam.name == name:
                return cam
        raise KeyError(f"scene {self.name!r} has no camera {name!r}; it has: {', '.join(c.name for c in self.cameras)}")


EntityTemplate.model_rebuild()

# Imported last: these modules build on StrictModel above.
from scenes.crowd_spec import CrowdSpec  # noqa: E402
from scenes.traffic_spec import TrafficSpec  # noqa: E402

SceneSpec.model_rebuild()
