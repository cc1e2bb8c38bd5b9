"""The GUI tools' own costs: composing the controller's image per frame (overlay view, HUD,
hints) and the inserter's map view, and the server's map render (``get_map``).

    .venv/bin/python -m benchmarks.gui [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from benchmarks import tables
from benchmarks.machine import describe
from mss_client import protocol as p
from mss_client.decoding import Frame
from mss_client.gui import controller, inserter
from mss_client.minimap import MapGrid


def _frame(w: int, h: int) -> Frame:
    rng = np.random.default_rng(0)
    header = p.FrameHeader(camera="cam", seq=0, tick=0, sim_time_s=0.0, wall_time_s=0.0, width_px=w, height_px=h, fov_deg=60.0,
                           K=np.eye(3).tolist(), world_from_camera=np.eye(4).tolist(), passes=[])
    return Frame(header=header, passes={"rgb": rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
                                        "semantic": rng.integers(0, 12, (h, w), dtype=np.uint8)})


def _median_ms(fn, reps: int) -> float:
    fn()  # warm
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def measure(quick: bool = False) -> dict:
    reps = 10 if quick else 40
    draws = []
    for w, h in [(64, 48), (640, 480)] + ([] if quick else [(1280, 720), (1920, 1080)]):
        frame = _frame(w, h)
        for mode in ("rgb", "overlay"):
            state = controller.ControllerState(cameras=["cam"], view_mode=mode)
            shown = controller.draw(frame, state).shape
            draws.append({"tool": "control", "width_px": w, "height_px": h, "view": mode, "window": f"{shown[1]}×{shown[0]}",
                          "ms": _median_ms(lambda: controller.draw(frame, state), reps)})
    grid = MapGrid(-42, -42, 42, 42, 512, 512)
    state = inserter.InserterState(grid=grid, scale=inserter.fit_scale(grid))
    state.press(300, 300)
    the_map = np.zeros((512, 512, 3), np.uint8)
    shown = inserter.draw(the_map, state).shape
    draws.append({"tool": "insert", "width_px": 512, "height_px": 512, "view": "map + 1 camera", "window": f"{shown[1]}×{shown[0]}",
                  "ms": _median_ms(lambda: inserter.draw(the_map, state), reps)})
    maps = []
    try:
        from mss_server.blender import BlenderRenderer
    except ImportError:  # the GUI's environment: no Blender, no map render
        BlenderRenderer = None
    if BlenderRenderer is not None:
        import scenes
        from mss_server.map_render import render_map
        from mss_server.world import state_at_once

        for name, cut in [("test", None), ("eps_lite", 2.5)] + ([] if quick else [("city_day", None)]):
            spec = scenes.load(name)
            with BlenderRenderer() as renderer:
                renderer.load_scene(spec)
                renderer.set_world_state(state_at_once(spec, 0.0))
                request = p.GetMap(id=1, width_px=512, cut_height_m=cut)
                reply, _ = render_map(spec, renderer, request)
                maps.append({"scene": name, "cut_height_m": cut, "width_px": reply.width_px, "height_px": reply.height_px,
                             "m_per_px": reply.metres_per_px,
                             "ms": _median_ms(lambda: render_map(spec, renderer, request), 3 if quick else 7)})
    return {"machine": describe("numpy", "opencv-contrib-python-headless", "opencv-contrib-python", "bpy"), "draws": draws, "maps": maps}


def report(result: dict) -> str:
    out = [f"Machine: {result['machine']}", "", "Composing the window's image (median ms per call):", "",
           tables.markdown(result["draws"], [("tool", "tool", ""), ("frame", tables.size, ""), ("view", "view", ""),
                                             ("window", "window", ""), ("ms", "ms", ".2f")])]
    if result["maps"]:
        out += ["", "get_map, rendered by Blender (Workbench, no anti-aliasing; rgb + semantic; median ms):", "",
                tables.markdown(result["maps"], [("scene", "scene", ""), ("cut at m", "cut_height_m", ""), ("map", tables.size, ""),
                                                 ("m/px", "m_per_px", ".3f"), ("ms", "ms", ".0f")])]
    return "\n".join(out)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    print(report(measure(parser.parse_args().quick)))
