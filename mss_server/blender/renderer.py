"""BlenderRenderer: renders camera views to numpy arrays, passes on request.

``render`` draws one view; ``render_many`` draws the views due at one instant, those that
share a size (and, for RGB, a quality) in ONE Blender render call through Blender's
multi-view (``render.use_multiview``, ``views_format='MULTIVIEW'``: one render view per camera,
each finding its camera by ``camera_suffix``). Bit-identical to rendering each alone
(tests/blender/test_multiview.py) and cheaper, since Blender syncs the scene and sets up the
engine once per call instead of once per camera (benchmarks/multiview.py, docs/benchmarks.md).
"""

from __future__ import annotations

import logging
import time
from contextlib import contextmanager

import bpy
import cv2
import numpy as np

from mss_client import geometry
from mss_client.semantics import CLASS_BY_NAME
from mss_server.blender import camera_mapping, devices, engines, readback, scene_build
from mss_server.blender.entities import EntityPool
from mss_server.blender.planar_shadows import PlanarShadows
from mss_server.renderer import LABEL_PASSES, CameraView, Job, RenderError, RenderOutput, RenderPass, RenderQuality
from mss_server.world import WorldState
from scenes import sky
from scenes.spec import SceneSpec

log = logging.getLogger(__name__)

# RGB engines whose views are batched (measured: benchmarks/multiview.py). Labels are always
# Workbench and always batched.
BATCH_ENGINES = frozenset({"workbench"})
MIN_BATCH_VIEWS = 2  # measured: two views in one call already cost less than two calls
SKY_VIEWS_KEPT = 16  # views whose whole sky is kept (3.7 MB each at VGA)
_BATCH_CAMERA = "mssbatch"  # slot cameras mssbatch_v0, mssbatch_v1, …; views v0, v1, … (suffix _v0, …)


def _render_still(scene: bpy.types.Scene, path: str) -> None:
    scene.render.filepath = path
    with readback.quiet_stdout():
        result = bpy.ops.render.render(write_still=True, scene=scene.name)
    if "FINISHED" not in result:
        raise RenderError(f"Blender's render call returned {result} for {path}")


