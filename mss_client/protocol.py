"""The MSS wire protocol, version 1: one schema that server and clients both import.

Control ("cheap"): a client's ZeroMQ DEALER sends one frame, a JSON request; the server's
ROUTER answers each request with exactly one reply, carrying the request's ``id``. A reply
may be followed by binary frames (a frame fetched from a camera's buffer).

Data ("nasty"): the server's PUB socket sends each camera frame as the multipart message
``[topic, header_json, pass_0, pass_1, …]`` with topic ``frame/<camera>/`` (the trailing
slash keeps camera ``a`` from matching ``ab``); see :class:`FrameHeader`.

docs/protocol.md documents every message; a test keeps it complete.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, model_validator

PROTOCOL_VERSION = 1

MIN_SIZE_PX, MAX_WIDTH_PX, MAX_HEIGHT_PX = 16, 3840, 2160
MIN_FPS, MAX_FPS = 1.0, 30.0

Finite = Annotated[float, Field(allow_inf_nan=False)]
Vec3 = tuple[Finite, Finite, Finite]
CameraName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,63}$")]
CameraType = Literal["fixed", "mobile", "ptz"]
CameraKind = Literal["user", "scene"]
Encoding = Literal["raw", "jpeg", "png"]
PassName = Literal["rgb", "semantic", "instance", "depth"]
Mode = Literal["continuous", "on_demand"]


class Message(BaseModel):
    model_config = ConfigDict(extra="forbid")


def frame_topic(camera: str) -> bytes:
    return f"frame/{camera}/".encode()


# -- cameras ----------------------------------------------------------------------------------


LensModel = Literal["pinhole", "brown_conrady", "fisheye"]


class SensorModel(Message):
    """A physically based image sensor (docs/sensor.md), applied to the rendered RGB: the
    render, times ``scene_light``, is the scene's linear radiance at ``REFERENCE_EXPOSURE_S`` and
    ISO 100 (linear 1.0 fills the well then; a night scene is rendered to look bright, so
    ``scene_light`` 0.01 makes it 100× darker to the sensor); the sensor collects ``exposure_s`` worth of it (times
    ``vignetting`` towards the corners and ``white_balance`` per channel) as electrons, adds
    Poisson shot noise and Gaussian read noise, amplifies by ``iso / 100`` (full well = white
    at ISO 100) and clips. ``auto_exposure`` steers exposure time (then ISO, up to ``max_iso``)
    so the mean linear level tends to ``target_level``, changing at most ``ae_rate_ev_per_s``
    stops per second of simulation time. Noise is seeded by (``seed``, camera, tick): the
    same in a replay."""

    exposure_s: Annotated[float, Field(gt=0, le=1)] = 0.01
    scene_light: Annotated[float, Field(ge=1e-5, le=1e3)] = 1.0
    iso: Annotated[float, Field(ge=25, le=409600)] = 100.0
    full_well_e: Annotated[float, Field(ge=100, le=1e6)] = 6000.0
    read_noise_e: Annotated[float, Field(ge=0, le=1000)] = 3.0
    vignetting: Annotated[float, Field(ge=0, le=1)] = 1.0  # relative illumination at the image corner (1: none)
    white_balance: tuple[Annotated[float, Field(gt=0, le=8)], Annotated[float, Field(gt=0, le=8)], Annotated[float, Field(gt=0, le=8)]] = (1.0, 1.0, 1.0)
    auto_exposure: bool = False
    target_level: Annotated[float, Field(gt=0, lt=1)] = 0.18
    ae_rate_ev_per_s: Annotated[float, Field(gt=0, le=100)] = 2.0
    max_exposure_s: Annotated[float, Field(gt=0, le=1)] = 1 / 30
    max_iso: Annotated[float, Field(ge=25, le=409600)] = 6400.0
    seed: Annotated[int, Field(ge=0, lt=2**32)] = 0


REFERENCE_EXPOSURE_S = 0.01


class MotionBlur(Message):
    """Motion blur (docs/sensor.md): the shutter stays open ``shutter_s`` centred on the
    capture instant; the RGB is the mean (in linear light) of ``subframes`` renders spread
    evenly over it, the first and last at its ends, with every entity moved along its velocity
    (any engine). Labels, depth and ground truth are of the capture instant (mid-exposure)."""

    shutter_s: Annotated[float, Field(gt=0, le=1)] = 1 / 60
    subframes: Annotated[int, Field(ge=2, le=32)] = 8


class RollingShutter(Message):
    """Rolling shutter (docs/sensor.md): rows are read out top to bottom over ``readout_s``,
    the middle row at the capture instant. The frame is put together from ``bands``
    horizontal bands, each rendered at the instant of its middle row with every entity moved
    along its velocity and the camera where it is then (rows within a band share its instant:
    an error of at most readout_s / (2·bands)). All passes and the 2-D ground truth come from
    the same bands; 3-D boxes and keypoints are of the capture instant."""

    readout_s: Annotated[float, Field(gt=0, le=1)] = 1 / 30
    bands: Annotated[int, Field(ge=2, le=256)] = 16


class CameraParams(Message):
    """The parameters of a camera that can change while it streams (all optional in
    :class:`SetCamera`). fps above 30 is set to 30 and the reply says so. ``lens_model`` and
    ``dist_coeffs`` are OpenCV's (docs/sensor.md): ``pinhole`` (no coefficients),
    ``brown_conrady`` (cv2.projectPoints' k1 k2 p1 p2 [k3 [k4 k5 k6]]), ``fisheye``
    (cv2.fisheye's k1 k2 k3 k4; K then spans ``fov_deg`` across the width for the ideal
    equidistant lens); a lens whose distortion folds over inside the image is refused.
    ``sensor`` (noise, exposure), ``motion_blur`` and ``rolling_shutter`` are off when null."""

    width_px: Annotated[int, Field(ge=MIN_SIZE_PX, le=MAX_WIDTH_PX)] = 640
    height_px: Annotated[int, Field(ge=MIN_SIZE_PX, le=MAX_HEIGHT_PX)] = 480
    fps: Annotated[float, Field(ge=MIN_FPS, le=1000, allow_inf_nan=False)] = 10.0
    fov_deg: Annotated[float, Field(ge=1, le=170)] = 60.0
    encoding: Encoding = "raw"
    jpeg_quality: Annotated[int, Field(ge=1, le=100)] = 90
    png_level: Annotated[int, Field(ge=0, le=9)] = 1
    passes: Annotated[list[PassName], Field(min_length=1, max_length=4)] = ["rgb"]
    streaming: bool = True
    buffer_frames: Annotated[int, Field(ge=1, le=300)] = 30
    # Per-object ground truth in every frame header (FrameHeader.objects); it needs the
    # instance pass, which is then rendered even when not in ``passes`` (and not sent).
    ground_truth: bool = True
    lens_model: LensModel = "pinhole"
    dist_coeffs: Annotated[list[Finite], Field(max_length=8)] = []
    sensor: SensorModel | None = None
    motion_blur: MotionBlur | None = None
    rolling_shutter: RollingShutter | None = None
    # The clipping planes: nothing nearer than near_m or farther than far_m is drawn (depth and
    # ground truth alike). null: 0.05 m, and the scene's extent (its box's diagonal); every
    # frame header carries the planes it was rendered with. Depth's relative error grows with
    # distance / near_m: 1e-3 beyond 1 km at 0.05 m, 1.4e-4 at 10 km at 0.5 m (docs/datasets.md).
    near_m: Annotated[float, Field(gt=0, le=1000, allow_inf_nan=False)] | None = None
    far_m: Annotated[float, Field(gt=0, le=1_000_000, allow_inf_nan=False)] | None = None

    @model_validator(mode="after")
    def _clip_planes(self):
        if self.near_m is not None and self.far_m is not None and not self.far_m > self.near_m:
            raise ValueError(f"far_m ({self.far_m:g}) must be beyond near_m ({self.near_m:g})")
        return self

    @model_validator(mode="after")
    def _unique_passes(self):
        if len(set(self.passes)) != len(self.passes):
            raise ValueError(f"passes repeat a name: {self.passes}")
        return self

    @model_validator(mode="after")
    def _lens_images(self):
        if self.lens_model != "pinhole" or self.dist_coeffs:
            from mss_client.geometry import lens_problem  # numpy: only for cameras with a lens

            problem = lens_problem(self.width_px, self.height_px, self.fov_deg, self.lens_model, self.dist_coeffs)
            if problem:
                raise ValueError(problem)
        return self


class PTZLimits(Message):
    """A PTZ head moves no faster than this (degrees per second; zoom in fov degrees per second)."""

    max_pan_dps: Annotated[float, Field(gt=0, le=720)] = 90.0
    max_tilt_dps: Annotated[float, Field(gt=0, le=720)] = 60.0
    max_zoom_dps: Annotated[float, Field(gt=0, le=720)] = 30.0


#: What each camera type may do after creation (the server enforces it; clients and GUIs
#: read it to offer only what is allowed). No camera rolls.
CAMERA_MOTIONS: dict[str, frozenset[str]] = {
    "fixed": frozenset({"zoom"}),
    "ptz": frozenset({"rotate", "zoom", "presets"}),
    "mobile": frozenset({"move", "rotate", "zoom"}),
}


class CameraSpec(CameraParams):
    """Everything needed to create a camera. ``look_at_m``, when given, aims the camera at that
    point, in the frame of ``position_m`` (it sets pan and tilt; ``pan_deg``/``tilt_deg`` are then
    ignored). With ``parent`` (an entity name) the camera rides that entity:
    ``position_m``/``pan_deg``/``tilt_deg`` are in the entity's frame (x forward, y left, z up),
    measured from ``mount`` when one is named."""

    name: CameraName
    type: CameraType = "fixed"
    position_m: Vec3 = (0.0, 0.0, 0.0)
    pan_deg: Finite = 0.0
    tilt_deg: Annotated[float, Field(ge=-90, le=90)] = 0.0
    look_at_m: Vec3 | None = None  # instead of pan/tilt
    parent: CameraName | None = None
    mount: CameraName | None = None
    ptz: PTZLimits = PTZLimits()


class CameraInfo(Message):
    """A camera as the server sees it now. ``owner`` is the creating client's ``client_id``
    (null for scene cameras); ``world_from_camera`` is null while the camera's parent entity is
    not in the world."""

    name: str
    kind: CameraKind
    type: CameraType
    owner: str | None  # the client that created it; None for scene cameras and orphans (their client left without a goodbye)
    parent: str | None
    mount: str | None
    position_m: Vec3
    pan_deg: float
    tilt_deg: float
    target_pan_deg: float  # where a PTZ head is heading (equal to pan_deg when it is still)
    target_tilt_deg: float
    target_fov_deg: float
    params: CameraParams
    ptz: PTZLimits
    presets: list[str]
    world_from_camera: list[list[float]] | None  # None while its parent entity is not in the world
    K: list[list[float]]
    frames_sent: int
    next_seq: int


class CameraStats(Message):
    """Per-camera statistics in `status`."""

    name: str
    streaming: bool
    requested_fps: float
    delivered_fps: float  # frames published per second of wall time, recent window
    frames_sent: int
    dropped: int  # capture instants skipped because rendering fell behind (continuous mode)
    publish_dropped: int = 0  # rendered frames the publisher's bounded queue had no room for (encoding fell behind)
    render_errors: int = 0  # instants whose render failed for this camera (also counted in `dropped`)
    last_error: str | None = None  # the latest render failure, with its tick


class WorkerStats(Message):
    """A render worker process in `status` (a server started with workers: docs/scale_out.md)."""

    id: str  # the worker's socket identity (hex), as the server's log names it
    host: str
    pid: int
    ready: bool  # false while it loads the scene
    cameras: list[str]  # the cameras it renders


# -- requests ---------------------------------------------------------------------------------


class Request(Message):
    id: Annotated[int, Field(ge=0, le=2**53)]
    v: Literal[1] = PROTOCOL_VERSION


class Hello(Request):
    """Introduce yourself; the reply describes the server, the scene and where frames are published."""

    type: Literal["hello"] = "hello"
    client_name: Annotated[str, Field(max_length=100)] = ""


class CreateCamera(Request):
    """Create a user camera (owned by this client). Names are unique across all cameras."""

    type: Literal["create_camera"] = "create_camera"
    camera: CameraSpec


class DeleteCamera(Request):
    """Delete a user camera. Scene cameras cannot be deleted (stop them instead)."""

    type: Literal["delete_camera"] = "delete_camera"
    name: CameraName


class ListCameras(Request):
    """Every camera: user cameras of all clients and the scene's pre-installed cameras."""

    type: Literal["list_cameras"] = "list_cameras"


class GetCamera(Request):
    """One camera's current state."""

    type: Literal["get_camera"] = "get_camera"
    name: CameraName


class CameraChanges(Message):
    """A partial :class:`CameraParams`: only the fields given change."""

    width_px: Annotated[int, Field(ge=MIN_SIZE_PX, le=MAX_WIDTH_PX)] | None = None
    height_px: Annotated[int, Field(ge=MIN_SIZE_PX, le=MAX_HEIGHT_PX)] | None = None
    fps: Annotated[float, Field(ge=MIN_FPS, le=1000, allow_inf_nan=False)] | None = None
    fov_deg: Annotated[float, Field(ge=1, le=170)] | None = None
    encoding: Encoding | None = None
    jpeg_quality: Annotated[int, Field(ge=1, le=100)] | None = None
    png_level: Annotated[int, Field(ge=0, le=9)] | None = None
    passes: Annotated[list[PassName], Field(min_length=1, max_length=4)] | None = None
    streaming: bool | None = None
    buffer_frames: Annotated[int, Field(ge=1, le=300)] | None = None
    ground_truth: bool | None = None
    lens_model: LensModel | None = None
    dist_coeffs: Annotated[list[Finite], Field(max_length=8)] | None = None
    sensor: SensorModel | Literal[False] | None = None  # replaces the whole sensor; false turns it off
    motion_blur: MotionBlur | Literal[False] | None = None  # likewise
    rolling_shutter: RollingShutter | Literal[False] | None = None  # likewise
    near_m: Annotated[float, Field(gt=0, le=1000, allow_inf_nan=False)] | Literal[False] | None = None  # false: back to the default
    far_m: Annotated[float, Field(gt=0, le=1_000_000, allow_inf_nan=False)] | Literal[False] | None = None  # likewise


class SetCamera(Request):
    """Change parameters of a camera while it streams; they apply from its next frame. Starting and stopping a camera is `streaming`."""

    type: Literal["set_camera"] = "set_camera"
    name: CameraName
    changes: CameraChanges


class MoveCamera(Request):
    """Translate (mobile cameras only). ``relative``: ``position_m`` is a displacement in
    the camera's parent frame (the world, or its entity)."""

    type: Literal["move_camera"] = "move_camera"
    name: CameraName
    position_m: Vec3
    relative: bool = False


class RotateCamera(Request):
    """Pan (about the vertical) and tilt (about the camera's x); mobile and PTZ cameras.
    No camera rolls. A PTZ head turns towards the target at its maximum speeds."""

    type: Literal["rotate_camera"] = "rotate_camera"
    name: CameraName
    pan_deg: Finite = 0.0
    tilt_deg: Finite = 0.0
    relative: bool = False


class ZoomCamera(Request):
    """Change the field of view; a PTZ camera gets there at its maximum zoom speed, the
    others at once."""

    type: Literal["zoom_camera"] = "zoom_camera"
    name: CameraName
    fov_deg: Finite
    relative: bool = False


class SavePreset(Request):
    """Store a PTZ camera's current pan, tilt and fov under a name."""

    type: Literal["save_preset"] = "save_preset"
    name: CameraName
    preset: CameraName


class GotoPreset(Request):
    """Turn a PTZ camera to a stored preset's pan, tilt and fov (at its maximum speeds)."""

    type: Literal["goto_preset"] = "goto_preset"
    name: CameraName
    preset: CameraName


class SetMode(Request):
    """Switch between `continuous` and `on_demand` (and set the real-time factor of continuous mode). Switching to continuous answers waiting frame requests with `wrong_mode`."""

    type: Literal["set_mode"] = "set_mode"
    mode: Mode
    real_time_factor: Annotated[float, Field(gt=0, le=100)] | None = None


class RequestFrame(Request):
    """On demand: advance the world to the next capture instant of any streaming camera,
    render the cameras due then, and reply when they are published. With several
    on-demand clients the world advances once every one of them has asked (a barrier)."""

    type: Literal["request_frame"] = "request_frame"


class GetFrame(Request):
    """Fetch a frame from a camera's buffer (its last ``buffer_frames``): the newest when
    ``seq`` is None. The reply is followed by the frame's binary parts."""

    type: Literal["get_frame"] = "get_frame"
    name: CameraName
    seq: Annotated[int, Field(ge=0)] | None = None


class GetStatus(Request):
    """Clock, mode and per-camera requested and delivered fps and dropped frames."""

    type: Literal["get_status"] = "get_status"


class GetMap(Request):
    """A top-down orthographic image of the whole scene, north up (image right = world +X,
    image up = world +Y), for placing cameras on it. The area is the scene's static objects
    grown by ``margin_m``; ``height_px`` None follows its aspect ratio. The view is cut at
    ``cut_height_m`` (what lies above, such as a hall's ceiling, is left out); None: above
    everything. Rendered with Workbench. The reply is followed by the passes' binary parts."""

    type: Literal["get_map"] = "get_map"
    width_px: Annotated[int, Field(ge=MIN_SIZE_PX, le=MAX_WIDTH_PX)] = 512
    height_px: Annotated[int, Field(ge=MIN_SIZE_PX, le=MAX_HEIGHT_PX)] | None = None
    passes: Annotated[list[Literal["rgb", "semantic"]], Field(min_length=1, max_length=2)] = ["rgb", "semantic"]
    margin_m: Annotated[float, Field(ge=0, le=10_000, allow_inf_nan=False)] = 2.0
    cut_height_m: Finite | None = None


class Goodbye(Request):
    """Leave: the client's user cameras are deleted and it leaves the on-demand barrier."""

    type: Literal["goodbye"] = "goodbye"


AnyRequest = Annotated[
    Union[
        Hello, CreateCamera, DeleteCamera, ListCameras, GetCamera, SetCamera, MoveCamera, RotateCamera,
        ZoomCamera, SavePreset, GotoPreset, SetMode, RequestFrame, GetFrame, GetStatus, GetMap, Goodbye,
    ],
    Field(discriminator="type"),
]
REQUEST_ADAPTER: TypeAdapter = TypeAdapter(AnyRequest)


# -- replies ----------------------------------------------------------------------------------


class Reply(Message):
    id: int | None  # the request's id; None only when the request was too broken to have one
    v: Literal[1] = PROTOCOL_VERSION


class SemanticClassInfo(Message):
    """One of the semantic classes (docs/semantics.md): its id in semantic maps, its name and palette colour."""

    id: int
    name: str
    rgb: tuple[int, int, int]


class EntityInfo(Message):
    """A moving entity cameras can ride (`parent`), with its mount points."""

    name: str
    class_name: str
    instance_id: int
    mounts: list[str]


class HelloReply(Reply):
    """Server and protocol version, your client id, the scene, its classes and palette, its cameras and entities, and the frame endpoint."""

    type: Literal["hello_reply"] = "hello_reply"
    server_version: str
    protocol_version: int = PROTOCOL_VERSION
    client_id: str
    scene: str
    scene_description: str
    classes: list[SemanticClassInfo]
    scene_cameras: list[str]
    entities: list[EntityInfo]
    publish_endpoint: str
    mode: Mode
    real_time_factor: float
    lease_timeout_s: float = 10.0  # an on-demand client silent for longer (and not waiting) leaves the barrier


class CameraCreated(Reply):
    """The new camera; `notes` list adjustments the server made."""

    type: Literal["camera_created"] = "camera_created"
    camera: CameraInfo
    notes: list[str] = []  # adjustments the server made, e.g. "fps 45 is above 30: set to 30"


class CameraDeleted(Reply):
    """The camera is gone, with its buffer."""

    type: Literal["camera_deleted"] = "camera_deleted"
    name: str


class CameraList(Reply):
    """All cameras."""

    type: Literal["camera_list"] = "camera_list"
    cameras: list[CameraInfo]


class CameraState(Reply):
    """Answer to get/set/move/rotate/zoom/preset requests: the camera after the change."""

    type: Literal["camera_state"] = "camera_state"
    camera: CameraInfo
    notes: list[str] = []


class ModeSet(Reply):
    """The mode now in force."""

    type: Literal["mode_set"] = "mode_set"
    mode: Mode
    real_time_factor: float


class PublishedFrame(Message):
    """A frame published for an on-demand instant."""

    camera: str
    seq: int


class FrameDone(Reply):
    """On demand: the instant rendered and the frames published for it (they are in the cameras' buffers too), and the world events since the previous instant (every on-demand client gets every tick's events, whichever cameras were due)."""

    type: Literal["frame_done"] = "frame_done"
    tick: int
    sim_time_s: float
    frames: list[PublishedFrame]
    events: list["WorldEvent"] = []


class FrameReply(Reply):
    """A buffered frame: its header here, its parts as the following binary frames."""

    type: Literal["frame_reply"] = "frame_reply"
    header: "FrameHeader"


class MapImage(Reply):
    """The top-down map: the area it covers and its pixel grid, then one binary part per pass
    (described in ``passes``, raw). ``bounds_m`` = [x_min, y_min, x_max, y_max] is the area
    the image covers exactly (pixels square, ``metres_per_px`` on a side); the centre of
    pixel (u, v) is the world point (x, y, 1) = ``world_from_pixel`` @ (u, v, 1), i.e.
    x = x_min + (u + 0.5)·m, y = y_max − (v + 0.5)·m. ``scene_bounds_m`` is the scene's
    box [x_min, y_min, z_min, x_max, y_max, z_max]; ``camera_height_m`` where the view was cut."""

    type: Literal["map_image"] = "map_image"
    bounds_m: tuple[float, float, float, float]
    width_px: int
    height_px: int
    metres_per_px: float
    world_from_pixel: list[list[float]]
    scene_bounds_m: tuple[float, float, float, float, float, float]
    camera_height_m: float
    passes: list["PassInfo"]


class Status(Reply):
    """The server's clock, mode, clients and per-camera statistics."""

    type: Literal["status"] = "status"
    tick: int
    sim_time_s: float
    mode: Mode
    real_time_factor: float
    clients: int
    on_demand_waiting: int
    cameras: list[CameraStats]
    workers: list[WorkerStats] = []  # render workers; empty when the server renders in its own process
    state_error: str | None = None  # with --state: why the last write failed (retried until one succeeds); null: written


class Bye(Reply):
    """Goodbye acknowledged; the user cameras that were deleted with this client."""

    type: Literal["bye"] = "bye"
    deleted_cameras: list[str]


ErrorCode = Literal[
    "bad_request",  # not JSON, wrong fields or values (``details`` lists pydantic's errors)
    "unsupported_version",
    "not_found",  # no such camera, entity, mount or preset
    "name_taken",
    "not_permitted",  # the camera type forbids it, or the camera is a scene camera
    "not_owner",  # the camera belongs to another client (the server can allow foreign control)
    "quota_exceeded",  # the client's camera count or pixel rate would exceed the server's limit
    "wrong_mode",
    "no_streaming_camera",  # on demand with no camera streaming: nothing to advance to
    "shutting_down",
    "internal",
]


class ErrorReply(Reply):
    """The request was not carried out; nothing changed."""

    type: Literal["error"] = "error"
    code: ErrorCode
    message: str
    details: list[dict[str, Any]] = []


AnyReply = Annotated[
    Union[HelloReply, CameraCreated, CameraDeleted, CameraList, CameraState, ModeSet, FrameDone, FrameReply, MapImage, Status, Bye, ErrorReply],
    Field(discriminator="type"),
]
REPLY_ADAPTER: TypeAdapter = TypeAdapter(AnyReply)


# -- frames -----------------------------------------------------------------------------------


class PassInfo(Message):
    """One binary part of a frame: ``raw`` is C-order ``dtype`` × ``shape``; ``jpeg`` and
    ``png`` are the encoded file (decode to ``shape``)."""

    name: PassName
    encoding: Encoding
    dtype: Literal["uint8", "uint32", "float32"]
    shape: list[int]
    nbytes: int


Box2D = tuple[int, int, int, int]
Box2DFloat = tuple[float, float, float, float]


COCO_KEYPOINTS = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
                  "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
                  "left_knee", "right_knee", "left_ankle", "right_ankle")
