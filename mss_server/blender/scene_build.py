"""Reset Blender and build a :class:`~scenes.spec.SceneSpec` into bpy data: static objects,
materials, sky and sun, lamps, weather. Entities are posed by :mod:`entities`."""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import cv2
import numpy as np
from mathutils import Euler, Vector

from mss_server.blender import engines
from mss_server.blender import light_pools
from mss_server.blender import studio_light as blender_studio_light
from mss_server.blender.planar_shadows import PlanarShadows
from scenes import daylight, textures
from scenes.colour import srgb_decode, srgb_encode
from scenes.meshes import mesh_for
from scenes.spec import Lighting, SceneSpec, Shape, Sphere, Texture
from scenes.studio_light import studio_light_for

EMISSION_STRENGTH = 6.0  # lit windows, lamp heads and headlights at night
RAIN_FALL_MPS = 9.0
# Bump from a texture's height map (0..1 over the image): depth of its relief in metres.
BUMP_STRENGTH = 0.5
BUMP_DISTANCE_M = 0.01
WORKBENCH_TEXTURE_REDUCTION = 2  # Workbench's copy of an albedo has 1/2 the texels a side (Library.workbench_image)
# What Workbench shows of a non-glowing building surface at night, in linear light (build_scene).
NIGHT_FACADE_DIM = 0.12
EXPOSURE_PROPERTY = engines.EXPOSURE_PROPERTY


def srgb_to_linear(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    """sRGB bytes → linear floats (Blender's material and world colours are linear)."""
    return tuple(float(x) for x in srgb_decode(np.asarray(rgb, dtype=float) / 255.0))


def label_color(instance_id: int) -> tuple[float, float, float, float]:
    """Object colour that the label render writes back as the 24-bit ``instance_id``
    (Workbench flat shading with the Raw view transform returns bytes = round(255·value))."""
    return ((instance_id >> 16 & 255) / 255.0, (instance_id >> 8 & 255) / 255.0, (instance_id & 255) / 255.0, 1.0)


def reset_to_empty() -> bpy.types.Scene:
    """Blender's factory state with no objects: nothing from a previous scene survives."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def _bpy_mesh(name: str, shape: Shape) -> bpy.types.Mesh:
    tri = mesh_for(shape)
    faces = np.asarray(tri.faces, dtype=np.int32)
    # One slot, filled per object (link='OBJECT'), so objects can share this mesh yet differ in colour.
    bpy_mesh = mesh_from_arrays(name, np.asarray(tri.vertices, dtype=np.float32), faces, np.zeros(len(faces), np.int32), 1)
    if isinstance(shape, Sphere):
        bpy_mesh.shade_smooth()
    else:  # Blender ≥ 4.1 shades a mesh without a sharp_face attribute smooth: boxes became pillows
        bpy_mesh.shade_flat()
    return bpy_mesh


def set_positions(mesh: bpy.types.Mesh, vertices: np.ndarray) -> None:
    """Rewrite a mesh's vertex positions: through the ``position`` attribute, 0.003 ms for a
    car's 580 vertices where ``vertices.foreach_set("co")`` takes 0.5 ms."""
    mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(vertices, dtype=np.float32).ravel())


def mesh_from_arrays(name: str, vertices: np.ndarray, faces: np.ndarray, face_slot: np.ndarray, slots: int) -> bpy.types.Mesh:
    bpy_mesh = bpy.data.meshes.new(name)
    bpy_mesh.vertices.add(len(vertices))
    bpy_mesh.vertices.foreach_set("co", vertices.ravel())
    bpy_mesh.loops.add(faces.size)
    bpy_mesh.loops.foreach_set("vertex_index", faces.ravel())
    bpy_mesh.polygons.add(len(faces))
    bpy_mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    bpy_mesh.polygons.foreach_set("material_index", face_slot)
    bpy_mesh.update()
    for _ in range(slots):
        bpy_mesh.materials.append(None)
    return bpy_mesh


