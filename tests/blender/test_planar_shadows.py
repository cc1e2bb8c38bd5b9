"""Workbench's planar ground shadows: where the sun puts them, in the RGB pass only.

A 1 × 1 × 2 m pillar on a grey floor, the sun 45° up in the +X direction: its shadow lies
on the floor between x = −0.5 and x = −2.5 (the top edge lands 2 m beyond the foot), and
nowhere on the sunny side. Labels and depth are those of a scene without shadows."""

from __future__ import annotations

import numpy as np
import pytest

from mss_client import geometry
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import EntityState, WorldState
from scenes import people
from scenes.people import gait
from scenes.spec import Box, Lighting, Plane, SceneObject, SceneSpec

pytestmark = pytest.mark.blender

VIEW = CameraView(name="top", width_px=64, height_px=48, fov_deg=50.0,
                  world_from_camera=geometry.look_at(eye_m=[0.0, -6.0, 9.0], target_m=[0.0, 0.0, 0.0]))
ALL = frozenset({RenderPass.RGB, RenderPass.INSTANCE, RenderPass.DEPTH})
WORKBENCH = RenderQuality(engine="workbench")


def _scene(planar_shadows: str = "sun") -> SceneSpec:
    return SceneSpec(
        name="shadow_test", description="a pillar in the sun",
        objects=[SceneObject(name="floor", shape=Plane(size_m=(30.0, 30.0)), class_name="sidewalk", color_rgb=(160, 160, 160)),
                 SceneObject(name="pillar", shape=Box(size_m=(1.0, 1.0, 2.0)), position_m=(0.0, 0.0, 1.0), class_name="structure",
                             casts_shadow=True)],
        lighting=Lighting(sun_elevation_deg=45.0, sun_azimuth_deg=0.0, planar_shadows=planar_shadows))


def _floor_px(points_m) -> list[tuple[int, int]]:
    K = geometry.intrinsics_from_fov(VIEW.width_px, VIEW.height_px, VIEW.fov_deg)
    uv, _ = geometry.project_points(K, VIEW.world_from_camera, np.asarray(points_m, float))
    return [(int(v), int(u)) for u, v in uv]


def _luma(rgb: np.ndarray, rc: tuple[int, int]) -> float:
    r, c = rc
    return float(rgb[r - 1:r + 2, c - 1:c + 2].astype(float).mean())


def test_the_shadow_falls_away_from_the_sun_and_only_in_the_rgb_pass(renderer):
    renderer.load_scene(_scene("off"))
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    plain = renderer.render(VIEW, ALL, WORKBENCH)
    renderer.load_scene(_scene("sun"))
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    shaded = renderer.render(VIEW, ALL, WORKBENCH)

    in_shadow, sunny, beside = _floor_px([(-1.6, 0.0, 0.0), (1.6, 0.0, 0.0), (-1.6, 2.0, 0.0)])
    assert _luma(shaded.rgb, in_shadow) < 0.8 * _luma(plain.rgb, in_shadow)  # darkened, ...
    assert _luma(shaded.rgb, in_shadow) > 0.2 * _luma(plain.rgb, in_shadow)  # ... translucent: the floor shows through
    for rc in (sunny, beside):  # the sunny side and beyond the shadow's width: untouched
        assert _luma(shaded.rgb, rc) == pytest.approx(_luma(plain.rgb, rc), abs=1.0)
    # Labels and depth describe the objects: exactly those of the scene without shadows.
    np.testing.assert_array_equal(shaded.instance, plain.instance)
    np.testing.assert_array_equal(shaded.depth, plain.depth)


def test_cycles_casts_its_own_shadow_and_shows_no_planar_one(renderer):
    renderer.load_scene(_scene("sun"))
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    import bpy

    from mss_server.blender import engines, planar_shadows

    engines.configure_rgb(bpy.context.scene, RenderQuality(engine="cycles", samples=1))
    assert bpy.context.scene.collection.children[planar_shadows.COLLECTION].hide_render
    engines.configure_rgb(bpy.context.scene, WORKBENCH)
    assert not bpy.context.scene.collection.children[planar_shadows.COLLECTION].hide_render
    engines.configure_labels(bpy.context.scene)
    assert bpy.context.scene.collection.children[planar_shadows.COLLECTION].hide_render


