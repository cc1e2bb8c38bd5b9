"""Road vehicles in Blender: ground truth's silhouette of a vehicle with turned and steered
wheels is Blender's mask; brake lights light up per instance; each instance gets its plates."""

import dataclasses
import math

import numpy as np
import pytest

from mss_client import geometry
from mss_server.blender.vehicle_look import plate_image
from mss_server.ground_truth import GroundTruth
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.world import EntityState, WorldState
from mss_server.world.world import vehicle_joints
from scenes import vehicles
from scenes.spec import Box, EntityTemplate, Lighting, SceneObject, SceneSpec

W, H = 160, 120
NAMES = ("sedan", "van", "bus", "motorbike", "bicycle")


def _spec(names=NAMES) -> SceneSpec:
    ground = SceneObject(name="ground", shape=Box(size_m=(80, 80, 0.1)), position_m=(0, 0, -0.05), class_name="road")
    return SceneSpec(name="vehicles", description="road vehicles", objects=[ground],
                     templates=[f() for f in vehicles.ROAD_VEHICLES if f().name in names])


def _state(template: str, iid: int, lamps=frozenset(), yaw_deg: float = 0.0, tick: int = 0) -> WorldState:
    t = next(f() for f in vehicles.ROAD_VEHICLES if f().name == template)
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    pose = geometry.pose(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), (0.0, 0.0, 0.0))
    joints = vehicle_joints(vehicles.wheel_rig(t), odometer_m=2.1, yaw_rate_rps=0.4, speed_mps=4.0)
    return WorldState(tick=tick, sim_time_s=0.0, entities={"it": EntityState("it", iid, t.class_name, pose, np.zeros(3), template=template,
                                                                              joints=joints, lamps=frozenset(lamps))})


@pytest.mark.parametrize("name", NAMES)
def test_silhouette_of_a_vehicle_with_turned_wheels_is_blenders_mask(renderer, name):
    spec = _spec()
    renderer.load_scene(spec)
    gt = GroundTruth(spec)
    length = {"bus": 12.0, "van": 5.2}.get(name, 4.7 if name == "sedan" else 2.0)
    for k, (eye, yaw) in enumerate((((0.9, -0.7, 0.45), 20.0), ((-0.6, 0.9, 0.7), -35.0), ((0.05, -1.2, 0.15), 0.0))):
        state = _state(name, 500 + k, yaw_deg=yaw, tick=k)
        renderer.set_world_state(state)
        view = CameraView(name="v", width_px=W, height_px=H, fov_deg=60.0,
                          world_from_camera=geometry.look_at(np.array(eye) * length * 1.3 + [0, 0, 1.0], (0.0, 0.0, 0.8)))
        mask = renderer.render(view, frozenset({RenderPass.INSTANCE}), RenderQuality()).instance == 500 + k
        silhouette = gt.silhouette(view, state, "it")
        assert mask.sum() > 300
        differ = int(np.count_nonzero(mask != silhouette))
        assert differ <= max(2, 0.005 * mask.sum()), (name, k, differ, int(mask.sum()))


def test_brake_lights_light_up_and_go_out(renderer):
    spec = _spec(("sedan",))
    renderer.load_scene(spec)
    # From behind and a little above: the tail lights face the camera.
    view = CameraView(name="v", width_px=W, height_px=H, fov_deg=40.0, world_from_camera=geometry.look_at((-7.0, 0.0, 1.6), (0.0, 0.0, 0.7)))
    quality = RenderQuality()

    def rear(lamps) -> np.ndarray:
        renderer.set_world_state(_state("sedan", 44, lamps))  # white paint
        return renderer.render(view, frozenset({RenderPass.RGB}), quality).rgb.astype(int)

    dark, lit = rear(()), rear({"brake"})
    changed = np.any(dark != lit, axis=2)
    assert changed.sum() >= 20  # the two tail lights
    redness = lambda rgb: rgb[changed, 0] - np.maximum(rgb[changed, 1], rgb[changed, 2])  # noqa: E731
    assert redness(lit).mean() > redness(dark).mean() + 30, (redness(dark).mean(), redness(lit).mean())
    np.testing.assert_array_equal(rear(()), dark)  # and out again


