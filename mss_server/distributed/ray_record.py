"""``mss record --ray``: a dataset of a recorded world rendered by Ray actors (docs/scale_out.md).

The single-process ``mss record`` drives a server on demand: every request steps the world
to the earliest instant a streaming camera is due and renders the cameras due then. Here
the same thing happens, split over time and cameras:

1. **The schedule, without Blender.** The driver runs the server's own :class:`Service`
   in-process, on demand, with a renderer that draws nothing, and drives it with the
   requests ``mss record`` sends (cameras created from the rig, passes, streaming and
   ground truth set, ``request_frame`` until every camera has its frames, each camera
   stopped once it has them). That records the world (unless ``replay_world`` is given)
   and yields every stepped instant's world events.
2. **Tasks.** (camera, frame range) chunks. A Ray actor owns one Blender renderer with the
   scene loaded once; for a task it builds a fresh service on the world replay and replays
   the same requests from t = 0, rendering (with ground truth and the sensor stage) only
   the task's frames. Every other frame costs the world replay and the header only, so
   ticks, sequence numbers, events and camera motion are exactly those of the single
   process, and a replayed instant is bit for bit the recorded one.
3. **Writing.** The driver decodes each frame the way the client decodes the wire, and
   feeds :class:`mss_client.dataset.DatasetWriter` in frame order per camera: the same
   files as ``mss record`` against ``mss serve --mode on_demand --replay-world FILE``.

Fault tolerance: actors restart and Ray retries their tasks (``max_restarts`` and
``max_task_retries`` unlimited); a task's frames reach the driver together and are written
once, in order, so a dead actor loses no frame and duplicates none. A frame counts once its
line is in frames.jsonl (the resume rule of ``mss record``): Ctrl-C stops, the same command
continues from the frames on disk, and the frames are those an uninterrupted run writes.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, TextIO

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mss_client import protocol as p
from mss_client.dataset import DEFAULT_DEPTH_SCALE_M, WORLD_EVENTS_FILE, DatasetWriter
from mss_client.decoding import decode_frame
from mss_client.errors import InvalidArgument
from mss_server.renderer import PRESETS, RenderOutput, RenderPass, RenderQuality

INSTALL_HINT = "mss record --ray needs Ray: pip install 'mss[ray]'"
WORLD_FILE = "world.jsonl.gz"  # the world recording kept in the dataset when none was given
CLIENT = "mss-record"  # the client name the in-process services hear


class RayMissing(ImportError):
    """``mss record --ray`` without the ray extra installed."""


def import_ray():
    try:
        import ray
    except ImportError as exc:
        raise RayMissing(INSTALL_HINT) from exc
    return ray


class RecordJob(BaseModel):
    """What every actor needs to replay the recording's requests (sent to each once)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    scene: str
    world_path: str
    cameras: list[str] = Field(default_factory=list)  # existing cameras (scene cameras)
    rig: list[p.CameraSpec] = Field(default_factory=list)  # cameras to create first
    frames: int = Field(ge=1)
    passes: list[str]
    quality: RenderQuality = Field(default_factory=lambda: PRESETS["standard"])

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.rig] if self.rig else list(self.cameras)


def _blank(view, passes) -> RenderOutput:
    """A frame nobody will see: the right shapes, no Blender."""
    h, w = view.height_px, view.width_px
    out = RenderOutput(view=view)
    for ps in passes:
        ps = RenderPass(ps)
        if ps is RenderPass.RGB:
            out.rgb = np.zeros((h, w, 3), np.uint8)
        elif ps is RenderPass.SEMANTIC:
            out.semantic = np.zeros((h, w), np.uint8)
        elif ps is RenderPass.INSTANCE:
            out.instance = np.zeros((h, w), np.uint32)
        else:
            out.depth = np.full((h, w), np.inf, np.float32)
    return out


