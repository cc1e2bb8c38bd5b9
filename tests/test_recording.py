"""World recording and replay: recorded instants come back bit for bit, others are
interpolated, the end of a recording is an error, and a replayed service gives a camera the
same world as the live run."""

import gzip
import json

import numpy as np
import pytest

import scenes
from mss_client import protocol as p
from mss_server.publisher import Publisher
from mss_server.service import Service, ServiceSettings
from mss_server.world.recording import ReplayEnded, ReplayError, ReplayWorld, WorldTimeline, read_states
from mss_server.world.world import World
from tests.fakes import FakeRenderer


def assert_same_world(a, b):
    assert list(a.entities) == list(b.entities)
    for name, ea in a.entities.items():
        eb = b.entities[name]
        assert (ea.instance_id, ea.class_name, ea.template, ea.lane_id) == (eb.instance_id, eb.class_name, eb.template, eb.lane_id)
        assert np.array_equal(ea.world_from_entity, eb.world_from_entity), name
        assert np.array_equal(ea.velocity_mps, eb.velocity_mps), name
        assert ea.joints == eb.joints, name
        assert ea.lamps == eb.lamps, name  # brake lights and indicators replay too
    assert a.signals == b.signals


@pytest.fixture(scope="module")
def test_spec():
    return scenes.load("test")


def _record(spec, path, instants, step_s):
    timeline = WorldTimeline(World(spec), path, step_s)
    try:
        return [timeline.state_at(k, t) for k, t in enumerate(instants)]
    finally:
        timeline.close()