def test_each_instance_gets_its_own_plates(renderer):
    spec = _spec(("sedan",))
    renderer.load_scene(spec)
    images = {}
    for iid in (7, 8):
        car = dataclasses.replace(_state("sedan", iid).entities["it"], name=f"car{iid}")  # plates follow the name
        renderer.set_world_state(WorldState(tick=iid, sim_time_s=0.0, entities={f"car{iid}": car}))
        inst = renderer._pool.active[f"car{iid}"]
        pixels = np.empty(len(inst.plate.image.pixels), np.float32)
        inst.plate.image.pixels.foreach_get(pixels)
        h, w = inst.plate.image.size[1], inst.plate.image.size[0]
        images[iid] = np.round(pixels.reshape(h, w, 4)[::-1, :, :3] * 255).astype(np.uint8)
        np.testing.assert_array_equal(images[iid], plate_image(vehicles.plate_text(vehicles.appearance_key(f"car{iid}"))))
        # Both plates (front and rear) show it.
        plated = [slot.material for slot, part in zip(inst.obj.material_slots, inst.model.geometry.parts) if part.plate]
        assert len(plated) == 2 and plated[0] is plated[1] is inst.plate.material
    assert not np.array_equal(images[7], images[8])


def test_a_window_seen_at_a_slant_lets_the_view_through_as_head_on(renderer):
    """Cycles: a vehicle's pane against a uniform sky, head-on and at 60° incidence. Through
    clear glass both pass about the same light (Fresnel: 96 % and 91 % per face); the pane's
    inner face, met from behind, once reflected totally beyond 42° (the Fresnel node's IOR
    1/1.5 there), so side windows seen at a slant were black and a bus's cabin was dark."""
    pane = EntityTemplate(name="pane", class_name="car", parts=[vehicles.glass(Box(size_m=(0.05, 2.0, 2.0)))])
    far = SceneObject(name="far", shape=Box(size_m=(1.0, 1.0, 1.0)), position_m=(0.0, 0.0, -500.0), class_name="other")
    spec = SceneSpec(name="pane", description="a pane against the sky", objects=[far], templates=[pane],
                     lighting=Lighting(sun_strength=0.0, sky_rgb=(180, 180, 180), sky_strength=1.0))
    renderer.load_scene(spec)
    cycles = RenderQuality(engine="cycles", samples=8)

    def mean_through(incidence_deg: float, with_pane: bool = True) -> float:
        entities = {"it": EntityState("it", 9, "car", np.eye(4), np.zeros(3), template="pane")} if with_pane else {}
        renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities=entities))
        a = math.radians(incidence_deg)
        eye = (-1.5 * math.cos(a), -1.5 * math.sin(a), 0.0)
        view = CameraView(name="v", width_px=32, height_px=24, fov_deg=10.0, world_from_camera=geometry.look_at(eye, (0.0, 0.0, 0.0)))
        return float(renderer.render(view, frozenset({RenderPass.RGB}), cycles).rgb.mean())

    sky, head_on, slant = mean_through(0.0, with_pane=False), mean_through(0.0), mean_through(60.0)
    assert head_on < 0.9 * sky, (sky, head_on)  # the tint
    assert slant >= 0.8 * head_on, (sky, head_on, slant)


def test_workbench_sees_through_a_pane_but_labels_and_depth_stop_at_it(renderer):
    """Workbench draws vehicle glass translucent in its RGB pass (a camera in a bus sees the
    street), while the label pass draws it opaque: the pane's pixels are the vehicle's, at
    the pane's depth, as before."""
    pane = EntityTemplate(name="pane", class_name="car", parts=[vehicles.glass(Box(size_m=(0.05, 2.0, 2.0)))])
    wall = SceneObject(name="wall", shape=Box(size_m=(0.2, 20.0, 20.0)), position_m=(6.0, 0.0, 0.0), class_name="building",
                       color_rgb=(220, 40, 40))
    spec = SceneSpec(name="pane_wb", description="a pane before a red wall", objects=[wall], templates=[pane],
                     lighting=Lighting(sun_elevation_deg=45.0))
    renderer.load_scene(spec)
    view = CameraView(name="v", width_px=32, height_px=24, fov_deg=10.0, world_from_camera=geometry.look_at((-1.5, 0.0, 0.0), (0.0, 0.0, 0.0)))
    passes = frozenset({RenderPass.RGB, RenderPass.INSTANCE, RenderPass.DEPTH})
    workbench = RenderQuality(engine="workbench")
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={}))
    bare = renderer.render(view, passes, workbench)
    renderer.set_world_state(WorldState(tick=0, sim_time_s=0.0, entities={"it": EntityState("it", 9, "car", np.eye(4), np.zeros(3), template="pane")}))
    glazed = renderer.render(view, passes, workbench)
    assert (glazed.instance == 9).all() and np.allclose(glazed.depth, 1.5 - 0.025, atol=0.01)  # the pane fills the view
    r, g, b = glazed.rgb.reshape(-1, 3).mean(axis=0)
    r0 = bare.rgb[..., 0].mean()
    assert 0.3 * r0 < r < 0.9 * r0 and r > 1.5 * max(g, b), (r0, r, g, b)  # the red wall through tinted glass