class _SelectiveRenderer:
    """Renders the views ``wanted`` names (a camera, or its lens faces ``camera~face``) with
    the real renderer and blanks the others; poses Blender only before a real render."""

    def __init__(self, inner, wanted: Callable[[str], bool]) -> None:
        self.inner, self.wanted = inner, wanted
        self._state = self._posed = None
        self.render_s = 0.0
        self.renders = 0

    def load_scene(self, spec) -> None:  # the actor loaded it once
        pass

    def set_world_state(self, state) -> None:
        self._state = state

    def render(self, view, passes, quality) -> RenderOutput:
        if self.inner is None or not self.wanted(view.name.split("~")[0]):
            return _blank(view, passes)
        t0 = time.perf_counter()
        if self._posed is not self._state:
            self.inner.set_world_state(self._state)
            self._posed = self._state
        out = self.inner.render(view, passes, quality)
        self.render_s += time.perf_counter() - t0
        self.renders += 1
        return out

    def drop_camera(self, name: str) -> None:
        if self.inner is not None:
            self.inner.drop_camera(name)

    def close(self) -> None:
        pass


class _Sink:
    """Counts every camera's frames; encodes the wanted ones as the server's publisher does."""

    def __init__(self, wanted: Callable[[str], bool]) -> None:
        self.wanted = wanted
        self.count: dict[str, int] = {}
        self.frames: list[tuple[str, int, str, list[bytes]]] = []  # camera, index, header JSON, pass parts

    def submit(self, header, out, params, block: bool = False) -> None:
        from mss_server.frames import encode_frame

        k = self.count.get(header.camera, 0)
        if self.wanted(header.camera):
            h, parts = encode_frame(header, out, params)
            self.frames.append((header.camera, k, h.model_dump_json(), [bytes(x) for x in parts]))
        self.count[header.camera] = k + 1

    def get(self, camera, seq):
        return None

    def drop(self, camera) -> None:
        pass


class Session:
    """One in-process service on demand, driven with the requests of ``mss record``
    (mss_client/record.py): rig cameras created, passes/streaming/ground truth set, then one
    :meth:`step` per ``request_frame``, each camera stopped once it has ``job.frames``."""

    def __init__(self, spec, job: RecordJob, renderer=None, task: tuple[str, int, int] | None = None,
                 record_world: str | None = None) -> None:
        from mss_server.service import Service, ServiceSettings

        self.job, self.task = job, task
        self.sink = _Sink(self.wanted)
        self.renderer = _SelectiveRenderer(renderer, self.wanted)
        settings = ServiceSettings(mode="on_demand", quality=job.quality, record_world=record_world,
                                   replay_world=None if record_world else job.world_path)
        self.svc = Service(spec, self.renderer, self.sink, settings, 0.0)
        sensor = self.svc.sensor
        objects, finish = sensor.objects, sensor.finish
        # Ground truth and the sensor stage only for frames that are kept (nothing they do
        # carries from one frame to the next: see mss_server/sensor).
        sensor.objects = lambda gt, view, params, state, out: objects(gt, view, params, state, out) if self.wanted(view.name) else []
        sensor.finish = (lambda camera, view, outs, state, tick, renderer, quality, passes:
                         finish(camera, view, outs, state, tick, renderer, quality, passes) if self.wanted(camera.name)
                         else _blank(view, passes))
        self._id = 0
        try:
            for cam in job.rig:
                self._call(p.CreateCamera(id=0, camera=cam))
            for name in job.names:
                self._call(p.GetCamera(id=0, name=name))
            for name in job.names:
                self._call(p.SetCamera(id=0, name=name, changes=p.CameraChanges(passes=job.passes, streaming=True, ground_truth=True)))
        except BaseException:
            self.svc.close()
            raise
        self.fps = {name: self.svc.cameras[name].params.fps for name in job.names}
        self._stopped: set[str] = set()

    def wanted(self, camera: str) -> bool:
        if self.task is None:
            return False
        name, start, end = self.task
        return camera == name and start <= self.sink.count.get(camera, 0) < end

    def _call(self, request):
        self._id += 1
        request = request.model_copy(update={"id": self._id})
        reply = self.svc.handle(CLIENT, request.model_dump_json().encode(), 0.0, save_state=False)[0].reply
        if isinstance(reply, p.ErrorReply):
            raise InvalidArgument(f"{type(request).__name__}: {reply.code}: {reply.message}", field="cameras")
        return reply

    def done(self) -> bool:
        return all(self.sink.count.get(n, 0) >= self.job.frames for n in self.job.names)

    def step(self) -> p.FrameDone:
        done = self._call(p.RequestFrame(id=0))
        for name in self.job.names:
            if name not in self._stopped and self.sink.count.get(name, 0) >= self.job.frames:
                self._call(p.SetCamera(id=0, name=name, changes=p.CameraChanges(streaming=False)))
                self._stopped.add(name)
        return done

    def close(self) -> None:
        self.svc.close()


