"""The run configuration: a TOML file, then command-line overrides, into frozen dataclasses.

Loaded once in cli.main and passed down. Every key, with its unit and default, is listed in
DEFAULT_TOML below (also `parcelorient config` prints it) and in the README.
"""

from __future__ import annotations

import enum
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from parcelorient.detect.base import DetectorKind
from parcelorient.detect.belt import BeltDetectorSettings
from parcelorient.detect.yolo import YoloSettings
from parcelorient.line.angle_type import THESIS_RANGES, AngleTypes
from parcelorient.line.track import TrackSettings
from parcelorient.messages import QueuePolicy
from parcelorient.sources.base import SourceKind
from parcelorient.types import AngleType, ArrowPosition, Face, Method, View


DEFAULT_TOML = """\
# parcelorient configuration. Every key is optional; these are the defaults.
source = "sim"            # sim | realsense | video (video: set cameras.<view>.path)
method = "default"        # default (ours) | thesis (the thesis's own algorithms)
scenario = "default"      # simulator scenario: a built-in name or a path to a .toml file
history = "history.csv"   # CSV history (thesis Table 4.3); appended to, created with its header ("": none)
parcels = "parcels.csv"   # one row per parcel, written as it leaves the views; appended to likewise ("": none)
duration_s = 0            # stop after this many seconds (0: run until the source ends or Ctrl-C)
realtime = true           # sim: pace frames to the wall clock like a live camera
pair_tolerance_s = 0.05   # top and side frames closer in time than this are merged

[cameras.top]
serial = ""               # RealSense serial ("" = first connected camera)
path = ""                 # recording for --source video: video file, image folder or .bag
roi = []                  # region of interest, [[u, v], ...] pixels; [] = the belt area
belt_axis_deg = 0.0       # belt running direction in the image (uncalibrated cameras only)
face = "horizontal"       # face the detector outlines: horizontal (top face) | vertical | any
measure_angle = true      # this camera measures the rotation angle (thesis: the top camera)
arrow_position = "Top"    # what an arrow seen by this camera means: Top | Side
eye_mm = []               # camera pose in the belt frame for real cameras: centre [x, y, z] ...
target_mm = []            # ... and a point it looks at; [] = uncalibrated
rotation = []             # ... or, instead of target_mm, its exact orientation (rows: image right, down, view) (`parcelorient calibrate`)
intrinsics = []           # recordings only: [width, height, fx, fy, cx, cy] px (RealSense reports its own)
detector = "belt"         # belt (model-free, depth) | model (the shipped ONNX model) | onnx | darknet
model = ""                # onnx: a YOLO .onnx file; darknet: a .cfg file
weights = ""              # darknet: its .weights file

[cameras.side]
serial = ""
path = ""
roi = []
belt_axis_deg = 0.0
face = "vertical"
measure_angle = false
arrow_position = "Side"
eye_mm = []
target_mm = []
rotation = []
intrinsics = []
detector = "belt"
model = ""
weights = ""

[detect]                  # the model-free belt detector
scale = 4                 # segmentation grid subsampling
min_height_mm = 50.0      # lower things are belt (paper, stickers)
max_height_mm = 1000.0
belt_width_mm = 700.0
jump_mm = 30.0            # depth step that separates two touching surfaces
min_area_px = 1500        # smallest parcel, full-resolution pixels
min_face_mm = 80.0        # shortest side of a parcel's top face: touching parcels are split by shape into faces this wide (0: never)
colour_threshold = 4.0    # without depth: distance from the belt colour

[model]                   # how a learned detector (detector = model | onnx | darknet) runs
provider = "cpu"          # ONNX Runtime execution provider: cpu | cuda | tensorrt | openvino
threads = 1               # its threads per camera (0: ONNX Runtime's choice)
imgsz = 0                 # input size for models with a dynamic input (0: the model's own)
score_threshold = 0.25    # lowest class score kept
iou_threshold = 0.45      # NMS overlap (rotated IoU for oriented boxes)
layout = "auto"           # output layout: auto | v5 | v8 | obb
classes = []              # class names kept, e.g. ["box"]; [] = all

[measure]                 # the default method's measurement
reread_every = 4          # read a parcel's mark afresh every this many frames, carry it over between (1: every frame)
max_belt_speed_m_s = 2.5  # the fastest the belt runs: how far a parcel can move between two frames

[track]                   # one id per parcel across frames and cameras (belt-frame tracking)
belt_speed_m_s = 0.0      # the belt's speed; 0: estimated from the tracks (shown live)
tolerance_mm = 30.0       # how far one box may stick out of another and still lie inside it
gate_mm = 60.0            # the largest matching cost accepted (mm)
lost_after_s = 0.5        # a parcel no camera has seen this long is finished
min_observations = 3      # the fewest sightings of a parcel for a record (fewer: a flicker)

[angle_types]             # thesis Table 4.4: [[low, high], ...] degrees, low included
acute = [[50.0, 85.0]]
right = [[85.0, 100.0]]
obtuse = [[100.0, 130.0]]
straight = [[40.0, 50.0], [130.0, 150.0]]

[thesis]                  # the thesis method's colour threshold for "bourbon" parcels (OpenCV HSV)
hsv_lower = [5, 60, 60]
hsv_upper = [30, 255, 255]

[queue]
size = 64                 # observations waiting between a camera and the decision process
policy = "drop-oldest"    # drop-oldest (count and show drops) | block

[dashboard]               # the live web page of `parcelorient run` (docs/DASHBOARD.md)
enabled = true
host = "127.0.0.1"        # address it listens on; any other than loopback needs the access token
port = 8000               # 0: any free port (printed at start)
token = ""                # access token; "" = a new one is made at each start and printed
frames_per_s = 5.0        # camera pictures per camera and second offered to the browser
width = 640               # their width, pixels (JPEG)
allowed_hosts = []        # host names (besides IP addresses and localhost) the page may be reached by
"""


