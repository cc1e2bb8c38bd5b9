"""Generates docs/protocol.md from the protocol models, so the page cannot drift from the code.

    python -m mss_client.protocol_doc > docs/protocol.md
"""

from __future__ import annotations

import inspect
import json

from mss_client import protocol as p

INTRO = f"""# MSS protocol, version {p.PROTOCOL_VERSION}

Everything a client in any language needs. Generated from `mss_client/protocol.py` by
`python -m mss_client.protocol_doc`; a test fails when this page and the code disagree.

## Sockets and framing

* **Control**: the server binds a ZeroMQ **ROUTER** socket (default `tcp://127.0.0.1:5555`).
  A client connects a **DEALER** socket and sends each request as **one frame of UTF-8 JSON**.
  The server answers every request with **exactly one reply**: one JSON frame, followed by
  binary frames only for `frame_reply`. Replies carry the request's `id`; match on it and
  ignore replies to ids you have given up on. A request that is not valid JSON, has more
  than one frame, or exceeds 1 MiB gets an `error` reply, with the request's `id` whenever it
  reads as an integer (`5`, `5.0`, `"5"`, also out of range) and `id` null only when none does.
  The server answers between renders, so a reply can wait for the instant being rendered
  (seconds with Cycles on a CPU): choose a per-request timeout above one frame's render time.
* Give your DEALER socket an identity (`ZMQ_IDENTITY`) `BASE#TAG` if you may reconnect: your
  client id comes from BASE, and a resent request (same BASE, same `id`, same bytes) is answered
  with the answer already given, without acting twice — the server keeps each client's last 32
  answers, so a client may pipeline up to 32 requests and resend any (the "Lazy Pirate" pattern: time out, close,
  reconnect with the same BASE and a new TAG, resend, give up after a bounded number of tries).
  The server hands no identity in use over: a connection that reuses a live one's identity is
  ignored. A fixed identity works too, but a reconnect under it may go unanswered until the
  server has seen the old connection close (a dead one within the 10 s heartbeat timeout).
* Every JSON message has `"v": {p.PROTOCOL_VERSION}` (optional in requests) and a `"type"`. Unknown
  fields in a request are errors, not ignored. Replies and frame headers may gain fields within
  version {p.PROTOCOL_VERSION}: a client ignores the fields it does not know.
* **Frames**: the server binds a **PUB** socket (its endpoint is in `hello_reply.publish_endpoint`;
  by default the control port + 1). A server bound to a wildcard address announces its host
  name there: connect to the publish port on the host you reached the control socket on.
  Subscribe to the topic `frame/<camera>/` (with the trailing slash) for each camera, and to
  `server/` for server notices. A frame is the multipart message

  | frame | content |
  |---|---|
  | 0 | topic, `frame/<camera>/` |
  | 1 | header, JSON: `FrameHeader` below |
  | 2 … | one binary part per entry of `header.passes`, in that order |

  A binary part with `encoding` `raw` is the array in C order with the given `dtype`
  (little-endian) and `shape`: `rgb` is `uint8` H×W×3 (R, G, B); `semantic` `uint8` H×W class
  ids; `instance` `uint32` H×W object ids (0 = none); `depth` `float32` H×W metres along the
  optical axis (`inf` = no surface; for a `brown_conrady` lens still the camera-frame z of the
  surface seen at the pixel, so `depth × (x, y, 1)` with `(x, y)` from `cv2.undistortPoints` is
  the point; for a `fisheye` lens the distance along the pixel's ray, since the axis depth
  vanishes at 90° off the axis; docs/sensor.md). `jpeg` and `png` parts are the encoded file. Labels and depth
  are never lossy: `semantic` is raw or PNG, `instance` and `depth` always raw.
* `seq` counts each camera's published frames from 0: a gap is a frame you lost (slow
  subscriber). Fetch it from the camera's buffer with `get_frame` while it is still there.
* `server/` messages are one JSON frame after the topic; `{{"type": "server_goodbye"}}` means the
  server is stopping; `{{"type": "render_error", "camera", "tick", "sim_time_s", "message"}}` says a
  camera's render failed at that tick (the other cameras went on; see `render_errors` in `status`);
  `{{"type": "world_events", "tick", "sim_time_s", "events": [WorldEvent, …]}}` carries a tick's
  world events to every subscriber, whichever cameras it follows (best effort, like all of PUB).
* After a server restart (`mss serve --state`) `tick` and `seq` start again at 0: a seq lower
  than the last one seen means the server restarted (docs/reliability.md).
* A client's id (camera `owner`) is a one-way digest of its identity's BASE, so reading it
  tells no identity to copy; with CURVE it is prefixed by the client's public key. Only a user camera's owner may change or delete it
  (`not_owner`), unless the server runs with `--allow-foreign-control`; scene cameras may be
  steered by anyone and deleted by no one; a camera whose client left without a goodbye and
  was forgotten is an orphan (`owner` null) that any client may take over.

## Conventions

World: Z up, metres. Camera: OpenCV axes (x right, y down, z forward). `world_from_camera` is the
4×4 row-major matrix taking camera coordinates to world coordinates. `K` is the 3×3 pinhole
matrix, with the centre of pixel (u, v) at integer coordinates (`cx = (W − 1)/2` for a centred
principal point); `fov_deg` is horizontal. A lens (`lens_model`, `dist_coeffs` in the header, as
OpenCV reads them: `cv2.projectPoints` / `cv2.undistort` for `brown_conrady`, `cv2.fisheye` for
`fisheye`) applies to every pass and to the pixel ground truth. Pan turns about world Z (0 = looking along +X,
positive towards +Y), tilt about the camera's x (positive up); no camera rolls. A camera with a
`parent` entity is placed in that entity's frame (x forward, y left, z up), from its `mount`.

## Modes and time

One world clock. A camera at f fps captures at simulation times k/f; all cameras due at one
instant render the same world state and carry the same `tick` and `sim_time_s`.

* `continuous`: simulation time follows wall time × `real_time_factor`. Capture instants that
  rendering could not keep up with are skipped and counted in the camera's `dropped`.
* `on_demand`: the world waits. `request_frame` advances it to the next capture instant of any
  streaming camera, renders the cameras due then, publishes them and only then replies
  `frame_done`. With several on-demand clients the world advances once all of them have asked
  (a barrier); a client silent for longer than the server's lease (default 10 s) leaves it.

## Error codes

`error.code` is one of: {", ".join(f"`{c}`" for c in p.ErrorCode.__args__)}. `message` says what went
wrong and usually what to do; for `bad_request`, `details` lists each invalid field (`loc`, `msg`, `type`).
"""


