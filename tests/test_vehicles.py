"""Road vehicle models (scenes/vehicles.py): they build, their panels are closed convex
meshes, their wheels turn about their axles and steer, and the world drives wheels and lamps
from the traffic."""

import math

import numpy as np
import pytest
import trimesh

from mss_server.world.world import BLINK_HZ, MAX_STEER_RAD, vehicle_joints, vehicle_lamps
from scenes import vehicles
from scenes.meshes import EntityModel, mesh_for
from scenes.spec import Box, Cylinder, EntityPart, EntityTemplate, Joint, MeshShape, Sphere

TEMPLATES = {f().name: f() for f in vehicles.ROAD_VEHICLES}


def _model(t: EntityTemplate) -> EntityModel:
    return EntityModel.build(t.parts, t.joints)


def test_every_class_has_its_own_model():
    assert {"hatchback", "sedan", "suv", "van", "taxi", "bus", "truck", "motorbike", "bicycle"} <= set(TEMPLATES)
    shapes = {name: _model(t).vertices.max(axis=0) - _model(t).vertices.min(axis=0) for name, t in TEMPLATES.items()}
    # Distinct in size where it matters: a hatchback shorter than a sedan, an SUV and a van taller.
    assert shapes["hatchback"][0] < shapes["sedan"][0] - 0.5
    assert shapes["suv"][2] > shapes["sedan"][2] + 0.2 and shapes["van"][2] > shapes["suv"][2] + 0.2
    assert shapes["bus"][0] > 11.5 and shapes["bicycle"][1] < 0.8


@pytest.mark.parametrize("name", sorted(TEMPLATES))
def test_panels_are_closed_convex_meshes_and_the_rest_watertight(name):
    t = TEMPLATES[name]
    for part in t.parts:
        mesh = mesh_for(part.shape)
        if isinstance(part.shape, MeshShape):
            assert part.shape.convex, part.shape.name
            assert mesh.is_watertight and mesh.is_convex and mesh.volume > 0, part.shape.name
        else:
            assert isinstance(part.shape, (Box, Cylinder, Sphere)) and mesh.is_watertight
    assert t.class_name in ("car", "bus_truck")
    # Lamps and plates where traffic and cameras expect them.
    lamps = {p.lamp for p in t.parts if p.lamp}
    assert {"brake", "indicator_left", "indicator_right"} <= lamps or name == "bicycle"
    assert any(p.plate for p in t.parts) or name == "bicycle"
    assert len({p.metallic > 0 for p in t.parts if p.color_choices}) >= 1


def test_paints_are_many_and_metallic_on_cars():
    assert len(set(vehicles.PAINT)) >= 12
    body = [p for p in TEMPLATES["sedan"].parts if p.color_choices == vehicles.PAINT]
    assert body and all(p.metallic >= 0.5 for p in body)


def _wheel_vertices(model: EntityModel, joint: str) -> np.ndarray:
    name_parts = [k for k, p in enumerate(model.parts) if p.joint == joint]
    return np.nonzero(np.isin(model.vertex_part, name_parts))[0]


@pytest.mark.parametrize("name", ["sedan", "bus", "truck", "motorbike", "bicycle"])
def test_spin_turns_each_wheel_about_its_axle_and_nothing_else(name):
    t = TEMPLATES[name]
    model = _model(t)
    rig = vehicles.wheel_rig(t)
    assert rig is not None and len(rig.spin) >= 2 and len(rig.steer) >= 1 and rig.wheelbase_m > 0.8
    posed = model.posed({j: 0.7 for j in rig.spin})
    moved = np.zeros(len(model.vertices), bool)
    for joint in rig.spin:
        idx = _wheel_vertices(model, joint)
        moved[idx] = True
        pivot = np.asarray(model.joints[joint].pivot_m, np.float32)
        assert pivot[2] == pytest.approx(rig.radius_m)  # the axle at the wheel's radius above the ground
        rest, now = model.vertices[idx] - pivot, posed[idx] - pivot
        # About the y axis through the pivot: y kept, distance to the axle kept, angle +0.7 rad.
        np.testing.assert_allclose(now[:, 1], rest[:, 1], atol=1e-5)
        np.testing.assert_allclose(np.hypot(now[:, 0], now[:, 2]), np.hypot(rest[:, 0], rest[:, 2]), atol=1e-5)
        far = np.hypot(rest[:, 0], rest[:, 2]) > 0.05
        turned = np.arctan2(rest[far, 2], rest[far, 0]) - np.arctan2(now[far, 2], now[far, 0])
        np.testing.assert_allclose(np.angle(np.exp(1j * turned)), 0.7, atol=1e-4)
        # Rolling forward: the top of the wheel moves forward.
        top = np.argmax(rest[:, 2])
        assert now[top, 0] > rest[top, 0] + 0.1 * rig.radius_m
    np.testing.assert_array_equal(posed[~moved], model.vertices[~moved])