class ConfigError(ValueError):
    """A config file or value is wrong; the message names the key and what it must be."""


@dataclass(frozen=True, slots=True)
class CameraConfig:
    """One camera's settings (see DEFAULT_TOML for each key)."""

    view: View
    serial: str = ""
    path: str = ""
    roi: tuple[tuple[float, float], ...] = ()
    belt_axis_deg: float = 0.0
    face: Face = Face.HORIZONTAL
    measure_angle: bool = True
    arrow_position: ArrowPosition = ArrowPosition.TOP
    eye_mm: tuple[float, ...] = ()
    target_mm: tuple[float, ...] = ()
    rotation: tuple[tuple[float, ...], ...] = ()
    intrinsics: tuple[float, ...] = ()
    detector: DetectorKind = DetectorKind.BELT
    model: str = ""
    weights: str = ""

    def __post_init__(self) -> None:
        key = f"cameras.{self.view.value}"
        if self.detector in (DetectorKind.ONNX, DetectorKind.DARKNET) and not self.model:
            what = "a YOLO .onnx file" if self.detector is DetectorKind.ONNX else "a darknet .cfg file"
            raise ConfigError(f"{key}.detector = {self.detector.value!r} needs {key}.model = {what}")
        if self.detector is DetectorKind.DARKNET and not self.weights:
            raise ConfigError(f"{key}.detector = \"darknet\" needs {key}.weights = its .weights file")
        if self.roi and (len(self.roi) < 3 or any(len(p) != 2 for p in self.roi)):
            raise ConfigError(f"{key}.roi must be [] or at least 3 points [[u, v], ...]")
        if self.arrow_position is ArrowPosition.NONE:
            raise ConfigError(f"{key}.arrow_position must be Top or Side")
        if self.rotation:
            r = np.asarray(self.rotation, dtype=np.float64)
            if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0:
                raise ConfigError(f"{key}.rotation must be [] or a 3 x 3 rotation matrix (rows: the image's right, "
                                  "down and viewing direction in belt coordinates)")
            if len(self.eye_mm) != 3 or self.target_mm:
                raise ConfigError(f"{key}.rotation needs eye_mm = [x, y, z] and target_mm = [] (one pose, not two)")
        elif (len(self.eye_mm), len(self.target_mm)) not in ((0, 0), (3, 3)):
            raise ConfigError(f"{key}.eye_mm and target_mm must both be [] or both [x, y, z]")
        if len(self.intrinsics) not in (0, 6) or (self.intrinsics and min(self.intrinsics[:4]) <= 0):
            raise ConfigError(f"{key}.intrinsics must be [] or [width, height, fx, fy, cx, cy] with positive sizes")


def _default_camera(view: View) -> CameraConfig:
    if view is View.TOP:
        return CameraConfig(View.TOP)
    return CameraConfig(View.SIDE, face=Face.VERTICAL, measure_angle=False, arrow_position=ArrowPosition.SIDE)


