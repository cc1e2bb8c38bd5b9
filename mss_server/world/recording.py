"""World recording and replay: simulate once, render again later with other cameras.

:class:`WorldTimeline` is the world as the service sees it: it steps the simulation
(:class:`~mss_server.world.world.World`), detects world events
(:mod:`mss_server.world.events`) and, when recording, writes every state it computes.
:class:`ReplayWorld` serves the same ``state_at(tick, t_s)`` from a recording, without
SUMO or JuPedSim.

What is recorded. Every instant the service rendered (exactly the state the renderer got)
and, between them, every instant of a fixed grid ``k · step_s`` (default 1/30 s), so that a
replay with cameras at other rates finds its instants: every rate that divides 30 fps lands
on recorded instants. The world is stepped at the grid instants too, which is cheap (about
1 ms per state for the city, docs/world_steps.md) and changes nothing at the rendered ones
(the world at an instant does not depend on the other instants asked for).

Replay. An instant that was recorded (within 1 µs) is served exactly as recorded: same
poses, joints, lanes and signals, bit for bit, so a camera of the live run renders the same
frames again. An instant between two recorded ones is interpolated (positions linearly,
rotations along the shortest arc, joints linearly; lanes, signals and who is present from
the earlier one) and counted in :attr:`ReplayWorld.interpolated`; one after the end of the
recording raises :class:`ReplayEnded` (the world cannot be made up).

File: gzip-compressed JSON lines (exact: Python writes floats with ``repr``, which reads
back to the same double). Line 1 is a header; each further line one instant, holding only
what changed since the line before: entities whose state changed, the entity order when
it changed, signals when they changed, and the events detected at that instant. A
recording cut short (a killed server) reads back up to its last complete line.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import logging
import math
import zlib
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from mss_server.world.events import EventDetector
from mss_server.world.world import EntityState, World, WorldState
from scenes.spec import SceneSpec

log = logging.getLogger(__name__)

FORMAT = "mss-world-recording"
VERSION = 1
DEFAULT_STEP_S = 1.0 / 30.0
MATCH_EPS_S = 1e-6
_FLUSH_EVERY = 30  # lines: at most about a second of a 30 Hz grid is lost when the server is killed


class ReplayError(ValueError):
    """A recording that does not fit: another scene, a broken file."""


class ReplayEnded(RuntimeError):
    """An instant outside the recording."""


def scene_hash(spec: SceneSpec) -> str:
    return hashlib.sha256(spec.model_dump_json().encode()).hexdigest()[:16]


# -- writing -----------------------------------------------------------------------------------


def _dynamic(e: EntityState) -> list:
    joints = [e.joints[k] for k in sorted(e.joints)]
    return [e.world_from_entity.ravel().tolist(), e.velocity_mps.tolist(), e.lane_id, joints, sorted(e.lamps)]


def _static(e: EntityState) -> list:
    return [e.instance_id, e.class_name, e.template, sorted(e.joints)]


def _unused_path(path: Path) -> Path:
    """``path``, or ``name.2.ext``, ``name.3.ext`` … when it exists: a recording is never overwritten."""
    if not path.exists():
        return path
    suffixes = "".join(path.suffixes)
    stem = path.name[: len(path.name) - len(suffixes)] if suffixes else path.name
    n = 2
    while (candidate := path.with_name(f"{stem}.{n}{suffixes}")).exists():
        n += 1
    return candidate


class WorldWriter:
    """Writes states as lines of changes (see the module text)."""

    def __init__(self, path: Path, spec: SceneSpec, step_s: float, crossing_lane_ids: frozenset[str]) -> None:
        self.path = _unused_path(Path(path))
        if self.path != Path(path):  # e.g. a server restarted with the same flags: keep the first run's world
            log.warning("%s exists: recording the world to %s instead", path, self.path)
        self._file = gzip.open(self.path, "xt", encoding="utf-8", compresslevel=6)
        header = {"format": FORMAT, "version": VERSION, "scene": spec.name, "scene_hash": scene_hash(spec),
                  "step_s": step_s, "crossing_lane_ids": sorted(crossing_lane_ids)}
        self._file.write(json.dumps(header) + "\n")
        self._static: dict[str, list] = {}
        self._dynamic: dict[str, list] = {}
        self._order: list[str] = []
        self._signals: dict[str, str] | None = None
        self._lines = 0
        self.states_written = 0

    def write(self, state: WorldState, rendered: bool, events: list[dict]) -> None:
        line: dict = {"t": state.sim_time_s, "tick": state.tick if rendered else None}
        order = list(state.entities)
        if order != self._order:
            line["order"] = order
            self._order = order
        new, changed = {}, []
        for name, e in state.entities.items():
            static = _static(e)
            if self._static.get(name) != static:
                new[name] = static
                self._static[name] = static
            dynamic = _dynamic(e)
            if self._dynamic.get(name) != dynamic:
                changed.append([name, *dynamic])
                self._dynamic[name] = dynamic
        for gone in [n for n in self._dynamic if n not in state.entities]:
            del self._dynamic[gone]
            del self._static[gone]
        if new:
            line["new"] = new
        if changed:
            line["e"] = changed
        if state.signals != self._signals:
            line["signals"] = state.signals
            self._signals = dict(state.signals)
        if events:
            line["events"] = events
        self._file.write(json.dumps(line, separators=(",", ":")) + "\n")
        self.states_written += 1
        self._lines += 1
        if self._lines % _FLUSH_EVERY == 0:
            self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


class WorldTimeline:
    """The live world for the service: simulation + events (+ recording).

    ``state_at(tick, t_s)`` first steps the grid instants before ``t_s`` when recording (they
    are written, not returned), then ``t_s`` itself. The state returned carries the events
    detected since the previous one."""

    def __init__(self, world: World, record_path: Path | None = None, step_s: float = DEFAULT_STEP_S) -> None:
        if not (math.isfinite(step_s) and step_s > 0):
            raise ValueError(f"the recording step must be a positive number of seconds, got {step_s!r}")
        self.world = world
        self.step_s = step_s
        self.detector = EventDetector(world.crossing_lane_ids)
        self.writer = WorldWriter(record_path, world.spec, step_s, world.crossing_lane_ids) if record_path else None
        self._next_k = 0  # the next grid instant to record is _next_k · step_s
        self._last_t: float | None = None

    @property
    def crossing_lane_ids(self) -> frozenset[str]:
        return self.world.crossing_lane_ids

    def state_at(self, tick: int, sim_time_s: float) -> WorldState:
        events: list[dict] = []
        if self.writer is not None:
            while (g := self._next_k * self.step_s) < sim_time_s - MATCH_EPS_S:
                self._next_k += 1
                if self._last_t is not None and g <= self._last_t + MATCH_EPS_S:
                    continue  # already recorded (a rendered instant on the grid)
                grid_state = self.world.state_at(-1, g)
                grid_events = [e.to_json() for e in self.detector.update(grid_state)]
                self.writer.write(grid_state, rendered=False, events=grid_events)
                events += grid_events
                self._last_t = g
            if abs(self._next_k * self.step_s - sim_time_s) <= MATCH_EPS_S:
                self._next_k += 1  # this instant is on the grid: it is recorded below
        state = self.world.state_at(tick, sim_time_s)
        mine = [e.to_json() for e in self.detector.update(state)]
        if self.writer is not None:
            self.writer.write(state, rendered=True, events=mine)
        self._last_t = sim_time_s
        return _with_events(state, tuple(events + mine))

    def close(self) -> None:
        try:
            if self.writer is not None:
                self.writer.close()
        finally:
            self.world.close()


def _with_events(state: WorldState, events: tuple) -> WorldState:
    return WorldState(tick=state.tick, sim_time_s=state.sim_time_s, entities=state.entities, signals=state.signals, events=events)


# -- reading -----------------------------------------------------------------------------------


def _lines(path: Path) -> Iterator[dict]:
    """The JSON lines of a recording; a cut-short file ends at its last complete line."""
    try:
        with gzip.open(path, "rt", encoding="utf-8") as f:
            for number, text in enumerate(f, 1):
                try:
                    yield json.loads(text)
                except json.JSONDecodeError:
                    log.warning("%s: line %d is incomplete (a recording cut short): replay ends before it", path, number)
                    return
    except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
        if isinstance(exc, gzip.BadGzipFile) and "Not a gzipped file" in str(exc):
            raise ReplayError(f"{path} is not a world recording (not gzip)") from exc
        log.warning("%s ends early (%s): replay ends at its last complete line", path, exc)


def read_header(path: Path) -> dict:
    for header in _lines(Path(path)):
        if header.get("format") != FORMAT:
            raise ReplayError(f"{path} is not a world recording (format {header.get('format')!r})")
        if header.get("version") != VERSION:
            raise ReplayError(f"{path} is a version {header.get('version')} recording; this server reads version {VERSION}")
        return header
    raise ReplayError(f"{path} is empty")


class RecordedState:
    """One recorded instant: the state, whether the live server rendered it, its events."""

    __slots__ = ("state", "rendered_tick", "events")

    def __init__(self, state: WorldState, rendered_tick: int | None, events: list[dict]) -> None:
        self.state, self.rendered_tick, self.events = state, rendered_tick, events


def read_states(path: Path) -> Iterator[RecordedState]:
    """Every recorded instant in time order."""
    path = Path(path)
    lines = _lines(path)
    read_header(path)
    next(lines)  # the header
    static: dict[str, list] = {}
    entities: dict[str, EntityState] = {}
    order: list[str] = []
    signals: dict[str, str] = {}
    for line in lines:
        for name, st in line.get("new", {}).items():
            static[name] = st
        if "order" in line:
            order = line["order"]
            static = {n: static[n] for n in order}
            entities = {n: entities[n] for n in order if n in entities}
        for name, pose, velocity, lane_id, joint_values, *lamps in line.get("e", ()):  # lamps: absent in older files
            iid, class_name, template, joint_names = static[name]
            pose_m = np.array(pose, dtype=float).reshape(4, 4)
            entities[name] = EntityState(name, iid, class_name, pose_m, np.array(velocity, dtype=float), template=template,
                                         joints=dict(zip(joint_names, joint_values)), lane_id=lane_id,
                                         lamps=frozenset(lamps[0]) if lamps else frozenset())
        if "signals" in line:
            signals = line["signals"]
        state = WorldState(tick=line["tick"] if line["tick"] is not None else -1, sim_time_s=line["t"],
                           entities={n: entities[n] for n in order}, signals=dict(signals))
        yield RecordedState(state, line["tick"], line.get("events", []))


def _interpolate(a: WorldState, b: WorldState, w: float, tick: int, t_s: float) -> WorldState:
    out = {}
    for name, ea in a.entities.items():
        eb = b.entities.get(name)
        if eb is None:
            out[name] = ea
            continue
        Ra, Rb = ea.world_from_entity[:3, :3], eb.world_from_entity[:3, :3]
        rvec, _ = cv2.Rodrigues(np.ascontiguousarray(Ra.T @ Rb))
        R = Ra @ cv2.Rodrigues(rvec * w)[0]
        pose = np.eye(4)
        pose[:3, :3] = R
        pose[:3, 3] = (1 - w) * ea.world_from_entity[:3, 3] + w * eb.world_from_entity[:3, 3]
        joints = {k: (1 - w) * v + w * eb.joints.get(k, v) for k, v in ea.joints.items()}
        out[name] = EntityState(name, ea.instance_id, ea.class_name, pose, (1 - w) * ea.velocity_mps + w * eb.velocity_mps,
                                template=ea.template, joints=joints, lane_id=ea.lane_id, lamps=ea.lamps)
    return WorldState(tick=tick, sim_time_s=t_s, entities=out, signals=dict(a.signals))


class ReplayWorld:
    """``state_at(tick, t_s)`` from a recording (forward in time only, like the live world;
    memory stays two states whatever the recording's length)."""

    def __init__(self, path: Path, spec: SceneSpec | None = None) -> None:
        self.path = Path(path)
        self.header = read_header(self.path)
        if spec is not None:
            if self.header["scene"] != spec.name:
                raise ReplayError(f"{path} is a recording of scene {self.header['scene']!r}, not {spec.name!r}")
            if self.header["scene_hash"] != scene_hash(spec):
                raise ReplayError(f"{path} was recorded from another version of scene {spec.name!r} (its description changed)")
        self.spec = spec
        self.step_s: float = self.header["step_s"]
        self._states = read_states(self.path)
        self._a: RecordedState | None = None  # the last recorded instant at or before the time asked
        self._b: RecordedState | None = next(self._states, None)
        if self._b is None:
            raise ReplayError(f"{path} holds no state")
        self._t = -math.inf
        self.exact = 0  # instants served as recorded
        self.interpolated = 0  # instants served between recorded ones

    @property
    def crossing_lane_ids(self) -> frozenset[str]:
        return frozenset(self.header["crossing_lane_ids"])

    @property
    def end_s(self) -> float | None:
        """The last instant read so far (the end once the file is exhausted)."""
        return (self._b or self._a).state.sim_time_s

    def state_at(self, tick: int, sim_time_s: float) -> WorldState:
        if sim_time_s < self._t - MATCH_EPS_S:
            raise ValueError(f"replay time only moves forward: asked for t = {sim_time_s} s, already at {self._t} s")
        events: list[dict] = []
        while self._b is not None and self._b.state.sim_time_s <= sim_time_s + MATCH_EPS_S:
            self._a = self._b
            if self._a.state.sim_time_s > self._t + MATCH_EPS_S:
                events += self._a.events
            self._b = next(self._states, None)
        self._t = max(self._t, sim_time_s)
        a = self._a
        if a is None:
            raise ReplayEnded(f"t = {sim_time_s} s is before the recording starts ({self._b.state.sim_time_s} s)")
        if abs(a.state.sim_time_s - sim_time_s) <= MATCH_EPS_S:
            self.exact += 1
            s = a.state
            return WorldState(tick=tick, sim_time_s=sim_time_s, entities=s.entities, signals=dict(s.signals), events=tuple(events))
        if self._b is None:
            raise ReplayEnded(f"t = {sim_time_s:.3f} s is after the end of the recording {self.path} ({a.state.sim_time_s:.3f} s)")
        if self.interpolated == 0:
            log.warning("replay: t = %.6f s was not recorded (recorded every %.4f s and at the live cameras' instants): "
                        "interpolating; such instants are counted", sim_time_s, self.step_s)
        self.interpolated += 1
        b = self._b.state
        w = (sim_time_s - a.state.sim_time_s) / (b.sim_time_s - a.state.sim_time_s)
        return _with_events(_interpolate(a.state, b, w, tick, sim_time_s), tuple(events))

    def close(self) -> None:
        self._states.close()


def open_world(spec: SceneSpec, record_path: str | Path | None = None, replay_path: str | Path | None = None,
               step_s: float = DEFAULT_STEP_S) -> WorldTimeline | ReplayWorld:
    """The world a server runs: live (recorded to ``record_path`` when given) or a replay."""
    if record_path and replay_path:
        raise ValueError("record or replay a world, not both")
    if replay_path:
        return ReplayWorld(Path(replay_path), spec)
    return WorldTimeline(World(spec), Path(record_path) if record_path else None, step_s)