def test_steering_turns_the_spinning_wheel_about_the_vertical_through_its_pivot():
    t = TEMPLATES["sedan"]
    model = _model(t)
    rig = vehicles.wheel_rig(t)
    steer = rig.steer[0]
    spin = next(j.name for j in t.joints if j.parent == steer)
    idx = _wheel_vertices(model, spin)
    pivot = np.asarray(model.joints[steer].pivot_m, np.float64)
    spun = model.posed({spin: 0.4})[idx].astype(float)
    both = model.posed({spin: 0.4, steer: 0.3})[idx].astype(float)
    c, s = math.cos(0.3), math.sin(0.3)
    expected = (spun - pivot) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + pivot  # spin on the axle, then steer
    np.testing.assert_allclose(both, expected, atol=1e-4)
    # The rear wheels do not steer.
    rear = [j for j in rig.spin if model.joints[j].parent is None]
    assert rear and all(np.array_equal(model.posed({steer: 0.3})[_wheel_vertices(model, j)], model.vertices[_wheel_vertices(model, j)]) for j in rear)


def test_a_joint_on_a_joint_must_name_one_listed_before_it():
    part = EntityPart(shape=Box(size_m=(1, 1, 1)), joint="b")
    with pytest.raises(ValueError, match="not a joint listed before it"):
        EntityTemplate(name="t", class_name="car", parts=[part],
                       joints=[Joint(name="b", pivot_m=(0, 0, 0), parent="a"), Joint(name="a", pivot_m=(0, 0, 0))])


def test_a_template_of_interior_parts_only_is_refused():
    with pytest.raises(ValueError, match="every part is interior"):
        EntityTemplate(name="t", class_name="car", parts=[EntityPart(shape=Box(size_m=(1, 1, 1)), interior=True)])


def test_wheel_angles_follow_distance_and_turn():
    rig = vehicles.wheel_rig(TEMPLATES["sedan"])
    joints = vehicle_joints(rig, odometer_m=10.0, yaw_rate_rps=0.0, speed_mps=8.0)
    assert all(joints[j] == pytest.approx(10.0 / rig.radius_m) for j in rig.spin)
    assert all(joints[j] == 0.0 for j in rig.steer)
    # Turning left (yaw growing) steers left: the bicycle model's angle, atan(L·ω/v).
    left = vehicle_joints(rig, 0.0, 0.5, 5.0)
    assert all(left[j] == pytest.approx(math.atan(rig.wheelbase_m * 0.5 / 5.0)) for j in rig.steer)
    assert all(vehicle_joints(rig, 0.0, -50.0, 5.0)[j] == -MAX_STEER_RAD for j in rig.steer)
    assert vehicle_joints(None, 3.0, 0.1, 2.0) == {}


def test_lamps_brake_and_blink():
    assert vehicle_lamps(False, 0, 0.0) == frozenset()
    assert vehicle_lamps(True, 0, 0.0) == {"brake"}
    period = 1.0 / BLINK_HZ
    assert vehicle_lamps(False, 1, 0.1 * period) == {"indicator_left"}
    assert vehicle_lamps(False, 1, 0.6 * period) == frozenset()  # the dark half of the flash
    assert vehicle_lamps(True, -1, 2 * period + 0.01) == {"brake", "indicator_right"}


def test_plates_are_random_per_instance_and_fixed_by_it():
    texts = {vehicles.plate_text(i) for i in range(200)}
    assert len(texts) == 200
    assert vehicles.plate_text(17) == vehicles.plate_text(17)
    assert all(len(t) == 9 and t[2] == " " and t[3:6].isdigit() for t in texts)


def test_hull_is_convex_and_named():
    shape = vehicles.loft("x", [(0.0, 1.0, 0.8, 0.0, 1.0, 0.2), (2.0, 1.0, 0.8, 0.0, 1.0, 0.2)])
    mesh = trimesh.Trimesh(shape.vertices_m, shape.faces)
    assert shape.convex and mesh.is_convex and mesh.is_watertight
    np.testing.assert_allclose(mesh.bounds, [[0, -1, 0], [2, 1, 1]], atol=1e-6)