def box_uv(vertices: np.ndarray, faces: np.ndarray, tile_m: tuple[float, float]) -> np.ndarray:
    """Per-loop UVs by box projection in the mesh's own (metric) coordinates: a face is
    projected along its normal's dominant axis (walls: u horizontal, v = height; floors:
    u = x, v = y), and one UV unit is one texture tile of ``tile_m`` metres."""
    tri = vertices[faces].astype(np.float64)  # F×3×3
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    axis = np.abs(normal).argmax(axis=1)[:, None]
    u = np.where(axis == 0, tri[..., 1], tri[..., 0])
    v = np.where(axis == 2, tri[..., 1], tri[..., 2])
    return np.stack([u / tile_m[0], v / tile_m[1]], axis=-1).reshape(-1, 2).astype(np.float32)


def add_uv_layer(bpy_mesh: bpy.types.Mesh, uv: np.ndarray) -> None:
    layer = bpy_mesh.uv_layers.new(name="UVMap")
    layer.data.foreach_set("uv", uv.ravel())


class Library:
    """Meshes, materials and images made once and shared by every object that needs the same."""

    def __init__(self) -> None:
        self.meshes: dict[tuple, bpy.types.Mesh] = {}
        self.materials: dict[tuple, bpy.types.Material] = {}
        self.images: dict[str, bpy.types.Image] = {}

    def mesh(self, shape: Shape, uv_tile_m: tuple[float, float] | None = None) -> bpy.types.Mesh:
        """The mesh of ``shape``; with ``uv_tile_m``, one with box-projected UVs at that tile size."""
        key = (shape, uv_tile_m)
        if key not in self.meshes:
            bpy_mesh = _bpy_mesh(f"mesh_{len(self.meshes)}_{shape.shape}", shape)
            if uv_tile_m is not None and getattr(shape, "uv", None) is not None:  # its own texture coordinates
                add_uv_layer(bpy_mesh, np.asarray(shape.uv, dtype=np.float32)[np.asarray(shape.faces)].reshape(-1, 2))
            elif uv_tile_m is not None:
                tri = mesh_for(shape)
                add_uv_layer(bpy_mesh, box_uv(np.asarray(tri.vertices), np.asarray(tri.faces), uv_tile_m))
            self.meshes[key] = bpy_mesh
        return self.meshes[key]

    def image(self, path, non_color: bool = False) -> bpy.types.Image:
        key = str(path)
        if key not in self.images:
            bpy_image = bpy.data.images.load(key, check_existing=True)
            if non_color:
                bpy_image.colorspace_settings.name = "Non-Color"
            self.images[key] = bpy_image
        return self.images[key]

    def workbench_image(self, path, dim: float = 1.0) -> bpy.types.Image:
        """The albedo at half its resolution (area-averaged), for Workbench alone: it samples
        textures without mipmaps (its sampler sets linear filtering only), so a floor seen from
        20 m takes one of 8 texels per pixel and sparkles; halving the texels halves that
        (docs/scenes.md, "Textures in Workbench"). Cycles and EEVEE filter the full image.
        ``dim`` < 1 darkens it (in linear light): a facade at night (NIGHT_FACADE_DIM)."""
        key = ("workbench", str(path), dim)
        if key not in self.images:
            bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
            half = cv2.resize(bgr, (bgr.shape[1] // WORKBENCH_TEXTURE_REDUCTION, bgr.shape[0] // WORKBENCH_TEXTURE_REDUCTION),
                              interpolation=cv2.INTER_AREA)
            h, w = half.shape[:2]
            pixels = np.ones((h, w, 4), np.float32)
            pixels[..., :3] = half[::-1, :, ::-1] / 255.0  # RGB, rows from the bottom (Blender's order)
            if dim != 1.0:
                pixels[..., :3] = srgb_encode(srgb_decode(pixels[..., :3]) * dim)
            image = bpy.data.images.new(f"workbench_{Path(path).stem}{'_dim' if dim != 1.0 else ''}", w, h, alpha=False)
            image.pixels.foreach_set(pixels.ravel())
            image.pack()
            self.images[key] = image
        return self.images[key]

    def material(self, rgb, roughness: float, glowing: bool = False, texture: Texture = "none", texture_seed: int = 0,
                 workbench_dim: float = 1.0):
        """A Principled BSDF material: a flat colour, or with ``texture`` the procedural image
        tinted by ``rgb`` on Base Color (the active node, which Workbench's texture mode shows),
        its roughness map on Roughness and its height map through a Bump node on Normal.
        Textured meshes need a UV map (``Library.mesh(shape, uv_tile_m)``). ``workbench_dim``
        darkens what Workbench shows (colour or image) and nothing else."""
        key = (tuple(rgb), round(roughness, 3), glowing, texture, texture_seed, workbench_dim)
        if key not in self.materials:
            linear = srgb_to_linear(rgb)
            bpy_mat = bpy.data.materials.new(f"mat_{len(self.materials)}")
            bpy_mat.diffuse_color = (*(c * workbench_dim for c in linear), 1.0)  # what Workbench shows without a texture
            bpy_mat.roughness = roughness
            tree = bpy_mat.node_tree
            bsdf = tree.nodes.get("Principled BSDF")
            bsdf.inputs["Base Color"].default_value = (*linear, 1.0)
            bsdf.inputs["Roughness"].default_value = roughness
            albedo = self._textured(tree, bsdf, texture, tuple(rgb), texture_seed, workbench_dim) if texture != "none" else None
            if glowing:
                bsdf.inputs["Emission Color"].default_value = (*linear, 1.0)
                if albedo is not None:  # a lit sign glows in its image's colours: its lettering stays readable
                    tree.links.new(albedo.outputs["Color"], bsdf.inputs["Emission Color"])
                glow = textures.KINDS[texture].glow if texture != "none" else 1.0  # a picture shines less (TextureKind.glow)
                bsdf.inputs["Emission Strength"].default_value = EMISSION_STRENGTH * glow
            self.materials[key] = bpy_mat
        return self.materials[key]

    def _textured(self, tree, bsdf, texture: str, rgb, seed: int, workbench_dim: float = 1.0):
        """Wire the texture's images into ``bsdf``; returns the albedo's image node."""
        albedo_path, surface_path = textures.texture_files(texture, rgb, seed)
        nodes, links = tree.nodes, tree.links
        albedo = nodes.new("ShaderNodeTexImage")
        albedo.image = self.image(albedo_path)
        albedo.interpolation = "Linear"
        links.new(albedo.outputs["Color"], bsdf.inputs["Base Color"])
        surface = nodes.new("ShaderNodeTexImage")
        surface.image = self.image(surface_path, non_color=True)
        split = nodes.new("ShaderNodeSeparateColor")
        links.new(surface.outputs["Color"], split.inputs["Color"])
        links.new(split.outputs["Red"], bsdf.inputs["Roughness"])
        bump = nodes.new("ShaderNodeBump")
        bump.inputs["Strength"].default_value = BUMP_STRENGTH
        bump.inputs["Distance"].default_value = BUMP_DISTANCE_M
        links.new(split.outputs["Green"], bump.inputs["Height"])
        links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
        # Workbench's texture colour mode shows the active image node: an unlinked one with
        # the albedo at half resolution (workbench_image), which Cycles and EEVEE ignore.
        workbench = nodes.new("ShaderNodeTexImage")
        workbench.image = self.workbench_image(albedo_path, workbench_dim)
        workbench.interpolation = "Linear"
        nodes.active = workbench
        return albedo


def new_mesh_object(scene, name, shape, position, rotation_deg, rgb, roughness, instance_id, library: Library,
                    parent=None, emissive=False, texture: Texture = "none", texture_scale_m: float = 1.0,
                    texture_seed: int = 0, workbench_dim: float = 1.0) -> bpy.types.Object:
    uv_tile_m = textures.uv_tile_m(texture, texture_scale_m) if texture != "none" else None
    bpy_obj = bpy.data.objects.new(name, library.mesh(shape, uv_tile_m))
    scene.collection.objects.link(bpy_obj)
    if parent is not None:
        bpy_obj.parent = parent  # identity parent inverse: the offset is in the parent's frame
    bpy_obj.location = position
    bpy_obj.rotation_euler = Euler([math.radians(a) for a in rotation_deg], "XYZ")
    bpy_obj.material_slots[0].link = "OBJECT"
    bpy_obj.material_slots[0].material = library.material(rgb, roughness, emissive, texture, texture_seed, workbench_dim)
    bpy_obj.color = label_color(instance_id)
    bpy_obj.pass_index = instance_id
    return bpy_obj


def link_physical_sky(world: bpy.types.World, sun_elevation_deg: float) -> bpy.types.ShaderNode:
    """Blender's physical sky (multiple scattering) as ``world``'s background colour; the one
    that scenes use and that sky_probe measures (scenes/daylight.py's table)."""
    tree = world.node_tree
    sky = tree.nodes.new("ShaderNodeTexSky")
    sky.sky_type = "MULTIPLE_SCATTERING"
    sky.sun_elevation = math.radians(sun_elevation_deg)
    # The sun is the sun lamp (its shadows, its strength): the sky's own sun disc would light the scene twice.
    sky.sun_disc = False
    tree.links.new(sky.outputs["Color"], tree.nodes.get("Background").inputs["Color"])
    return sky


def _build_world(scene: bpy.types.Scene, spec: SceneSpec) -> None:
    light: Lighting = spec.lighting
    sky = srgb_to_linear(light.sky_rgb)
    bpy_world = bpy.data.worlds.new("world")
    bpy_world.color = sky  # Workbench's background
    tree = bpy_world.node_tree
    background = tree.nodes.get("Background")
    background.inputs["Strength"].default_value = light.sky_strength
    if light.physical_sky:
        sky_tex = link_physical_sky(bpy_world, light.sun_elevation_deg)
        # Blender's sky measures the sun's rotation from -Y, clockwise; ours from +X, counter-clockwise.
        sky_tex.sun_rotation = math.radians(90.0 - light.sun_azimuth_deg)
        background.inputs["Strength"].default_value = daylight.physical_sky_strength(light)  # a clear sky's share next to the sun
    else:
        background.inputs["Color"].default_value = (*sky, 1.0)
    if spec.weather.kind == "fog":
        # Koschmieder: visibility V (5 % contrast) ↔ extinction σ = 3 / V.
        scatter = tree.nodes.new("ShaderNodeVolumeScatter")
        scatter.inputs["Density"].default_value = 3.0 / spec.weather.visibility_m
        tree.links.new(scatter.outputs["Volume"], tree.nodes["World Output"].inputs["Volume"])
    scene.world = bpy_world
    white = daylight.white_point(light)  # Cycles/EEVEE balance for daylight (engines.configure_rgb)
    scene[engines.WHITE_POINT_PROPERTY] = list(white) if white else []

    sun_dir = Vector(light.sun_direction().tolist())
    if light.sun_strength > 0 and light.sun_elevation_deg > 0:
        bpy_sun = bpy.data.lights.new("sun", "SUN")
        bpy_sun.color, bpy_sun.energy = daylight.sun_lamp(light)  # sunlight through the air at its elevation, or the moon
        bpy_sun.angle = math.radians(0.53)
        bpy_sun_obj = bpy.data.objects.new("sun", bpy_sun)
        # A sun shines along its local -Z, so its +Z points at the sun.
        bpy_sun_obj.rotation_euler = sun_dir.to_track_quat("Z", "Y").to_euler()
        scene.collection.objects.link(bpy_sun_obj)
    # Workbench's studio shadows come from this direction: keep them consistent with the sun.
    scene.display.light_direction = tuple(sun_dir.normalized())


def _build_lamps(scene, spec: SceneSpec) -> int:
    made = 0
    for i, lamp in enumerate(spec.lights):
        if lamp.night_only and not spec.lighting.night:
            continue  # leave out what the scene does not need
        bpy_light = bpy.data.lights.new(f"lamp_{i}", "POINT")
        bpy_light.energy = lamp.power_w
        bpy_light.color = srgb_to_linear(lamp.color_rgb)
        bpy_light.shadow_soft_size = lamp.radius_m
        obj = bpy.data.objects.new(f"lamp_{i}", bpy_light)
        obj.location = lamp.position_m
        scene.collection.objects.link(obj)
        made += 1
    return made


def _build_rain(scene, spec: SceneSpec, library: Library, seed: int = 7) -> bpy.types.Object | None:
    """Streaks in a box over the scene, in one mesh; the renderer slides it down each frame.
    It is hidden in the label pass: labels describe the objects behind the rain."""
    if spec.weather.kind != "rain":
        return None
    lo, hi = _scene_bounds(spec)
    rng = np.random.default_rng(seed)
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])
    height = 40.0
    count = int(min(60_000, area * height * 0.02 * max(spec.weather.rain_mm_per_h, 1.0) / 8.0))
    xyz = rng.uniform([lo[0], lo[1], 0.0], [hi[0], hi[1], 2 * height], size=(count, 3))
    streak = np.array([[0.0, 0.0, 0.0], [0.006, 0.0, 0.0], [0.006, 0.0, 0.35], [0.0, 0.0, 0.35]])
    vertices = (xyz[:, None, :] + streak[None]).reshape(-1, 3)
    base = np.arange(count)[:, None] * 4
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]])
    bpy_mesh = bpy.data.meshes.new("rain")
    bpy_mesh.from_pydata(vertices.tolist(), [], faces.tolist())
    bpy_mesh.materials.append(library.material((200, 210, 225), 0.05))
    obj = bpy.data.objects.new("rain", bpy_mesh)
    scene.collection.objects.link(obj)
    obj["mss_height_m"] = height
    return obj


