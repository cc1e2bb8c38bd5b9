"""The renderer seam: what the server asks of a renderer, with no Blender in sight.

A renderer owns a built scene and renders camera views into numpy arrays: one at a time
(``render``, every renderer) and, where it can do better than a loop, the views due at one
instant together (``render_many``, :class:`BatchRenderer`: Blender's multi-view, the worker
pool). The Blender implementation lives in :mod:`mss_server.blender`; tests and the service
can use any object with the same shape (:class:`Renderer`).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from mss_client import geometry
from mss_server.world import WorldState
from scenes.spec import SceneSpec


class RenderPass(str, enum.Enum):
    RGB = "rgb"  # uint8 H×W×3
    SEMANTIC = "semantic"  # uint8 H×W class ids (colour image via mss_client.semantics.colorize)
    INSTANCE = "instance"  # uint32 H×W instance ids, 0 = no object
    DEPTH = "depth"  # float32 H×W metres along the optical axis, +inf = no surface

    @classmethod
    def parse_list(cls, text: str) -> frozenset["RenderPass"]:
        """Parse "rgb,semantic" with an error naming the valid passes."""
        names = [t.strip() for t in text.split(",") if t.strip()]
        valid = ", ".join(p.value for p in cls)
        if not names:
            raise ValueError(f"no passes given; choose from {valid}")
        try:
            return frozenset(cls(n) for n in names)
        except ValueError:
            bad = [n for n in names if n not in {p.value for p in cls}]
            raise ValueError(f"unknown pass {', '.join(bad)}; choose from {valid}") from None


LABEL_PASSES = frozenset({RenderPass.SEMANTIC, RenderPass.INSTANCE, RenderPass.DEPTH})

Engine = Literal["workbench", "cycles", "eevee"]


class RenderQuality(BaseModel):
    """How the RGB pass is rendered. Labels and depth are exact whatever this says."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    engine: Engine = "workbench"
    # Cycles: path samples per pixel; EEVEE: temporal AA samples; Workbench: AA samples,
    # 1 meaning no anti-aliasing, 2–4 FXAA (one sample, a screen-space filter).
    samples: int = Field(default=1, ge=1, le=4096)
    denoise: bool = False  # Cycles only: OpenImageDenoise
    persistent_data: bool = True  # Cycles only: keep the scene in memory between frames

    @model_validator(mode="after")
    def _denoise_needs_cycles(self) -> "RenderQuality":
        if self.denoise and self.engine != "cycles":
            raise ValueError(f"denoise applies to the cycles engine only, not {self.engine!r}")
        return self


# Chosen from the error-against-run-time study (docs/benchmarks.md, benchmarks/quality_pareto.py):
# every Cycles preset denoises (1 spp + OIDN beats 16 spp without it), and 16 spp + denoise is
# where the curve flattens (64 spp costs 3.4× for +4 dB PSNR).
PRESETS: dict[str, RenderQuality] = {
    "preview": RenderQuality(engine="workbench", samples=1),
    # The served default: FXAA smooths the staircase edges no lens makes (docs/scenes.md,
    # "Anti-aliasing"), for +50 % of a CPU frame where 5 AA samples cost 4.8×.
    "standard": RenderQuality(engine="workbench", samples=2),
    "workbench": RenderQuality(engine="workbench", samples=8),
    "cycles_fast": RenderQuality(engine="cycles", samples=4, denoise=True),
    "cycles": RenderQuality(engine="cycles", samples=16, denoise=True),
    "eevee": RenderQuality(engine="eevee", samples=16),
}


@dataclass(frozen=True)
class CameraView:
    """One camera at one instant: everything a renderer needs to draw it."""

    name: str
    width_px: int
    height_px: int
    fov_deg: float  # horizontal; unused by an orthographic view
    world_from_camera: np.ndarray  # 4×4, OpenCV camera axes
    near_m: float = 0.05  # a camera's come from its params or the scene (Camera.clip_m)
    far_m: float = 2000.0
    # Orthographic projection (the top-down map): the view spans this many metres across the
    # image width, pixels square; None is the pinhole camera of ``fov_deg``.
    ortho_width_m: float | None = None

    @property
    def K(self) -> np.ndarray:
        if self.ortho_width_m is not None:
            raise ValueError(f"view {self.name!r} is orthographic: it has no pinhole matrix K")
        return geometry.intrinsics_from_fov(self.width_px, self.height_px, self.fov_deg)



@dataclass
class RenderOutput:
    """The passes that were asked for (the others stay None) and where the time went."""

    view: CameraView
    rgb: np.ndarray | None = None
    semantic: np.ndarray | None = None
    instance: np.ndarray | None = None
    depth: np.ndarray | None = None
    # Milliseconds per stage, e.g. {"rgb_render": 12.1, "rgb_readback": 0.6, ...}.
    timings_ms: dict[str, float] = field(default_factory=dict)
    # Instance ids of the people the label pass drew by their far stand-in (PersonModel.far):
    # ground truth measures the same mesh for them (GroundTruth.objects).
    coarse_ids: frozenset[int] = frozenset()

    def passes(self) -> dict[RenderPass, np.ndarray]:
        return {p: a for p in RenderPass if (a := getattr(self, p.value)) is not None}


class Renderer(Protocol):
    def load_scene(self, spec: SceneSpec) -> None:
        """Reset to an empty state and build ``spec``."""

    def set_world_state(self, state: WorldState) -> None:
        """Pose the scene's entities for the next renders."""

    def render(self, view: CameraView, passes: frozenset[RenderPass], quality: RenderQuality) -> RenderOutput:
        """Render ``view`` with exactly the passes asked for."""

    def drop_camera(self, name: str) -> None:
        """Forget a camera that was deleted (its renderer-side data goes with it)."""

    def close(self) -> None:
        """Release scratch files and scene data."""


# One camera's render at an instant: its view, the passes it needs, the quality of its RGB.
Job = tuple[CameraView, frozenset[RenderPass], RenderQuality]


class BatchRenderer(Renderer, Protocol):
    def render_many(self, jobs: list[Job]) -> list[RenderOutput | Exception]:
        """Render every job at the current world state; one result per job, in order: its
        output, or the exception that stopped it (the other jobs go on)."""


def render_jobs(renderer: Renderer, jobs: list[Job]) -> list[RenderOutput | Exception]:
    """``jobs`` through the renderer's ``render_many`` where it has one, else one ``render``
    at a time, each failure kept in its place."""
    render_many = getattr(renderer, "render_many", None)
    if render_many is not None:
        return render_many(jobs)
    outs: list[RenderOutput | Exception] = []
    for view, passes, quality in jobs:
        try:
            outs.append(renderer.render(view, passes, quality))
        except Exception as exc:
            outs.append(exc)
    return outs


class RenderError(RuntimeError):
    """A render failed; the message says which call and why."""
