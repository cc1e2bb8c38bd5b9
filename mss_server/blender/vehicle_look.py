"""How vehicles look in Blender: metallic paint under a clear coat, lamps switched per
instance (brake lights, indicators), and licence plates drawn with OpenCV as small image
textures, each instance its own registration.

Workbench shows a material's ``diffuse_color`` (and ``metallic``/``roughness`` in studio
light), so a lit lamp is also a brighter colour there; Cycles and EEVEE show the node tree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import bpy
import cv2
import numpy as np

from mss_server.blender import scene_build
from scenes.colour import srgb_decode
from scenes.meshes import EntityModel
from scenes.spec import Box, EntityPart
from scenes.vehicles import plate_text

LAMP_LIT_RGB = {"brake": (255, 35, 25), "indicator_left": (255, 165, 0), "indicator_right": (255, 165, 0)}
LAMP_LIT_STRENGTH = 4.0  # lit by day too; stronger washes the red out to white under AgX
PLATE_PX = (56, 256)  # height, width: ≈ 2 px per mm of a 520 mm plate
SHARP_ANGLE_DEG = 50.0  # sharper edges stay sharp: the bodies' 45° bevels shade round, a box stays a box
WORKBENCH_METALLIC = 0.4
GLASS_TINT = (0.55, 0.6, 0.62, 1.0)  # linear: a grey-green tint, ~40 % of the light through a pane
# Workbench draws a material whose colour has alpha < 1 translucent (in its RGB pass only: the
# label pass draws object colours, opaque). A pane is a closed shell, so a view through it
# crosses two faces: each lets 1 - alpha through, 40 % in all, as GLASS_TINT does in Cycles.
WORKBENCH_GLASS_ALPHA = 1.0 - 0.4 ** 0.5


@dataclass
class Plate:
    material: bpy.types.Material
    image: bpy.types.Image
    text: str = ""


def plate_image(text: str) -> np.ndarray:
    """An EU-style plate (RGB uint8, PLATE_PX): black registration on white, blue band left."""
    h, w = PLATE_PX
    img = np.full((h, w, 3), 238, np.uint8)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (20, 20, 20), 3)
    cv2.rectangle(img, (3, 3), (26, h - 4), (30, 60, 170), -1)
    cv2.circle(img, (15, 18), 7, (240, 200, 20), 1, cv2.LINE_AA)
    scale, thickness = 1.35, 3
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_DUPLEX, scale, thickness)
    scale *= min(1.0, (w - 40) / tw)
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_DUPLEX, scale, thickness)
    cv2.putText(img, text, (30 + (w - 36 - tw) // 2, (h + th) // 2), cv2.FONT_HERSHEY_DUPLEX, scale, (15, 15, 15), thickness, cv2.LINE_AA)
    return img


def prepare_mesh(mesh: bpy.types.Mesh, model: EntityModel) -> None:
    """Smooth shading with sharp creases (curved bodies, crisp boxes), and UVs on the plates."""
    mesh.shade_smooth()
    mesh.set_sharp_from_angle(angle=math.radians(SHARP_ANGLE_DEG))
    plates = [k for k, p in enumerate(model.parts) if p.plate and isinstance(p.shape, Box)]
    if not plates:
        return
    corners = model.vertices[model.faces.ravel()].astype(np.float64)  # one per loop
    loop_part = np.repeat(model.face_part, 3)
    uv = np.zeros((len(corners), 2), np.float32)
    for k in plates:
        p = model.parts[k]
        yaw = math.radians(p.rotation_deg[2])  # plates turn about z only
        local = corners[loop_part == k] - np.asarray(p.offset_m)
        y = -math.sin(yaw) * local[:, 0] + math.cos(yaw) * local[:, 1]
        _, sy, sz = p.shape.size_m
        # Seen from in front of its +x face, the plate's +y is to the viewer's right.
        uv[loop_part == k] = np.column_stack([0.5 + y / sy, 0.5 + local[:, 2] / sz])
    layer = mesh.uv_layers.new(name="UVMap")
    layer.data.foreach_set("uv", uv.ravel())


class VehicleLook:
    """Materials for vehicle parts, made once per scene and shared where they can be."""

    def __init__(self, library: "scene_build.Library", night: bool) -> None:
        self.library = library
        self.night = night
        self._paints: dict[tuple, bpy.types.Material] = {}
        self._lit: dict[tuple, bpy.types.Material] = {}
        self._plates = 0

    def material(self, part: EntityPart, rgb, lit: bool = False) -> bpy.types.Material:
        if part.lamp is not None and lit:
            return self._lit_lamp(part.lamp)
        if part.glass:
            return self._glass(rgb)
        if part.metallic > 0:
            return self._paint(rgb, part.roughness, part.metallic)
        return self.library.material(rgb, part.roughness, part.emissive and self.night)

    def _paint(self, rgb, roughness: float, metallic: float) -> bpy.types.Material:
        key = (tuple(rgb), round(roughness, 3), round(metallic, 3))
        if key not in self._paints:
            linear = scene_build.srgb_to_linear(rgb)
            m = bpy.data.materials.new(f"paint_{len(self._paints)}")
            m.diffuse_color = (*linear, 1.0)
            # Workbench's studio light darkens metals to near grey: a lighter touch there keeps the colour legible.
            m.metallic, m.roughness = WORKBENCH_METALLIC * metallic, roughness
            bsdf = m.node_tree.nodes.get("Principled BSDF")
            bsdf.inputs["Base Color"].default_value = (*linear, 1.0)
            bsdf.inputs["Metallic"].default_value = metallic
            bsdf.inputs["Roughness"].default_value = roughness
            bsdf.inputs["Coat Weight"].default_value = 1.0 if metallic >= 0.3 else 0.5
            bsdf.inputs["Coat Roughness"].default_value = 0.03
            self._paints[key] = m
        return self._paints[key]

    def _glass(self, rgb) -> bpy.types.Material:
        key = ("glass", tuple(rgb))
        if key not in self._paints:
            m = bpy.data.materials.new(f"glass_{len(self._paints)}")
            m.diffuse_color = (*scene_build.srgb_to_linear(rgb), WORKBENCH_GLASS_ALPHA)
            m.roughness = 0.05
            # Thin tinted glass: straight through (a pane, not a lens: the hulls are solid), with a
            # Fresnel reflection, so light gets into the cabins and a camera sees in.
            nodes, links = m.node_tree.nodes, m.node_tree.links
            nodes.remove(nodes.get("Principled BSDF"))
            see = nodes.new("ShaderNodeBsdfTransparent")
            see.inputs["Color"].default_value = GLASS_TINT
            shine = nodes.new("ShaderNodeBsdfGlossy")
            shine.inputs["Roughness"].default_value = 0.02
            fresnel = nodes.new("ShaderNodeFresnel")
            fresnel.inputs["IOR"].default_value = 1.5
            mix = nodes.new("ShaderNodeMixShader")
            links.new(fresnel.outputs["Fac"], mix.inputs["Fac"])
            links.new(see.outputs["BSDF"], mix.inputs[1])
            links.new(shine.outputs["BSDF"], mix.inputs[2])
            # Reflect on the way in only. A ray leaving a pane meets its inner face from behind,
            # where the Fresnel node takes IOR 1/1.5 and reflects totally beyond 42°: side
            # windows seen at a slant were mirrors from inside, and a bus's cabin was black in
            # Cycles (mean luma 3 by day) though the sun shone through its windows.
            geometry = nodes.new("ShaderNodeNewGeometry")
            way_out = nodes.new("ShaderNodeMixShader")
            links.new(geometry.outputs["Backfacing"], way_out.inputs["Fac"])
            links.new(mix.outputs["Shader"], way_out.inputs[1])
            links.new(see.outputs["BSDF"], way_out.inputs[2])
            links.new(way_out.outputs["Shader"], nodes.get("Material Output").inputs["Surface"])
            self._paints[key] = m
        return self._paints[key]

    def _lit_lamp(self, lamp: str) -> bpy.types.Material:
        key = (lamp,)
        if key not in self._lit:
            linear = scene_build.srgb_to_linear(LAMP_LIT_RGB[lamp])
            m = bpy.data.materials.new(f"lamp_{lamp}_lit")
            m.diffuse_color = (*linear, 1.0)
            bsdf = m.node_tree.nodes.get("Principled BSDF")
            bsdf.inputs["Base Color"].default_value = (*linear, 1.0)
            bsdf.inputs["Emission Color"].default_value = (*linear, 1.0)
            bsdf.inputs["Emission Strength"].default_value = LAMP_LIT_STRENGTH
            self._lit[key] = m
        return self._lit[key]

    def new_plate(self) -> Plate:
        """A plate material of its own (an instance's two plates share it)."""
        h, w = PLATE_PX
        image = bpy.data.images.new(f"plate_{self._plates}", width=w, height=h, alpha=False)
        m = bpy.data.materials.new(f"plate_{self._plates}")
        self._plates += 1
        m.diffuse_color = (0.85, 0.85, 0.85, 1.0)
        m.roughness = 0.4
        tree = m.node_tree
        tex = tree.nodes.new("ShaderNodeTexImage")
        tex.image = image
        tex.interpolation = "Linear"
        tree.links.new(tex.outputs["Color"], tree.nodes.get("Principled BSDF").inputs["Base Color"])
        tree.nodes.active = tex  # Workbench's texture colour mode shows the active image node
        return Plate(m, image)

    def show_plate(self, plate: Plate, key: int) -> None:
        text = plate_text(key)
        if text == plate.text:
            return
        rgb = plate_image(text)[::-1].astype(np.float32) / 255.0  # Blender's rows go bottom-up
        linear = srgb_decode(rgb) if plate.image.colorspace_settings.name != "sRGB" else rgb
        rgba = np.concatenate([linear, np.ones((*linear.shape[:2], 1), np.float32)], axis=2)
        plate.image.pixels.foreach_set(rgba.ravel())
        plate.image.update()
        plate.text = text