def _scene_bounds(spec: SceneSpec) -> tuple[np.ndarray, np.ndarray]:
    pts = [np.asarray(o.position_m) for o in spec.objects] + [np.asarray(c.position_m) for c in spec.cameras if c.parent is None]
    pts = np.array(pts) if pts else np.zeros((1, 3))
    return pts.min(axis=0) - 20.0, pts.max(axis=0) + 20.0


SHADOW_KEEP = 0.2  # a static shadow's share of its caster's triangles (the outline survives; measured in docs/scenes.md)


def _coarse(bpy_mesh: bpy.types.Mesh, min_faces: int = 500) -> bpy.types.Mesh | None:
    """A decimated copy of a many-triangle static mesh, for its planar shadow (None: use it as it is)."""
    import fast_simplification

    if len(bpy_mesh.loops) != 3 * len(bpy_mesh.polygons) or len(bpy_mesh.polygons) < min_faces:
        return None  # quads or few faces: cheap already
    faces = np.empty(len(bpy_mesh.loops), np.int32)
    vertices = np.empty(3 * len(bpy_mesh.vertices), np.float32)
    bpy_mesh.vertices.foreach_get("co", vertices)
    bpy_mesh.polygons.foreach_get("vertices", faces)
    v, f = fast_simplification.simplify(vertices.reshape(-1, 3), faces.reshape(-1, 3), target_reduction=1.0 - SHADOW_KEEP)
    return mesh_from_arrays(f"{bpy_mesh.name}_shadow", v.astype(np.float32), f.astype(np.int32), np.zeros(len(f), np.int32), 1)


