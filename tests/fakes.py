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
        if view.ortho_width_m is not None:
            return self._render_top_down(view, passes)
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

    def _render_top_down(self, view: CameraView, passes: frozenset[RenderPass]) -> RenderOutput:
        """An orthographic view straight down: each static object's footprint (its xy box),
        lower objects first, in its colour and class, on the background class."""
        from mss_client.minimap import MapGrid
        from mss_client.semantics import CLASS_BY_NAME
        from scenes.extent import object_bounds_m

        assert np.allclose(view.world_from_camera[:3, :3], MapGrid(0, 0, 1, 1, 1, 1).world_from_camera(0)[:3, :3]), "north-up top-down views only"
        self.calls.append((view, passes, self.state))
        h, w = view.height_px, view.width_px
        cx, cy = view.world_from_camera[:2, 3]
        half_w, half_h = view.ortho_width_m / 2, view.ortho_width_m * h / w / 2
        grid = MapGrid(cx - half_w, cy - half_h, cx + half_w, cy + half_h, w, h)
        rgb = np.zeros((h, w, 3), np.uint8)
        semantic = np.full((h, w), CLASS_BY_NAME[self.spec.background_class].id, np.uint8)
        boxes = sorted(((object_bounds_m(o), o) for o in self.spec.objects), key=lambda b: b[0][1][2])
        for (lo, hi), obj in boxes:
            if lo[2] >= view.world_from_camera[2, 3]:
                continue  # wholly above the camera: cut away
            (u0, v1), (u1, v0) = grid.pixels_from_world([lo[:2], hi[:2]])
            # Pixels whose centres lie inside the footprint.
            cols = slice(max(0, int(np.ceil(u0))), max(0, int(np.floor(u1)) + 1))
            rows = slice(max(0, int(np.ceil(v0))), max(0, int(np.floor(v1)) + 1))
            rgb[rows, cols] = obj.color_rgb
            semantic[rows, cols] = CLASS_BY_NAME[obj.class_name].id
        out = RenderOutput(view=view)
        if RenderPass.RGB in passes:
            out.rgb = rgb
        if RenderPass.SEMANTIC in passes:
            out.semantic = semantic
        return out

    def drop_camera(self, name: str) -> None:
        self.dropped.append(name)

    def close(self) -> None:
        self.closed = True