class BlenderRenderer:
    """Owns bpy for this process. Call from the main thread only.

    ``threads``: Blender's render threads (Cycles' tiles, the compositor). None is Blender's
    own choice, every hardware thread of the machine — too many where the process was given
    fewer CPUs (a Ray actor's share of a node, a pinned process). ``device``: "cpu", or "gpu"
    (:mod:`mss_server.blender.devices`: a NoGpuError where there is none)."""

    def __init__(self, threads: int | None = None, device: str = "cpu") -> None:
        if threads is not None and threads < 1:
            raise ValueError(f"threads must be at least 1, not {threads}")
        self._threads = threads
        self._device = device
        self._cycles_device = devices.use(device)  # "GPU"/"CPU" for --device gpu, None: the CPU default
        self._scratch = readback.ScratchDir()
        self._spec: SceneSpec | None = None
        self._bpy_cameras: dict[str, bpy.types.Object] = {}
        self._pool: EntityPool | None = None
        self._built: scene_build.BuiltScene | None = None
        self._semantic_lut = np.zeros(1, dtype=np.uint8)
        self._sky: np.ndarray | None = None  # the painted day sky of the scene (scenes/sky.py), Workbench only
        self._sky_views: dict[tuple, np.ndarray] = {}  # a view seen twice → its whole sky image (oldest first)
        self._sky_seen: dict[tuple, None] = {}
        self._depth_output = None  # the compositor's File Output node
        self._batch_slots: dict[str, bpy.types.Object] = {}  # render view name → its slot camera
        self.render_calls = 0  # Blender render calls made (tests check that unasked passes cost none)
        self.batched_calls = 0  # of which multi-view calls (several cameras in one)

    # -- scene -----------------------------------------------------------------------------
    def load_scene(self, spec: SceneSpec) -> None:
        t0 = time.perf_counter()
        if spec.blend is not None:
            self._built = self._open_blend(spec)
        else:
            self._built = scene_build.build_scene(spec)
        self._pool = EntityPool(self._built.scene, self._built.library, spec.lighting.night, self._built.shadows)
        for template in spec.templates:
            self._pool.add_model(template.name, template.parts, template.joints)
        for entity in spec.entities:
            if entity.template is None:
                self._pool.add_model(entity.name, entity.parts, [])
        self._spec = spec
        light = spec.lighting
        # By day outdoors Workbench's flat background colour becomes the painted sky (scenes/sky.py).
        self._sky = (sky.sky_image(tuple(light.sky_rgb), light.sun_azimuth_deg, light.sun_elevation_deg)
                     if spec.blend is None and light.physical_sky and not light.night else None)
        self._sky_views, self._sky_seen = {}, {}
        self._bpy_cameras = {}
        self._batch_slots = {}
        # instance id → class id; index 0 (no object) is the background's class. Entities
        # that appear later (traffic) extend it in set_world_state.
        labelled = [(o.instance_id, o.class_name) for o in [*spec.objects, *spec.entities]]
        if spec.signal_lamps_instance_id is not None:
            labelled.append((spec.signal_lamps_instance_id, "pole_sign"))
        if spec.blend is not None:
            labelled += [(spec.blend.instance_ids[n], c) for n, c in spec.blend.classes.items()]
        lut = np.zeros(max((i for i, _ in labelled), default=0) + 1, dtype=np.uint8)
        lut[0] = CLASS_BY_NAME[spec.background_class].id
        for instance_id, class_name in labelled:
            lut[instance_id] = CLASS_BY_NAME[class_name].id
        self._semantic_lut = lut
        self._setup_outputs(bpy.context.scene)
        if self._cycles_device is not None:
            # Building a scene reads Blender's factory settings, preferences included: the
            # GPU chosen at start-up is chosen again.
            self._cycles_device = devices.use(self._device)
            bpy.context.scene[engines.CYCLES_DEVICE_PROPERTY] = self._cycles_device
        if self._threads is not None:
            bpy.context.scene.render.threads_mode = "FIXED"
            bpy.context.scene.render.threads = self._threads
        log.info("built scene %r: %d objects in %.0f ms", spec.name, len(spec.objects), (time.perf_counter() - t0) * 1e3)

    @staticmethod
    def _open_blend(spec: SceneSpec) -> scene_build.BuiltScene:
        """The user's file as it is, with each mesh object's label colour set to its id."""
        bpy.ops.wm.open_mainfile(filepath=spec.blend.path)
        scene = bpy.context.scene
        for name, instance_id in spec.blend.instance_ids.items():
            obj = scene.objects.get(name)
            if obj is None:
                raise RenderError(f"{spec.blend.path} has no object {name!r} any more: describe the file again")
            obj.color = scene_build.label_color(instance_id)
            obj.pass_index = instance_id
        if scene.world is None:
            scene.world = bpy.data.worlds.new("world")
        return scene_build.BuiltScene(scene, scene_build.Library(), None, None, PlanarShadows(scene, spec.lighting))

    def _setup_outputs(self, scene: bpy.types.Scene) -> None:
        settings = scene.render.image_settings
        settings.file_format = "TARGA_RAW"
        settings.color_mode = "RGB"
        # Depth: the compositor writes the Z pass as an uncompressed float EXR. It only runs
        # when depth is asked for (use_compositing is switched per render).
        # The Render Layers node only grows a Depth output if the Z pass is on when it is made.
        scene.render.engine = "BLENDER_WORKBENCH"
        scene.view_layers[0].use_pass_z = True
        tree = bpy.data.node_groups.new("mss_compositor", "CompositorNodeTree")
        scene.compositing_node_group = tree
        layers = tree.nodes.new("CompositorNodeRLayers")
        output = tree.nodes.new("CompositorNodeOutputFile")
        output.file_output_items.new("FLOAT", "depth")
        output.format.media_type = "IMAGE"
        output.format.file_format = "OPEN_EXR"
        output.format.color_mode = "RGB"  # OpenCV reads R,G,B(,A,Y) channels, not the "V" of BW
        output.format.color_depth = "32"
        output.format.exr_codec = "NONE"
        output.directory = str(self._scratch.path)
        output.file_name = "label_"
        tree.links.new(layers.outputs["Depth"], output.inputs["depth"])
        self._depth_output = output
        scene.render.use_compositing = False

    def set_world_state(self, state: WorldState) -> None:
        """Pose every entity as ``state`` says; cameras see this until the next call."""
        top = max((e.instance_id for e in state.entities.values()), default=0)
        if top >= len(self._semantic_lut):
            self._semantic_lut = np.concatenate([self._semantic_lut, np.zeros(top + 1 - len(self._semantic_lut), np.uint8)])
        for e in state.entities.values():
            self._semantic_lut[e.instance_id] = CLASS_BY_NAME[e.class_name].id
        if self._spec.blend is not None:  # the file's own animation, on the simulation clock
            frame = self._spec.blend.frame_at(state.sim_time_s)
            self._built.scene.frame_set(int(frame), subframe=frame - int(frame))
        self._pool.apply(state.entities)
        self._built.shadows.follow()
        if self._built.signals is not None:
            self._built.signals.show(state.signals)
        rain = self._built.rain
        if rain is not None:  # falling, wrapped over the height of the streak box
            rain.location.z = -((state.sim_time_s * scene_build.RAIN_FALL_MPS) % rain["mss_height_m"])

    # -- rendering -------------------------------------------------------------------------
    def _camera_for(self, scene: bpy.types.Scene, view: CameraView) -> bpy.types.Object:
        bpy_obj = self._bpy_cameras.get(view.name)
        if bpy_obj is None:
            bpy_obj = self._bpy_cameras[view.name] = camera_mapping.new_camera(scene, f"cam_{view.name}")
        camera_mapping.place_camera(scene, bpy_obj, view)
        return bpy_obj

    def render(self, view: CameraView, passes: frozenset[RenderPass], quality: RenderQuality) -> RenderOutput:
        if self._spec is None:
            raise RenderError("no scene loaded: call load_scene(spec) first")
        scene = bpy.context.scene
        scene.camera = self._camera_for(scene, view)
        out = RenderOutput(view=view)
        with self._drawn_for([view]) as coarse:
            if RenderPass.RGB in passes:
                self._render_rgb(scene, quality, out)
            if passes & LABEL_PASSES:
                self._render_labels(scene, passes, out)
                out.coarse_ids = coarse
        return out

    @contextmanager
    def _drawn_for(self, views: list[CameraView], instant_views: list[CameraView] | None = None):
        """Blender is given only the entities that one of ``views`` can see (EntityPool.cull)
        while the block runs, and the people far from all ``instant_views`` (default ``views``)
        by their stand-in; yields those people's ids."""
        self._pool.cull(views, instant_views)
        try:
            yield self._pool.people.coarse_ids()
        finally:
            self._pool.uncull()

    def _render_rgb(self, scene, quality: RenderQuality, out: RenderOutput) -> None:
        path = self._scratch.file("rgb.tga")
        t0 = time.perf_counter()
        self._rgb_render_call(scene, quality, path)
        t1 = time.perf_counter()
        out.rgb = self._read_rgb(path, out.view)
        out.timings_ms["rgb_render"] = (t1 - t0) * 1e3
        out.timings_ms["rgb_readback"] = (time.perf_counter() - t1) * 1e3

    def _rgb_render_call(self, scene, quality: RenderQuality, path: str) -> None:
        engines.configure_rgb(scene, quality)
        scene.render.use_compositing = False
        painted_sky = quality.engine == "workbench" and self._sky is not None
        scene.render.film_transparent = painted_sky  # the background's alpha says where the sky goes
        scene.render.image_settings.color_mode = "RGBA" if painted_sky else "RGB"
        try:
            _render_still(scene, path)
        finally:
            scene.render.image_settings.color_mode = "RGB"
        self.render_calls += 1

    def _read_rgb(self, path: str, view: CameraView) -> np.ndarray:
        """An RGB render as RGB; where it is transparent (the background of a Workbench render
        by day), the painted sky along each pixel's ray, blended by the alpha."""
        pixels = readback.read_tga_bgr(path)
        if pixels.shape[2] != 4:
            return cv2.cvtColor(pixels, cv2.COLOR_BGR2RGB)
        rgb = cv2.cvtColor(pixels, cv2.COLOR_BGRA2RGB)
        behind = pixels[..., 3] < 255
        if self._sky is None or view.ortho_width_m is not None or not behind.any():
            return rgb
        ys, xs = np.nonzero(behind)
        a = pixels[ys, xs, 3:4].astype(np.float32) / 255.0
        rgb[ys, xs] = np.clip(rgb[ys, xs] * a + self._sky_at(view, ys, xs) * (1.0 - a) + 0.5, 0, 255).astype(np.uint8)
        return rgb

    def _sky_at(self, view: CameraView, ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
        """The sky behind pixels (ys, xs) of ``view``. A view seen again (a fixed camera's next
        frame) gets its whole sky image made once and kept: 10 ms a VGA frame become 1."""
        key = (view.width_px, view.height_px, view.fov_deg, view.world_from_camera.tobytes())
        whole = self._sky_views.get(key)
        if whole is None and key in self._sky_seen:
            grid = geometry.pixel_grid(view.width_px, view.height_px)
            rays = geometry.pixel_rays(view.K, grid) @ view.world_from_camera[:3, :3].T
            # float32 as the per-pixel path computes it: a frame is the same, cached or not.
            whole = self._sky_views[key] = sky.sky_along(self._sky, rays).reshape(view.height_px, view.width_px, 3)
            while len(self._sky_views) > SKY_VIEWS_KEPT:
                self._sky_views.pop(next(iter(self._sky_views)))
        if whole is not None:
            return whole[ys, xs]
        self._sky_seen[key] = None
        while len(self._sky_seen) > 4 * SKY_VIEWS_KEPT:
            self._sky_seen.pop(next(iter(self._sky_seen)))
        rays = geometry.pixel_rays(view.K, np.column_stack([xs, ys])) @ view.world_from_camera[:3, :3].T
        return sky.sky_along(self._sky, rays)

    def _render_labels(self, scene, passes: frozenset[RenderPass], out: RenderOutput) -> None:
        want_depth = RenderPass.DEPTH in passes
        path = self._scratch.file("label.tga")
        t0 = time.perf_counter()
        self._label_render_call(scene, want_depth, path)
        t1 = time.perf_counter()
        self._read_labels(path, self._scratch.file("label_depth.exr") if want_depth else None, passes, out)
        out.timings_ms["label_render"] = (t1 - t0) * 1e3
        out.timings_ms["label_readback"] = (time.perf_counter() - t1) * 1e3

    def _label_render_call(self, scene, want_depth: bool, path: str) -> None:
        """One Workbench render of flat instance-id colours (every view of the scene's
        multi-view when it is on); the compositor writes depth beside it when asked."""
        engines.configure_labels(scene)
        scene.render.use_compositing = want_depth
        bpy_world = scene.world
        sky = tuple(bpy_world.color)
        bpy_world.color = (0.0, 0.0, 0.0)  # background → id 0
        rain = self._built.rain
        if rain is not None:
            rain.hide_render = True  # labels show the objects behind the rain
        try:
            _render_still(scene, path)
        finally:
            bpy_world.color = sky
            if rain is not None:
                rain.hide_render = False
        self.render_calls += 1

    def _read_labels(self, path: str, depth_path: str | None, passes: frozenset[RenderPass], out: RenderOutput) -> None:
        instance = readback.instance_ids_from_bgr(readback.read_tga_bgr(path))
        top = int(instance.max(initial=0))
        if top >= len(self._semantic_lut):
            raise RenderError(f"label render holds id {top}, which no object has")
        if RenderPass.INSTANCE in passes:
            out.instance = instance
        if RenderPass.SEMANTIC in passes:
            out.semantic = self._semantic_lut[instance]
        if depth_path is not None:
            depth = readback.read_exr_gray(depth_path)
            depth[instance == 0] = np.inf
            out.depth = depth

    # -- many views in one call --------------------------------------------------------------
    def render_many(self, jobs: list[Job]) -> list[RenderOutput | Exception]:
        """Render every job at the current world state; one result per job, in order: its
        output, or the exception that stopped it (a failed call fails only its own group).

        RGB jobs with the same size and quality (of an engine in ``BATCH_ENGINES``) render in
        one multi-view call, label jobs with the same size (and depth asked or not) in another;
        a group of fewer than ``MIN_BATCH_VIEWS`` renders alone, as :meth:`render` does."""
        if self._spec is None:
            raise RenderError("no scene loaded: call load_scene(spec) first")
        names = [view.name for view, _, _ in jobs]
        if len(set(names)) != len(names):
            raise RenderError("a batch renders each camera once")
        outs: list[RenderOutput | Exception] = [RenderOutput(view=view) for view, _, _ in jobs]
        rgb_groups: dict[tuple, list[int]] = {}
        label_groups: dict[tuple, list[int]] = {}
        for k, (view, passes, quality) in enumerate(jobs):
            if RenderPass.RGB in passes:
                batchable = quality.engine in BATCH_ENGINES
                rgb_groups.setdefault((view.width_px, view.height_px, quality, None if batchable else k), []).append(k)
            if passes & LABEL_PASSES:
                label_groups.setdefault((view.width_px, view.height_px, RenderPass.DEPTH in passes), []).append(k)
        scene = bpy.context.scene
        for (_, _, quality, _), ks in rgb_groups.items():
            self._group(scene, jobs, ks, outs, "rgb", lambda sc, path, q=quality: self._rgb_render_call(sc, q, path),
                        lambda k, path, _d: setattr(outs[k], "rgb", self._read_rgb(path, jobs[k][0])))
        for (_, _, want_depth), ks in label_groups.items():
            self._group(scene, jobs, ks, outs, "label", lambda sc, path, d=want_depth: self._label_render_call(sc, d, path),
                        lambda k, path, depth_path: self._read_labels(path, depth_path, jobs[k][1], outs[k]), want_depth)
        return outs

    def _group(self, scene, jobs, ks: list[int], outs: list, kind: str, render_call, read, want_depth: bool = False) -> None:
        """Render the jobs ``ks`` (one size) in one call and read each view's files into its
        output. Which people are drawn coarse is decided over every job's view, so a camera's
        RGB and labels show the same mesh though other cameras share each call."""
        ks = [k for k in ks if not isinstance(outs[k], Exception)]
        if not ks:
            return
        instant_views = [view for view, _, _ in jobs]
        t0 = time.perf_counter()
        try:
            if len(ks) < MIN_BATCH_VIEWS:
                scene.camera = self._camera_for(scene, jobs[ks[0]][0])
                paths = [(self._scratch.file(f"{kind}.tga"), self._scratch.file("label_depth.exr"))]
                with self._drawn_for([jobs[ks[0]][0]], instant_views) as coarse:
                    render_call(scene, paths[0][0])
            else:
                self._multiview_on(scene, [jobs[k][0] for k in ks])
                try:
                    with self._drawn_for([jobs[k][0] for k in ks], instant_views) as coarse:
                        render_call(scene, self._scratch.file(f"{kind}.tga"))
                finally:
                    self._multiview_off(scene)
                paths = [(self._scratch.file(f"{kind}_v{i}.tga"), self._scratch.file(f"label_depth_v{i}.exr")) for i in range(len(ks))]
        except Exception as exc:
            for k in ks:
                outs[k] = exc
            return
        t1 = time.perf_counter()
        per_view_ms = (t1 - t0) * 1e3 / len(ks)
        for k, (path, depth_path) in zip(ks, paths):
            t2 = time.perf_counter()
            try:
                read(k, path, depth_path if want_depth else None)
            except Exception as exc:
                outs[k] = exc
                continue
            if kind == "label":  # what ground truth must measure for this frame's labels
                outs[k].coarse_ids = coarse
            outs[k].timings_ms[f"{kind}_render"] = per_view_ms
            outs[k].timings_ms[f"{kind}_readback"] = (time.perf_counter() - t2) * 1e3

    def _multiview_on(self, scene, views: list[CameraView]) -> None:
        """One render view per camera, each with its own slot camera placed at its view."""
        render = scene.render
        existing = {v.name for v in render.views}
        for i, view in enumerate(views):
            name = f"v{i}"
            if name not in existing:
                render.views.new(name).camera_suffix = f"_{name}"
            slot = self._batch_slots.get(name)
            if slot is None:
                wanted = f"{_BATCH_CAMERA}_{name}"
                slot = self._batch_slots[name] = camera_mapping.new_camera(scene, wanted)
                if slot.name != wanted:  # Blender finds a view's camera by this exact name
                    raise RenderError(f"Blender named the batch camera {slot.name!r}: an object {wanted!r} exists already")
            camera_mapping.place_camera(scene, slot, view)
        used = {f"v{i}" for i in range(len(views))}
        for v in render.views:
            v.use = v.name in used
        render.use_multiview = True
        render.views_format = "MULTIVIEW"
        render.image_settings.views_format = "INDIVIDUAL"
        scene.camera = self._batch_slots["v0"]
        self.batched_calls += 1

    @staticmethod
    def _multiview_off(scene) -> None:
        scene.render.use_multiview = False

    # -- measurement -----------------------------------------------------------------------
    def bare_render_ms(self, view: CameraView, quality: RenderQuality, file_format: str | None = None) -> tuple[float, str | None]:
        """Time Blender's own render call for the RGB pass, as the baseline that our full
        path is compared with. With ``file_format`` (a Blender format id such as "BMP") the
        render also writes that file; returns (ms, path or None)."""
        scene = bpy.context.scene
        scene.camera = self._camera_for(scene, view)
        engines.configure_rgb(scene, quality)
        scene.render.use_compositing = False
        settings = scene.render.image_settings
        saved_format, saved_compression = settings.file_format, settings.compression
        path = None
        try:
            if file_format is not None:
                settings.file_format = file_format
                settings.compression = 0  # PNG: store, the fairest case for a lossless file
                path = self._scratch.file("bare" + scene.render.file_extension)
                scene.render.filepath = path
            t0 = time.perf_counter()  # the culling counts: it is part of every render call now
            with self._drawn_for([view]):
                with readback.quiet_stdout():
                    bpy.ops.render.render(write_still=file_format is not None, scene=scene.name)
                return (time.perf_counter() - t0) * 1e3, path
        finally:
            settings.file_format, settings.compression = saved_format, saved_compression

    def drop_camera(self, name: str) -> None:
        """Remove the Blender camera made for ``name``: camera churn leaves no data behind."""
        bpy_obj = self._bpy_cameras.pop(name, None)
        if bpy_obj is not None:
            bpy_cam = bpy_obj.data
            bpy.data.objects.remove(bpy_obj)
            bpy.data.cameras.remove(bpy_cam)

    def set_culling(self, on: bool, level_of_detail: bool = True) -> None:
        """Off: every entity is given to Blender at full detail in every call (benchmarks measure
        what culling saves). ``level_of_detail``: far people drawn by their stand-in (the
        default; PeoplePool.level_of_detail)."""
        self._pool.culling = on
        self._pool.people.level_of_detail = level_of_detail

    def blender_data_blocks(self) -> dict[str, int]:
        """How many objects, cameras, meshes and materials Blender holds (churn checks)."""
        return {"objects": len(bpy.data.objects), "cameras": len(bpy.data.cameras), "meshes": len(bpy.data.meshes),
                "materials": len(bpy.data.materials)}

    def visible_mesh_objects(self) -> int:
        """How many mesh objects a render draws now (the main cost on the CPU)."""
        return sum(1 for o in bpy.data.objects if o.type == "MESH" and not o.hide_render)

    def close(self) -> None:
        self._scratch.remove()
        self._spec = None

    def __enter__(self) -> "BlenderRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
