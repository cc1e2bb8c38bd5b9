"""Messages between the server's worker pool and its render workers: one JSON header frame,
then raw numpy buffers (the ZeroMQ guide's "cheap or nasty": JSON for control, bytes for data;
no pickle on the wire).

Every message is ``[header_json, *buffers]`` (a ROUTER prepends the worker's identity). The
header's ``type`` says what it is:

worker → server
  ``hello``      I am here (``pid``, ``host``, and the scene I hold already, if any)
  ``ready``      the scene is loaded (its ``digest``): give me cameras
  ``heartbeat``  I am alive (every ``heartbeat_s``, also while rendering)
  ``result``     one camera of a batch: its passes as buffers (``arrays`` says dtype/shape)
  ``failed``     one camera of a batch failed (``error``)
  ``goodbye``    I am leaving (SIGTERM, Ctrl-C)

server → worker
  ``scene``      load this scene (a name or a .blend path) and check its ``digest``
  ``heartbeat``  the server is alive
  ``render``     cameras of a batch (a tick) for this worker; the first message of a batch
                 carries the tick's world state (JSON + pose buffers), later ones reuse it
  ``drop``       forget a camera (deleted, or moved to another worker)
  ``goodbye``    the server is stopping

Floats in JSON round-trip exactly (Python writes the shortest repr that reads back the same
float64), so a view sent as JSON is the view the server computed, bit for bit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any

import numpy as np

from mss_server.renderer import CameraView, RenderOutput, RenderPass, RenderQuality
from mss_server.world import EntityState, WorldState

WIRE_VERSION = 1


class WireError(ValueError):
    """A worker message that does not decode (wrong version, frames, shapes)."""


def message(kind: str, buffers: list | None = None, **fields: Any) -> list:
    return [json.dumps({"v": WIRE_VERSION, "type": kind, **fields}).encode(), *(buffers or [])]


def parse(frames: list) -> tuple[dict, list]:
    """(header, buffers) of a received message; raises WireError on anything malformed."""
    if not frames:
        raise WireError("empty message")
    try:
        header = json.loads(bytes(frames[0]))
    except (ValueError, UnicodeDecodeError) as exc:
        raise WireError(f"header is not JSON: {exc}") from None
    if not isinstance(header, dict) or not isinstance(header.get("type"), str):
        raise WireError("header is not an object with a type")
    if header.get("v") != WIRE_VERSION:
        raise WireError(f"wire version {header.get('v')!r}, this side speaks {WIRE_VERSION}")
    return header, list(frames[1:])


def _buffer(frame) -> memoryview:
    return frame.buffer if hasattr(frame, "buffer") else memoryview(frame)


def spec_digest(spec) -> str:
    """Both sides build the scene from the same name; the digest catches different code."""
    return hashlib.sha256(spec.model_dump_json().encode()).hexdigest()[:16]


# -- world state ---------------------------------------------------------------------------------
# An entity's array fields (pose, velocity) travel as one stacked float64 buffer each; its other
# fields (names, ids, joints, ...) as JSON. Written over the dataclass's fields, so a field
# added to EntityState travels without a change here.
_ENTITY_FIELDS = [f.name for f in dataclasses.fields(EntityState)]
_ENTITY_ARRAYS = ("world_from_entity", "velocity_mps")
_ENTITY_SETS = {f.name for f in dataclasses.fields(EntityState) if str(f.type).startswith("frozenset")}  # as sorted lists


def _jsonable(value):
    return sorted(value) if isinstance(value, frozenset) else value


def encode_state(state: WorldState) -> tuple[dict, list]:
    """What a renderer draws: every entity, the signals, the time. Not the world's events
    (lane changes...): they are the frames' metadata, which the server keeps."""
    entities = list(state.entities.values())
    buffers = [np.ascontiguousarray(np.array([getattr(e, f) for e in entities], dtype=np.float64)) for f in _ENTITY_ARRAYS]
    rows = [{f: _jsonable(getattr(e, f)) for f in _ENTITY_FIELDS if f not in _ENTITY_ARRAYS} for e in entities]
    meta = {"tick": state.tick, "sim_time_s": state.sim_time_s, "signals": state.signals, "entities": rows}
    return meta, buffers


