"""Blender's render threads follow what the process was given (a Ray actor's CPUs), not
every hardware thread of the machine (issue 17)."""

from __future__ import annotations

import pytest

from mss_server.world import WorldState
from scenes.spec import Box, SceneObject, SceneSpec

pytestmark = pytest.mark.blender

SPEC = SceneSpec(name="threads", description="one box", objects=[SceneObject(name="box", shape=Box(size_m=(1.0, 1.0, 1.0)), class_name="other")])


def test_a_renderer_given_threads_renders_with_that_many_and_keeps_them_across_scene_loads():
    import bpy

    from mss_server.blender import BlenderRenderer

    with BlenderRenderer(threads=1) as renderer:
        for _ in range(2):  # each load builds a new scene
            renderer.load_scene(SPEC)
            renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
            assert bpy.context.scene.render.threads_mode == "FIXED" and bpy.context.scene.render.threads == 1


def test_without_threads_blender_chooses_and_fewer_than_one_is_refused():
    import bpy

    from mss_server.blender import BlenderRenderer

    with BlenderRenderer() as renderer:
        renderer.load_scene(SPEC)
        assert bpy.context.scene.render.threads_mode == "AUTO"
    with pytest.raises(ValueError, match="threads"):
        BlenderRenderer(threads=0)
