"""One world step (1/30 s on) of the hall (JuPedSim crowd) and of the city (SUMO traffic)."""

import itertools

import pytest

import scenes
from mss_server.world import World

pytestmark = pytest.mark.bench


@pytest.mark.parametrize("scene", ["eps_full", "city_day"])
def test_world_step(benchmark, scene):
    world = World(scenes.load(scene))
    ticks = itertools.count(1)

    def step():
        k = next(ticks)
        return world.state_at(k, k / 30)

    try:
        # A bounded number of rounds: each advances the world, so calibration must not run it for minutes.
        state = benchmark.pedantic(step, rounds=90, iterations=1, warmup_rounds=30)
    finally:
        world.close()
    assert state.entities