def decode_state(meta: dict, buffers: list) -> WorldState:
    rows = meta["entities"]
    if len(buffers) != len(_ENTITY_ARRAYS):
        raise WireError(f"a world state has {len(_ENTITY_ARRAYS)} buffers ({', '.join(_ENTITY_ARRAYS)}), got {len(buffers)}")
    arrays = {}
    for name, frame, shape in zip(_ENTITY_ARRAYS, buffers, ((4, 4), (3,))):
        flat = np.frombuffer(_buffer(frame), dtype=np.float64)
        if flat.size != len(rows) * int(np.prod(shape)):
            raise WireError(f"the {name} buffer does not hold {len(rows)} entities")
        arrays[name] = flat.reshape(len(rows), *shape)
    entities = {}
    for k, row in enumerate(rows):
        row = {f: frozenset(v) if f in _ENTITY_SETS else v for f, v in row.items()}
        e = EntityState(**row, **{name: a[k].copy() for name, a in arrays.items()})
        entities[e.name] = e
    return WorldState(tick=int(meta["tick"]), sim_time_s=float(meta["sim_time_s"]), entities=entities, signals=dict(meta["signals"]))


# -- jobs ----------------------------------------------------------------------------------------
def encode_view(view: CameraView) -> dict:
    d = dataclasses.asdict(view)
    d["world_from_camera"] = np.asarray(view.world_from_camera, dtype=np.float64).tolist()
    return d


def decode_view(d: dict) -> CameraView:
    return CameraView(**{**d, "world_from_camera": np.array(d["world_from_camera"], dtype=np.float64)})


def render_message(batch: int, jobs: list[tuple[CameraView, frozenset[RenderPass], RenderQuality]], state: WorldState | None = None) -> list:
    """Cameras of one tick for a worker; the tick's world state goes with the first of them
    (a worker keeps the state of the batch it was last sent one)."""
    meta, buffers = encode_state(state) if state is not None else (None, [])
    encoded = [{"view": encode_view(v), "passes": sorted(p.value for p in passes), "quality": q.model_dump()} for v, passes, q in jobs]
    fields = {"state": meta} if meta is not None else {}
    return message("render", buffers, batch=batch, jobs=encoded, **fields)


def decode_jobs(header: dict) -> list[tuple[CameraView, frozenset[RenderPass], RenderQuality]]:
    return [(decode_view(j["view"]), frozenset(RenderPass(p) for p in j["passes"]), RenderQuality(**j["quality"])) for j in header["jobs"]]


# -- results -------------------------------------------------------------------------------------
def result_message(batch: int, out: RenderOutput) -> list:
    arrays, buffers = [], []
    for name, array in out.passes().items():
        array = np.ascontiguousarray(array)
        arrays.append({"pass": name.value, "dtype": str(array.dtype), "shape": list(array.shape)})
        buffers.append(memoryview(array).cast("B"))
    return message("result", buffers, batch=batch, camera=out.view.name, arrays=arrays, timings_ms=out.timings_ms,
                   coarse_ids=sorted(out.coarse_ids))


def decode_result(header: dict, buffers: list, view: CameraView) -> RenderOutput:
    arrays = header["arrays"]
    if len(arrays) != len(buffers):
        raise WireError(f"result names {len(arrays)} passes but carries {len(buffers)} buffers")
    out = RenderOutput(view=view, timings_ms={k: float(v) for k, v in header["timings_ms"].items()},
                       coarse_ids=frozenset(int(i) for i in header.get("coarse_ids", ())))
    for info, frame in zip(arrays, buffers):
        name, dtype, shape = RenderPass(info["pass"]), np.dtype(info["dtype"]), tuple(int(s) for s in info["shape"])
        array = np.frombuffer(_buffer(frame), dtype=dtype)
        if array.size != int(np.prod(shape)):
            raise WireError(f"{name.value} pass of {header.get('camera')}: {array.size} values for shape {shape}")
        setattr(out, name.value, array.reshape(shape))
    return out