PERSON_JOINTS = ("pelvis", "spine", "chest", "neck", "head", "upper_arm_l", "forearm_l", "hand_l", "upper_arm_r",
                 "forearm_r", "hand_r", "thigh_l", "shin_l", "foot_l", "thigh_r", "shin_r", "foot_r", "head_top",
                 "hand_tip_l", "hand_tip_r", "toe_l", "toe_r", "heel_l", "heel_r")


class ObjectTruth(Message):
    """Ground truth of one entity (a mover: person, vehicle, aircraft) in one frame. Listed
    when any part of its unoccluded silhouette falls inside the image, even if it is fully
    hidden behind something (then ``box_px`` is null and ``visible_px`` 0). Static scenery is
    not listed (its objects have instance ids of their own in the instance pass, where 0 is no
    object). ``instance_id`` is the entity's id in the instance pass: the same in every
    camera and for the whole run (never reused). Pixel boxes are ``[x_min, y_min, x_max,
    y_max]`` in the OpenCV pixel frame (the centre of pixel (u, v) at integer coordinates).
    ``box_px``: the tight box of the object's visible pixels in the instance pass, as pixel
    indices with the maxima exclusive (``x_max - x_min`` is the width in pixels; it equals
    the bounding box of ``instance == instance_id``). ``amodal_box_px``: the box around the
    projection of its 3-D box (clipped at the near plane), in continuous pixel coordinates
    (pixel u covers u - 0.5 … u + 0.5); it may extend past the image, except for an object
    crossing the camera's plane (partly behind the camera), whose amodal box is that of its
    part inside the view frustum. ``silhouette_px``: the pixels inside the image its posed 3-D
    model would cover if nothing occluded it, counting every visible pixel too (so
    ``visible_px`` ≤ ``silhouette_px``).
    ``visible_fraction`` = ``visible_px`` / ``silhouette_px`` (occlusion by other things,
    inside the image); ``truncation``: the fraction of its whole unoccluded silhouette that
    lies outside the image (0 = fully inside); the fraction of it that you see is
    ``visible_fraction × (1 − truncation)``. The 3-D box is tight around the posed model, in
    its own frame (x forward, y left, z up): ``center_m`` (world), ``size_m`` (length along
    its heading, width, height), ``yaw_deg`` (heading: counter-clockwise from world +X,
    -180…180). ``foot_m``: the bottom centre of the 3-D box (the point on the ground under a
    person or vehicle; for aircraft the bottom of the box, above the ground).
    People also carry their ``identity`` (an integer that names the same person in every
    camera, frame and replay), ``keypoints_px``: COCO's 17 keypoints (nose, eyes, ears,
    shoulders, elbows, wrists, hips, knees, ankles; ``protocol.COCO_KEYPOINTS``) as
    ``(u, v, visibility)`` in this camera's image (its lens included) with COCO's flags —
    2 the keypoint's pixel shows this person (face points also facing the camera, and not inside a full-face helmet), 1 in front
    of the camera but occluded or outside the image, 0 behind the camera (u = v = 0);
    ``joints_m``: the 3-D joints (``protocol.PERSON_JOINTS``) in world metres; and
    ``attributes``: what they look like (build, height_m, skin, hair style and colour, top,
    bottom, patterns, shoes, accessories, with sRGB colours)."""

    instance_id: int
    name: str  # the entity's name, e.g. "bus", "vehicle.f0.3", "person.12"
    class_name: str
    class_id: int  # its id in the semantic pass
    box_px: Box2D | None
    amodal_box_px: Box2DFloat
    visible_px: int
    silhouette_px: int
    visible_fraction: float
    truncation: float
    center_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    yaw_deg: float
    foot_m: tuple[float, float, float]
    # People only (null for anything else): who they are and where their body is.
    identity: int | None = None  # the same person in every camera, frame and run of the world
    keypoints_px: list[tuple[float, float, int]] | None = None  # COCO-17 order: (u, v, visibility 0/1/2)
    joints_m: list[tuple[float, float, float]] | None = None  # world metres, in protocol.PERSON_JOINTS order
    attributes: dict[str, Any] | None = None  # clothing, colours, hair, accessories, height (docs/protocol.md)


