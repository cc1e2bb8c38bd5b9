"""The service: a pure function of (state, message) → replies. No sockets, no threads.

The server's I/O loop feeds it raw request bytes and the wall clock; it answers with
:class:`Outgoing` replies addressed to clients, and submits rendered frames to a sink.
Tests drive it directly with a fake renderer.

Clock: one world clock. A camera at f fps captures at simulation times k/f; all cameras
due at the same instant render the same world state (one tick). In continuous mode
simulation time follows wall time × real-time factor, and capture instants that rendering
could not keep up with are skipped and counted per camera. On demand the world waits: it
advances to the next capture instant when every on-demand client has asked (a barrier);
a client silent for longer than the lease leaves the barrier.
"""

from __future__ import annotations

import copy
import hashlib
from collections import OrderedDict
import json
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Protocol

from pydantic import ValidationError

from mss_client import protocol as p
from mss_client.semantics import CLASSES
from mss_server import persistence
from mss_server.access import AccessPolicy
from mss_server.cameras import Camera, CameraError
from mss_server.ground_truth import GroundTruth
from mss_server.map_render import render_map
from mss_server.renderer import PRESETS, Renderer, RenderOutput, RenderPass, RenderQuality
from mss_server.sensor import SensorStage
from mss_server.world import WorldState
from mss_server.world.recording import open_world
from scenes.spec import SceneSpec

log = logging.getLogger(__name__)
_EPS_S = 1e-9
RESEND_CACHE_SIZE = 32  # answers kept per client for resends: a pipelining client may have this many in flight
_STATE_RETRY_S = 1.0  # a failed state write is retried this often (and after every change)
_MOTION_SAVE_S = 0.5  # simulation seconds between state writes while a PTZ head turns
# Requests after which the state file is rewritten (when the server has one).
_CHANGES_STATE = frozenset({"create_camera", "delete_camera", "set_camera", "move_camera", "rotate_camera", "zoom_camera",
                            "save_preset", "goto_preset", "set_mode", "goodbye"})


class Outgoing(NamedTuple):
    client: str
    reply: p.Reply
    parts: list = []


class FrameSink(Protocol):
    def submit(self, header: p.FrameHeader, out: RenderOutput, params: p.CameraParams, block: bool = False) -> None:
        """Encode, buffer and publish a frame (the server does it off the bpy thread)."""

    def get(self, camera: str, seq: int | None):
        """(header, parts) from the camera's buffer, or None."""

    def drop(self, camera: str) -> None:
        """Forget a deleted camera's buffer."""


@dataclass
class ServiceSettings:
    publish_endpoint: str = ""
    mode: p.Mode = "continuous"
    real_time_factor: float = 1.0
    lease_timeout_s: float = 10.0
    quality: RenderQuality = field(default_factory=lambda: PRESETS["standard"])  # as mss serve: Workbench, FXAA
    server_version: str = "0"
    access: AccessPolicy = field(default_factory=AccessPolicy)  # ownership and per-client quotas
    state_path: str | None = None  # where the camera registry and settings persist (mss_server/persistence.py)
    state_fsync: bool = False  # fsync each state write: survives power loss, not only a killed process
    record_world: str | None = None  # write every world state here (mss_server/world/recording.py)
    replay_world: str | None = None  # serve the world from this recording instead of simulating it
    record_step_s: float = 1.0 / 30.0  # the recording's grid between rendered instants


@dataclass
class _Client:
    name: str
    last_seen_s: float
    in_barrier: bool = False
    pending_id: int | None = None  # an on-demand request not yet answered
    pending_digest: int | None = None
    request_digest: int | None = None  # of the request being handled