def schedule(spec, job: RecordJob, record_world: str | None = None) -> tuple[dict[str, float], list[tuple[int, float, list]]]:
    """The dry run: the cameras' fps and every stepped instant's (tick, time, world events);
    with ``record_world`` the world is simulated and recorded there."""
    session = Session(spec, job, record_world=record_world)
    steps = []
    try:
        while not session.done():
            done = session.step()
            steps.append((done.tick, done.sim_time_s, [e.model_dump(mode="json") if hasattr(e, "model_dump") else e for e in done.events]))
    finally:
        session.close()
    return session.fps, steps


class RenderActor:
    """A Ray actor: one Blender renderer, the scene built once, any number of tasks."""

    def __init__(self, job_json: str, cores: list[int] | None = None, world: bytes | None = None, threads: int | None = None) -> None:
        if cores:  # single-core actors: pin the process (Blender's thread pool then shares those cores)
            os.sched_setaffinity(0, set(cores))
        from mss_server.blender import BlenderRenderer
        from mss_server.render_job import load_scene_or_blend

        self.job = RecordJob.model_validate_json(job_json)
        if world is not None:  # the driver's world recording, on this node's disk (no shared file system needed)
            import tempfile

            fd, path = tempfile.mkstemp(prefix="mss-world-", suffix=".jsonl.gz")
            with os.fdopen(fd, "wb") as f:
                f.write(world)
            import atexit

            atexit.register(os.unlink, path)
            self.job = self.job.model_copy(update={"world_path": path})
        t0 = time.perf_counter()
        self.spec = load_scene_or_blend(self.job.scene)
        # Blender's threads: the CPUs Ray gave this actor, not every thread of the node.
        self.renderer = BlenderRenderer(threads=len(cores) if cores else threads)
        self.renderer.load_scene(self.spec)
        self.load_s = time.perf_counter() - t0
        import ray

        self.node = ray.util.get_node_ip_address()

    def pid(self) -> int:
        return os.getpid()

    def run(self, camera: str, start: int, end: int) -> dict:
        """Frames ``start`` … ``end - 1`` of ``camera``. The world is replayed from t = 0 for a
        task, unless it continues this actor's last one (the driver hands an actor the next
        range of its camera when there is one): then its session just goes on."""
        t0 = time.perf_counter()
        session = getattr(self, "session", None)
        if session is None or session.task[0] != camera or session.sink.count.get(camera, 0) != start:
            if session is not None:
                session.close()
            self.session = session = None
            session = Session(self.spec, self.job, self.renderer, task=(camera, start, end))
        session.task = (camera, start, end)
        session.sink.frames = []
        session.renderer.render_s = 0.0
        try:
            while session.sink.count.get(camera, 0) < end:
                session.step()
        except BaseException:
            session.close()
            raise
        self.session = session if not session.done() else None
        if self.session is None:
            session.close()
        busy = time.perf_counter() - t0
        return {"camera": camera, "start": start, "frames": session.sink.frames, "node": self.node, "busy_s": busy,
                "render_s": session.renderer.render_s, "pid": os.getpid()}


@dataclass
class NodeStats:
    frames: int = 0
    tasks: int = 0
    busy_s: float = 0.0
    render_s: float = 0.0
    actors: set = field(default_factory=set)


def _write(writer: DatasetWriter, batch: list, previous, written: list) -> None:
    """One task's frames of one camera, after the camera's previous batch."""
    if previous is not None:
        previous.result()
    for name, index, header_json, parts in batch:
        if index != writer.frames[name]:
            raise RuntimeError(f"a task of {name} returned frame {index}, expected {writer.frames[name]}")
        writer.add(decode_frame(p.FrameHeader.model_validate_json(header_json), parts))
        written[0] += 1


def _tasks(remaining_from: dict[str, int], frames: int, chunk: int) -> list[tuple[str, int, int]]:
    tasks = [(cam, k, min(k + chunk, frames)) for cam, first in remaining_from.items() for k in range(first, frames, chunk)]
    return sorted(tasks, key=lambda t: (t[1], t[0]))  # early frames first: the in-order writer's buffer stays small