def _type(schema: dict, defs: dict) -> str:
    if "$ref" in schema:
        return f"`{schema['$ref'].rsplit('/', 1)[-1]}`"
    if "anyOf" in schema:
        return " or ".join(_type(s, defs) for s in schema["anyOf"])
    if "const" in schema:
        return f"`{json.dumps(schema['const'])}`"
    if "enum" in schema:
        return " \\| ".join(f"`{json.dumps(v)}`" for v in schema["enum"])
    kind = schema.get("type", "any")
    if kind == "array":
        if "prefixItems" in schema:
            return "[" + ", ".join(_type(s, defs) for s in schema["prefixItems"]) + "]"
        return f"list of {_type(schema.get('items', {}), defs)}"
    if kind == "null":
        return "null"
    if kind == "object" and "additionalProperties" in schema:
        return "object"
    return kind


def _constraints(schema: dict) -> str:
    parts = []
    for key, text in (("minimum", "≥"), ("exclusiveMinimum", ">"), ("maximum", "≤"), ("exclusiveMaximum", "<"),
                      ("minLength", "length ≥"), ("maxLength", "length ≤"), ("minItems", "items ≥"), ("maxItems", "items ≤")):
        if key in schema:
            parts.append(f"{text} {schema[key]}")
    if "pattern" in schema:
        parts.append(f"matches `{schema['pattern']}`")
    for sub in schema.get("anyOf", []):
        if sub.get("type") != "null":
            inner = _constraints(sub)
            if inner:
                parts.append(inner)
    return ", ".join(parts)