class WorldEvent(Message):
    """A world event (see docs/datasets.md): ``lane_change`` (details: edge, from_lane,
    to_lane, direction left/right), ``overtake`` (``entity`` passed ``other`` on the same road
    edge in another lane), ``crossing_start`` / ``crossing_end`` (a pedestrian on / off a
    crossing). ``sim_time_s``: the first world state that shows it; a frame carries the
    events since the previous tick."""

    type: Literal["lane_change", "overtake", "crossing_start", "crossing_end"]
    sim_time_s: float
    entity: str
    instance_id: int
    other: str | None = None
    other_instance_id: int | None = None
    details: dict[str, Any] = {}


class FrameHeader(Message):
    """Frame metadata: which camera, which instant, the calibration at that instant (``K``, ``dist_coeffs``, ``world_from_camera``), the parts that follow, the pose of every entity (shared by all cameras at this tick) and the ground truth of each entity in this camera's view (``objects``, see :class:`ObjectTruth`). A frame's ground truth travels in its own header."""

    camera: str
    seq: int  # per camera, from 0, +1 per published frame: a gap means a lost frame
    tick: int  # the world tick: equal ticks = the same world instant, in every camera
    sim_time_s: float
    wall_time_s: float  # server's time.time() when published
    width_px: int
    height_px: int
    fov_deg: float
    K: list[list[float]]
    world_from_camera: list[list[float]]
    passes: list[PassInfo]
    # Ground truth of the instant: every entity's pose (same for all cameras at this tick).
    entities: list[dict[str, Any]] = []
    # The lens, as OpenCV reads it (docs/sensor.md): "pinhole" with dist_coeffs zero (an ideal
    # pinhole); "brown_conrady": (k1, k2, p1, p2, k3[, k4, k5, k6]) for cv2.projectPoints /
    # cv2.undistort; "fisheye": (k1, k2, k3, k4) for cv2.fisheye.
    dist_coeffs: list[float] = [0.0, 0.0, 0.0, 0.0, 0.0]
    lens_model: LensModel = "pinhole"
    # The exposure this frame was taken with, for a camera with a ``sensor`` (auto-exposure changes it).
    exposure_s: float | None = None
    iso: float | None = None
    # A rolling-shutter camera's readout (first row to last; the middle row is read at
    # ``sim_time_s``); null for a global shutter.
    readout_s: float | None = None
    # The clipping planes this frame was rendered with (the camera's, or the defaults).
    near_m: float | None = None
    far_m: float | None = None
    # Per-object ground truth in this camera (ObjectTruth); empty when the camera's
    # ``ground_truth`` is off.
    objects: list[ObjectTruth] = []
    # World events since the previous tick (the same in every camera rendered at this tick).
    events: list[WorldEvent] = []


FrameReply.model_rebuild()
MapImage.model_rebuild()
FrameDone.model_rebuild()