class BuiltScene:
    def __init__(self, scene, library: Library, rain, signals: "SignalLamps | None", shadows: PlanarShadows) -> None:
        self.scene = scene
        self.library = library
        self.rain = rain
        self.signals = signals
        self.shadows = shadows


def build_scene(spec: SceneSpec) -> BuiltScene:
    """Reset and build ``spec``'s static world (entities are added by the entity pool)."""
    scene = reset_to_empty()
    scene[EXPOSURE_PROPERTY] = spec.lighting.exposure_ev
    scene[engines.WORKBENCH_EXPOSURE_PROPERTY] = spec.lighting.workbench_exposure_ev
    blender_studio_light.store(scene, studio_light_for(spec.lighting))
    _build_world(scene, spec)
    library = Library()
    night = spec.lighting.night
    shadows = PlanarShadows(scene, spec.lighting)
    for obj in spec.objects:
        # At night Workbench's fixed studio light would light every facade as evenly as the
        # street; dimmed, they stay dark between their lit windows, signs and lamps' pools.
        dim = NIGHT_FACADE_DIM if night and obj.class_name == "building" and not obj.emissive else 1.0
        texture, rgb = obj.texture, obj.color_rgb
        if night and texture != "none" and textures.KINDS[texture].night_rgb is not None:  # a daylight picture: a flat colour after dark
            texture, rgb = "none", textures.KINDS[texture].night_rgb
        bpy_obj = new_mesh_object(scene, obj.name, obj.shape, obj.position_m, obj.rotation_deg, rgb, obj.roughness,
                                  obj.instance_id, library, emissive=obj.emissive and night, texture=texture,
                                  texture_scale_m=obj.texture_scale_m, texture_seed=obj.texture_seed, workbench_dim=dim)
        if obj.casts_shadow:
            shadows.cast(bpy_obj, spec.lighting.planar_shadow_ground_z_m, moves=False, mesh=_coarse(bpy_obj.data))
    _build_lamps(scene, spec)
    light_pools.build(scene, spec)
    signals = SignalLamps(scene, spec, library) if spec.signal_lamps else None
    return BuiltScene(scene, library, _build_rain(scene, spec, library), signals, shadows)