def test_the_world_shows_what_the_traffic_says_brakes_indicators_and_wheels():
    from mss_server.world import World
    from scenes.spec import SceneSpec
    from scenes.traffic_spec import TrafficSpec, VehicleClassSpec

    traffic = TrafficSpec(grid_x=3, grid_y=3, pedestrians=0, warmup_s=20.0, vehicles=[
        VehicleClassSpec(name="car", class_name="car", template="sedan", count=25, length_m=4.7),
        VehicleClassSpec(name="bike", class_name="car", template="bicycle", sumo_vclass="bicycle", count=3, length_m=1.8, width_m=0.65,
                         max_speed_mps=5.5)])
    spec = SceneSpec(name="t", description="traffic", objects=[], templates=[TEMPLATES["sedan"], TEMPLATES["bicycle"]], traffic=traffic)
    world = World(spec)
    rigs = {n: vehicles.wheel_rig(TEMPLATES[n]) for n in ("sedan", "bicycle")}
    seen_brake = seen_blink = seen_steer = 0
    last_spin: dict[str, float] = {}
    try:
        for k in range(60):
            t = 0.25 * k
            state = world.state_at(k, t)
            truth = {f"vehicle.{v.id}": v for v in world._traffic.state_at(t).vehicles}
            for name, e in state.entities.items():
                if name.endswith(".rider"):  # a two-wheeler's rider: a person (test_riders_sit_on_their_two_wheelers)
                    continue
                v = truth[name]
                assert ("brake" in e.lamps) == v.braking
                blink_on = (t * BLINK_HZ) % 1.0 < 0.5
                assert ("indicator_left" in e.lamps) == (v.blinker > 0 and blink_on)
                assert ("indicator_right" in e.lamps) == (v.blinker < 0 and blink_on)
                rig = rigs[e.template]
                assert e.joints == vehicle_joints(rig, v.odometer_m, v.yaw_rate_rps, v.speed_mps)
                spin = e.joints[rig.spin[0]]
                assert spin >= last_spin.get(name, 0.0) - 1e-9  # wheels only roll forward
                last_spin[name] = spin
                seen_brake += v.braking
                seen_blink += v.blinker != 0
                seen_steer += abs(e.joints[rig.steer[0]]) > 0.1
    finally:
        world.close()
    assert seen_brake and seen_blink and seen_steer  # the run had braking, lane changes or turns, and steering


def test_ground_truth_drops_only_pieces_inside_another_that_moves_with_them():
    from mss_server.ground_truth import _split

    big, small = Box(size_m=(2, 2, 2)), Box(size_m=(0.5, 0.5, 0.5))
    joint = [Joint(name="j", pivot_m=(0, 0, 0))]
    inside = EntityModel.build([EntityPart(shape=big), EntityPart(shape=small, offset_m=(0.5, 0.5, 0.5))])
    poking_out = EntityModel.build([EntityPart(shape=big), EntityPart(shape=small, offset_m=(0.9, 0.0, 0.0))])
    on_a_joint = EntityModel.build([EntityPart(shape=big), EntityPart(shape=small, joint="j")], joint)
    twins = EntityModel.build([EntityPart(shape=big), EntityPart(shape=big)])
    assert [len(_split(m).piece_vertices) for m in (inside, poking_out, on_a_joint, twins)] == [1, 2, 2, 1]
    # The seats inside a car's glass are dropped; its wheels, lamps and plates are not.
    t = TEMPLATES["sedan"]
    assert len(_split(_model(t)).piece_vertices) == len(t.parts) - 4