def _table(model) -> str:
    schema = model.model_json_schema()
    defs = schema.get("$defs", {})
    required = set(schema.get("required", []))
    rows = ["| field | type | required / default | constraints |", "|---|---|---|---|"]
    for name, prop in schema["properties"].items():
        default = "required" if name in required else f"`{json.dumps(prop.get('default'))}`"
        rows.append(f"| `{name}` | {_type(prop, defs)} | {default} | {_constraints(prop)} |")
    return "\n".join(rows)


def _section(model) -> str:
    doc = inspect.cleandoc(model.__doc__ or "").replace("\n", " ")
    type_field = model.model_fields.get("type")
    # Only messages are titled by their type; a type's own `type` field (CameraSpec's) is data.
    is_message = issubclass(model, p.Request) or model in REPLIES
    title = f"`{type_field.default}` ({model.__name__})" if is_message and type_field is not None else f"`{model.__name__}`"
    return f"### {title}\n\n{doc}\n\n{_table(model)}\n"


REQUESTS = [p.Hello, p.CreateCamera, p.DeleteCamera, p.ListCameras, p.GetCamera, p.SetCamera, p.MoveCamera, p.RotateCamera,
            p.ZoomCamera, p.SavePreset, p.GotoPreset, p.SetMode, p.RequestFrame, p.GetFrame, p.GetStatus, p.GetMap, p.Goodbye]
REPLIES = [p.HelloReply, p.CameraCreated, p.CameraDeleted, p.CameraList, p.CameraState, p.ModeSet, p.FrameDone,
           p.FrameReply, p.MapImage, p.Status, p.Bye, p.ErrorReply]
TYPES = [p.CameraSpec, p.CameraParams, p.CameraChanges, p.SensorModel, p.MotionBlur, p.RollingShutter, p.PTZLimits, p.CameraInfo, p.CameraStats, p.WorkerStats, p.FrameHeader, p.ObjectTruth, p.PassInfo,
         p.PublishedFrame, p.SemanticClassInfo, p.EntityInfo]

EXAMPLE = """## Example exchange

```
→ {"id": 1, "type": "hello", "client_name": "my-tracker"}
← {"id": 1, "v": 1, "type": "hello_reply", "scene": "test", "publish_endpoint": "tcp://127.0.0.1:5556", …}
→ {"id": 2, "type": "create_camera", "camera": {"name": "cam1", "type": "ptz", "position_m": [0, -8, 6], "pan_deg": 90, "fps": 45}}
← {"id": 2, "v": 1, "type": "camera_created", "camera": {…, "params": {"fps": 30.0, …}}, "notes": ["fps 45 is above the maximum 30: set to 30"]}
→ {"id": 3, "type": "move_camera", "name": "cam1", "position_m": [1, 0, 0]}
← {"id": 3, "v": 1, "type": "error", "code": "not_permitted", "message": "camera 'cam1' is PTZ: it pans, tilts and zooms but never translates", "details": []}
   SUB "frame/cam1/" ← ["frame/cam1/", {"camera": "cam1", "seq": 0, "tick": 1, "passes": [{"name": "rgb", "encoding": "raw", "dtype": "uint8", "shape": [480, 640, 3], "nbytes": 921600}], …}, <921600 bytes>]
```
"""


def render() -> str:
    parts = [INTRO, EXAMPLE, "## Requests\n"]
    parts += [_section(m) for m in REQUESTS]
    parts.append("## Replies\n")
    parts += [_section(m) for m in REPLIES]
    parts.append("## Types used above\n")
    parts += [_section(m) for m in TYPES]
    return "\n".join(parts).rstrip() + "\n"


if __name__ == "__main__":
    print(render(), end="")