@dataclass(frozen=True, slots=True)
class QueueConfig:
    size: int = 64
    policy: QueuePolicy = QueuePolicy.DROP_OLDEST

    def __post_init__(self) -> None:
        if not isinstance(self.size, int) or self.size < 1:
            raise ConfigError(f"queue.size = {self.size!r} must be an integer >= 1")


@dataclass(frozen=True, slots=True)
class MeasureConfig:
    reread_every: int = 4
    max_belt_speed_m_s: float = 2.5

    def __post_init__(self) -> None:
        if not isinstance(self.reread_every, int) or self.reread_every < 1:
            raise ConfigError(f"measure.reread_every = {self.reread_every!r} must be an integer >= 1")
        if self.max_belt_speed_m_s <= 0:
            raise ConfigError(f"measure.max_belt_speed_m_s = {self.max_belt_speed_m_s} must be > 0")


@dataclass(frozen=True, slots=True)
class ThesisConfig:
    hsv_lower: tuple[int, int, int] = (5, 60, 60)
    hsv_upper: tuple[int, int, int] = (30, 255, 255)

    def __post_init__(self) -> None:
        for key in ("hsv_lower", "hsv_upper"):
            v = getattr(self, key)
            if len(v) != 3 or not all(isinstance(x, int) and 0 <= x <= 255 for x in v):
                raise ConfigError(f"thesis.{key} = {list(v)} must be three integers 0-255 (OpenCV HSV)")


@dataclass(frozen=True, slots=True)
class DashboardConfig:
    enabled: bool = True
    host: str = "127.0.0.1"
    port: int = 8000
    token: str = ""
    frames_per_s: float = 5.0
    width: int = 640
    allowed_hosts: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.port, int) or not 0 <= self.port <= 65535:
            raise ConfigError(f"dashboard.port = {self.port!r} must be an integer 0-65535 (0: any free port)")
        if not self.host:
            raise ConfigError('dashboard.host must be an address, e.g. "127.0.0.1" or "0.0.0.0"')
        if not 0 < self.frames_per_s <= 30:
            raise ConfigError(f"dashboard.frames_per_s = {self.frames_per_s} must be > 0 and <= 30")
        if not isinstance(self.width, int) or not 160 <= self.width <= 1920:
            raise ConfigError(f"dashboard.width = {self.width!r} must be an integer 160-1920")
        if self.token and (len(self.token) < 8 or not self.token.isascii() or not self.token.isprintable()
                           or " " in self.token):
            raise ConfigError("dashboard.token must be at least 8 printable ASCII characters without spaces")
        if not all(isinstance(h, str) and h for h in self.allowed_hosts):
            raise ConfigError('dashboard.allowed_hosts must be a list of host names, e.g. ["line3.example"]')


