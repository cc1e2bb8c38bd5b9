"""People rendered by Blender: textured in every engine, ground truth exact, keypoints on the body."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mss_client import geometry
from mss_server.ground_truth import GroundTruth
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import EntityState, WorldState
from scenes import people
from scenes.people import gait
from scenes.people.model import COCO_KEYPOINTS
from scenes.spec import Box, Lighting, Plane, SceneObject, SceneSpec

IDENTITY = people.identity_for(3, "person.1")


def _scene(occluder: bool = False) -> SceneSpec:
    objects = [SceneObject(name="floor", shape=Plane(size_m=(30.0, 30.0)), class_name="sidewalk", color_rgb=(120, 120, 120))]
    if occluder:  # a low wall between the camera and the person's legs
        objects.append(SceneObject(name="wall", shape=Box(size_m=(0.1, 3.0, 0.55)), position_m=(-1.5, 0.0, 0.275), class_name="structure"))
    return SceneSpec(name="person_test", description="one person", objects=objects, lighting=Lighting(sun_elevation_deg=45.0))


def _state(identity: int = IDENTITY) -> WorldState:
    model = people.person_model(identity)
    pose = np.eye(4)
    pose[:3, :3] = [[-1, 0, 0], [0, -1, 0], [0, 0, 1]]  # facing the camera at -x
    entity = EntityState("walker", 40, "person", pose, np.zeros(3), template=people.template_name(identity),
                         joints=gait.walk(0.7, 1.3, model.legs))
    return WorldState(tick=0, sim_time_s=0.0, entities={"walker": entity})


VIEW = CameraView(name="cam", width_px=48, height_px=80, fov_deg=15.0,
                  world_from_camera=geometry.look_at(eye_m=[-4.5, 0.3, 1.1], target_m=[0.0, 0.0, 0.85]))


@pytest.mark.parametrize("quality", [RenderQuality(engine="workbench"), RenderQuality(engine="cycles", samples=4),
                                     pytest.param(RenderQuality(engine="eevee", samples=1), marks=pytest.mark.slow)],
                         ids=["workbench", "cycles", "eevee"])
def test_a_person_is_textured_in_every_engine(renderer, quality):
    renderer.load_scene(_scene())
    renderer.set_world_state(_state())
    out = renderer.render(VIEW, frozenset({RenderPass.RGB, RenderPass.INSTANCE}), quality)
    mask = out.instance == 40
    assert mask.sum() > 300
    pixels = out.rgb[mask].astype(float)
    magenta = (pixels[:, 0] > 200) & (pixels[:, 1] < 60) & (pixels[:, 2] > 200)  # Blender's missing-texture colour
    assert magenta.mean() < 0.01
    assert pixels.std(axis=0).mean() > 12  # skin, clothes and hair: not one flat colour


@pytest.mark.parametrize("level_of_detail", [True, False], ids=["far_stand_in", "full_mesh"])
def test_ground_truth_silhouette_is_the_rendered_mask_and_keypoints_lie_on_it(renderer, level_of_detail):
    spec = _scene()
    state = _state()
    renderer.load_scene(spec)
    renderer.set_culling(True, level_of_detail)
    renderer.set_world_state(state)
    out = renderer.render(VIEW, frozenset({RenderPass.INSTANCE}), RenderQuality())
    assert out.coarse_ids == ({40} if level_of_detail else set())  # the walker is ~70 px tall
    gt = GroundTruth(spec)
    (truth,) = gt.objects(VIEW, state, out.instance, out.coarse_ids)
    mask = out.instance == 40
    np.testing.assert_array_equal(gt.silhouette(VIEW, state, "walker", coarse=level_of_detail), mask)
    assert truth.visible_fraction == 1.0 and truth.box_px is not None
    kp = np.array(truth.keypoints_px)
    visible = kp[kp[:, 2] == 2]
    assert len(visible) >= 12
    inside = [mask[int(round(v)), int(round(u))] for u, v, _ in visible]
    assert np.mean(inside) >= 0.95
    assert truth.identity == IDENTITY and truth.attributes == people.person_model(IDENTITY).attributes()


def test_a_joint_behind_an_occluder_is_marked_occluded(renderer):
    spec = _scene(occluder=True)
    state = _state()
    renderer.load_scene(spec)
    renderer.set_world_state(state)
    out = renderer.render(VIEW, frozenset({RenderPass.INSTANCE}), RenderQuality())
    (truth,) = GroundTruth(spec).objects(VIEW, state, out.instance)
    flags = {name: int(v) for name, (_, _, v) in zip(COCO_KEYPOINTS, truth.keypoints_px)}
    assert flags["left_ankle"] == flags["right_ankle"] == 1  # behind the wall
    assert flags["nose"] == 2 and flags["left_shoulder"] == 2
    assert 0.3 < truth.visible_fraction < 0.95


def test_the_same_identity_renders_the_same_after_a_reload(renderer):
    spec = _scene()
    renderer.load_scene(spec)
    renderer.set_world_state(_state())
    a = renderer.render(VIEW, frozenset({RenderPass.RGB}), RenderQuality()).rgb
    renderer.load_scene(spec)  # as after a server restart: everything built anew
    renderer.set_world_state(_state())
    b = renderer.render(VIEW, frozenset({RenderPass.RGB}), RenderQuality()).rgb
    np.testing.assert_array_equal(a, b)
    other = people.identity_for(3, "person.2")
    renderer.set_world_state(_state(other))
    c = renderer.render(VIEW, frozenset({RenderPass.RGB}), RenderQuality()).rgb
    assert np.abs(a.astype(int) - c.astype(int)).mean() > 2