# SUMO signal characters → (lamp colour, slot height above the yellow lamp in metres).
_SIGNAL_LOOK = {
    "r": ("red", 0.3), "s": ("red", 0.3), "u": ("yellow", 0.0), "y": ("yellow", 0.0), "Y": ("yellow", 0.0),
    "g": ("green", -0.3), "G": ("green", -0.3), "o": (None, 0.0), "O": (None, 0.0),
}
_LAMP_RGB = {"red": (255, 30, 20), "yellow": (255, 170, 0), "green": (40, 255, 90)}
_LAMP_SIZE_M = (0.06, 0.26, 0.26)


class SignalLamps:
    """Every traffic-light lamp in three objects, one per colour, each holding all the lamps:
    those not of its colour collapse to a point. Three objects instead of one per lamp (the
    city has ~140), and each tick only rewrites vertex positions."""

    def __init__(self, scene, spec: SceneSpec, library: Library) -> None:
        import trimesh

        box = trimesh.creation.box(extents=_LAMP_SIZE_M)
        corners = np.asarray(box.vertices, dtype=np.float32)
        lamps = spec.signal_lamps
        self.keys = [(lamp.signal_id, lamp.link_index) for lamp in lamps]
        rest = []
        for lamp in lamps:
            c, s = math.cos(math.radians(lamp.yaw_deg)), math.sin(math.radians(lamp.yaw_deg))
            R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float32)
            rest.append(corners @ R.T + np.asarray(lamp.position_m, dtype=np.float32))
        self.rest = np.stack(rest)  # lamps × 8 × 3, at the yellow slot
        faces = (np.asarray(box.faces, dtype=np.int32)[None] + 8 * np.arange(len(lamps), dtype=np.int32)[:, None, None]).reshape(-1, 3)
        self.objects = {}
        for colour, rgb in _LAMP_RGB.items():
            mesh = mesh_from_arrays(f"signal_{colour}", self.rest.reshape(-1, 3), faces, np.zeros(len(faces), np.int32), 1)
            obj = bpy.data.objects.new(f"signal_{colour}", mesh)
            scene.collection.objects.link(obj)
            obj.material_slots[0].link = "OBJECT"
            obj.material_slots[0].material = library.material(rgb, 0.3, glowing=True)  # lit by day too
            obj.color = label_color(spec.signal_lamps_instance_id)
            obj.pass_index = spec.signal_lamps_instance_id
            self.objects[colour] = obj

    def show(self, signals: dict[str, str]) -> None:
        looks = []
        for tl_id, link in self.keys:
            state = signals.get(tl_id, "")
            looks.append(_SIGNAL_LOOK.get(state[link] if link < len(state) else "o", (None, 0.0)))
        for colour, obj in self.objects.items():
            vertices = self.rest.copy()
            for k, (lit, dz) in enumerate(looks):
                if lit == colour:
                    vertices[k, :, 2] += dz
                else:  # not this colour: all 8 corners on one point, nothing drawn
                    vertices[k] = vertices[k].mean(axis=0)
            obj.data.vertices.foreach_set("co", vertices.ravel())
            obj.data.update()
