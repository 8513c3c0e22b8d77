"""Recorded frames as a source: a video file, or a folder of images with optional depth and timestamps.

A folder holds colour images (.png/.jpg/.jpeg/.bmp, read in name order), optionally `depth/STEM.png`
(16-bit, millimetres, 0 = no data) beside each, and optionally `timestamps.csv` with columns
`file,timestamp_s` (used as given); without it frame i is at i / fps.
"""

from __future__ import annotations

import csv
import logging
from itertools import pairwise
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.sources.base import SourceBase, SourceError
from parcelorient.types import Frame, View

if TYPE_CHECKING:
    from parcelorient.calibrate import Board, BoardPlacement
    from parcelorient.config import Config
    from parcelorient.lens import Undistortion
    from parcelorient.sources.factory import CalibrationFrame, DepthView

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
DEFAULT_FPS = 30.0

_Raw = tuple[np.ndarray, np.ndarray | None, float]  # BGR colour, depth in mm, timestamp_s


def to_bgr(image: np.ndarray) -> np.ndarray:
    """An 8-bit BGR copy of a grey, BGR or BGRA image (16-bit images are scaled down to 8 bits)."""
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.dtype != np.uint8:
        raise ValueError(f"image type {image.dtype} is not 8- or 16-bit")
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1):
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if image.ndim == 3 and image.shape[2] == 3:
        return image.copy()
    raise ValueError(f"image of shape {image.shape} is not grey, BGR or BGRA")


class _VideoFile:
    """Frames of a video file; timestamps from the container, else index / fps."""

    def __init__(self, path: Path, fps: float | None) -> None:
        self._capture = cv2.VideoCapture(str(path))
        if not self._capture.isOpened():
            raise SourceError(f"cannot open video {path}; is it a video file OpenCV can read (.mp4, .avi, ...)?")
        self.fps = fps or self._capture.get(cv2.CAP_PROP_FPS) or DEFAULT_FPS
        count = int(self._capture.get(cv2.CAP_PROP_FRAME_COUNT))
        self.length = count if count > 0 else None
        self._index, self._first = 0, None
        self._first = self.read()
        if self._first is None:
            self.close()
            raise SourceError(f"video {path} has no frame OpenCV can decode; re-encode it (e.g. to H.264 .mp4)")

    def read(self) -> _Raw | None:
        if self._first is not None:
            first, self._first = self._first, None
            return first
        ok, image = self._capture.read()
        if not ok:
            return None
        pos_ms = self._capture.get(cv2.CAP_PROP_POS_MSEC)
        t = pos_ms / 1000.0 if pos_ms > 0 or self._index == 0 else self._index / self.fps
        self._index += 1
        return image, None, t

    def rewind(self) -> None:
        self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
        self._index = 0

    def close(self) -> None:
        self._capture.release()


class _ImageFolder:
    """Images of a folder in name order, with depth and timestamps where the folder has them."""

    def __init__(self, folder: Path, fps: float | None) -> None:
        self.files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise SourceError(f"no images ({'/'.join(IMAGE_SUFFIXES)}) in {folder}; point to a folder of frames")
        self.fps = fps or DEFAULT_FPS
        self.length = len(self.files)
        self.depth_files = _depth_files(folder, self.files)
        self.timestamps_s = _timestamps(folder / "timestamps.csv", self.files, self.fps)
        self._index = 0

    def read(self) -> _Raw | None:
        if self._index >= len(self.files):
            return None
        i, self._index = self._index, self._index + 1
        try:
            color = to_bgr(_read_image(self.files[i], cv2.IMREAD_UNCHANGED))
        except ValueError as e:
            raise SourceError(f"image {self.files[i]}: {e}; save it as 8-bit grey, BGR or BGRA") from e
        depth = None
        if self.depth_files is not None:
            depth = _read_image(self.depth_files[i], cv2.IMREAD_UNCHANGED)
            if depth.dtype != np.uint16 or depth.ndim != 2 or depth.shape != color.shape[:2]:
                raise SourceError(
                    f"depth image {self.depth_files[i]} must be a 16-bit one-channel PNG (mm) of {color.shape[1]}x"
                    f"{color.shape[0]} like its colour image, got {depth.dtype} {depth.shape}"
                )
        return color, depth, self.timestamps_s[i]

    def rewind(self) -> None:
        self._index = 0

    def close(self) -> None:
        pass


def _read_image(path: Path, flags: int) -> np.ndarray:
    image = cv2.imread(str(path), flags)
    if image is None:
        raise SourceError(f"cannot read image {path}; replace or remove the file")
    return image


def _depth_files(folder: Path, files: list[Path]) -> list[Path] | None:
    depth_dir = folder / "depth"
    if not depth_dir.is_dir():
        return None
    depth = [depth_dir / f"{f.stem}.png" for f in files]
    missing = [p.name for p in depth if not p.is_file()]
    if missing:
        raise SourceError(
            f"{depth_dir} lacks {len(missing)} depth image(s), first {missing[0]}; add them or remove depth/"
        )
    return depth


def _timestamps(csv_path: Path, files: list[Path], fps: float) -> list[float]:
    if not csv_path.is_file():
        return [i / fps for i in range(len(files))]
    by_name: dict[str, float] = {}
    with csv_path.open(newline="") as f:
        reader = csv.DictReader(f)
        if not reader.fieldnames or not {"file", "timestamp_s"} <= set(reader.fieldnames):
            raise SourceError(f"{csv_path} needs a header line 'file,timestamp_s'")
        for row in reader:
            value = row["timestamp_s"]
            try:
                by_name[(row["file"] or "").strip()] = float(value)
            except (TypeError, ValueError):
                raise SourceError(f"{csv_path} line {reader.line_num}: timestamp_s {value!r} is not a number") from None
    missing = [p.name for p in files if p.name not in by_name]
    if missing:
        raise SourceError(f"{csv_path} has no timestamp for {len(missing)} image(s), first {missing[0]}")
    stamps = [by_name[p.name] for p in files]
    for (a, b), p in zip(pairwise(stamps), files[1:], strict=True):
        if b <= a:
            raise SourceError(f"{csv_path}: timestamp of {p.name} ({b}) is not after the one before ({a})")
    return stamps