class Service:
    def __init__(self, spec: SceneSpec, renderer: Renderer, sink: FrameSink, settings: ServiceSettings, now_s: float,
                 wall_clock: Callable[[], float] = time.time) -> None:
        self.spec = spec
        self.renderer = renderer
        self.sink = sink
        self.settings = settings
        self.wall_clock = wall_clock
        self.world = open_world(spec, settings.record_world, settings.replay_world, settings.record_step_s)
        self.tick = 0
        self.sim_time_s = 0.0
        self.state: WorldState = self.world.state_at(0, 0.0)
        self.mode: p.Mode = settings.mode
        self.real_time_factor = settings.real_time_factor
        self._anchor = (now_s, 0.0)  # (wall, sim) where continuous time was last re-based
        self.cameras: dict[str, Camera] = {c.name: Camera.from_scene_camera(c, spec, 0.0) for c in spec.cameras}
        self.clients: dict[str, _Client] = {}
        # Per client: (request id, digest of the request's bytes, the reply) of its last answer,
        # so a resent request (same id, same bytes) is answered again without acting twice.
        self._last_reply: dict[str, tuple[int, int, Outgoing]] = {}
        # And its last RESEND_CACHE_SIZE answers by request id (digest, reply): a client that
        # pipelines requests and resends any of them is answered again, never acted on twice.
        self._recent: dict[str, OrderedDict[int, tuple[int, Outgoing]]] = {}
        self._last_instant_s: float | None = None  # the last simulation instant rendered
        self.renderer.set_world_state(self.state)
        self.ground_truth = GroundTruth(spec)
        self.sensor = SensorStage()  # lens, motion blur, noise and exposure (mss_server/sensor)
        self._store = persistence.StateStore(settings.state_path, settings.state_fsync) if settings.state_path else None
        self._state_dirty = False
        self.state_error: str | None = None  # why the last state write failed (retried until one succeeds)
        self._state_retry_s = 0.0
        self._motion_saved_s = 0.0  # simulation time of the last write for a PTZ head in motion
        try:
            saved = self._store.load() if self._store is not None else None
            if saved is not None:
                persistence.restore(self, saved)
            if self._store is not None:  # refuse to start on a file no write would reach
                self._store.check_writable(persistence.snapshot(self))
        except BaseException:  # a state file of another scene, say: stop the simulators we started
            self.world.close()
            raise
        if saved is not None:
            log.info("restored %d cameras and %s mode from %s", len(saved["cameras"]), self.mode, self._store.path)
            # Their clients count as seen now: one that never comes back is forgotten after the
            # usual silence, its cached reply with it, and its cameras become orphans.
            owners = {c.owner for c in self.cameras.values() if c.kind == "user" and c.owner is not None}
            for client in owners | set(self._last_reply):
                self.clients.setdefault(client, _Client(name="", last_seen_s=now_s))

    # -- entry points --------------------------------------------------------------------------
    def handle(self, client: str, raw: bytes, now_s: float, save_state: bool = True) -> list[Outgoing]:
        """Answer one request. Never raises: every request gets exactly one reply (an
        on-demand frame request gets it when its frame is published). With ``save_state``
        False a change is written to the state file only by the next :meth:`save_state` (the
        server writes once per batch of requests, before sending their answers)."""
        request_id = _best_effort_id(raw)
        try:
            return self._handle(client, raw, request_id, now_s)
        except Exception as exc:  # a bug of ours: report it, keep serving
            log.exception("internal error handling a request from %s", client)
            return [Outgoing(client, p.ErrorReply(id=request_id, code="internal", message=f"{type(exc).__name__}: {exc}"))]
        finally:
            if save_state:
                self.save_state()

    def save_state(self) -> None:
        """Write the state file if a request changed something since the last write."""
        if self._state_dirty and self._store is not None:
            self._state_dirty = False
            try:
                self._store.save(persistence.snapshot(self))
            except Exception as exc:  # the change stands; say so, and the next change or poll tries again
                self._state_dirty = True
                error = f"could not write the state file {self._store.path}: {type(exc).__name__}: {exc}"[:500]
                if self.state_error is None:
                    log.error("%s (changes are kept in memory and the write is retried)", error)
                    self._notify({"type": "state_write_failed", "path": str(self._store.path), "message": error})
                self.state_error = error
                return
            if self.state_error is not None:
                log.warning("the state file %s is written again", self._store.path)
                self._notify({"type": "state_write_recovered", "path": str(self._store.path)})
                self.state_error = None

    def _notify(self, event: dict) -> None:
        """A notice to every subscriber of ``server/``."""
        announce = getattr(self.sink, "announce", None)
        if announce is not None:
            announce(json.dumps(event).encode(), block=False)

    def _handle(self, client: str, raw: bytes, request_id: int | None, now_s: float) -> list[Outgoing]:
        try:
            request = p.REQUEST_ADAPTER.validate_json(raw)
        except ValidationError as exc:
            details = _details(exc)
            version_error = any(list(d.get("loc") or [None])[-1] == "v" for d in details)
            code = "unsupported_version" if version_error else "bad_request"
            message = (
                f"this server speaks protocol version {p.PROTOCOL_VERSION}" if version_error else _summarize(details)
            )
            return [Outgoing(client, p.ErrorReply(id=request_id, code=code, message=message, details=details))]
        state = self.clients.get(client)
        if state is None:
            state = self.clients[client] = _Client(name="", last_seen_s=now_s)
        state.last_seen_s = now_s
        digest = _digest(raw)
        cached = self._cached_reply(client, request.id, digest)
        if cached is not None:
            return [cached]  # a resend (the client timed out and retried): same answer
        if state.pending_id == request.id:
            if state.pending_digest == digest:
                return []  # a resend of the frame request still waiting on the barrier
            return [Outgoing(client, p.ErrorReply(id=request.id, code="bad_request",
                                                  message=f"request id {request.id} belongs to a frame request still waiting; use a new id"))]
        state.request_digest = digest
        try:
            out = getattr(self, f"_on_{request.type}")(client, request, now_s)
        except CameraError as exc:
            out = [Outgoing(client, p.ErrorReply(id=request.id, code=exc.code, message=exc.message))]
        except ValidationError as exc:
            details = _details(exc)
            out = [Outgoing(client, p.ErrorReply(id=request.id, code="bad_request", message=_summarize(details), details=details))]
        except Exception as exc:  # a bug of ours: report it, keep serving
            log.exception("internal error on %s", request.type)
            out = [Outgoing(client, p.ErrorReply(id=request.id, code="internal", message=f"{type(exc).__name__}: {exc}"))]
        for o in out:
            # Only this request's own answer (barrier answers to others are kept by _try_barrier);
            # frames fetched from a buffer are not cached: a resend reads the buffer again.
            if o.client == client and o.reply.id == request.id and client in self.clients and not isinstance(o.reply, p.FrameReply):
                self._remember(client, request.id, digest, o)
        # After the cache: the state file keeps this answer, so a resend to a restarted server
        # (the reply was lost in the crash) is answered again, not carried out twice.
        if request.type in _CHANGES_STATE and self._store is not None and not any(
                o.client == client and o.reply.id == request.id and isinstance(o.reply, p.ErrorReply) for o in out):
            self._state_dirty = True
        return out

    def _remember(self, client: str, request_id: int, digest: int, o: Outgoing) -> None:
        self._last_reply[client] = (request_id, digest, o)
        recent = self._recent.setdefault(client, OrderedDict())
        recent[request_id] = (digest, o)
        recent.move_to_end(request_id)
        while len(recent) > RESEND_CACHE_SIZE:
            recent.popitem(last=False)

    def _cached_reply(self, client: str, request_id: int, digest: int) -> Outgoing | None:
        """The answer already given to this request (same id, same bytes), if still kept."""
        hit = self._recent.get(client, {}).get(request_id)
        if hit is not None and hit[0] == digest:
            return hit[1]
        last = self._last_reply.get(client)  # also restored from the state file
        return last[2] if last is not None and last[:2] == (request_id, digest) else None

    def _include_now(self) -> bool:
        """Whether the current simulation instant can still be captured (not rendered yet)."""
        return self._last_instant_s is None or abs(self._last_instant_s - self.sim_time_s) > _EPS_S

    def poll(self, now_s: float) -> list[Outgoing]:
        """Do what time says is due: expire leases; in continuous mode render the earliest
        due instant (the server calls this in its loop)."""
        out = self._expire_leases(now_s)
        if self.mode == "continuous":
            target = self._continuous_sim_time(now_s)
            self._skip_missed(target)
            due_at = self._earliest_due()
            try:
                if due_at is not None and due_at <= target + _EPS_S:
                    self._render_instant(due_at)
                elif target > self.sim_time_s:
                    self._advance_to(target)
            except Exception:  # the world failed (e.g. the traffic simulator): report, keep serving
                log.exception("stepping the world to %.3f s failed", target)
                if due_at is not None:  # that instant is lost: count it and move on, do not spin on it
                    for cam in self.cameras.values():
                        if cam.is_due(due_at):
                            cam.capture_index += 1
                            cam.dropped += 1
        if self._state_dirty and (self.state_error is None or now_s >= self._state_retry_s):
            self.save_state()  # a PTZ head's motion (_advance_to), or a failed write's retry
            self._state_retry_s = now_s + _STATE_RETRY_S
        return out

    def seconds_until_due(self, now_s: float) -> float | None:
        """Wall seconds until the next continuous capture (None: nothing scheduled)."""
        if self.mode != "continuous":
            return None
        due_at = self._earliest_due()
        if due_at is None:
            return None
        return max(0.0, (due_at - self._continuous_sim_time(now_s)) / self.real_time_factor)

    def close(self) -> None:
        """Stop the world's simulators (SUMO runs in this process)."""
        self.world.close()

    def shutdown(self) -> list[Outgoing]:
        """Answer every waiting frame request before the server stops."""
        out = []
        for client, state in self.clients.items():
            if state.pending_id is not None:
                out.append(Outgoing(client, p.ErrorReply(id=state.pending_id, code="shutting_down", message="the server is shutting down")))
                state.pending_id = None
        return out

    # -- the clock -----------------------------------------------------------------------------
    def _continuous_sim_time(self, now_s: float) -> float:
        wall0, sim0 = self._anchor
        return sim0 + max(0.0, now_s - wall0) * self.real_time_factor

    def _earliest_due(self) -> float | None:
        times = [c.next_capture_s() for c in self.cameras.values() if c.params.streaming]
        return min(times) if times else None

    def _skip_missed(self, target_s: float) -> None:
        """Continuous mode: a camera more than one frame behind jumps to its latest due
        instant; the instants skipped are counted as dropped, never silently lost."""
        for cam in self.cameras.values():
            if not cam.params.streaming:
                continue
            latest = math.floor(target_s * cam.params.fps + _EPS_S)
            if latest > cam.capture_index:
                cam.dropped += latest - cam.capture_index
                cam.capture_index = latest

    def _advance_to(self, t_s: float) -> None:
        dt = t_s - self.sim_time_s
        if dt > 0:
            moving = [cam for cam in self.cameras.values() if cam.is_moving()]
            for cam in self.cameras.values():
                cam.advance(dt)
            self.sim_time_s = t_s
            # A PTZ head's pose is saved when it arrives and every _MOTION_SAVE_S while it
            # turns, so a restart resumes it at most that much motion behind (then it goes on).
            if moving and self._store is not None and (
                    any(not cam.is_moving() for cam in moving) or t_s - self._motion_saved_s >= _MOTION_SAVE_S):
                self._state_dirty = True
                self._motion_saved_s = t_s

    def _render_instant(self, t_s: float) -> list[p.PublishedFrame]:
        """Step the world once to ``t_s`` and render every camera due then."""
        self._advance_to(t_s)
        self.tick += 1
        self._last_instant_s = t_s
        self.state = self.world.state_at(self.tick, t_s)
        self.renderer.set_world_state(self.state)
        announce = getattr(self.sink, "announce", None)
        if self.state.events and announce is not None:  # every tick's events, whichever cameras one subscribes to
            announce(json.dumps({"type": "world_events", "tick": self.tick, "sim_time_s": t_s, "events": list(self.state.events)}).encode(),
                     block=False)
        entities = [e.to_json() for e in self.state.entities.values()]
        published = []
        for cam, view, out in self._render_cameras([c for c in self.cameras.values() if c.is_due(t_s)]):
            cam.capture_index += 1
            try:
                if isinstance(out, Exception):  # this camera's failure only
                    raise out
                objects = self.sensor.objects(self.ground_truth, view, cam.params, self.state, out) if cam.params.ground_truth else []
            except Exception as exc:
                self._render_failed(cam, exc)
                continue
            header = p.FrameHeader(
                camera=cam.name, seq=cam.next_seq, tick=self.tick, sim_time_s=t_s, wall_time_s=self.wall_clock(),
                width_px=view.width_px, height_px=view.height_px, fov_deg=view.fov_deg, **self.sensor.header_fields(cam.name, cam.params, view),
                world_from_camera=view.world_from_camera.tolist(), passes=[], entities=entities, objects=objects, events=list(self.state.events),
                near_m=view.near_m, far_m=view.far_m,
            )
            self.sink.submit(header, out, cam.params, block=self.mode == "on_demand")  # on demand: never dropped
            cam.next_seq += 1
            cam.frames_sent += 1
            cam.publish_wall_times.append(time.monotonic())
            published.append(p.PublishedFrame(camera=cam.name, seq=header.seq))
        return published

    def _render_cameras(self, cams: list[Camera]):
        """(camera, view, output or the exception that stopped it), in order. One batch call
        for all of them when the renderer has one (render workers: mss_server/workers/pool.py);
        else one by one, each yielded as soon as it is rendered (its encoding overlaps the next)."""
        jobs = []
        for cam in cams:
            try:
                view = cam.view(self.state)  # a parent that left the world fails here, for this camera only
            except Exception as exc:
                jobs.append((cam, None, exc))  # the error where the passes would be
                continue
            # Ground truth needs the instance pass: rendered then even when not asked for (and not sent).
            passes = frozenset(RenderPass(x) for x in cam.params.passes) | ({RenderPass.INSTANCE} if cam.params.ground_truth else set())
            jobs.append((cam, view, passes))
        # A camera with a lens renders pinhole source views (in the same batch), warped after (mss_server/sensor).
        quality = self.settings.quality
        subjobs = {}
        for cam, view, passes in jobs:
            if view is not None:
                try:
                    subjobs[cam.name] = self.sensor.jobs(cam.params, view, passes)
                except Exception as exc:
                    subjobs[cam.name] = exc
        render_many = getattr(self.renderer, "render_many", None)
        if render_many is not None:
            todo = [(v, ps, quality) for sub in subjobs.values() if isinstance(sub, list) for v, ps in sub]
            try:
                outs = iter(render_many(todo) if todo else [])
            except Exception as exc:  # the batch as a whole failed: every camera of it
                outs = iter([exc] * len(todo))
            for cam, view, passes in jobs:
                sub = subjobs.get(cam.name) if view is not None else passes
                got = [next(outs) for _ in sub] if isinstance(sub, list) else sub
                yield cam, view, self._finish(cam, view, got, passes) if isinstance(sub, list) else got
            return
        for cam, view, passes in jobs:
            sub = subjobs.get(cam.name) if view is not None else passes
            if not isinstance(sub, list):
                yield cam, view, sub
                continue
            try:
                got = [self.renderer.render(v, ps, quality) for v, ps in sub]
            except Exception as exc:
                got = [exc]
            yield cam, view, self._finish(cam, view, got, passes)

    def _finish(self, cam: Camera, view, got: list, passes) -> RenderOutput | Exception:
        try:
            return self.sensor.finish(cam, view, got, self.state, self.tick, self.renderer, self.settings.quality, passes)
        except Exception as exc:
            return exc

    def _render_failed(self, cam: Camera, exc: Exception) -> None:
        """One camera's render failed: count it, keep it for `status`, tell subscribers of
        ``server/``; the other cameras of the instant go on."""
        log.error("render failed for camera %s at tick %d: %s", cam.name, self.tick, exc, exc_info=exc)
        cam.dropped += 1
        cam.render_errors += 1
        cam.last_error = f"tick {self.tick}: {type(exc).__name__}: {exc}"[:500]
        announce = getattr(self.sink, "announce", None)
        if announce is not None:
            announce(json.dumps({"type": "render_error", "camera": cam.name, "tick": self.tick, "sim_time_s": self.sim_time_s,
                                 "message": cam.last_error}).encode(), block=False)

    # -- on-demand barrier ---------------------------------------------------------------------
    def _try_barrier(self, now_s: float) -> list[Outgoing]:
        members = {c: s for c, s in self.clients.items() if s.in_barrier}
        if not members or any(s.pending_id is None for s in members.values()):
            return []
        due_at = self._earliest_due()
        if due_at is None:
            replies = [Outgoing(c, p.ErrorReply(id=s.pending_id, code="no_streaming_camera",
                                                message="no camera is streaming: start one with set_camera changes={streaming: true}"))
                       for c, s in members.items()]
        else:
            try:
                published = self._render_instant(due_at)
                replies = [Outgoing(c, p.FrameDone(id=s.pending_id, tick=self.tick, sim_time_s=self.sim_time_s, frames=published,
                                                         events=list(self.state.events)))
                           for c, s in members.items()]
            except Exception as exc:  # every waiting client hears about it, not just the last to ask
                log.exception("stepping the world to %.3f s failed", due_at)
                replies = [Outgoing(c, p.ErrorReply(id=s.pending_id, code="internal", message=f"the world step failed: {exc}"))
                           for c, s in members.items()]
        digests = {c: s.pending_digest for c, s in members.items()}
        for s in members.values():
            s.pending_id = s.pending_digest = None
            s.last_seen_s = now_s  # the lease runs from its answer, not from its (long-waiting) request
        for o in replies:
            self._remember(o.client, o.reply.id, digests[o.client], o)
        return replies

    def _expire_leases(self, now_s: float) -> list[Outgoing]:
        """A barrier member that has not asked and stayed silent for longer than the lease
        leaves the barrier. One whose request waits is never held against the others: its
        request counts as asked, so a client killed while waiting lets the next instant
        through and then, silent, leaves after one lease."""
        lease = self.settings.lease_timeout_s
        expired = [c for c, s in self.clients.items() if s.in_barrier and s.pending_id is None and now_s - s.last_seen_s > lease]
        for c in expired:
            log.info("client %s left the on-demand barrier: silent for more than %.1f s", c, lease)
            self.clients[c].in_barrier = False
        # Clients long gone without a goodbye: forget their bookkeeping. Their cameras stay
        # (a subscriber may still watch them) as orphans: any client may take one over.
        for c in [c for c, s in self.clients.items() if s.pending_id is None and now_s - s.last_seen_s > max(60.0, 6 * lease)]:
            del self.clients[c]
            self._last_reply.pop(c, None)
            self._recent.pop(c, None)
            for cam in self.cameras.values():
                if cam.kind == "user" and cam.owner == c:
                    log.info("camera %s is an orphan: its client %s left without a goodbye", cam.name, c)
                    cam.owner = None
                    self._state_dirty = True
        return self._try_barrier(now_s) if expired else []

    # -- handlers ------------------------------------------------------------------------------
    def _camera(self, name: str, client: str | None = None, action: str = "") -> Camera:
        """The camera ``name``; with ``client``, one that client may ``action`` (its owner's rule)."""
        cam = self.cameras.get(name)
        if cam is None:
            raise CameraError("not_found", f"no camera {name!r}; cameras: {', '.join(sorted(self.cameras)) or 'none'}")
        if client is not None:
            self.settings.access.check_control(client, cam, action)
            if cam.kind == "user" and cam.owner is None:  # an orphan: whoever steers it takes it over
                cam.owner = client
        return cam

    def _state_reply(self, client, request, cam: Camera, notes=()) -> list[Outgoing]:
        return [Outgoing(client, p.CameraState(id=request.id, camera=cam.info(self.state), notes=list(notes)))]

    def _on_hello(self, client, request: p.Hello, now_s):
        self.clients[client].name = request.client_name
        return [Outgoing(client, p.HelloReply(
            id=request.id, server_version=self.settings.server_version, client_id=client, scene=self.spec.name,
            scene_description=self.spec.description,
            classes=[p.SemanticClassInfo(id=c.id, name=c.name, rgb=c.rgb) for c in CLASSES],
            scene_cameras=[c.name for c in self.spec.cameras],
            entities=[p.EntityInfo(name=e.name, class_name=e.class_name, instance_id=e.instance_id, mounts=[m.name for m in self.spec.entity_model(e)[2]])
                      for e in self.spec.entities],
            publish_endpoint=self.settings.publish_endpoint, mode=self.mode, real_time_factor=self.real_time_factor,
            lease_timeout_s=self.settings.lease_timeout_s,
        ))]

    def _on_create_camera(self, client, request: p.CreateCamera, now_s):
        spec = request.camera
        existing = self.cameras.get(spec.name)
        if existing is not None:
            whose = "a scene camera" if existing.kind == "scene" else f"a user camera of client {existing.owner}"
            raise CameraError("name_taken", f"a camera named {spec.name!r} exists already ({whose}); names are unique")
        cam, notes = Camera.from_spec(spec, "user", client, self.spec, self.sim_time_s, self._include_now())
        self.settings.access.check_new_camera(client, self.cameras.values(), cam.params)
        self.cameras[cam.name] = cam
        return [Outgoing(client, p.CameraCreated(id=request.id, camera=cam.info(self.state), notes=notes))]

    def _on_delete_camera(self, client, request: p.DeleteCamera, now_s):
        cam = self._camera(request.name)
        if cam.kind == "scene":
            raise CameraError("not_permitted", f"{cam.name!r} is a scene camera: stop it (set_camera streaming=false) instead of deleting it")
        self.settings.access.check_control(client, cam, "delete")
        self._forget(cam.name)
        return [Outgoing(client, p.CameraDeleted(id=request.id, name=cam.name))]

    def _forget(self, name: str) -> None:
        cam = self.cameras.pop(name)
        self.sink.drop(name)
        self.renderer.drop_camera(name)
        for source in self.sensor.drop(name, cam.params):  # a lens camera's source views
            self.renderer.drop_camera(source)

    def _on_list_cameras(self, client, request, now_s):
        return [Outgoing(client, p.CameraList(id=request.id, cameras=[c.info(self.state) for c in self.cameras.values()]))]

    def _on_get_camera(self, client, request: p.GetCamera, now_s):
        return self._state_reply(client, request, self._camera(request.name))

    def _on_set_camera(self, client, request: p.SetCamera, now_s):
        cam = self._camera(request.name, client, "change")
        trial = copy.copy(cam)  # apply to a copy first: a change over the owner's quota changes nothing
        trial.apply_changes(request.changes.model_dump(exclude_none=True), self.sim_time_s, self._include_now())
        self.settings.access.check_new_params(client, cam, self.cameras.values(), trial.params)
        notes = cam.apply_changes(request.changes.model_dump(exclude_none=True), self.sim_time_s, self._include_now())
        if cam.kind == "scene":  # whoever last set a scene camera streaming pays for its pixels
            cam.charged_to = client if cam.params.streaming else None
        return self._state_reply(client, request, cam, notes)

    def _on_move_camera(self, client, request: p.MoveCamera, now_s):
        cam = self._camera(request.name, client, "move")
        cam.move(request.position_m, request.relative)
        return self._state_reply(client, request, cam)

    def _on_rotate_camera(self, client, request: p.RotateCamera, now_s):
        cam = self._camera(request.name, client, "rotate")
        return self._state_reply(client, request, cam, cam.rotate(request.pan_deg, request.tilt_deg, request.relative))

    def _on_zoom_camera(self, client, request: p.ZoomCamera, now_s):
        cam = self._camera(request.name, client, "zoom")
        return self._state_reply(client, request, cam, cam.zoom(request.fov_deg, request.relative))

    def _on_save_preset(self, client, request: p.SavePreset, now_s):
        cam = self._camera(request.name, client, "save a preset of")
        cam.save_preset(request.preset)
        return self._state_reply(client, request, cam)

    def _on_goto_preset(self, client, request: p.GotoPreset, now_s):
        cam = self._camera(request.name, client, "steer")
        cam.goto_preset(request.preset)
        return self._state_reply(client, request, cam)

    def _on_set_mode(self, client, request: p.SetMode, now_s):
        out = []
        if request.real_time_factor is not None:
            self.real_time_factor = request.real_time_factor
        if request.mode != self.mode and request.mode == "continuous":
            # Waiting frame requests can no longer be served: answer them.
            for c, s in self.clients.items():
                if s.pending_id is not None:
                    out.append(Outgoing(c, p.ErrorReply(id=s.pending_id, code="wrong_mode", message="the server switched to continuous mode")))
                    s.pending_id = None
                s.in_barrier = False
        self.mode = request.mode
        self._anchor = (now_s, self.sim_time_s)
        include_now = self._include_now()
        for cam in self.cameras.values():
            cam.reschedule(self.sim_time_s, include_now)
        out.append(Outgoing(client, p.ModeSet(id=request.id, mode=self.mode, real_time_factor=self.real_time_factor)))
        return out

    def _on_request_frame(self, client, request: p.RequestFrame, now_s):
        if self.mode != "on_demand":
            raise CameraError("wrong_mode", "request_frame needs on_demand mode: send set_mode mode=on_demand first")
        state = self.clients[client]
        out = []
        if state.pending_id is not None:  # a new frame request replaces a waiting one: the old id still gets its one reply
            out.append(Outgoing(client, p.ErrorReply(id=state.pending_id, code="bad_request",
                                                     message=f"frame request {state.pending_id} superseded by request {request.id}")))
        state.in_barrier = True
        state.pending_id, state.pending_digest = request.id, state.request_digest
        return out + self._try_barrier(now_s)

    def _on_get_frame(self, client, request: p.GetFrame, now_s):
        cam = self._camera(request.name)
        found = self.sink.get(cam.name, request.seq)
        if found is None:
            raise CameraError("not_found", f"camera {cam.name!r} has no buffered frame {request.seq if request.seq is not None else '(none yet)'}"
                              f"; it keeps its last {cam.params.buffer_frames} frames")
        header, parts = found
        return [Outgoing(client, p.FrameReply(id=request.id, header=header), list(parts))]

    def _on_get_status(self, client, request, now_s):
        wall = time.monotonic()
        return [Outgoing(client, p.Status(
            id=request.id, tick=self.tick, sim_time_s=self.sim_time_s, mode=self.mode, real_time_factor=self.real_time_factor,
            clients=len(self.clients), on_demand_waiting=sum(s.pending_id is not None for s in self.clients.values()),
            state_error=self.state_error,
            cameras=[c.stats(wall, self._publish_dropped(c.name)) for c in self.cameras.values()],
            workers=[p.WorkerStats(id=w.id, host=w.host, pid=w.pid, ready=w.ready, cameras=w.cameras)
                     for w in getattr(self.renderer, "workers", list)()],  # a WorkerPool's (mss_server/workers)
        ))]

    def _publish_dropped(self, camera: str) -> int:
        dropped = getattr(self.sink, "dropped_frames", None)
        return dropped(camera) if dropped is not None else 0

    def _on_get_map(self, client, request: p.GetMap, now_s):
        reply, parts = render_map(self.spec, self.renderer, request)
        return [Outgoing(client, reply, parts)]

    def _on_goodbye(self, client, request, now_s):
        state = self.clients.pop(client)
        self._last_reply.pop(client, None)
        self._recent.pop(client, None)
        out = []
        if state.pending_id is not None:
            out.append(Outgoing(client, p.ErrorReply(id=state.pending_id, code="wrong_mode", message="goodbye cancelled this frame request")))
        mine = [n for n, c in self.cameras.items() if c.kind == "user" and c.owner == client]
        for n in mine:
            self._forget(n)
        out.append(Outgoing(client, p.Bye(id=request.id, deleted_cameras=mine)))
        return out + self._try_barrier(now_s)


