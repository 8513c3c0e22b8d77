"""Intel RealSense cameras and their recordings as frame sources (pyrealsense2, imported lazily).

One read path serves a live camera, a recording (.bag, or .db3 as SDK 2.59 writes them) and
frames pushed through an `rs.software_device`: wait for a frameset, align depth to colour, convert.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, Protocol

import cv2
import numpy as np

from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.lens import Lens, Undistortion, undistortion
from parcelorient.sources.base import SourceBase, SourceError
from parcelorient.sources.realsense_devices import NO_CAMERA, import_rs, list_cameras, select_serials
from parcelorient.types import Frame, View

if TYPE_CHECKING:
    from parcelorient.calibrate import Board, BoardPlacement
    from parcelorient.config import Config
    from parcelorient.sources.factory import CalibrationFrame, DepthView

log = logging.getLogger(__name__)

FRAME_TIMEOUT_S = 5.0  # a live camera that sends nothing for this long is treated as lost
_POLL_MS = 100  # how long one wait for a frameset lasts before the end of a recording is checked
_END_GRACE_S = 1.0  # after a recording is read to its end, how long its last frames may take to come out

_COLOR_TO_BGR = {"bgr8": None, "rgb8": cv2.COLOR_RGB2BGR, "bgra8": cv2.COLOR_BGRA2BGR, "rgba8": cv2.COLOR_RGBA2BGR}


def intrinsics_of(video_profile: Any) -> Intrinsics:
    """The pinhole intrinsics of an SDK video stream profile (its lens: lens_of)."""
    k = video_profile.as_video_stream_profile().get_intrinsics()
    return Intrinsics(k.width, k.height, k.fx, k.fy, k.ppx, k.ppy)


# librealsense's distortion models that parcelorient.lens undoes; "modified" Brown-Conrady (older
# D400 colour firmware) differs from Brown-Conrady only in a second-order tangential term
_LENSES = {"brown_conrady": False, "modified_brown_conrady": False, "inverse_brown_conrady": True}


def lens_of(video_profile: Any) -> Lens | None:
    """The lens distortion an SDK video stream profile reports; None where it has none."""
    k = video_profile.as_video_stream_profile().get_intrinsics()
    coefficients = tuple(float(c) for c in k.coeffs)
    model = str(k.model).rsplit(".", 1)[-1]
    if model == "none" or not any(coefficients):
        return None
    if model not in _LENSES:
        raise SourceError(f"the camera's lens model {model} (a fisheye) is not supported; use a D400-series "
                          "camera's colour stream")
    return Lens(coefficients, inverse=_LENSES[model])


def depth_to_mm(raw: np.ndarray, depth_scale_m: float) -> np.ndarray:
    """z16 depth units as uint16 millimetres (0 stays 0 = no data; beyond 65535 mm is clipped)."""
    scale = depth_scale_m * 1000.0
    if abs(scale - 1.0) < 1e-6:
        return raw.astype(np.uint16, copy=True)
    mm = np.rint(raw.astype(np.float32) * np.float32(scale))
    return np.clip(mm, 0, np.iinfo(np.uint16).max).astype(np.uint16)


def frameset_to_frame(
    frameset: Any, view: View, index: int, timestamp_s: float, camera: CameraModel | None = None
) -> Frame:
    """A Frame from an SDK frameset whose depth is already aligned to its colour (copies the pixels)."""
    color_frame, depth_frame = frameset.get_color_frame(), frameset.get_depth_frame()
    if not color_frame or not depth_frame:
        raise SourceError("a RealSense frameset lacks colour or depth; enable both streams")
    fmt = color_frame.profile.format().name
    if fmt not in _COLOR_TO_BGR:
        raise SourceError(f"RealSense colour format {fmt} is not supported; record colour as bgr8 or rgb8")
    color = np.asanyarray(color_frame.get_data())
    code = _COLOR_TO_BGR[fmt]
    color = color.copy() if code is None else cv2.cvtColor(color, code)
    depth_mm = depth_to_mm(np.asanyarray(depth_frame.get_data()), depth_frame.get_units())
    return Frame(view, index, timestamp_s, color, depth_mm, camera)


class FrameWaiter(Protocol):
    """What frames are read from: an rs.pipeline, or an rs.syncer fed by an rs.software_device."""

    def try_wait_for_frames(self, timeout_ms: int = ...) -> tuple[bool, Any]: ...


class _Clock:
    """Device timestamps (ms) as seconds since the first frame, kept increasing when a recording loops."""

    def __init__(self, fps: float) -> None:
        self._period_ms = 1000.0 / fps
        self._first_ms: float | None = None
        self._offset_ms = 0.0
        self._last_ms: float | None = None

    def seconds(self, device_ms: float) -> float:
        if self._first_ms is None:
            self._first_ms = device_ms
        t = device_ms + self._offset_ms
        if self._last_ms is not None and t <= self._last_ms:
            self._offset_ms += self._last_ms + self._period_ms - t
            t = device_ms + self._offset_ms
        self._last_ms = t
        return (t - self._first_ms) / 1000.0


class RealSenseSource(SourceBase):
    """Colour (bgr8) and depth (z16, aligned to colour, in mm) from one RealSense camera or recording.

    A recording plays as fast as it is read (not in real time), so no frame is dropped; `read()`
    returns None when it has played to its end. `pose` = (rotation 3x3, centre_mm) places the camera
    in the belt frame; without it frames carry no CameraModel.
    """

    def __init__(
        self,
        view: View,
        serial: str | None = None,
        bag_path: str | Path | None = None,
        width: int = 1280,
        height: int = 720,
        fps: int = 30,
        pose: tuple[np.ndarray, np.ndarray] | None = None,
        loop_bag: bool = False,
        *,
        frame_timeout_s: float = FRAME_TIMEOUT_S,
    ) -> None:
        if serial and bag_path is not None:
            raise ValueError("give a camera serial or a bag_path, not both")
        if pose is not None:
            CameraModel(Intrinsics(1, 1, 1.0, 1.0, 0.0, 0.0), *pose)  # raises ValueError on a bad pose
        self.view = view
        self.serial = serial or None
        self.bag_path = Path(bag_path) if bag_path is not None else None
        self.width, self.height, self.fps = width, height, fps
        self.pose = pose
        self.loop_bag = loop_bag
        self.frame_timeout_s = frame_timeout_s
        self._given: FrameWaiter | None = None
        self._given_name = ""
        self._rs: ModuleType | None = None
        self._align: Any = None
        self._pipeline: Any = None
        self._playback: Any = None
        self._frames: FrameWaiter | None = None
        self._reset()

    @classmethod
    def from_frames(
        cls,
        view: View,
        frames: FrameWaiter,
        *,
        name: str = "software",
        fps: int = 30,
        pose: tuple[np.ndarray, np.ndarray] | None = None,
        frame_timeout_s: float = FRAME_TIMEOUT_S,
    ) -> RealSenseSource:
        """A source on framesets from `frames` (e.g. an rs.syncer of an rs.software_device), owned by the caller."""
        source = cls(view, fps=fps, pose=pose, frame_timeout_s=frame_timeout_s)
        source._given, source._given_name = frames, name
        return source

    @property
    def description(self) -> str:
        if self._given is not None:
            return f"realsense:{self._given_name}"
        if self.bag_path is not None:
            return f"bag:{self.bag_path}"
        return f"realsense:{self.serial or 'first camera'}"

    @property
    def length(self) -> int | None:
        return None

    def _reset(self) -> None:
        self._index = 0
        self._clock = _Clock(self.fps)
        self._camera: CameraModel | None = None
        self._lens: tuple[Undistortion | None] | None = None  # worked out from the first frameset

    def open(self) -> None:
        rs = self._rs = import_rs()
        self._reset()
        self._align = rs.align(rs.stream.color)
        if self._given is not None:
            self._frames = self._given
        elif self.bag_path is not None:
            self._open_bag(rs, self.bag_path)
        else:
            self._open_camera(rs)
        log.info("opened %s", self.description)

    def _open_bag(self, rs: ModuleType, path: Path) -> None:
        if not path.is_file():
            raise SourceError(f"RealSense recording {path} does not exist; check the path")
        config = rs.config()
        try:
            config.enable_device_from_file(str(path), repeat_playback=self.loop_bag)
            config.enable_stream(rs.stream.color)
            config.enable_stream(rs.stream.depth)
            self._start(rs, config)
            self._playback = self._pipeline.get_active_profile().get_device().as_playback()
            self._playback.set_real_time(False)
        except RuntimeError as e:
            self.close()
            raise SourceError(
                f"cannot play RealSense recording {path}: {e}; it must be a .bag/.db3 file recorded by the "
                "RealSense SDK with colour and depth streams"
            ) from e

    def _open_camera(self, rs: ModuleType) -> None:
        connected = [c.serial for c in list_cameras()]
        if not connected:
            raise SourceError(NO_CAMERA)
        if self.serial is not None and self.serial not in connected:
            raise SourceError(f"RealSense camera {self.serial} is not connected; connected: {', '.join(connected)}")
        config = rs.config()
        if self.serial is not None:
            config.enable_device(self.serial)
        config.enable_stream(rs.stream.color, self.width, self.height, rs.format.bgr8, self.fps)
        config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        name = self.serial or connected[0]
        try:
            self._start(rs, config)
        except RuntimeError as e:
            self.close()
            if "resolve" in str(e).lower():
                raise SourceError(
                    f"RealSense camera {name} cannot stream colour {self.width}x{self.height} bgr8 and depth z16 at "
                    f"{self.fps} fps ({e}); choose a mode it supports, or plug it into a USB 3 port"
                ) from e
            raise SourceError(
                f"cannot start RealSense camera {name}: {e}; is another program (realsense-viewer, a second "
                "parcelorient) using it? if not, unplug and replug it"
            ) from e
        self.serial = self._pipeline.get_active_profile().get_device().get_info(rs.camera_info.serial_number)

    def _start(self, rs: ModuleType, config: Any) -> None:
        pipeline = rs.pipeline()
        pipeline.start(config)
        self._pipeline = self._frames = pipeline

    def read(self) -> Frame | None:
        if self._frames is None:
            raise SourceError(f"{self.description} is not open; use it as `with source: ...`")
        frameset = self._next_frameset()
        if frameset is None:
            return None
        color = frameset.get_color_frame()
        if self._lens is None:  # the colour stream's lens: depth is aligned to its distorted image
            self._lens = (undistortion(lens_of(color.profile), intrinsics_of(color.profile)),)
        if self._camera is None and self.pose is not None:
            self._camera = CameraModel(intrinsics_of(color.profile), *self.pose)
        timestamp_s = self._clock.seconds(color.get_timestamp())
        frame = frameset_to_frame(frameset, self.view, self._index, timestamp_s, self._camera)
        self._index += 1
        return frame if self._lens[0] is None else self._lens[0].frame(frame)

    def _next_frameset(self) -> Any:
        """The next frameset with both streams, aligned; None at the end of a recording."""
        assert self._frames is not None, "read() checks that the source is open"
        deadline = time.monotonic() + self.frame_timeout_s
        ended_at: float | None = None
        while True:
            try:
                ok, frameset = self._frames.try_wait_for_frames(_POLL_MS)
                if ok and self._is_pair(frameset):
                    return self._align.process(frameset)
            except RuntimeError as e:
                raise SourceError(f"{self.description} stopped sending frames: {e}; check its USB cable") from e
            if ok:
                log.debug("%s: skipped a frameset that is not one colour and depth pair", self.description)
            elif self._ended():
                # the file is read to its end, but its last frames may still be on their way through
                # the SDK's syncer (late on a busy machine): the recording ends when none came for a while
                if ended_at is None:
                    ended_at = time.monotonic()
                elif time.monotonic() - ended_at > _END_GRACE_S:
                    return None
            if time.monotonic() > deadline:
                raise SourceError(
                    f"no frames from {self.description} for {self.frame_timeout_s:g} s; is it still connected "
                    "(to a USB 3 port)?"
                )

    def _is_pair(self, frameset: Any) -> bool:
        """Colour and depth both there and taken together (within half a frame period).

        The SDK's pipeline completes a frameset that its syncer let out with one stream alone with
        the last frame it saw of the other, so a frameset can hold a colour image and the depth of
        the next or previous moment; measuring one against the other would place the parcel wrongly.
        """
        color, depth = frameset.get_color_frame(), frameset.get_depth_frame()
        if not color or not depth:
            return False
        return abs(color.get_timestamp() - depth.get_timestamp()) < 500.0 / self.fps

    def _ended(self) -> bool:
        if self._playback is None:
            return False
        assert self._rs is not None, "a recording plays once the SDK is imported (open)"
        return self._playback.current_status() == self._rs.playback_status.stopped

    def close(self) -> None:
        pipeline, self._pipeline, self._frames, self._playback = self._pipeline, None, None, None
        if pipeline is None:
            return
        try:
            pipeline.stop()
        except RuntimeError as e:
            log.warning("stopping %s: %s", self.description, e)


# -- the kind's entries (parcelorient.sources.factory) ------------------------------------------------
INTRINSICS_FROM_CONFIG = False  # a RealSense camera reports its own


def preflight(config: Config) -> dict[View, str | None]:
    """The line's RealSense cameras are connected (the serials the config names, or the first ones found)."""
    chosen = select_serials(tuple(config.cameras[v].serial or None for v in config.views))
    return dict(zip(config.views, chosen, strict=True))


def open_camera(config: Config, view: View, serial: str | None = None) -> RealSenseSource:
    from parcelorient.sources.poses import pose_of

    return RealSenseSource(view, serial=serial or config.cameras[view].serial or None, pose=pose_of(config, view))


def duration_frames(config: Config) -> int | None:
    return None  # live: duration_s is wall-clock time


def describe(config: Config) -> str:
    return "realsense"


def calibration_frame(config: Config, view: View, board: Board, placement: BoardPlacement) -> CalibrationFrame:
    """A frame of the camera, opened with a placeholder pose: the frame then carries the device's intrinsics."""
    from parcelorient.sources.factory import CalibrationFrame, first_frame, placeholder_posed

    frame = first_frame(placeholder_posed(config, view), view)
    if frame.camera is None:
        raise SourceError(f"the {view.value} camera reported no intrinsics")
    return CalibrationFrame(frame.color, frame.camera.intrinsics)


def depth_view(config: Config, view: View) -> DepthView:
    """The camera's first depth frame, read with a placeholder pose."""
    from parcelorient.sources.factory import posed_depth

    return posed_depth(config, view)