@dataclass(frozen=True, slots=True)
class Config:
    source: SourceKind = SourceKind.SIM
    method: Method = Method.DEFAULT
    scenario: str = "default"
    history: Path | None = Path("history.csv")  # None: no history sink
    parcels: Path | None = Path("parcels.csv")  # None: no parcels sink
    duration_s: float = 0.0
    realtime: bool = True
    pair_tolerance_s: float = 0.05
    cameras: dict[View, CameraConfig] = field(default_factory=lambda: {v: _default_camera(v) for v in View})
    detect: BeltDetectorSettings = field(default_factory=BeltDetectorSettings)
    measure: MeasureConfig = field(default_factory=MeasureConfig)
    model: YoloSettings = field(default_factory=YoloSettings)
    track: TrackSettings = field(default_factory=TrackSettings)  # [track], belt speeds as set there
    angle_types: AngleTypes = field(default_factory=AngleTypes)
    thesis: ThesisConfig = field(default_factory=ThesisConfig)
    queue: QueueConfig = field(default_factory=QueueConfig)
    dashboard: DashboardConfig = field(default_factory=DashboardConfig)
    config_path: Path | None = None

    def __post_init__(self) -> None:
        if self.duration_s < 0:
            raise ConfigError(f"duration_s = {self.duration_s} must be >= 0")
        if self.pair_tolerance_s <= 0:
            raise ConfigError(f"pair_tolerance_s = {self.pair_tolerance_s} must be > 0")

    @property
    def tracking(self) -> TrackSettings:
        """The tracker's settings: the [track] section, with the fastest belt from [measure]."""
        return replace(self.track, max_speed_mm_s=self.measure.max_belt_speed_m_s * 1000.0)

    def with_overrides(self, **changes: Any) -> Config:
        """A copy with the given top-level keys changed (None values are ignored)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def with_detector(self, detector: DetectorKind | None, model: str | None = None,
                      weights: str | None = None) -> Config:
        """A copy with both cameras on the given detector (and model files); None leaves them as they are."""
        if detector is None and model is None and weights is None:
            return self
        changes: dict[str, Any] = {k: v for k, v in (("detector", detector), ("model", model), ("weights", weights))
                                   if v is not None}
        return replace(self, cameras={v: replace(c, **changes) for v, c in self.cameras.items()})


def _typed(key: str, value: Any, default: Any) -> Any:
    """Check a TOML value against the type of its default: lists become tuples, names become enums."""
    if isinstance(default, enum.Enum):
        by_name = {m.value.lower(): m for m in type(default)}
        if isinstance(value, str) and value.lower() in by_name:
            return by_name[value.lower()]
        allowed = " or ".join(m.value for m in type(default) if m.value != "None")
        raise ConfigError(f"{key} = {value!r} must be {allowed}")
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r} must be true or false")
        return value
    if isinstance(default, int):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r} must be an integer")
        return value
    if isinstance(default, float):
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r} must be a number")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {value!r} must be a string")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list):
            raise ConfigError(f"{key} = {value!r} must be a list")
        return tuple(tuple(v) if isinstance(v, list) else v for v in value)
    return value


def _build(cls, key: str, values: Any, base: Any, **fixed: Any):
    if not isinstance(values, dict):
        raise ConfigError(f"[{key}] must be a table")
    known = {f.name for f in fields(cls)} - set(fixed)
    kwargs = {}
    for name, value in values.items():
        if name not in known:
            raise ConfigError(f"unknown key {key}.{name}; known: {', '.join(sorted(known))}")
        kwargs[name] = _typed(f"{key}.{name}", value, getattr(base, name))
    try:
        return replace(base, **kwargs, **fixed)
    except ConfigError:
        raise
    except (TypeError, ValueError) as e:
        raise ConfigError(f"[{key}]: {e}") from None


def _track(values: Any, base: TrackSettings) -> TrackSettings:
    """[track]: the tracker's settings, its belt speed given in m/s like [measure]'s."""
    if not isinstance(values, dict):
        raise ConfigError("[track] must be a table")
    values = dict(values)
    known = {"belt_speed_m_s", "tolerance_mm", "gate_mm", "lost_after_s", "min_observations"}
    for name in values:
        if name not in known:
            raise ConfigError(f"unknown key track.{name}; known: {', '.join(sorted(known))}")
    speed = _typed("track.belt_speed_m_s", values.pop("belt_speed_m_s", base.belt_speed_mm_s / 1000.0), 0.0)
    if speed < 0:
        raise ConfigError(f"track.belt_speed_m_s = {speed} must be >= 0 (0: estimate it)")
    return _build(TrackSettings, "track", values, base, belt_speed_mm_s=speed * 1000.0,
                  max_speed_mm_s=base.max_speed_mm_s)


def _camera(view: View, values: Any) -> CameraConfig:
    return _build(CameraConfig, f"cameras.{view.value}", values, _default_camera(view))


def _angle_types(values: Any) -> AngleTypes:
    if not isinstance(values, dict):
        raise ConfigError("[angle_types] must be a table")
    ranges = dict(THESIS_RANGES)
    names = {t.value.lower(): t for t in AngleType if t is not AngleType.NONE}
    for name, spans in values.items():
        if name not in names:
            raise ConfigError(f"unknown key angle_types.{name}; known: {', '.join(names)}")
        if not isinstance(spans, list) or not all(isinstance(s, list) and len(s) == 2 for s in spans):
            raise ConfigError(f"angle_types.{name} must be a list of [low, high] pairs, e.g. [[50, 85]]")
        ranges[names[name]] = tuple((float(a), float(b)) for a, b in spans)
    try:
        return AngleTypes(ranges)
    except ValueError as e:
        raise ConfigError(f"angle_types: {e}") from None


def config_from_dict(data: dict, path: Path | None = None) -> Config:
    """Validate parsed TOML into a Config; every unknown key or bad value raises ConfigError."""
    data = dict(data)
    base = Config()
    kwargs: dict[str, Any] = {"config_path": path}
    cameras = dict(base.cameras)
    for key, value in data.items():
        if key == "cameras":
            if not isinstance(value, dict):
                raise ConfigError("[cameras] must hold [cameras.top] and [cameras.side]")
            for name, cam in value.items():
                try:
                    view = View(name)
                except ValueError:
                    raise ConfigError(f"unknown camera cameras.{name}; use cameras.top and cameras.side") from None
                cameras[view] = _camera(view, cam)
        elif key == "detect":
            kwargs["detect"] = _build(BeltDetectorSettings, "detect", value, base.detect)
        elif key == "model":
            kwargs["model"] = _build(YoloSettings, "model", value, base.model)
        elif key == "measure":
            kwargs["measure"] = _build(MeasureConfig, "measure", value, base.measure)
        elif key == "angle_types":
            kwargs["angle_types"] = _angle_types(value)
        elif key == "track":
            kwargs["track"] = _track(value, base.track)
        elif key == "thesis":
            kwargs["thesis"] = _build(ThesisConfig, "thesis", value, base.thesis)
        elif key == "queue":
            kwargs["queue"] = _build(QueueConfig, "queue", value, base.queue)
        elif key == "dashboard":
            kwargs["dashboard"] = _build(DashboardConfig, "dashboard", value, base.dashboard)
        elif key == "method":
            kwargs["method"] = parse_method(value)
        elif key in ("history", "parcels"):
            name = _typed(key, value, "")
            kwargs[key] = Path(name) if name else None
        elif key in ("source", "scenario", "duration_s", "realtime", "pair_tolerance_s"):
            kwargs[key] = _typed(key, value, getattr(base, key))
        else:
            raise ConfigError(f"unknown key {key!r}; see `parcelorient config` for every key")
    kwargs["cameras"] = cameras
    return replace(base, **kwargs)


def parse_method(value: Any) -> Method:
    try:
        return Method(value)
    except ValueError:
        raise ConfigError(f"method = {value!r} must be one of {', '.join(m.value for m in Method)}") from None


def load_config(path: str | Path | None) -> Config:
    """The defaults, or a TOML config file laid over them."""
    if path is None:
        return Config()
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file {p} not found; `parcelorient config > {p.name}` writes one with every key") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read config file {p}: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"config file {p} is not valid TOML: {e}") from None
    return config_from_dict(data, p)


def write_pose(path: Path, view: View, eye_mm, rotation, intrinsics: tuple[float, ...] | None = None) -> None:
    """Set a camera's pose (and intrinsics, for recordings) in a config file, keeping the rest of
    the file and its comments as they are; the file is created if missing."""
    values = {"eye_mm": [round(float(c), 2) for c in eye_mm], "target_mm": [],
              "rotation": [[round(float(c), 6) for c in row] for row in np.asarray(rotation)]}
    if intrinsics is not None:
        values["intrinsics"] = [round(float(c), 3) for c in intrinsics]
    update_camera(path, view, values)


def write_roi(path: Path, view: View, roi_uv) -> None:
    """Set a camera's region of interest ([[u, v], ...] pixels, [] for none) in a config file, as
    write_pose does."""
    update_camera(path, view, {"roi": [[round(float(u), 1), round(float(v), 1)] for u, v in roi_uv]})


def update_camera(path: Path, view: View, values: dict[str, Any]) -> None:
    """Set keys of [cameras.<view>] in a config file, keeping the rest of the file and its comments
    as they are (the file is created if missing); a file that would not load is never written."""
    import tomlkit

    try:
        doc = tomlkit.parse(path.read_text(encoding="utf-8")) if path.exists() else tomlkit.document()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read config file {path}: {e}") from None
    except tomlkit.exceptions.ParseError as e:
        raise ConfigError(f"config file {path} is not valid TOML: {e}") from None
    cameras = doc.setdefault("cameras", tomlkit.table(is_super_table=True))
    camera = cameras.setdefault(view.value, tomlkit.table())
    for key, value in values.items():
        camera[key] = value
    config_from_dict(tomlkit.loads(tomlkit.dumps(doc)).unwrap(), path)
    try:
        path.write_text(tomlkit.dumps(doc), encoding="utf-8")
    except OSError as e:
        raise ConfigError(f"cannot write config file {path}: {e.strerror}") from None
