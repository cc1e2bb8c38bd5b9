"""The world's look (issue 13): every procedural texture renders in all three engines, Workbench
shows image textures and keeps the colour of untextured materials, and a sunlit test scene's
mean luminance lands in the band docs/scenes.md gives for each engine."""

import numpy as np
import pytest

from benchmarks.exposure import luminance_stats
from mss_client import geometry
from mss_server.renderer import PRESETS, CameraView, RenderPass, RenderQuality
from mss_server.world import WorldState, state_at_once
from scenes import textures
from scenes.city import DAY_EXPOSURE_EV
from scenes.spec import Box, Lighting, Plane, SceneObject, SceneSpec

KINDS = sorted(textures.KINDS)
QUALITIES = {"workbench": RenderQuality(engine="workbench", samples=1), "cycles": RenderQuality(engine="cycles", samples=4),
             "eevee": RenderQuality(engine="eevee", samples=4)}
# Mean Rec. 709 luma (0–255) of the sunlit swatches below (their first two rows) at 128×96 (docs/scenes.md, "Light and exposure"):
# measured 138 / 134 / 137 on 2026-12-22 (Workbench studio light; Cycles and EEVEE under AgX at the city's day exposure, daylight white balance).
LUMA_BAND = {"workbench": (90, 140), "cycles": (90, 140), "eevee": (90, 140)}
RED_AT_M = (2.2 * 6, 2.2 * 2, 0.0)  # the third row's last slot
assert len(KINDS) < 20, "three rows of swatches and the red box fill the top view"