def test_riders_sit_on_their_two_wheelers_hands_on_the_bar_and_pedal():
    """Each bicycle and motorbike carries a rider, a person of their own (class person, an
    identity, a skinned body): hips on the saddle, facing and moving as the vehicle does,
    hands at the handlebar, and on a bicycle the legs turn the pedals as it rolls."""
    from mss_server.world.world import World
    from scenes import people
    from scenes.spec import SceneSpec
    from scenes.traffic_spec import TrafficSpec, VehicleClassSpec

    traffic = TrafficSpec(grid_x=3, grid_y=3, pedestrians=0, warmup_s=20.0, vehicles=[
        VehicleClassSpec(name="bike", class_name="car", template="bicycle", sumo_vclass="bicycle", count=3, length_m=1.8, width_m=0.65,
                         max_speed_mps=5.5),
        VehicleClassSpec(name="moto", class_name="car", template="motorbike", sumo_vclass="motorcycle", count=2, length_m=2.2, width_m=0.8)])
    spec = SceneSpec(name="t", description="two wheels", objects=[], templates=[TEMPLATES["bicycle"], TEMPLATES["motorbike"]], traffic=traffic)
    world = World(spec)
    knees: dict[str, list[float]] = {}
    try:
        for k in range(20):
            state = world.state_at(k, 0.5 * k)
            two_wheelers = {n: e for n, e in state.entities.items() if e.template in vehicles.SADDLES}
            riders = {n: e for n, e in state.entities.items() if n.endswith(".rider")}
            assert set(riders) == {f"{n}.rider" for n in two_wheelers} and two_wheelers
            for name, bike in two_wheelers.items():
                rider, saddle = riders[f"{name}.rider"], vehicles.SADDLES[bike.template]
                assert rider.class_name == "person" and people.identity_from_template(rider.template) is not None
                assert rider.instance_id != bike.instance_id
                np.testing.assert_allclose(rider.world_from_entity[:3, :3], bike.world_from_entity[:3, :3], atol=1e-12)
                np.testing.assert_allclose(rider.velocity_mps, bike.velocity_mps)
                model = people.person_model(people.identity_from_template(rider.template))
                # A motorbike's rider wears a full-face helmet, a cyclist none; no rider pulls a suitcase.
                assert ("helmet" in model.identity.accessories) == (bike.template == "motorbike"), (name, model.identity.accessories)
                worn = set(model.identity.accessories)
                assert "suitcase" not in worn and not ("hat" in worn and worn & {"helmet", "cycling_helmet"})
                posed = model.joint_positions(rider.joints)
                to_bike = np.linalg.inv(bike.world_from_entity) @ rider.world_from_entity
                local = {j: to_bike[:3, :3] @ posed[j] + to_bike[:3, 3] for j in ("thigh_l", "thigh_r", "hand_l", "hand_r")}
                np.testing.assert_allclose((local["thigh_l"] + local["thigh_r"]) / 2, saddle.hip_m, atol=1e-9)
                for hand in ("hand_l", "hand_r"):  # x, z at the grips (y: shoulder width apart)
                    assert np.hypot(local[hand][0] - saddle.hand_m[0], local[hand][2] - saddle.hand_m[2]) < 0.08, (name, hand, local[hand])
                if saddle.pedals:
                    knees.setdefault(name, []).append(rider.joints["knee_l.flex"])
    finally:
        world.close()
    assert any(max(v) - min(v) > 0.5 for v in knees.values())  # pedalling: the knee swings by over 30°


def test_a_bus_cabin_never_shows_outside_its_closed_shell_so_ground_truth_may_skip_it():
    """Ground truth skips a bus's interior (seats, lining, poles: ``EntityPart.interior``). That
    is exact only while the shell around it is closed: from all round the bus, low and high,
    near and far, and from the camera inside it, the silhouette with the interior measured is
    the one without, pixel for pixel."""
    from mss_client import geometry
    from mss_server.ground_truth import GroundTruth, _split
    from mss_server.renderer import CameraView
    from mss_server.world import EntityState, WorldState
    from scenes.spec import SceneEntity, SceneSpec

    bus = TEMPLATES["bus"]
    assert sum(p.interior for p in bus.parts) >= 40
    measured = bus.model_copy(update={"name": "bus_measured", "parts": [p.model_copy(update={"interior": False}) for p in bus.parts]})
    assert len(_split(_model(bus)).piece_vertices) < len(_split(_model(measured)).piece_vertices) - 40
    spec = SceneSpec(name="bus", description="a bus, its interior skipped or measured", objects=[], templates=[bus, measured],
                     entities=[SceneEntity(name=t.name, class_name="bus_truck", template=t.name, instance_id=k + 1)
                               for k, t in enumerate((bus, measured))])
    gt = GroundTruth(spec)
    pose = geometry.pose(np.eye(3), (0.0, 0.0, 0.0))
    state = WorldState(tick=1, sim_time_s=0.0, entities={t.name: EntityState(t.name, k + 1, "bus_truck", pose, np.zeros(3), template=t.name)
                                                          for k, t in enumerate((bus, measured))})
    rng = np.random.default_rng(3)
    views = []
    for _ in range(60):
        distance, azimuth, height = rng.uniform(4.0, 30.0), rng.uniform(-math.pi, math.pi), rng.uniform(0.2, 15.0)
        eye = np.array([distance * math.cos(azimuth), distance * math.sin(azimuth), height])
        target = rng.uniform([-6.0, -1.3, 0.3], [6.0, 1.3, 3.2])
        d = target - eye
        pan, tilt = math.degrees(math.atan2(d[1], d[0])), math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])))
        views.append((eye, pan, tilt, float(rng.uniform(20.0, 70.0))))
    inside = next(m for m in bus.mounts if m.name == "inside")
    views.append((np.asarray(inside.offset_m), inside.pan_deg, inside.tilt_deg, 100.0))
    covered = 0
    for eye, pan, tilt, fov in views:
        view = CameraView(name="cam", width_px=160, height_px=120, fov_deg=fov,
                          world_from_camera=geometry.pose(geometry.rotation_from_pan_tilt_roll(pan, tilt), eye))
        skipped, full = gt.silhouette(view, state, bus.name), gt.silhouette(view, state, measured.name)
        assert np.array_equal(skipped, full), (eye, pan, tilt)
        covered += full.any()
    assert covered == len(views)
    assert gt.silhouette(view, state, bus.name).all()  # the inside camera sees nothing but its bus
