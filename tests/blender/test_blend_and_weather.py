"""A user's .blend file as a scene; fog and rain as scene parameters."""

import subprocess
import sys

import bpy
import numpy as np
import pytest

import scenes
from mss_client.semantics import CLASS_BY_NAME
from mss_server.blender.blend_import import BlendSceneError, describe
from mss_server.cameras import scene_camera_view
from mss_server.renderer import RenderPass, RenderQuality
from mss_server.world import World
from scenes.spec import Weather

pytestmark = pytest.mark.blender


def _make_blend(path, with_classes=True):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cars = bpy.data.collections.new("car")
    scene.collection.children.link(cars)
    bpy.ops.mesh.primitive_cube_add(size=2.0, location=(0.0, 0.0, 1.0))
    cube = bpy.context.active_object
    scene.collection.objects.unlink(cube)
    cars.objects.link(cube)
    cube.keyframe_insert("location", frame=1)
    cube.location = (4.0, 0.0, 1.0)
    cube.keyframe_insert("location", frame=25)
    bpy.ops.mesh.primitive_plane_add(size=40.0)
    ground = bpy.context.active_object
    if with_classes:
        ground["mss_class"] = "road"
    cam_data = bpy.data.cameras.new("cam")
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (2.0, -14.0, 5.0)
    cam.rotation_euler = (np.radians(72), 0.0, 0.0)
    scene.render.fps, scene.frame_start, scene.frame_end = 24, 1, 48
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def test_a_blend_file_becomes_a_scene_with_its_camera_classes_and_animation(renderer, tmp_path):
    path = tmp_path / "street.blend"
    _make_blend(path)
    spec = describe(path)
    assert [c.name for c in spec.cameras] == ["Camera"] and spec.blend.classes == {"Cube": "car", "Plane": "road"}
    renderer.load_scene(spec)
    world = World(spec)
    view = scene_camera_view(spec, spec.cameras[0], world.state_at(0, 0.0))
    centres = []
    for t in (0.0, 1.0):  # frame 1 and frame 25: the cube's keyframes
        renderer.set_world_state(world.state_at(0, t))
        out = renderer.render(view, frozenset({RenderPass.SEMANTIC, RenderPass.INSTANCE}), RenderQuality())
        assert {CLASS_BY_NAME["car"].id, CLASS_BY_NAME["road"].id} <= set(np.unique(out.semantic).tolist())
        cube = out.instance == spec.blend.instance_ids["Cube"]
        centres.append(np.nonzero(cube)[1].mean())
    assert centres[1] - centres[0] > 5  # the animation played on the simulation clock: it moved right


def test_a_blend_file_without_classes_is_a_clear_error(tmp_path):
    path = tmp_path / "bare.blend"
    _make_blend(path, with_classes=False)
    with pytest.raises(BlendSceneError, match="objects without a semantic class: Plane.*mss_class"):
        describe(path)
    result = subprocess.run([sys.executable, "-m", "mss_client.cli", "render", "--scene", str(path), "--out", str(tmp_path / "o")],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "without a semantic class" in result.stderr and "Traceback" not in result.stderr


@pytest.mark.slow
def test_fog_veils_the_distance_and_rain_leaves_the_labels_alone(renderer):
    base = scenes.load("test")
    quality = RenderQuality(engine="cycles", samples=2)
    results = {}
    for kind in ("clear", "fog", "rain"):
        spec = base.model_copy(update={"weather": Weather(kind=kind, visibility_m=25.0, rain_mm_per_h=40.0)})
        renderer.load_scene(spec)
        state = World(spec).state_at(0, 0.5)
        renderer.set_world_state(state)
        view = scene_camera_view(spec, spec.camera("corner"), state, 48, 32)
        results[kind] = renderer.render(view, frozenset({RenderPass.RGB, RenderPass.SEMANTIC}), quality)
    clear, fog, rain = results["clear"], results["fog"], results["rain"]
    assert fog.rgb.astype(float).std() < 0.8 * clear.rgb.astype(float).std()  # less contrast in fog
    np.testing.assert_array_equal(rain.semantic, clear.semantic)  # labels see through the rain
    # …but the image shows it (same Cycles seed: every difference is a ray that met a drop).
    assert np.abs(rain.rgb.astype(int) - clear.rgb.astype(int)).mean() > 0.05
