"""`mss render`: render every camera of a scene once and write the passes to a folder.

Files: ``CAMERA_rgb.png``; ``CAMERA_semantic.png`` (palette colours, see classes.json);
``CAMERA_instance.png`` (24-bit ids packed as R·65536 + G·256 + B); ``CAMERA_depth.png``
(uint16 millimetres, 0 = no surface or beyond 65.535 m) or ``CAMERA_depth.exr`` (float32
metres, inf = no surface); and ``classes.json``.
"""

from __future__ import annotations

import json
import logging
import statistics
from dataclasses import dataclass
from pathlib import Path

from mss_client.images import write_pass
from mss_client.semantics import classes_json
import scenes
from mss_server.cameras import scene_camera_view
from mss_server.renderer import RenderOutput, RenderPass, RenderQuality
from mss_server.sensor.noise import SensorState
from mss_server.world import state_at_once

log = logging.getLogger(__name__)


@dataclass
class RenderJob:
    scene: str
    out_dir: Path
    passes: frozenset[RenderPass]
    quality: RenderQuality
    width_px: int | None = None
    height_px: int | None = None
    depth_format: str = "png"  # "png" (uint16 mm) or "exr" (float32 m)
    cameras: list[str] | None = None
    device: str = "cpu"  # "gpu": mss_server.blender.devices


def write_passes(out: RenderOutput, out_dir: Path, depth_format: str) -> list[Path]:
    written = []
    for name, array in out.passes().items():
        suffix = ".exr" if name is RenderPass.DEPTH and depth_format == "exr" else ".png"
        written.append(write_pass(out_dir / f"{out.view.name}_{name.value}{suffix}", name.value, array))
    return written


def through_sensor(cam, rgb, state):
    """A scene camera's one RGB frame as the server serves it: developed through the camera's
    own sensor where it has one (``SceneCamera.sensor``; auto exposure starts where it says)."""
    if cam.sensor is None or rgb is None:
        return rgb
    return SensorState(cam.sensor).develop(rgb, cam.name, state.tick, state.sim_time_s)[0]


def load_scene_or_blend(name: str):
    """A scene by name, or a user's .blend file by path (read with Blender)."""
    if name.endswith(".blend"):
        from mss_server.blender.blend_import import describe

        return describe(name)
    return scenes.load(name)


def run(job: RenderJob) -> list[RenderOutput]:
    from mss_server.blender import BlenderRenderer  # bpy is loaded only for this command

    spec = load_scene_or_blend(job.scene)
    cameras = spec.cameras if job.cameras is None else [spec.camera(n) for n in job.cameras]
    job.out_dir.mkdir(parents=True, exist_ok=True)
    (job.out_dir / "classes.json").write_text(json.dumps(classes_json(), indent=2) + "\n")
    outputs = []
    state = state_at_once(spec)  # one instant is all this command renders
    with BlenderRenderer(device=job.device) as renderer:
        renderer.load_scene(spec)
        renderer.set_world_state(state)
        for cam in cameras:
            view = scene_camera_view(spec, cam, state, job.width_px, job.height_px)
            out = renderer.render(view, job.passes, job.quality)
            out.rgb = through_sensor(cam, out.rgb, state)
            paths = write_passes(out, job.out_dir, job.depth_format)
            timings = "  ".join(f"{k} {v:7.1f} ms" for k, v in out.timings_ms.items())
            print(f"{cam.name:>12}  {view.width_px}×{view.height_px}  {timings}  → {', '.join(p.name for p in paths)}")
            outputs.append(out)
    if len(outputs) > 1:
        # The first render of a process pays for shader compilation and scene upload.
        warm = [sum(o.timings_ms.values()) for o in outputs[1:]]
        print(f"median per camera after the first: {statistics.median(warm):.1f} ms (first: {sum(outputs[0].timings_ms.values()):.1f} ms)")
    return outputs