class VideoSource(SourceBase):
    """Frames from a video file or an image folder; `loop` replays it endlessly with time running on.
    `lens`: the recording camera's undistortion (parcelorient.lens), applied to every frame."""

    def __init__(
        self,
        view: View,
        path: str | Path,
        fps: float | None = None,
        camera: CameraModel | None = None,
        loop: bool = False,
        lens: Undistortion | None = None,
    ) -> None:
        if fps is not None and fps <= 0:
            raise ValueError(f"fps {fps} must be positive")
        self.view, self.path, self.fps, self.camera, self.loop = view, Path(path), fps, camera, loop
        self.lens = lens
        self._reader: _VideoFile | _ImageFolder | None = None
        self._length: int | None = None

    @property
    def description(self) -> str:
        return f"{'images' if self.path.is_dir() else 'video'}:{self.path}"

    @property
    def length(self) -> int | None:
        """Frames in the file or folder (known once open); None when looping."""
        return None if self.loop else self._length

    def open(self) -> None:
        if not self.path.exists():
            raise SourceError(f"{self.path} does not exist; give a video file or a folder of images")
        self._reader = _ImageFolder(self.path, self.fps) if self.path.is_dir() else _VideoFile(self.path, self.fps)
        self._length = self._reader.length
        self._index, self._offset_s = 0, 0.0
        self._last_s: float | None = None  # the timestamp of the last frame read
        log.info("opened %s (%s frames)", self.description, self._length or "unknown")

    def read(self) -> Frame | None:
        if self._reader is None:
            raise SourceError(f"{self.description} is not open; use it as `with source: ...`")
        raw = self._reader.read()
        if raw is None and self.loop and self._last_s is not None:  # its end, after at least one frame
            self._reader.rewind()
            self._offset_s = self._last_s + 1.0 / self._reader.fps
            raw = self._reader.read()
            if raw is None:
                raise SourceError(f"cannot rewind {self.description} to loop it; turn looping off or re-encode it")
            self._offset_s -= raw[2]
        if raw is None:
            return None
        color, depth_mm, t = raw
        self._check_camera(color)
        frame = Frame(self.view, self._index, t + self._offset_s, color, depth_mm, self.camera)
        if self.lens is not None:
            frame = self.lens.frame(frame)
        self._index, self._last_s = self._index + 1, frame.timestamp_s
        return frame

    def _check_camera(self, color: np.ndarray) -> None:
        k = self.camera.intrinsics if self.camera is not None else self.lens.intrinsics if self.lens else None
        if k is not None and (k.width, k.height) != (color.shape[1], color.shape[0]):
            raise SourceError(
                f"camera model is {k.width}x{k.height} but {self.description} has {color.shape[1]}x{color.shape[0]} "
                "frames; calibrate for this resolution"
            )

    def close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()


# -- the kind's entries (parcelorient.sources.factory) ------------------------------------------------
INTRINSICS_FROM_CONFIG = True  # a recording's intrinsics are cameras.<view>.intrinsics
BAG_SUFFIXES = (".bag", ".db3")  # RealSense recordings: played through the SDK's path for a live camera


def preflight(config: Config) -> dict[View, str | None]:
    """Each of the line's cameras has a recording, and it is there."""
    for view in config.views:
        path = config.cameras[view].path
        if not path:
            raise SourceError(f"--source video needs a recording for each camera of the line: --top PATH --side PATH "
                              f"(missing: {view.value}; or --only with the other camera, for a line without it)")
        if not Path(path).exists():
            raise SourceError(f"{view.value} recording {path} does not exist")
    return {v: None for v in config.views}


def open_camera(config: Config, view: View, serial: str | None = None) -> SourceBase:
    from parcelorient.sources.poses import pose_of, recorded_camera, recorded_lens

    path = config.cameras[view].path
    if not path:
        raise SourceError(f"--source video needs a recording for the {view.value} camera: --{view.value} PATH "
                          f"(a video file, an image folder or a RealSense .bag)")
    if Path(path).suffix.lower() in BAG_SUFFIXES:
        from parcelorient.sources.realsense import RealSenseSource

        return RealSenseSource(view, bag_path=Path(path), pose=pose_of(config, view))
    return VideoSource(view, Path(path), camera=recorded_camera(config, view), lens=recorded_lens(config, view))


def duration_frames(config: Config) -> int | None:
    return None  # duration_s is wall-clock time, as for a live camera


def describe(config: Config) -> str:
    return "video"


def calibration_frame(config: Config, view: View, board: Board, placement: BoardPlacement) -> CalibrationFrame:
    """The recording's first frame, with the intrinsics the config gives it (stored with the pose)."""
    from parcelorient.config import ConfigError
    from parcelorient.sources.factory import CalibrationFrame, first_frame

    frame = first_frame(config, view)
    if frame.camera is None:
        raise ConfigError(f"the {view.value} recording has no intrinsics: set cameras.{view.value}.intrinsics "
                          "(and a placeholder eye_mm/target_mm), or use --image with --intrinsics")
    return CalibrationFrame(frame.color, frame.camera.intrinsics, store_intrinsics=True)


def depth_view(config: Config, view: View) -> DepthView:
    """The camera's first depth frame, read with a placeholder pose."""
    from parcelorient.sources.factory import posed_depth

    return posed_depth(config, view)
