"""What each sensor effect costs a frame, at VGA, against the same camera without it; and the
pictures of docs/sensor.md.

    .venv/bin/python -m benchmarks.sensor_cost [--scene test] [--reps 7] [--images docs/images/sensor]

Cost: one camera at 640×480 (Workbench preview RGB, ground truth on: the server's default),
through the service exactly as a client's frame request is served (render, lens warp, blur
sub-frames, sensor, ground truth, publication); each configuration is the same camera with one
effect switched on. Rounds are interleaved (every configuration once per round, after a
warm-up round) and the medians reported, with the ratio of CPU time to the plain pinhole
camera's (on a shared machine wall time also counts the waits for a core).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path

import numpy as np

import scenes
from benchmarks import tables
from benchmarks.render_paths import machine
from mss_client import protocol as p
from mss_server.cameras import scene_camera_view
from mss_server.renderer import CameraView, RenderPass, RenderQuality
from mss_server.sensor import SensorStage

W, H = 640, 480
BROWN = [-0.3, 0.08, 0.0, 0.0, 0.0]
CONFIGS: list[tuple[str, dict]] = [
    ("pinhole (baseline)", {}),
    ("brown_conrady k1 -0.3, k2 0.08", {"lens_model": "brown_conrady", "dist_coeffs": BROWN}),
    ("fisheye 170°", {"lens_model": "fisheye", "dist_coeffs": [0.0, 0.0, 0.0, 0.0], "fov_deg": 170.0}),
    ("noise (sensor, fixed exposure)", {"sensor": p.SensorModel(exposure_s=0.004, iso=800.0)}),
    ("noise + auto-exposure + vignetting", {"sensor": p.SensorModel(auto_exposure=True, vignetting=0.6)}),
    ("motion blur, 4 sub-frames", {"motion_blur": p.MotionBlur(shutter_s=1 / 60, subframes=4)}),
    ("motion blur, 8 sub-frames", {"motion_blur": p.MotionBlur(shutter_s=1 / 60, subframes=8)}),
    ("rolling shutter, 8 bands", {"rolling_shutter": p.RollingShutter(readout_s=1 / 30, bands=8)}),
    ("rolling shutter, 24 bands", {"rolling_shutter": p.RollingShutter(readout_s=1 / 30, bands=24)}),
]


def cost(scene: str, reps: int, renderer) -> list[dict]:
    from mss_server.publisher import Publisher
    from mss_server.service import Service, ServiceSettings

    spec = scenes.load(scene)
    renderer.load_scene(spec)
    svc = Service(spec, renderer, Publisher(None, None, threaded=False), ServiceSettings(mode="on_demand"), 100.0)
    ids = iter(range(1, 10**9))

    def send(request):
        out = svc.handle("bench", request.model_copy(update={"id": next(ids)}).model_dump_json().encode(), 100.0)
        return [o.reply for o in out if o.client == "bench"]

    base = dict(name="bench", type="mobile", width_px=W, height_px=H, fov_deg=70.0, passes=["rgb"], fps=10)
    if spec.cameras:
        sc = spec.cameras[0]
        base.update(position_m=sc.position_m, pan_deg=sc.pan_deg, tilt_deg=sc.tilt_deg)
    (created,) = send(p.CreateCamera(id=0, camera=p.CameraSpec(**base)))
    assert isinstance(created, p.CameraCreated), created
    off = {"lens_model": "pinhole", "dist_coeffs": [], "sensor": False, "motion_blur": False, "rolling_shutter": False, "fov_deg": 70.0}
    times: dict[str, list[float]] = {name: [] for name, _ in CONFIGS}
    cpu_times: dict[str, list[float]] = {name: [] for name, _ in CONFIGS}
    for round_ in range(reps + 1):
        for name, changes in CONFIGS:
            (reply,) = send(p.SetCamera(id=0, name="bench", changes=p.CameraChanges(**(off | changes))))
            assert isinstance(reply, p.CameraState), reply
            t0, c0 = time.perf_counter(), time.process_time()
            (done,) = send(p.RequestFrame(id=0))
            elapsed, cpu = (time.perf_counter() - t0) * 1e3, (time.process_time() - c0) * 1e3
            assert isinstance(done, p.FrameDone) and done.frames, done
            if round_:  # the first round warms up (lens plans, Blender cameras)
                times[name].append(elapsed)
                cpu_times[name].append(cpu)
    svc.close()
    # The ratio is of CPU time (this process's, Blender's render threads included): on a shared
    # machine it counts the work, where wall time also counts the waiting for a core.
    baseline = statistics.median(cpu_times[CONFIGS[0][0]])
    return [{"effect": name, "ms": statistics.median(times[name]), "cpu_ms": statistics.median(cpu_times[name]),
             "ratio": statistics.median(cpu_times[name]) / baseline} for name in times]


@dataclasses.dataclass
class _Still:
    """A fixed camera for the pictures: a view in every world state (for blur sub-frames)."""

    name: str
    params: p.CameraParams
    view_of: object

    def view(self, state):
        return self.view_of(state)


def _shoot(renderer, stage, cam, state, passes=frozenset({RenderPass.RGB})) -> np.ndarray:
    quality = RenderQuality(engine="workbench", samples=8)
    view = cam.view(state)
    jobs = stage.jobs(cam.params, view, passes)
    outs = [renderer.render(v, ps, quality) for v, ps in jobs]
    return stage.finish(cam, view, outs, state, state.tick, renderer, quality, passes).rgb


def images(folder: Path, renderer, only: set[str] | None = None) -> list[Path]:
    import cv2

    from mss_client import geometry
    from mss_server.world import state_at_once

    folder.mkdir(parents=True, exist_ok=True)
    stage, written = SensorStage(), []

    def save(name, *rgbs):
        path = folder / name
        cv2.imwrite(str(path), cv2.cvtColor(np.hstack(rgbs), cv2.COLOR_RGB2BGR))
        written.append(path)

    # The hall: a fisheye under the ceiling, beside the pinhole camera it replaces.
    if only is None or 'hall' in only:
        spec = scenes.load("eps_full")
        state = state_at_once(spec, 20.0)
        renderer.load_scene(spec)
        renderer.set_world_state(state)
        sc = spec.camera("overview")
        base = scene_camera_view(spec, sc, state, 480, 360)
        pin = _Still("hall_pin", p.CameraParams(width_px=480, height_px=360, fov_deg=base.fov_deg), lambda s: base)
        fish_view = dataclasses.replace(base, fov_deg=170.0)
        fish = _Still("hall_fisheye", p.CameraParams(width_px=480, height_px=360, fov_deg=170.0, lens_model="fisheye",
                                                     dist_coeffs=[0.02, -0.01, 0.0, 0.0]), lambda s: fish_view)
        save("hall_fisheye.jpg", _shoot(renderer, stage, pin, state), _shoot(renderer, stage, fish, state))

    # The city by day: a junction camera with a barrel lens, and cv2.undistort of it.
    if only is None or 'junction' in only:
        spec = scenes.load("city_day")
        renderer.load_scene(spec)
        state = state_at_once(spec, 60.0)
        renderer.set_world_state(state)
        junction = scene_camera_view(spec, spec.camera("junction_1"), state, 480, 360)
        lensed = _Still("junction_lens", p.CameraParams(width_px=480, height_px=360, fov_deg=junction.fov_deg, lens_model="brown_conrady",
                                                        dist_coeffs=[-0.32, 0.09, 0.0005, -0.0005, -0.01]), lambda s: junction)
        distorted = _shoot(renderer, stage, lensed, state)
        K = geometry.lens_intrinsics(480, 360, junction.fov_deg, "brown_conrady")
        save("junction_distorted.jpg", distorted, cv2.undistort(distorted, K, np.array(lensed.params.dist_coeffs)))

    # Motion blur on a passing bus: the fastest bus of a few instants, seen from its side.
    if only is None or 'bus' in only:
        from mss_server.world import World

        spec = scenes.load("city_day")
        renderer.load_scene(spec)
        best, world = None, World(spec)
        try:  # one world stepped forward (each state_at_once would simulate from the start again)
            for k, t in enumerate(np.arange(30.0, 130.0, 10.0)):
                s = world.state_at(k, float(t))
                for e in s.entities.values():
                    if e.template == "bus" and (best is None or np.linalg.norm(e.velocity_mps) > best[0]):
                        best = (float(np.linalg.norm(e.velocity_mps)), s, e.name)
        finally:
            world.close()
        speed, state, bus = best
        renderer.set_world_state(state)
        e = state.entities[bus]
        centre = e.world_from_entity[:3, 3] + [0.0, 0.0, 1.6]
        side = np.cross([0.0, 0.0, 1.0], e.velocity_mps / speed)
        eye = centre + 14.0 * side + [0.0, 0.0, 0.5]
        T = geometry.look_at(eye, centre)
        view = CameraView("bus_blur", 480, 360, 60.0, T)
        sharp = _Still("bus_sharp", p.CameraParams(width_px=480, height_px=360, fov_deg=60.0), lambda s: view)
        blurred = _Still("bus_blur", p.CameraParams(width_px=480, height_px=360, fov_deg=60.0, motion_blur=p.MotionBlur(shutter_s=1 / 15, subframes=12)),
                         lambda s: view)
        save("bus_motion_blur.jpg", _shoot(renderer, stage, sharp, state), _shoot(renderer, stage, blurred, state))

        # Rolling shutter: a camera riding the bus, looking out of its side at the street going
        # by; the rows read later see the street further on, so upright edges lean.
        def from_the_bus(s):
            b = s.entities[bus]
            ahead = b.velocity_mps / max(np.linalg.norm(b.velocity_mps), 1e-9)
            out = np.cross([0.0, 0.0, 1.0], ahead)  # its left: the far kerb, poles and facades close by
            eye = b.world_from_entity[:3, 3] + [0.0, 0.0, 2.2] + 1.5 * out
            return CameraView("bus_side", 480, 360, 60.0, geometry.look_at(eye, eye + out - [0.0, 0.0, 0.05]))

        global_shutter = _Still("bus_side", p.CameraParams(width_px=480, height_px=360, fov_deg=60.0), from_the_bus)
        rolling = _Still("bus_side", p.CameraParams(width_px=480, height_px=360, fov_deg=60.0,
                                                    rolling_shutter=p.RollingShutter(readout_s=1 / 15, bands=60)), from_the_bus)
        save("bus_rolling_shutter.jpg", _shoot(renderer, stage, global_shutter, state), _shoot(renderer, stage, rolling, state))
        print(f"bus {bus} at {speed:.1f} m/s, t = {state.sim_time_s:.0f} s")

    # The city at night: the junction as rendered, and through a small sensor that sees the
    # scene 50× darker than the render shows it, exposed 1/30 s at ISO 1600 to the same brightness.
    if only is None or 'night' in only:
        spec = scenes.load("city_night")
        renderer.load_scene(spec)
        state = state_at_once(spec, 60.0)
        renderer.set_world_state(state)
        junction = scene_camera_view(spec, spec.camera("junction_0"), state, 480, 360)
        clean = _Still("night", p.CameraParams(width_px=480, height_px=360, fov_deg=junction.fov_deg), lambda s: junction)
        noisy = _Still("night", p.CameraParams(width_px=480, height_px=360, fov_deg=junction.fov_deg,
                                               sensor=p.SensorModel(scene_light=0.02, exposure_s=1 / 30, iso=1600.0, full_well_e=4000.0,
                                                                    read_noise_e=4.0, vignetting=0.7)),
                       lambda s: junction)
        save("night_noise.jpg", _shoot(renderer, stage, clean, state), _shoot(renderer, stage, noisy, state))
    return written


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="test")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--images", type=Path, help="also write docs/sensor.md's pictures into this folder")
    ap.add_argument("--only", help="only these pictures (comma-separated: hall, junction, bus, night)")
    ap.add_argument("--no-cost", action="store_true", help="skip the cost table")
    args = ap.parse_args()
    from mss_server.blender import BlenderRenderer

    renderer = BlenderRenderer()
    try:
        if not args.no_cost:
            rows = cost(args.scene, args.reps, renderer)
            print(f"{args.scene}, {W}×{H}, Workbench preview, ground truth on; {machine()}")
            print(tables.markdown(rows, [("effect", "effect", ""), ("wall ms / frame", "ms", ".1f"), ("CPU ms / frame", "cpu_ms", ".1f"),
                                         ("× pinhole (CPU)", "ratio", ".2f")]))
        if args.images:
            for path in images(args.images, renderer, set(args.only.split(",")) if args.only else None):
                print("wrote", path)
    finally:
        renderer.close()


if __name__ == "__main__":
    main()
