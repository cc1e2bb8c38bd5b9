"""BlenderRenderer: renders one camera view at a time to numpy arrays, passes on request."""

from __future__ import annotations

import logging
import time

import bpy
import numpy as np

from mss_client.semantics import CLASS_BY_NAME
from mss_server.blender import camera_mapping, engines, readback, scene_build
from mss_server.blender.entities import EntityPool
from mss_server.renderer import LABEL_PASSES, CameraView, RenderError, RenderOutput, RenderPass, RenderQuality
from mss_server.world import WorldState
from scenes.spec import SceneSpec

log = logging.getLogger(__name__)


def _render_still(scene: bpy.types.Scene, path: str) -> None:
    scene.render.filepath = path
    with readback.quiet_stdout():
        result = bpy.ops.render.render(write_still=True, scene=scene.name)
    if "FINISHED" not in result:
        raise RenderError(f"Blender's render call returned {result} for {path}")


class BlenderRenderer:
    """Owns bpy for this process. Call from the main thread only."""

    def __init__(self) -> None:
        self._scratch = readback.ScratchDir()
        self._spec: SceneSpec | None = None
        self._bpy_cameras: dict[str, bpy.types.Object] = {}
        self._pool: EntityPool | None = None
        self._built: scene_build.BuiltScene | None = None
        self._semantic_lut = np.zeros(1, dtype=np.uint8)
        self._depth_output = None  # the compositor's File Output node
        self.render_calls = 0  # Blender render calls made (tests check that unasked passes cost none)

    # -- scene -----------------------------------------------------------------------------
    def load_scene(self, spec: SceneSpec) -> None:
        t0 = time.perf_counter()
        if spec.blend is not None:
            self._built = self._open_blend(spec)
        else:
            self._built = scene_build.build_scene(spec)
        self._pool = EntityPool(self._built.scene, self._built.library, spec.lighting.night)
        for template in spec.templates:
            self._pool.add_model(template.name, template.parts, template.joints)
        for entity in spec.entities:
            if entity.template is None:
                self._pool.add_model(entity.name, entity.parts, [])
        self._spec = spec
        self._bpy_cameras = {}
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
        return scene_build.BuiltScene(scene, scene_build.Library(), None, None)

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
        if RenderPass.RGB in passes:
            self._render_rgb(scene, quality, out)
        if passes & LABEL_PASSES:
            self._render_labels(scene, passes, out)
        return out

    def _render_rgb(self, scene, quality: RenderQuality, out: RenderOutput) -> None:
        engines.configure_rgb(scene, quality)
        scene.render.use_compositing = False
        path = self._scratch.file("rgb.tga")
        t0 = time.perf_counter()
        _render_still(scene, path)
        t1 = time.perf_counter()
        out.rgb = readback.read_tga_rgb(path)
        self.render_calls += 1
        out.timings_ms["rgb_render"] = (t1 - t0) * 1e3
        out.timings_ms["rgb_readback"] = (time.perf_counter() - t1) * 1e3

    def _render_labels(self, scene, passes: frozenset[RenderPass], out: RenderOutput) -> None:
        engines.configure_labels(scene)
        want_depth = RenderPass.DEPTH in passes
        scene.render.use_compositing = want_depth
        bpy_world = scene.world
        sky = tuple(bpy_world.color)
        bpy_world.color = (0.0, 0.0, 0.0)  # background → id 0
        rain = self._built.rain
        if rain is not None:
            rain.hide_render = True  # labels show the objects behind the rain
        path = self._scratch.file("label.tga")
        t0 = time.perf_counter()
        try:
            _render_still(scene, path)
        finally:
            bpy_world.color = sky
            if rain is not None:
                rain.hide_render = False
        t1 = time.perf_counter()
        self.render_calls += 1
        instance = readback.instance_ids_from_bgr(readback.read_tga_bgr(path))
        if int(instance.max(initial=0)) >= len(self._semantic_lut):
            raise RenderError(f"label render holds id {int(instance.max())}, which no object has")
        if RenderPass.INSTANCE in passes:
            out.instance = instance
        if RenderPass.SEMANTIC in passes:
            out.semantic = self._semantic_lut[instance]
        if want_depth:
            depth = readback.read_exr_gray(self._scratch.file("label_depth.exr"))
            depth[instance == 0] = np.inf
            out.depth = depth
        out.timings_ms["label_render"] = (t1 - t0) * 1e3
        out.timings_ms["label_readback"] = (time.perf_counter() - t1) * 1e3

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
            t0 = time.perf_counter()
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
