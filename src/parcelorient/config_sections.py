"""The config's sections as frozen dataclasses: each key field's default and meaning live here
(parcelorient.config_keys), the sections of other stages ([detect], [model], [track],
[angle_types]) beside those stages. parcelorient.config reads files into them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from parcelorient.config_keys import ConfigError, key, not_a_key, section
from parcelorient.detect.base import DetectorKind
from parcelorient.detect.belt import BeltDetectorSettings
from parcelorient.detect.yolo import YoloSettings
from parcelorient.line.angle_type import AngleTypes
from parcelorient.measure.base import MarkReader
from parcelorient.line.track import TrackSettings
from parcelorient.messages import QueuePolicy
from parcelorient.sources.base import SourceKind
from parcelorient.types import ArrowPosition, Face, Method, View


@dataclass(frozen=True, slots=True)
class CameraConfig:
    """One camera's settings, [cameras.<view>]; its defaults are the top camera's (VIEW_DEFAULTS)."""

    view: View = not_a_key("which camera: the table [cameras.<view>] it is read from")
    enabled: bool = key(True, "the line has this camera (false: a line with the other camera only)",
                        details="fields only the missing camera can measure come out empty or Unknown, with the reason")
    serial: str = key("", 'RealSense serial ("": the next connected camera; both "": the first two, in order)')
    path: str = key("", "recording for --source video: video file, image folder or .bag")
    roi: tuple[tuple[float, float], ...] = key(
        (), "region of interest, [[u, v], ...] pixels (thesis 4.3.5); [] = the belt area")
    belt_axis_deg: float = key(0.0, "belt running direction in the image, degrees (uncalibrated cameras only)")
    face: Face = key(Face.HORIZONTAL, "face the detector outlines (and the arrow finder searches): "
                     "horizontal (top face) | vertical | any")
    measure_angle: bool = key(True, "this camera measures the rotation angle (thesis: the top camera)")
    arrow_position: ArrowPosition = key(ArrowPosition.TOP, "what an arrow seen by this camera means: Top | Side")
    eye_mm: tuple[float, ...] = key((), "a real camera's pose in the belt frame: its centre [x, y, z] mm "
                                    "(with target_mm or rotation); [] = uncalibrated")
    target_mm: tuple[float, ...] = key((), "a point [x, y, z] mm the camera at eye_mm looks at; [] = uncalibrated")
    rotation: tuple[tuple[float, ...], ...] = key(
        (), "instead of target_mm, its orientation: rows = image right, down, view, in belt coordinates",
        details="`parcelorient calibrate --write` sets it with `eye_mm`")
    intrinsics: tuple[float, ...] = key(
        (), "recordings only: [width, height, fx, fy, cx, cy] px (a RealSense camera or .bag reports its own)",
        details="with a pose, a recording with depth is measured like a live camera")
    distortion: tuple[float, ...] = key(
        (), "recordings only: the lens's distortion [k1, k2, p1, p2, k3] (OpenCV's order); [] = none",
        details="each frame is undistorted with it (and `intrinsics`) before it is measured, colour bilinear, "
        "depth nearest; a RealSense camera or .bag reports its own")
    detector: DetectorKind = key(
        DetectorKind.BELT, "belt (model-free, depth) | model (the shipped ONNX model) | cartons (the shipped "
        "colour model for cartons) | onnx | darknet",
        details="`onnx`: any YOLO ONNX export (`model` = its file; YOLOv5, YOLOv8/11 detect and OBB heads, "
        "recognised from the output and metadata); `darknet`: a darknet YOLOv3 (`model` = `.cfg`, "
        "`weights` = `.weights`)")
    model: str = key("", "onnx: a YOLO .onnx file; darknet: a .cfg file")
    weights: str = key("", "darknet: its .weights file")
    without_depth: DetectorKind = key(
        DetectorKind.BELT, "detector for frames without depth or pose (a colour camera, a recording without "
        "depth): belt (what differs from the belt's colour) | cartons (the shipped colour model) | model "
        "(not onnx or darknet)",
        details="only with `detector = \"belt\"` (a learned detector reads colour anyway); frames with depth "
        "still go to the model-free detector; the figures of both on real colour pictures are in docs/MODEL.md")

    def __post_init__(self) -> None:
        key = f"cameras.{self.view.value}"
        if self.without_depth not in (DetectorKind.BELT, DetectorKind.CARTONS, DetectorKind.MODEL):
            raise ConfigError(f"{key}.without_depth must be \"belt\", \"cartons\" or \"model\", "
                              f"not {self.without_depth.value!r}")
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
        if self.distortion:
            if len(self.distortion) not in (4, 5, 8) or not all(
                    isinstance(c, (int, float)) and np.isfinite(c) for c in self.distortion):
                raise ConfigError(f"{key}.distortion must be [] or 4, 5 or 8 finite numbers [k1, k2, p1, p2, k3, ...]")
            if not self.intrinsics:
                raise ConfigError(f"{key}.distortion needs {key}.intrinsics, the image's [width, height, fx, fy, "
                                  "cx, cy] it was calibrated with")


# Where a view's camera defaults differ from CameraConfig's own (those are the top camera's).
VIEW_DEFAULTS: dict[View, dict[str, Any]] = {
    View.TOP: {},
    View.SIDE: {"face": Face.VERTICAL, "measure_angle": False, "arrow_position": ArrowPosition.SIDE},
}


def default_camera(view: View) -> CameraConfig:
    return CameraConfig(view, **VIEW_DEFAULTS[view])


@dataclass(frozen=True, slots=True)
class QueueConfig:
    size: int = key(64, "observations waiting between a camera and the decision process")
    policy: QueuePolicy = key(QueuePolicy.DROP_OLDEST, "drop-oldest (count and show drops) | block")

    def __post_init__(self) -> None:
        if not isinstance(self.size, int) or self.size < 1:
            raise ConfigError(f"queue.size = {self.size!r} must be an integer >= 1")


@dataclass(frozen=True, slots=True)
class MeasureConfig:
    reader: MarkReader = key(
        MarkReader.LEARNED, "how the default method reads the \"this way up\" mark: learned (a network trained by "
        "parcelorient train-marks: the shipped one, or mark_model) or structural (the mark's shape fitted to the "
        "face's ink: the simulator's crisp mark only, about twice as fast)",
        details="figures in [MODEL.md](MODEL.md)")
    mark_model: str = key("", "the learned reader's ONNX file (parcelorient train-marks writes marks.onnx); "
                          "empty: the shipped one")
    smallest_mark_mm: float = key(
        20.0, "the smallest \"this way up\" mark the learned reader looks for, mm, on a face whose scale depth "
        "gives (a face seen from near is then read at fewer, smaller scales)",
        details="marks under 24 px are never looked for; without depth every mark of 24 px or more is")
    reread_every: int = key(
        4, "read a parcel's mark afresh every this many frames, carry it over between (1: every frame)",
        details="carried over only where the parcel is unmistakably the same one in belt coordinates; the thesis "
        "method always reads every frame; see [BENCHMARKS.md](BENCHMARKS.md)")
    max_belt_speed_m_s: float = key(
        2.5, "the fastest the belt runs, m/s: how far a parcel may move between two frames and be the same one")

    def __post_init__(self) -> None:
        if not isinstance(self.reread_every, int) or self.reread_every < 1:
            raise ConfigError(f"measure.reread_every = {self.reread_every!r} must be an integer >= 1")
        if not (isinstance(self.smallest_mark_mm, (int, float)) and np.isfinite(self.smallest_mark_mm)
                and self.smallest_mark_mm > 0):
            raise ConfigError(f"measure.smallest_mark_mm = {self.smallest_mark_mm!r} must be a number of mm > 0")
        if self.max_belt_speed_m_s <= 0:
            raise ConfigError(f"measure.max_belt_speed_m_s = {self.max_belt_speed_m_s} must be > 0")


@dataclass(frozen=True, slots=True)
class ThesisConfig:
    hsv_lower: tuple[int, int, int] = key((5, 60, 60), "lowest [H, S, V] of the colour, three integers 0-255")
    hsv_upper: tuple[int, int, int] = key((30, 255, 255), "highest [H, S, V] of the colour, three integers 0-255")

    def __post_init__(self) -> None:
        for name in ("hsv_lower", "hsv_upper"):
            v = getattr(self, name)
            if len(v) != 3 or not all(isinstance(x, int) and 0 <= x <= 255 for x in v):
                raise ConfigError(f"thesis.{name} = {list(v)} must be three integers 0-255 (OpenCV HSV)")


@dataclass(frozen=True, slots=True)
class DashboardConfig:
    enabled: bool = key(True, "serve the live dashboard (off: --no-dashboard)")
    host: str = key("127.0.0.1", "address it listens on (--dashboard-host); any but loopback needs the access token")
    port: int = key(8000, "port it listens on (--dashboard-port); 0: any free port (printed at start)")
    token: str = key("", 'access token (--dashboard-token); "" = a new one is made at each start and printed')
    frames_per_s: float = key(5.0, "camera pictures per camera and second offered to the browser (up to 30)")
    width: int = key(640, "width of those pictures, pixels (JPEG; 160-1920)")
    allowed_hosts: tuple[str, ...] = key(
        (), "host names (besides IP addresses and localhost) the page may be reached by",
        details="e.g. behind a reverse proxy")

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


def parse_method(value: Any) -> Method:
    try:
        return Method(value)
    except ValueError:
        raise ConfigError(f"method = {value!r} must be one of {', '.join(m.value for m in Method)}") from None


@dataclass(frozen=True, slots=True)
class Config:
    """The whole run configuration: the top-level keys, then one field per section of the file."""

    source: SourceKind = key(SourceKind.SIM, "sim | realsense | video (video: set cameras.<view>.path)")
    method: Method = key(Method.DEFAULT, "default (ours) | thesis (the thesis's own algorithms)",
                         parse=lambda _key, value: parse_method(value))
    scenario: str = key("default", "simulator scenario: a built-in name or a path to a .toml file")
    history: Path | None = key(Path("history.csv"), 'CSV history (thesis Table 4.3); appended to, created with '
                               'its header ("": none)')
    parcels: Path | None = key(Path("parcels.csv"), 'one row per parcel, written as it leaves the views; appended '
                               'to likewise ("": none)')
    annotate: str = key("", 'a folder: every annotate_every-th frame of each camera, annotated, as <view>_<frame>.jpg '
                        '("": none)')
    annotate_every: int = key(30, "frames between two annotated pictures of a camera (annotate)")
    duration_s: float = key(0.0, "stop after this many seconds (0: run until the source ends or Ctrl-C)")
    realtime: bool = key(True, "sim: pace frames to the wall clock like a live camera")
    pair_tolerance_s: float = key(0.05, "top and side frames closer in time than this, seconds, are merged")
    cameras: dict[View, CameraConfig] = section("each camera's settings, the same keys for both",
                                                lambda: {v: default_camera(v) for v in View}, each="camera")
    detect: BeltDetectorSettings = section("the model-free belt detector", BeltDetectorSettings)
    model: YoloSettings = section("how a learned detector (detector = model | onnx | darknet) runs", YoloSettings)
    measure: MeasureConfig = section("the default method's measurement", MeasureConfig)
    track: TrackSettings = section("one id per parcel across frames and cameras (belt-frame tracking)", TrackSettings)
    angle_types: AngleTypes = section("thesis Table 4.4: an angle's type by its range (in none: None)", AngleTypes)
    thesis: ThesisConfig = section('the thesis method\'s colour threshold for "bourbon" parcels (OpenCV HSV)',
                                   ThesisConfig)
    queue: QueueConfig = section("the queue from each camera to the decision process", QueueConfig)
    dashboard: DashboardConfig = section("the live web page of `parcelorient run` (docs/DASHBOARD.md)",
                                         DashboardConfig)
    config_path: Path | None = not_a_key("the file it was read from (None: the defaults)", None)

    def __post_init__(self) -> None:
        if not self.views:
            raise ConfigError("cameras.top.enabled and cameras.side.enabled are both false: a line needs a camera")
        if self.duration_s < 0:
            raise ConfigError(f"duration_s = {self.duration_s} must be >= 0")
        if not isinstance(self.annotate_every, int) or self.annotate_every < 1:
            raise ConfigError(f"annotate_every = {self.annotate_every!r} must be an integer >= 1")
        if self.pair_tolerance_s <= 0:
            raise ConfigError(f"pair_tolerance_s = {self.pair_tolerance_s} must be > 0")

    @property
    def views(self) -> tuple[View, ...]:
        """The cameras the line has, in View order."""
        return tuple(v for v in View if self.cameras[v].enabled)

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
