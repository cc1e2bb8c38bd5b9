"""Reset Blender and build a :class:`~scenes.spec.SceneSpec` into bpy data."""

from __future__ import annotations

import math

import bpy
import numpy as np
from mathutils import Euler, Vector

from scenes.meshes import mesh_for
from scenes.spec import SceneSpec, Shape, Sphere


def srgb_to_linear(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    """sRGB bytes → linear floats (Blender's material and world colours are linear)."""
    c = np.asarray(rgb, dtype=float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return tuple(float(x) for x in lin)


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
    vertices = np.asarray(tri.vertices, dtype=np.float32)
    faces = np.asarray(tri.faces, dtype=np.int32)
    bpy_mesh = bpy.data.meshes.new(name)
    bpy_mesh.vertices.add(len(vertices))
    bpy_mesh.vertices.foreach_set("co", vertices.ravel())
    bpy_mesh.loops.add(faces.size)
    bpy_mesh.loops.foreach_set("vertex_index", faces.ravel())
    bpy_mesh.polygons.add(len(faces))
    bpy_mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    bpy_mesh.update()
    if isinstance(shape, Sphere):
        bpy_mesh.shade_smooth()
    # One slot, filled per object (link='OBJECT'), so objects can share this mesh yet differ in colour.
    bpy_mesh.materials.append(None)
    return bpy_mesh


def _bpy_material(rgb: tuple[int, int, int], roughness: float) -> bpy.types.Material:
    linear = srgb_to_linear(rgb)
    bpy_mat = bpy.data.materials.new(f"mat_{rgb[0]:02x}{rgb[1]:02x}{rgb[2]:02x}_{roughness:.2f}")
    bpy_mat.diffuse_color = (*linear, 1.0)  # what Workbench shows
    bpy_mat.roughness = roughness
    bsdf = bpy_mat.node_tree.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (*linear, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    return bpy_mat


def _build_world(scene: bpy.types.Scene, spec: SceneSpec) -> None:
    light = spec.lighting
    sky = srgb_to_linear(light.sky_rgb)
    bpy_world = bpy.data.worlds.new("world")
    bpy_world.color = sky  # Workbench's background
    background = bpy_world.node_tree.nodes.get("Background")
    background.inputs["Color"].default_value = (*sky, 1.0)
    background.inputs["Strength"].default_value = light.sky_strength
    scene.world = bpy_world

    sun_dir = Vector(light.sun_direction().tolist())
    if light.sun_strength > 0 and light.sun_elevation_deg > 0:
        bpy_sun = bpy.data.lights.new("sun", "SUN")
        bpy_sun.energy = light.sun_strength
        bpy_sun.angle = math.radians(0.53)
        bpy_sun_obj = bpy.data.objects.new("sun", bpy_sun)
        # A sun shines along its local -Z, so its +Z points at the sun.
        bpy_sun_obj.rotation_euler = sun_dir.to_track_quat("Z", "Y").to_euler()
        scene.collection.objects.link(bpy_sun_obj)
    # Workbench's studio shadows come from this direction (in view space, but close enough
    # for a preview): keep them consistent with the sun.
    scene.display.light_direction = tuple(sun_dir.normalized())


class _Library:
    """Meshes and materials made once and shared by every object that needs the same."""

    def __init__(self) -> None:
        self.meshes: dict[Shape, bpy.types.Mesh] = {}
        self.materials: dict[tuple, bpy.types.Material] = {}

    def mesh(self, shape: Shape) -> bpy.types.Mesh:
        if shape not in self.meshes:
            self.meshes[shape] = _bpy_mesh(f"mesh_{len(self.meshes)}_{shape.shape}", shape)
        return self.meshes[shape]

    def material(self, rgb, roughness) -> bpy.types.Material:
        key = (tuple(rgb), roughness)
        if key not in self.materials:
            self.materials[key] = _bpy_material(*key)
        return self.materials[key]


def _bpy_object(scene, name, shape, position, rotation_deg, rgb, roughness, instance_id, library, parent=None):
    bpy_obj = bpy.data.objects.new(name, library.mesh(shape))
    scene.collection.objects.link(bpy_obj)
    if parent is not None:
        bpy_obj.parent = parent  # identity parent inverse: the offset is in the parent's frame
    bpy_obj.location = position
    bpy_obj.rotation_euler = Euler([math.radians(a) for a in rotation_deg], "XYZ")
    bpy_obj.material_slots[0].link = "OBJECT"
    bpy_obj.material_slots[0].material = library.material(rgb, roughness)
    bpy_obj.color = label_color(instance_id)
    bpy_obj.pass_index = instance_id
    return bpy_obj


def build_scene(spec: SceneSpec) -> dict[str, bpy.types.Object]:
    """Reset and build ``spec``. Returns each entity's root (an empty that its parts hang
    from, posed later from the world state) by entity name."""
    scene = reset_to_empty()
    _build_world(scene, spec)
    library = _Library()
    for obj in spec.objects:
        _bpy_object(scene, obj.name, obj.shape, obj.position_m, obj.rotation_deg, obj.color_rgb, obj.roughness, obj.instance_id, library)
    roots: dict[str, bpy.types.Object] = {}
    for entity in spec.entities:
        root = bpy.data.objects.new(entity.name, None)
        scene.collection.objects.link(root)
        root.location = entity.position_m
        root.rotation_euler = (0.0, 0.0, math.radians(entity.yaw_deg))
        for i, part in enumerate(entity.parts):
            _bpy_object(scene, f"{entity.name}.{i}", part.shape, part.offset_m, part.rotation_deg, part.color_rgb, part.roughness, entity.instance_id, library, parent=root)
        roots[entity.name] = root
    return roots
