"""The camera as a sensor (docs/sensor.md): lens distortion, motion blur, noise and exposure,
applied to the renders of a camera, without Blender.

:class:`SensorStage` is what the service calls: :meth:`~SensorStage.jobs` says which pinhole
views to render for a camera, :meth:`~SensorStage.finish` turns their renders into the
camera's frame (lens warp, motion-blur sub-frames, the sensor's exposure and noise),
:meth:`~SensorStage.objects` computes its ground truth and :meth:`~SensorStage.header_fields`
what its frame header says of the lens and exposure. A camera with none of these is a plain
pinhole: one job, its render passed through untouched.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mss_client import geometry
from mss_server.renderer import CameraView, RenderOutput, RenderPass
from mss_server.sensor import lens as lens_mod
from mss_server.sensor.lens import LensView, lens_view, project_points  # noqa: F401  (the keypoints module's entry)
from mss_server.sensor.noise import SensorState, linear_to_srgb, srgb_to_linear
from mss_server.world import WorldState

__all__ = ["SensorStage", "LensView", "lens_view", "project_points", "shifted_state"]


def shifted_state(state: WorldState, dt_s: float) -> WorldState:
    """The world ``dt_s`` seconds from ``state``, every entity moved along its velocity (poses
    and limbs otherwise held): the sub-frame instants of a motion-blurred exposure."""
    entities = {}
    for name, e in state.entities.items():
        T = e.world_from_entity.copy()
        T[:3, 3] = T[:3, 3] + np.asarray(e.velocity_mps, dtype=float) * dt_s
        entities[name] = dataclasses.replace(e, world_from_entity=T)
    return dataclasses.replace(state, sim_time_s=state.sim_time_s + dt_s, entities=entities)


class SensorStage:
    """The sensor side of every camera of a service (one per service)."""

    def __init__(self) -> None:
        self._sensors: dict[str, SensorState] = {}
        self._exposures: dict[str, object] = {}

    def drop(self, camera: str, params=None) -> list[str]:
        """Forget a camera; returns the renderer-side names its source views may have had
        (a lens camera's; the renderer drops those too)."""
        self._sensors.pop(camera, None)
        self._exposures.pop(camera, None)
        if params is None or not lens_mod.has_lens(params):
            return []
        return [f"{camera}~{face}" for face in ("lens", *lens_mod._CUBE)]

    # -- rendering ---------------------------------------------------------------------------
    def jobs(self, params, view: CameraView, passes: frozenset[RenderPass]) -> list[tuple[CameraView, frozenset[RenderPass]]]:
        """The pinhole renders that make this camera's frame at the capture instant (with
        motion blur, RGB comes from the sub-frames instead: see :meth:`finish`)."""
        if params.rolling_shutter is not None:
            return []  # every pass comes from the bands, rendered in finish()
        main = passes - {RenderPass.RGB} if params.motion_blur is not None else passes
        if not main:
            return []
        if not lens_mod.has_lens(params):
            return [(view, main)]
        return [(v, main) for v in lens_mod.plan_of(view, params).source_views(view)]

    def finish(self, camera, view: CameraView, outs: list, state: WorldState, tick: int, renderer, quality,
               passes: frozenset[RenderPass]) -> RenderOutput:
        """The camera's frame from the renders of :meth:`jobs` (``camera``: the service's
        camera record, whose ``view`` gives its pose in a sub-frame world)."""
        for out in outs:
            if isinstance(out, Exception):
                raise out
        params = camera.params
        plan = lens_mod.plan_of(view, params) if lens_mod.has_lens(params) else None
        blur = params.motion_blur
        if params.rolling_shutter is not None:
            out = self._rolling(camera, view, plan, state, renderer, quality, passes, params.rolling_shutter, blur)
        else:
            if plan is not None:
                out = plan.warp(view, outs) if outs else lens_mod.LensOutput(view=view, plan=plan, sources=[])
            else:
                out = outs[0] if outs else RenderOutput(view=view)
            if blur is not None and RenderPass.RGB in passes:
                out.rgb = self._blurred_rgb(camera, view, plan, state, renderer, quality, blur)
        sensor = params.sensor
        if sensor is None:
            self._sensors.pop(camera.name, None)
        elif out.rgb is not None:
            s = self._sensors.get(camera.name)
            if s is None or s.model != sensor:
                s = self._sensors[camera.name] = SensorState(sensor)
            out.rgb, self._exposures[camera.name] = s.develop(out.rgb, camera.name, tick, state.sim_time_s)
        return out

    def _blurred_rgb(self, camera, view, plan, state, renderer, quality, blur) -> np.ndarray:
        n = blur.subframes
        total = None
        try:
            for i in range(n):
                sub = shifted_state(state, blur.shutter_s * (i / (n - 1) - 0.5))  # the first and last at the shutter's ends
                renderer.set_world_state(sub)
                v = camera.view(sub)
                lin = srgb_to_linear(self._render_view(v, plan, renderer, quality, frozenset({RenderPass.RGB})).rgb)
                total = lin if total is None else total + lin
        finally:
            renderer.set_world_state(state)
        return linear_to_srgb(total / n)

    @staticmethod
    def _render_view(v: CameraView, plan, renderer, quality, passes: frozenset[RenderPass]) -> RenderOutput:
        if plan is None:
            return renderer.render(v, passes, quality)
        return plan.warp(v, [renderer.render(s, passes, quality) for s in plan.source_views(v)])

    def _rolling(self, camera, view, plan, state, renderer, quality, passes, rolling, blur) -> RenderOutput:
        """The frame from horizontal bands, each rendered (lens-warped, blurred) at the instant
        its middle row is read out; the band holding the middle row gives the frame its other
        fields (a lens camera's sources, for the ground truth of the capture instant)."""
        H = view.height_px
        edges = np.linspace(0, H, min(rolling.bands, H) + 1).round().astype(int)
        band_passes = passes - {RenderPass.RGB} if blur is not None else passes
        out = None
        try:
            for r0, r1 in zip(edges[:-1], edges[1:]):
                sub = shifted_state(state, ((r0 + r1) / 2 / H - 0.5) * rolling.readout_s)
                renderer.set_world_state(sub)
                v = camera.view(sub)
                band = self._render_view(v, plan, renderer, quality, band_passes) if band_passes else RenderOutput(view=v)
                if blur is not None and RenderPass.RGB in passes:
                    band.rgb = self._blurred_rgb(camera, v, plan, sub, renderer, quality, blur)
                if out is None:
                    out = band
                    arrays = {name: a.copy() for name, a in ((p.value, getattr(band, p.value)) for p in RenderPass) if a is not None}
                else:
                    for name, a in arrays.items():
                        a[r0:r1] = getattr(band, name)[r0:r1]
                if r0 <= H // 2 < r1:
                    out = band
        finally:
            renderer.set_world_state(state)
        for name, a in arrays.items():
            setattr(out, name, a)
        out.view = view
        return out

    # -- what the frame says --------------------------------------------------------------------
    def objects(self, gt, view: CameraView, params, state: WorldState, out: RenderOutput):
        if isinstance(out, lens_mod.LensOutput):
            return lens_mod.lens_objects(gt, lens_view(view, params), out, state)
        return gt.objects(view, state, out.instance, out.coarse_ids)

    def header_fields(self, camera: str, params, view: CameraView) -> dict:
        """K, dist_coeffs and lens_model (and the exposure, for a camera with a sensor; the
        readout, for a rolling shutter)."""
        fields = {"K": geometry.lens_intrinsics(view.width_px, view.height_px, view.fov_deg, params.lens_model).tolist(),
                  "dist_coeffs": lens_mod.served_dist_coeffs(params), "lens_model": params.lens_model}
        exposure = self._exposures.get(camera) if params.sensor is not None else None
        if exposure is not None:
            fields["exposure_s"], fields["iso"] = exposure.exposure_s, exposure.iso
        if params.rolling_shutter is not None:
            fields["readout_s"] = params.rolling_shutter.readout_s
        return fields
