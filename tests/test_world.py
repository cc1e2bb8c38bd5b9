"""The world model: closed-form motions, deterministic, finite at the extremes."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

import scenes
from mss_server.world import World
from mss_server.world.kinematics import PathFollower
from scenes.spec import PathMotion


def test_same_time_same_state_whatever_the_steps():
    spec = scenes.load("test")
    a, b = World(spec), World(spec)
    for t in np.linspace(0, 10, 7):
        sa, sb = a.state_at(1, t), b.state_at(99, t)
        for name in sa.entities:
            np.testing.assert_array_equal(sa.entities[name].world_from_entity, sb.entities[name].world_from_entity)


@pytest.mark.parametrize("dt", [1 / 120, 1 / 30, 1.0])
def test_speed_is_constant_and_nothing_is_nan(dt):
    spec = scenes.load("test")
    world = World(spec)
    speeds = {e.name: e.motion.speed_mps for e in spec.entities}
    for k in range(int(60 / dt)):
        state = world.state_at(k, k * dt)
        for name, e in state.entities.items():
            assert np.all(np.isfinite(e.world_from_entity)) and np.all(np.isfinite(e.velocity_mps))
            assert np.linalg.norm(e.velocity_mps) == pytest.approx(speeds[name])
            R = e.world_from_entity[:3, :3]
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_a_180_degree_turn_rounds_the_heading_smoothly():
    follower = PathFollower(PathMotion(waypoints_m=[(0, 0, 10), (20, 0, 10)], speed_mps=5.0, loop=False, turn_distance_m=4.0))
    yaws = np.unwrap([follower.state(t)[1] for t in np.arange(0, 8.0, 0.01)])
    assert np.all(np.isfinite(yaws))
    assert np.max(np.abs(np.diff(yaws))) < math.radians(30)  # no jump of 180°
    assert follower.state(2.0)[0] == pytest.approx([10, 0, 10])
    assert follower.state(6.0)[0] == pytest.approx([10, 0, 10])  # on the way back


def test_a_loop_closes_on_itself():
    follower = PathFollower(PathMotion(waypoints_m=[(0, 0, 0), (10, 0, 0), (10, 10, 0), (0, 10, 0)], speed_mps=2.0))
    np.testing.assert_allclose(follower.state(0.0)[0], follower.state(20.0)[0], atol=1e-9)
    assert follower.total_m == pytest.approx(40.0)


def test_degenerate_paths_are_refused():
    with pytest.raises(ValidationError, match="two equal consecutive waypoints"):
        PathMotion(waypoints_m=[(0, 0, 0), (0, 0, 0), (1, 0, 0)], speed_mps=1)
    with pytest.raises(ValidationError, match="do not repeat the first waypoint"):
        PathMotion(waypoints_m=[(0, 0, 0), (1, 0, 0), (0, 0, 0)], speed_mps=1)
    with pytest.raises(ValidationError):
        PathMotion(waypoints_m=[(0, 0, 0), (1, 0, 0)], speed_mps=0)


def test_hovering_entity_stays_put():
    from scenes.spec import Box, EntityPart, SceneEntity, SceneSpec

    heli = SceneEntity(name="heli", class_name="aircraft", parts=[EntityPart(shape=Box(size_m=(8, 2, 2)))], position_m=(1, 2, 50), yaw_deg=90)
    world = World(SceneSpec(name="h", description="", objects=[], entities=[heli]))
    for t in (0.0, 1e6):
        e = world.state_at(0, t).entities["heli"]
        np.testing.assert_allclose(e.world_from_entity[:3, 3], [1, 2, 50])
        np.testing.assert_allclose(e.world_from_entity[:3, 0], [0, 1, 0], atol=1e-12)
        assert not e.velocity_mps.any()


def _accelerations(follower, window_s=0.25, dt=0.02):
    ts = np.arange(0, follower.period_s, dt)
    return np.array([np.linalg.norm(follower.state(t + window_s)[2] - follower.state(t)[2]) / window_s for t in ts])


def test_a_spline_flight_keeps_its_speed_and_acceleration_limits():
    from mss_server.world.kinematics import SplineFollower
    from scenes.spec import SplineMotion

    f = SplineFollower(SplineMotion(waypoints_m=[(0, 0, 10), (100, 0, 10), (100, 60, 20), (0, 60, 15)], max_speed_mps=15, max_accel_mps2=2))
    speeds = [np.linalg.norm(f.state(t)[2]) for t in np.arange(0, f.period_s, 0.05)]
    assert max(speeds) <= 15 + 1e-9 and min(speeds) > 0
    # Measured over a quarter second (the tabulation is 5 cm): within 5 % of the limit.
    assert _accelerations(f).max() <= 2 * 1.05
    positions = np.array([f.state(t)[0] for t in np.arange(0, f.period_s, 0.01)])
    assert np.max(np.linalg.norm(np.diff(positions, axis=0), axis=1)) <= 15 * 0.01 + 1e-9  # no jumps
    np.testing.assert_allclose(f.state(0.0)[0], f.state(f.period_s)[0], atol=1e-9)


def test_a_helicopter_hovers_and_a_drone_survives_a_hairpin():
    from mss_server.world.kinematics import SplineFollower
    from scenes.spec import SplineMotion

    heli = SplineFollower(SplineMotion(waypoints_m=[(0, 0, 80), (200, 0, 90), (200, 200, 70)], max_speed_mps=30, max_accel_mps2=3, hover_s=(0, 10, 0)))
    stopped = [t for t in np.arange(0, heli.period_s, 0.1) if np.linalg.norm(heli.state(t)[2]) == 0.0]
    assert 9.5 <= len(stopped) * 0.1 <= 10.5  # ten seconds standing still in the air
    assert np.allclose(heli.state(stopped[0])[0], [200, 0, 90], atol=0.1)
    # A 180° turn on a 1 m wide hairpin: slow, finite, never backwards.
    drone = SplineFollower(SplineMotion(waypoints_m=[(0, 0, 10), (50, 0, 10), (50.5, 1, 10)], max_speed_mps=10, max_accel_mps2=3))
    for t in np.arange(0, drone.period_s, 0.01):
        p, yaw, v = drone.state(t)
        assert np.all(np.isfinite(p)) and np.isfinite(yaw) and np.all(np.isfinite(v))
        assert np.linalg.norm(v) <= 10 + 1e-9
    # The hairpin's measured peak is within 25 % of the limit (its curvature is sampled on 5 cm).
    assert _accelerations(drone).max() <= 3 * 1.25