def _swatches() -> SceneSpec:
    """One 2 m square per texture, seven to a row, and a plain red box in the last slot, seen from above."""
    objects = [SceneObject(name=f"swatch_{k}", shape=Plane(size_m=(2.0, 2.0)), class_name="other", position_m=(2.2 * (i % 7), 2.2 * (i // 7), 0.0),
                           color_rgb=textures.KINDS[k].default_rgb, texture=k) for i, k in enumerate(KINDS)]
    objects.append(SceneObject(name="plain_red", shape=Box(size_m=(2.0, 2.0, 0.1)), class_name="other", position_m=RED_AT_M,
                               color_rgb=(220, 30, 30)))
    return SceneSpec(name="swatches", description="texture swatches", objects=objects,
                     lighting=Lighting(sun_elevation_deg=60.0, sun_strength=3.0, physical_sky=True, exposure_ev=DAY_EXPOSURE_EV))


def _top_view(width_px: int, height_px: int) -> CameraView:
    return CameraView(name="top", width_px=width_px, height_px=height_px, fov_deg=60.0,
                      world_from_camera=geometry.look_at(eye_m=[6.6, 2.2, 13.0], target_m=[6.6, 2.2, 0.0], up=(0.0, 1.0, 0.0)))


def _pixel_of(view: CameraView, point_m) -> tuple[int, int]:
    uv, _ = geometry.project_points(view.K, view.world_from_camera, [point_m])
    return int(round(uv[0, 1])), int(round(uv[0, 0]))


@pytest.fixture(scope="module")
def swatch_renders(renderer):
    spec = _swatches()
    renderer.load_scene(spec)
    renderer.set_world_state(state_at_once(spec))
    view = _top_view(128, 96)
    return spec, view, {engine: renderer.render(view, frozenset({RenderPass.RGB}), q).rgb for engine, q in QUALITIES.items()}


@pytest.mark.parametrize("engine", sorted(QUALITIES))
def test_every_texture_renders_without_the_missing_texture_magenta(swatch_renders, engine):
    spec, view, rgb = swatch_renders[0], swatch_renders[1], swatch_renders[2][engine]
    px = rgb.astype(int)
    magenta = (px[..., 0] > 200) & (px[..., 2] > 200) & (px[..., 1] < 60)
    assert not magenta.any(), f"{engine}: {magenta.sum()} magenta pixels (a missing image)"
    for i, kind in enumerate(KINDS):
        r, c = _pixel_of(view, (2.2 * (i % 7), 2.2 * (i // 7), 0.0))
        patch = px[r - 3:r + 4, c - 3:c + 4].reshape(-1, 3)
        assert patch.std(axis=0).max() > 0.5, f"{engine}: {kind} renders as one flat colour"
        # The swatch looks like its texture's colour (hue order of the channels), not a default
        # grey: over most of the swatch (a picture such as a shop's interior is not its tint
        # at every spot, only on average).
        swatch = px[r - 6:r + 7, c - 6:c + 7].reshape(-1, 3).mean(axis=0)
        tint = np.asarray(textures.KINDS[kind].default_rgb)
        if np.ptp(tint) > 30:
            assert np.argmax(swatch) == np.argmax(tint), f"{engine}: {kind} {swatch} vs its tint {tint}"


def test_workbench_shows_the_image_and_keeps_the_colour_of_a_material_without_one(swatch_renders):
    spec, view, rgb = swatch_renders[0], swatch_renders[1], swatch_renders[2]["workbench"]
    r, c = _pixel_of(view, (RED_AT_M[0], RED_AT_M[1], 0.05))
    red = rgb[r - 2:r + 3, c - 2:c + 3].reshape(-1, 3).mean(axis=0)
    assert red[0] > 120 and red[1] < 60 and red[2] < 60, red
    # Bricks with mortar: the image itself, not the material's flat colour.
    i = KINDS.index("brick")
    r, c = _pixel_of(view, (2.2 * (i % 7), 2.2 * (i // 7), 0.0))
    assert rgb[r - 4:r + 5, c - 4:c + 5].astype(float).std() > 4.0


@pytest.mark.parametrize("engine", sorted(QUALITIES))
def test_a_sunlit_scene_is_exposed_within_the_documented_band(swatch_renders, engine):
    _, view, rgb = swatch_renders
    (r0, c0), (r1, c1) = _pixel_of(view, (-0.9, 3.1, 0.0)), _pixel_of(view, (14.1, -0.9, 0.0))  # the swatches, no background
    mean, clipped = luminance_stats(rgb[engine][min(r0, r1):max(r0, r1), min(c0, c1):max(c0, c1)])
    lo, hi = LUMA_BAND[engine]
    assert lo <= mean <= hi, f"{engine}: mean luma {mean:.0f} outside [{lo}, {hi}]"
    assert clipped <= 0.02


def test_workbench_shows_a_half_resolution_albedo_that_sparkles_less_far_away(renderer):
    """Workbench samples textures without mipmaps, so a textured floor seen from afar takes
    one texel in many per pixel and sparkles. Its active image node (what it shows) holds the
    albedo at half resolution (Library.workbench_image), unlinked, so Cycles and EEVEE keep
    the full one; far away it has less pixel-to-pixel noise than the full albedo, and the
    floor is as bright."""
    import bpy
    import cv2

    floor = SceneObject(name="floor", shape=Plane(size_m=(400.0, 400.0)), class_name="floor", color_rgb=(200, 195, 185),
                        texture="floor_tiles")
    spec = SceneSpec(name="far_floor", description="a tiled floor to the horizon", objects=[floor],
                     lighting=Lighting(sun_elevation_deg=60.0, sun_azimuth_deg=30.0))
    renderer.load_scene(spec)
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    view = CameraView(name="c", width_px=160, height_px=120, fov_deg=60.0,
                      world_from_camera=geometry.look_at(eye_m=[0.0, 0.0, 1.6], target_m=[0.0, 12.0, 0.0]))
    material = bpy.data.objects["floor"].material_slots[0].material
    nodes = material.node_tree.nodes
    shown = nodes.active
    full = next(n for n in nodes if n.type == "TEX_IMAGE" and n.outputs["Color"].is_linked and n.image.colorspace_settings.name != "Non-Color")
    assert not shown.outputs["Color"].is_linked and tuple(shown.image.size) == tuple(s // 2 for s in full.image.size)
    half = renderer.render(view, frozenset({RenderPass.RGB}), PRESETS["preview"]).rgb
    nodes.active = full  # as before: Workbench showing the full albedo
    sharp = renderer.render(view, frozenset({RenderPass.RGB}), PRESETS["preview"]).rgb
    nodes.active = shown

    def noise(rgb, rows):  # pixel-to-pixel variation (Laplacian) in a band of rows
        return float(cv2.Laplacian(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(float), cv2.CV_64F)[rows].std())

    far, near = slice(44, 54), slice(105, 120)  # the horizon is row 40: 20–60 m away, and ~3 m
    assert noise(half, far) < 0.85 * noise(sharp, far)  # measured 23.1 against 29.7
    assert abs(half.astype(float).mean() - sharp.astype(float).mean()) < 3  # the same floor, as bright


@pytest.mark.parametrize("engine, night", [("workbench", False), ("cycles", False), ("cycles", True)])
def test_a_mesh_with_its_own_texture_coordinates_shows_the_part_of_the_image_they_name(renderer, engine, night):
    """A 16 m × 1 m quad mapped onto the first band of the shop-sign image (the name CAFE,
    textures.SIGN_NAMES[0]) shows its light letters in the middle and none at its ends — also
    lit at night in Cycles, where it glows in its image's colours."""
    from scenes.spec import MeshShape

    v0, v1 = textures.sign_row_uv(0)
    quad = MeshShape(name="sign", vertices_m=((-8, -0.5, 0), (8, -0.5, 0), (8, 0.5, 0), (-8, 0.5, 0)), faces=((0, 1, 2), (0, 2, 3)),
                     uv=((0, v0), (1, v0), (1, v1), (0, v1)))
    sign = SceneObject(name="sign", shape=quad, class_name="other", color_rgb=(180, 40, 40), texture="shop_signs", roughness=0.4,
                       emissive=True)
    lighting = Lighting.at_time_of_day(23.0) if night else Lighting(sun_elevation_deg=90.0, physical_sky=True, exposure_ev=DAY_EXPOSURE_EV)
    spec = SceneSpec(name="sign", description="a sign", objects=[sign], lighting=lighting)
    renderer.load_scene(spec)
    renderer.set_world_state(state_at_once(spec))
    view = CameraView(name="top", width_px=256, height_px=32, fov_deg=70.0,
                      world_from_camera=geometry.look_at(eye_m=[0.0, 0.0, 11.5], target_m=[0.0, 0.0, 0.0], up=(0.0, 1.0, 0.0)))
    rgb = renderer.render(view, frozenset({RenderPass.RGB}), QUALITIES[engine]).rgb.astype(int)
    middle = rgb[12:20, 4:-4]  # the quad is rows 8–24, columns 1–254 (6.3 cm a pixel): its middle, between the rules
    letters = (middle.min(axis=2) > 150) & (middle[..., 1] > 0.8 * middle[..., 0])  # near white on red
    cols = np.nonzero(letters.sum(axis=0) >= 2)[0]
    assert cols.size > 10, f"{engine}: no lettering"
    assert 0.3 * 248 < cols.min() and cols.max() < 0.7 * 248, (engine, cols.min(), cols.max())  # centred, the ends plain red