def test_recorded_instants_replay_bit_for_bit_and_the_grid_between_them(tmp_path, test_spec):
    path = tmp_path / "w.jsonl.gz"
    instants = [0.0, 0.0, 0.2, 0.35, 1.0]
    live = _record(test_spec, path, instants, step_s=0.1)
    recorded = list(read_states(path))
    times = [r.state.sim_time_s for r in recorded]
    # Rendered instants (0 twice) plus the grid between them: 0.1, 0.3, 0.4 … 0.9.
    assert times == pytest.approx([0.0, 0.0, 0.1, 0.2, 0.3, 0.35, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    assert [r.rendered_tick for r in recorded if r.rendered_tick is not None] == [0, 1, 2, 3, 4]
    replay = ReplayWorld(path, test_spec)
    reference = World(test_spec)
    try:
        for k, t in enumerate([0.0, 0.1, 0.2, 0.35, 0.5, 1.0]):
            state = replay.state_at(100 + k, t)
            assert state.tick == 100 + k and state.sim_time_s == t
            assert_same_world(state, reference.state_at(k, t))
        assert replay.exact == 6 and replay.interpolated == 0
    finally:
        reference.close()
    assert_same_world(live[3], ReplayWorld(path, test_spec).state_at(0, 0.35))
    with pytest.raises(ReplayEnded):
        replay.state_at(200, 1.05)
    with pytest.raises(ValueError):
        replay.state_at(201, 0.5)


def test_an_instant_between_recorded_ones_is_interpolated(tmp_path, test_spec):
    path = tmp_path / "w.jsonl.gz"
    _record(test_spec, path, [0.0, 1.0], step_s=0.5)
    replay = ReplayWorld(path, test_spec)
    replay.state_at(0, 0.5)
    mid = replay.state_at(1, 0.6)
    reference = World(test_spec)
    s05, s10 = reference.state_at(0, 0.5), reference.state_at(1, 1.0)
    assert replay.interpolated == 1
    for name in ("bus", "walker", "drone"):
        expected = 0.8 * s05.entities[name].world_from_entity[:3, 3] + 0.2 * s10.entities[name].world_from_entity[:3, 3]
        assert np.allclose(mid.entities[name].world_from_entity[:3, 3], expected)
        R = mid.entities[name].world_from_entity[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3))


def test_a_recording_of_another_scene_or_no_recording_is_refused(tmp_path, test_spec):
    path = tmp_path / "w.jsonl.gz"
    _record(test_spec, path, [0.0, 0.5], step_s=0.25)
    other = test_spec.model_copy(update={"name": "other"})
    with pytest.raises(ReplayError, match="scene 'test', not 'other'"):
        ReplayWorld(path, other)
    changed = test_spec.model_copy(update={"description": "changed"})
    with pytest.raises(ReplayError, match="another version"):
        ReplayWorld(path, changed)
    junk = tmp_path / "junk.gz"
    junk.write_bytes(b"not a recording")
    with pytest.raises(ReplayError, match="not a world recording"):
        ReplayWorld(junk, test_spec)


def test_a_recording_cut_short_replays_up_to_its_last_complete_line(tmp_path, test_spec):
    path = tmp_path / "w.jsonl.gz"
    _record(test_spec, path, [0.0, 10.0], step_s=0.05)
    whole = list(read_states(path))
    raw = path.read_bytes()
    cut = tmp_path / "cut.jsonl.gz"
    cut.write_bytes(raw[: len(raw) * 2 // 3])
    part = list(read_states(cut))
    assert 0 < len(part) < len(whole)
    for a, b in zip(part, whole):
        assert_same_world(a.state, b.state)


def _service(spec, renderer, **settings):
    return Service(spec, renderer, Publisher(None, None, threaded=False), ServiceSettings(mode="on_demand", **settings), 0.0)


def _frames(svc, n):
    out = []
    for k in range(n):
        replies = svc.handle("c", p.RequestFrame(id=1000 + k).model_dump_json().encode(), 0.0)
        out.append(replies[0].reply)
    return out


def _camera(svc, name, fps, position):
    spec = p.CameraSpec(name=name, width_px=32, height_px=24, fps=fps, position_m=position, look_at_m=(0, 0, 0))
    reply = svc.handle("c", p.CreateCamera(id=hash(name) % 1000, camera=spec).model_dump_json().encode(), 0.0)[0].reply
    assert isinstance(reply, p.CameraCreated), reply


def test_a_replayed_service_gives_a_camera_the_world_of_the_live_run(tmp_path, test_spec):
    path = tmp_path / "w.jsonl.gz"
    live_renderer = FakeRenderer()
    live = _service(test_spec, live_renderer, record_world=str(path))
    _camera(live, "x", 5.0, (-20, -12, 5))
    _frames(live, 8)
    live.close()
    live_x = [(view.world_from_camera, state) for view, _, state in live_renderer.calls if view.name == "x"]

    replay_renderer = FakeRenderer()
    replay = _service(test_spec, replay_renderer, replay_world=str(path))
    _camera(replay, "x", 5.0, (-20, -12, 5))
    _camera(replay, "y", 4.0, (10, 10, 8))  # 0.25 s steps: off the 1/30 s grid, interpolated
    _frames(replay, 12)
    replay.close()
    replay_x = [(view.world_from_camera, state) for view, _, state in replay_renderer.calls if view.name == "x"]
    assert len(replay_x) >= 7
    for (pose_live, state_live), (pose_replay, state_replay) in zip(live_x, replay_x):
        assert state_live.sim_time_s == state_replay.sim_time_s
        assert np.array_equal(pose_live, pose_replay)
        assert_same_world(state_live, state_replay)
    assert replay.world.interpolated > 0


@pytest.mark.slow
def test_the_city_and_its_events_come_back_with_the_replay(tmp_path):
    spec = scenes.load("city_day")
    path = tmp_path / "city.jsonl.gz"
    instants = [k / 2 for k in range(41)]  # 20 s seen at 2 fps, recorded on the 1/30 s grid
    live = _record(spec, path, instants, step_s=1 / 30)
    live_events = [e for s in live for e in s.events]
    assert {e["type"] for e in live_events} & {"lane_change", "overtake", "crossing_start"}
    assert any(e.lamps for s in live for e in s.entities.values())  # something brakes or signals
    replay = ReplayWorld(path, spec)
    replayed = [replay.state_at(k, t) for k, t in enumerate(instants)]
    for a, b in zip(live, replayed):
        assert_same_world(a, b)
        assert a.events == b.events
    assert replay.interpolated == 0
    with gzip.open(path, "rt") as f:
        assert sum(1 for _ in f) == 1 + 20 * 30 + 1  # header, the grid, t = 0 twice


@pytest.mark.slow
def test_the_city_is_the_same_whichever_instants_it_is_asked_for():
    """What makes a recording grid harmless: asking for more instants changes nothing at the
    others (SUMO's steps, the pedestrians' gait summed per step)."""
    spec = scenes.load("city_day")
    coarse_instants = [k / 2 for k in range(21)]
    fine_instants = sorted(set(coarse_instants) | {k / 7 for k in range(71)})
    world = World(spec)
    try:
        coarse = {t: world.state_at(0, t) for t in coarse_instants}
    finally:
        world.close()
    world = World(spec)
    try:
        fine = {t: world.state_at(0, t) for t in fine_instants}
    finally:
        world.close()
    walkers = 0
    for t in coarse_instants:
        assert_same_world(coarse[t], fine[t])
        walkers += sum(1 for e in coarse[t].entities.values() if e.joints and any(e.joints.values()))
    assert walkers > 0


def test_world_events_reach_frame_done_and_the_frame_headers(test_spec):
    from mss_server.world.world import WorldState

    class WithEvent:
        def __init__(self, world):
            self.world = world

        def state_at(self, tick, t):
            s = self.world.state_at(tick, t)
            event = {"type": "crossing_start", "sim_time_s": t, "entity": "walker", "instance_id": 2, "details": {"crossing": ":J_c0_0"}}
            return WorldState(tick=s.tick, sim_time_s=s.sim_time_s, entities=s.entities, signals=s.signals, events=(event,))

        def close(self):
            self.world.close()

    sink = Publisher(None, None, threaded=False)
    svc = Service(test_spec, FakeRenderer(), sink, ServiceSettings(mode="on_demand"), 0.0)
    svc.world = WithEvent(svc.world)
    _camera(svc, "x", 5.0, (-20, -12, 5))
    done = _frames(svc, 2)[-1]
    assert [(e.type, e.entity, e.sim_time_s) for e in done.events] == [("crossing_start", "walker", done.sim_time_s)]
    header, _ = sink.get("x", None)
    assert header.events == done.events
    svc.close()


def test_world_events_are_announced_on_the_server_topic(test_spec):
    from mss_server.world.world import WorldState

    class Sink(Publisher):
        announced: list = []

        def announce(self, payload, block=True):
            self.announced.append(json.loads(payload))

    class WithEvent:
        def __init__(self, world):
            self.world = world

        def state_at(self, tick, t):
            s = self.world.state_at(tick, t)
            event = {"type": "lane_change", "sim_time_s": t, "entity": "bus", "instance_id": 1, "details": {}}
            return WorldState(tick=s.tick, sim_time_s=s.sim_time_s, entities=s.entities, signals=s.signals, events=(event,) if tick == 2 else ())

        def close(self):
            self.world.close()

    sink = Sink(None, None, threaded=False)
    svc = Service(test_spec, FakeRenderer(), sink, ServiceSettings(mode="on_demand"), 0.0)
    svc.world = WithEvent(svc.world)
    _camera(svc, "x", 5.0, (-20, -12, 5))
    _frames(svc, 3)
    assert [(m["type"], m["tick"], [e["entity"] for e in m["events"]]) for m in sink.announced] == [("world_events", 2, ["bus"])]
    svc.close()


def test_a_recording_is_never_overwritten(tmp_path):
    from mss_server.world.recording import _unused_path

    first = tmp_path / "city.rec.gz"
    assert _unused_path(first) == first
    first.write_bytes(b"x")
    assert _unused_path(first) == tmp_path / "city.2.rec.gz"
    (tmp_path / "city.2.rec.gz").write_bytes(b"y")
    assert _unused_path(first) == tmp_path / "city.3.rec.gz"
