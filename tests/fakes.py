"""A renderer with the real one's shapes and dtypes, for tests without Blender."""

from __future__ import annotations

import numpy as np

from mss_server.renderer import CameraView, RenderOutput, RenderPass, RenderQuality
from mss_server.world import WorldState
from scenes.spec import SceneSpec


class FakeRenderer:
    def __init__(self, fail_for: set[str] | None = None) -> None:
        self.spec: SceneSpec | None = None
        self.state: WorldState | None = None
        self.calls: list[tuple[CameraView, frozenset, WorldState]] = []
        self.fail_for = fail_for or set()
        self.closed = False
        self.dropped: list[str] = []

    def load_scene(self, spec: SceneSpec) -> None:
        self.spec = spec

    def set_world_state(self, state: WorldState) -> None:
        self.state = state

    def render(self, view: CameraView, passes: frozenset[RenderPass], quality: RenderQuality) -> RenderOutput:
        if view.name in self.fail_for:
            raise RuntimeError(f"fake failure for {view.name}")
        self.calls.append((view, passes, self.state))
        h, w = view.height_px, view.width_px
        out = RenderOutput(view=view)
        tick = self.state.tick if self.state else 0
        if RenderPass.RGB in passes:
            # A gradient whose level encodes the tick, so tests can tell frames apart.
            ramp = np.linspace(0, 255, w, dtype=np.float32).astype(np.uint8)
            out.rgb = np.dstack([np.tile(ramp, (h, 1)), np.full((h, w), tick % 256, np.uint8), np.zeros((h, w), np.uint8)])
        if RenderPass.SEMANTIC in passes:
            out.semantic = np.zeros((h, w), np.uint8)
            out.semantic[: h // 2] = 1
        if RenderPass.INSTANCE in passes:
            out.instance = np.full((h, w), 7, np.uint32)
        if RenderPass.DEPTH in passes:
            out.depth = np.full((h, w), 12.5, np.float32)
        out.timings_ms["rgb_render"] = 0.0
        return out

    def drop_camera(self, name: str) -> None:
        self.dropped.append(name)

    def close(self) -> None:
        self.closed = True