def _details(exc: ValidationError) -> list[dict]:
    """pydantic's error list as plain JSON. Without the offending input: it may be bytes
    that are not even UTF-8 (found by the fuzz test), and the client has it anyway."""
    return json.loads(json.dumps(exc.errors(include_url=False, include_input=False), default=str))


def _digest(raw: bytes) -> int:
    """Of a request's bytes, the same in every process (``hash`` is salted per process, and
    the resend cache outlives one in the state file)."""
    return int.from_bytes(hashlib.blake2b(raw, digest_size=8).digest(), "big")


def _best_effort_id(raw: bytes) -> int | None:
    """The request's id for an error reply when the request itself is invalid: whatever
    reads as an integer (5, 5.0, "5", also out of range), else None."""
    try:
        value = json.loads(raw).get("id")
    except Exception:
        return None
    if isinstance(value, bool):
        return None
    if isinstance(value, float):
        return int(value) if value.is_integer() else None
    if isinstance(value, str):
        try:
            return int(value.strip())
        except ValueError:
            return None
    return value if isinstance(value, int) else None


def _summarize(details: list[dict]) -> str:
    parts = []
    for d in details[:5]:
        loc = ".".join(str(x) for x in d.get("loc", ()))
        parts.append(f"{loc}: {d.get('msg')}" if loc else str(d.get("msg")))
    more = f" (+{len(details) - 5} more)" if len(details) > 5 else ""
    return "invalid request: " + "; ".join(parts) + more
