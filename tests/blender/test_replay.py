"""Done-means of world replay: a camera of a live run, replayed with another camera set,
renders the same frames bit for bit (Blender, tiny images)."""

import numpy as np
import pytest

import scenes
from mss_client import protocol as p
from mss_server.renderer import RenderQuality
from mss_server.service import Service, ServiceSettings

pytestmark = pytest.mark.blender


class CaptureSink:
    def __init__(self):
        self.frames: list[tuple[p.FrameHeader, object]] = []

    def submit(self, header, out, params, block=False):
        self.frames.append((header, out))

    def get(self, camera, seq):
        return None

    def drop(self, camera):
        pass


def _run(renderer, spec, cameras, frames, **settings):
    renderer.load_scene(spec)
    sink = CaptureSink()
    svc = Service(spec, renderer, sink, ServiceSettings(mode="on_demand", quality=RenderQuality(engine="workbench", samples=1), **settings), 0.0)
    try:
        for k, (name, fps, position, target) in enumerate(cameras):
            spec_ = p.CameraSpec(name=name, width_px=32, height_px=24, fps=fps, position_m=position, look_at_m=target,
                                 passes=["rgb", "instance"])
            reply = svc.handle("c", p.CreateCamera(id=k + 1, camera=spec_).model_dump_json().encode(), 0.0)[0].reply
            assert isinstance(reply, p.CameraCreated), reply
        for k in range(frames):
            reply = svc.handle("c", p.RequestFrame(id=100 + k).model_dump_json().encode(), 0.0)[0].reply
            assert isinstance(reply, p.FrameDone), reply
    finally:
        svc.close()
    return svc, sink.frames


X = ("x", 5.0, (-14.0, -9.0, 4.0), (0.0, 0.0, 1.0))
Y = ("y", 3.0, (12.0, 10.0, 6.0), (0.0, 0.0, 0.5))
Z = ("z", 4.0, (0.0, -15.0, 3.0), (0.0, 0.0, 1.0))  # 0.25 s: off the recording grid


def test_a_replay_with_other_cameras_renders_the_live_frames_of_a_camera_bit_for_bit(renderer, tmp_path):
    spec = scenes.load("test")
    path = tmp_path / "world.jsonl.gz"
    _, live = _run(renderer, spec, [X], 6, record_world=str(path))
    replay_svc, replay = _run(renderer, spec, [Z, X, Y], 11, replay_world=str(path))
    live_x = [(h, o) for h, o in live if h.camera == "x"]
    replay_x = [(h, o) for h, o in replay if h.camera == "x"]
    assert len(live_x) == 6 and len(replay_x) >= 6
    assert {h.camera for h, _ in replay} == {"x", "y", "z"} and replay_svc.world.interpolated > 0
    moved = False
    for (hl, ol), (hr, orr) in zip(live_x, replay_x):
        assert hl.sim_time_s == hr.sim_time_s
        assert hl.entities == hr.entities
        assert hl.world_from_camera == hr.world_from_camera
        assert [o.model_dump() for o in hl.objects] == [o.model_dump() for o in hr.objects]
        assert np.array_equal(ol.rgb, orr.rgb) and np.array_equal(ol.instance, orr.instance)
        moved |= not np.array_equal(ol.rgb, live_x[0][1].rgb)
    assert moved, "the world should move between the frames, or the comparison proves nothing"
    entity_ids = {e["instance_id"] for e in live_x[0][0].entities}
    assert any(entity_ids & set(np.unique(o.instance).tolist()) for _, o in live_x), "an entity should be in view"