def test_a_walker_s_shadow_follows_the_walker(renderer):
    identity = people.identity_for(3, "person.1")
    model = people.person_model(identity)
    spec = _scene("sun").model_copy(update={"objects": _scene().objects[:1]})  # the floor alone
    renderer.load_scene(spec)
    darkness = []
    for x in (-1.0, 1.0):  # the walker steps 2 m along +X; the shadow (towards −X) goes with it
        pose = np.eye(4)
        pose[:3, 3] = (x, 0.0, 0.0)
        walker = EntityState("walker", 40, "person", pose, np.zeros(3), template=people.template_name(identity),
                             joints=gait.walk(0.3, 1.3, model.legs))
        renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={"walker": walker}))
        out = renderer.render(VIEW, frozenset({RenderPass.RGB, RenderPass.INSTANCE}), WORKBENCH)
        behind = _floor_px([(x - 1.2, 0.0, 0.0)])[0]
        assert out.instance[behind] != 40  # the floor, not the person
        darkness.append([_luma(out.rgb, p) for p in _floor_px([(-2.2, 0.0, 0.0), (-0.2, 0.0, 0.0)])])
    # At x = −1 the shadow covers x ≈ −2.2, at x = +1 it covers x ≈ −0.2 instead.
    assert darkness[0][0] < 0.85 * darkness[1][0]
    assert darkness[1][1] < 0.85 * darkness[0][1]


def test_under_overhead_lamps_a_walker_stands_in_a_soft_pool(renderer):
    """Overhead lighting (the hall's): a person's shadow is nested ellipses at the feet
    (planar_shadows.contact_blob), darkest nearest them, fading to the bare floor beyond the
    outer ring; the pool turns with the heading (longer along it than across)."""
    from mss_server.blender.planar_shadows import CONTACT_RINGS

    view = CameraView(name="feet", width_px=160, height_px=120, fov_deg=40.0,
                      world_from_camera=geometry.look_at(eye_m=[0.0, -1.2, 2.6], target_m=[0.0, -0.2, 0.0]))
    K = geometry.intrinsics_from_fov(view.width_px, view.height_px, view.fov_deg)

    def px(points_m):
        uv, _ = geometry.project_points(K, view.world_from_camera, np.asarray(points_m, float))
        return [(int(round(v)), int(round(u))) for u, v in uv]

    identity = people.identity_for(3, "person.1")
    model = people.person_model(identity)
    floor = _scene().objects[:1]
    walker = EntityState("walker", 40, "person", np.eye(4), np.zeros(3), template=people.template_name(identity),
                         joints=gait.walk(0.3, 1.3, model.legs))  # heading +X
    renderer.load_scene(_scene("overhead").model_copy(update={"objects": floor}))
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={"walker": walker}))
    out = renderer.render(view, frozenset({RenderPass.RGB, RenderPass.INSTANCE}), WORKBENCH)
    renderer.load_scene(_scene("off").model_copy(update={"objects": floor}))
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    bare = renderer.render(view, frozenset({RenderPass.RGB}), WORKBENCH)

    (a0, b0, _), (a1, b1, _), (a2, b2, _) = CONTACT_RINGS
    # Across the heading (−Y, towards the camera), in the middle of each ring, and beyond.
    points = px([(0.0, -y, 0.0) for y in (0.75 * b0, (b0 + b1) / 2, (b1 + b2) / 2, b2 + 0.08)])
    points.append(px([((a1 + a2) / 2, 0.0, 0.0)])[0])  # along it, in the outer ring: beyond b2 across
    assert all(out.instance[rc] != 40 for rc in points)  # the floor, not the person

    def darkening(rc):
        r, c = rc
        return 1 - out.rgb[r, c].astype(float).mean() / bare.rgb[r, c].astype(float).mean()

    inner, middle, outer, beyond, along = map(darkening, points)
    assert inner > middle > outer > 0.02 and abs(beyond) < 0.02
    assert along > 0.02 and a2 > b2 + 0.08  # the long axis follows the heading
