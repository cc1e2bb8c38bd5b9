"""The top-down map of a scene (request ``get_map``): an orthographic view straight down
over the scene's extent, with the pixel↔world grid that places it exactly."""

from __future__ import annotations

import logging

from mss_client import protocol as p
from mss_client.minimap import MapGrid
from mss_server.cameras import CameraError
from mss_server.frames import encode_pass
from mss_server.renderer import PRESETS, CameraView, Renderer, RenderPass
from scenes.extent import scene_bounds_m
from scenes.spec import SceneSpec

log = logging.getLogger(__name__)

MAP_VIEW_NAME = "<map>"  # no camera can have this name (the protocol's names forbid < and >)
_ABOVE_TOP_M = 1.0  # the camera sits this far above the highest object when the view is not cut
_RAW = p.CameraParams(encoding="raw")


def map_grid(spec: SceneSpec, request: p.GetMap) -> tuple[MapGrid, tuple[float, ...]]:
    """The grid the map covers and the scene's 3-D box (x0, y0, z0, x1, y1, z1)."""
    try:
        lo, hi = scene_bounds_m(spec)
    except ValueError as exc:
        raise CameraError("not_found", f"no map: {exc}") from None
    grid = MapGrid.fit((lo[0], lo[1], hi[0], hi[1]), request.width_px, request.height_px, request.margin_m)
    if not p.MIN_SIZE_PX <= grid.height_px <= p.MAX_HEIGHT_PX:
        raise CameraError("bad_request", f"a map {request.width_px} px wide of this scene is {grid.height_px} px high, outside "
                                         f"{p.MIN_SIZE_PX}…{p.MAX_HEIGHT_PX}: give height_px or another width_px")
    return grid, (*lo.tolist(), *hi.tolist())


def render_map(spec: SceneSpec, renderer: Renderer, request: p.GetMap) -> tuple[p.MapImage, list]:
    grid, box = map_grid(spec, request)
    z_min, z_max = box[2], box[5]
    height_m = z_max + _ABOVE_TOP_M if request.cut_height_m is None else request.cut_height_m
    if height_m <= z_min:
        raise CameraError("bad_request", f"cut_height_m {height_m:g} is below the whole scene (its lowest point is at {z_min:g} m)")
    view = CameraView(name=MAP_VIEW_NAME, width_px=grid.width_px, height_px=grid.height_px, fov_deg=60.0,
                      world_from_camera=grid.world_from_camera(height_m), near_m=0.01, far_m=height_m - z_min + 1.0,
                      ortho_width_m=grid.ortho_width_m)
    passes = [RenderPass(x) for x in request.passes]
    # Workbench without anti-aliasing: the map stalls every camera while it renders, and AA 8
    # costs ten times as much (512² on the test scene: 1.5 s against 0.15 s on 2 loaded cores).
    out = renderer.render(view, frozenset(passes), PRESETS["preview"])
    infos, parts = [], []
    for name in passes:
        info, data = encode_pass(name, getattr(out, name.value), _RAW)
        infos.append(info)
        parts.append(data)
    log.info("map %d×%d px over %s (%.3f m/px)", grid.width_px, grid.height_px, grid.bounds_m, grid.metres_per_px)
    reply = p.MapImage(id=request.id, bounds_m=grid.bounds_m, width_px=grid.width_px, height_px=grid.height_px,
                       metres_per_px=grid.metres_per_px, world_from_pixel=grid.world_from_pixel.tolist(),
                       scene_bounds_m=box, camera_height_m=height_m, passes=infos)
    return reply, parts