def _node_actors(ray, actors_per_node: int) -> list[tuple[str, int, list[int] | None]]:
    """(node id, CPUs per actor, cores to pin or None) for each actor to start."""
    plan = []
    for node in ray.nodes():
        if not node.get("Alive"):
            continue
        cpus = int(node.get("Resources", {}).get("CPU", 0))
        if cpus < 1:
            continue
        per = max(1, cpus // actors_per_node)
        for i in range(min(actors_per_node, cpus)):
            cores = list(range(i * per, (i + 1) * per)) if actors_per_node > 1 else None
            plan.append((node["NodeID"], per, cores))
    return plan


def record_on_ray(out: str | Path, frames: int, scene: str, cameras: list[str] | None = None, rig: str | Path | None = None,
                  passes: list[str] | None = None, depth_format: str = "exr", depth_scale_m: float = DEFAULT_DEPTH_SCALE_M,
                  reid: dict | bool | None = None, quality: RenderQuality | None = None, replay_world: str | None = None,
                  record_world: str | None = None, address: str | None = None, actors_per_node: int = 1,
                  chunk_frames: int | None = None, progress: TextIO | None = sys.stderr,
                  on_result: Callable[[dict, list], None] | None = None) -> dict:
    """Record like :func:`mss_client.record.record` does against ``mss serve --mode on_demand
    --replay-world FILE`` (see the module text); returns the ground-truth counts."""
    ray = import_ray()
    from mss_client.record import Progress, checked_arguments
    from mss_server.render_job import load_scene_or_blend
    from mss_server.world.recording import read_header

    passes = checked_arguments(frames, passes, depth_format)
    if actors_per_node < 1:
        raise InvalidArgument(f"actors per node must be at least 1, got {actors_per_node}", field="actors_per_node")
    specs = []
    if rig is not None:
        from mss_client.rig import load_rig

        specs = load_rig(rig)
    if not specs and not cameras:
        raise InvalidArgument("no cameras to record: give --cameras or --rig", field="cameras")
    out = Path(out)
    created = not out.exists()
    spec = load_scene_or_blend(scene)
    quality = quality or PRESETS["standard"]  # as mss serve's default
    kept_world = out / WORLD_FILE
    world = Path(replay_world) if replay_world else Path(record_world) if record_world else kept_world
    job = RecordJob(scene=scene, world_path=str(world), cameras=list(cameras or []), rig=specs, frames=frames, passes=passes,
                    quality=quality)
    if world.is_file():
        if read_header(world).get("scene") != spec.name:
            raise InvalidArgument(f"{world} is a recording of another scene than {spec.name!r}", field="replay_world")
        fps, steps = schedule(spec, job)
    else:
        if replay_world:
            raise InvalidArgument(f"no world recording at {world}", field="replay_world")
        part = world.with_name(f".{world.name}.part") if world != kept_world else out.with_name(f".{out.name}.{WORLD_FILE}.part")
        part.unlink(missing_ok=True)
        fps, steps = schedule(spec, job, record_world=str(part))  # unknown cameras fail here, before any file
        world.parent.mkdir(parents=True, exist_ok=True)
        os.replace(part, world)
    started_ray = not ray.is_initialized()
    writer = bar = writing = None
    saved_handlers: dict = {}
    actors: list = []
    stats: dict[str, NodeStats] = {}
    t_run = time.monotonic()
    try:
        writer = DatasetWriter(out, job.names, passes, depth_format, scene=spec.name, fps=fps, depth_scale_m=depth_scale_m, reid=reid)
        (out / WORLD_EVENTS_FILE).unlink(missing_ok=True)  # the whole schedule's, rewritten: a resume adds none twice
        for tick, t_s, events in steps:
            writer.add_world_events(tick, t_s, events)
        first = dict(writer.frames)
        todo = {cam: first[cam] for cam in job.names if first[cam] < frames}
        if started_ray:
            # ray.init installs its own SIGTERM handler (sys.exit); the caller's come back at shutdown.
            saved_handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
            ray.init(address=address, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
        plan = _node_actors(ray, actors_per_node)
        if not plan:
            raise RuntimeError("the Ray cluster has no node with a CPU")
        chunk = chunk_frames or max(1, min(100, math.ceil(sum(frames - k for k in todo.values()) / (4 * len(plan)))))
        queue = _tasks(todo, frames, chunk)
        total = sum(frames - k for k in todo.values())
        if progress is not None and total:
            bar = Progress(total, progress)
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        Actor = ray.remote(max_restarts=-1, max_task_retries=-1)(RenderActor)
        job_json = job.model_dump_json()
        world_ref = ray.put(world.read_bytes())
        actors = [Actor.options(num_cpus=cpus, scheduling_strategy=NodeAffinitySchedulingStrategy(node, soft=True)).remote(job_json, cores, world_ref, max(1, int(cpus)))
                  for node, cpus, cores in plan]
        inflight: dict = {}
        ready: dict[str, dict[int, list]] = {cam: {} for cam in job.names}

        last: dict = {}  # actor → its last task: the next range of the same camera goes to it when there is one

        def submit(actor) -> None:
            if queue:
                prev = last.get(actor)
                follow = [i for i, t in enumerate(queue) if prev is not None and t[0] == prev[0] and t[1] == prev[2]]
                task = queue.pop(follow[0] if follow else 0)
                last[actor] = task
                inflight[actor.run.remote(*task)] = (actor, task)

        for actor in actors:  # two each: one rendering, the next already there
            submit(actor)
            submit(actor)
        # Decoding and writing (PNG encoding, fsync) in threads, one camera's frames in order:
        # the driver writes every frame of the cluster (0.2 s for a VGA frame's four passes).
        writing = ThreadPoolExecutor(max_workers=max(1, min(len(job.names), os.cpu_count() or 1, 8)), thread_name_prefix="mss-write")
        queued = dict(writer.frames)  # per camera: the next frame handed to the writing threads
        chain: dict = {}  # per camera: its last write
        written = [0]
        while inflight:
            finished, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
            seen = {}
            for ref in finished:
                actor, task = inflight.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayActorError:  # gone for good (its node left): the others take its tasks
                    queue.insert(0, task)
                    if actor in actors:
                        actors.remove(actor)
                    if not actors:
                        raise
                    submit(min(actors, key=lambda a: sum(1 for x, _ in inflight.values() if x is a)))
                    continue
                seen[ref] = (actor, result)
                s = stats.setdefault(result["node"], NodeStats())
                s.frames += len(result["frames"])
                s.tasks += 1
                s.busy_s += result["busy_s"]
                s.render_s += result["render_s"]
                s.actors.add(result["pid"])
                ready[result["camera"]][result["start"]] = result["frames"]
                cam = result["camera"]
                while queued[cam] in ready[cam]:  # in order per camera: each frame once
                    batch = ready[cam].pop(queued[cam])
                    queued[cam] += len(batch)
                    chain[cam] = writing.submit(_write, writer, batch, chain.get(cam), written)
            for future in chain.values():
                if future.done() and future.exception() is not None:
                    raise future.exception()
            if bar is not None:
                bar.update(written[0])
            for actor, result in seen.values():
                if on_result is not None:
                    on_result(result, actors)
                submit(actor)
        for future in chain.values():
            future.result()
        if bar is not None:
            bar.update(written[0])
    except BaseException:
        if writing is not None:
            writing.shutdown(wait=True, cancel_futures=False)  # the frames handed over are written first
        if created and out.exists() and (writer is None or not any(writer.frames.values())):
            shutil.rmtree(out, ignore_errors=True)
            writer = None
        raise
    finally:
        if writing is not None:
            writing.shutdown(wait=True, cancel_futures=False)  # frames being written complete (Ctrl-C too)
        if bar is not None:
            bar.close()
        try:
            if writer is not None:
                wall = time.monotonic() - t_run
                writer.manifest["runs"][-1]["ray"] = {
                    "address": address or "local", "actors_per_node": actors_per_node, "wall_s": round(wall, 3),
                    "nodes": {node: {"frames": s.frames, "tasks": s.tasks, "actors": len(s.actors), "frames_per_s": round(s.frames / wall, 3) if wall else None,
                                     "busy_s": round(s.busy_s, 3), "render_s": round(s.render_s, 3),
                                     "overhead_s_per_task": round((s.busy_s - s.render_s) / s.tasks, 4) if s.tasks else None}
                              for node, s in stats.items()}}
        finally:
            counts = writer.finish() if writer is not None else None
            for actor in actors:  # Ctrl-C or an error: their tasks stop too
                ray.kill(actor)
            if started_ray and ray.is_initialized():
                ray.shutdown()
            if threading.current_thread() is threading.main_thread():  # only there can handlers be set
                for sig, handler in saved_handlers.items():
                    if handler is not None:
                        signal.signal(sig, handler)
    return counts
