"""Every source kind in one registry (KINDS), and all that differs between kinds in the kind's
own module: it checks the configured cameras before a run (`preflight`, in the main process),
opens one camera (`open_camera`, in its worker), says how many frames a `duration_s` run gives
(`duration_frames`: the simulator counts simulated time; live sources and recordings run on the
wall clock), names itself (`describe`) and gives a camera's view of a calibration board
(`calibration_frame`). A new source is one module with those and one line here."""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Protocol

import numpy as np

from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.config import Config
from parcelorient.sources.base import Source, SourceError, SourceKind
from parcelorient.types import Frame, View

if TYPE_CHECKING:
    from parcelorient.calibrate import Board, BoardPlacement

Serials = dict[View, str | None]  # the device each camera is to open (RealSense), None where a kind has none

KINDS: dict[SourceKind, str] = {
    SourceKind.SIM: "parcelorient.sources.sim",
    SourceKind.REALSENSE: "parcelorient.sources.realsense",
    SourceKind.VIDEO: "parcelorient.sources.video",
}


@dataclass(frozen=True, slots=True, eq=False)
class CalibrationFrame:
    """A camera's view of a calibration board, with its intrinsics; `truth`: the camera's real pose
    where the source knows it (the simulator); `store_intrinsics`: the config must hold them (a
    recording), unlike a device that reports its own."""

    image: np.ndarray
    intrinsics: Intrinsics
    truth: CameraModel | None = None
    store_intrinsics: bool = False


@dataclass(frozen=True, slots=True, eq=False)
class DepthView:
    """A camera's depth frame (mm, 0 = none) with its intrinsics, to fit the belt plane in;
    `truth`: the camera's real pose where the source knows it (the simulator)."""

    depth_mm: np.ndarray
    intrinsics: Intrinsics
    truth: CameraModel | None = None


class KindModule(Protocol):
    # whether intrinsics given with a calibration image belong in the config (not for a device that reports its own)
    INTRINSICS_FROM_CONFIG: bool

    def preflight(self, config: Config) -> Serials:
        """Raise SourceError (or ScenarioError) now if a camera of the config cannot be opened."""
        ...

    def open_camera(self, config: Config, view: View, serial: str | None) -> Source:
        """The source for `view`, not yet opened."""
        ...

    def duration_frames(self, config: Config) -> int | None:
        """How many frames per camera a run of `duration_s` gives; None: it runs on the wall clock."""
        ...

    def describe(self, config: Config) -> str:
        """The source in a few words (the dashboard's header)."""
        ...

    def calibration_frame(self, config: Config, view: View, board: Board,
                          placement: BoardPlacement) -> CalibrationFrame:
        """The camera's view of the board (placed as `placement` says) to calibrate it from."""
        ...

    def depth_view(self, config: Config, view: View) -> DepthView:
        """A depth frame of the camera, to fit the belt plane in (`calibrate --plane`)."""
        ...


def kind_of(config: Config) -> KindModule:
    """The configured source kind's module (imported when used: a kind's extra may be missing)."""
    module: ModuleType = importlib.import_module(KINDS[config.source])
    return module  # type: ignore[return-value]  # a module keeps the KindModule contract by its functions


def preflight(config: Config) -> Serials:
    """Check both cameras of the configured source can be opened; the serials to open them by."""
    return kind_of(config).preflight(config)


def open_source(config: Config, view: View, serial: str | None = None) -> Source:
    """The source for `view` (not yet opened). Raises SourceError with what to do on bad settings."""
    return kind_of(config).open_camera(config, view, serial)


def frame_at(config: Config, view: View, index: int = 0, serial: str | None = None) -> Frame:
    """Frame `index` of the configured source's `view` camera (to calibrate from, or to look at)."""
    with open_source(config, view, serial) as source:
        for _ in range(index + 1):
            frame = source.read()
            if frame is None:
                raise SourceError(f"the {view.value} camera's source ended before frame {index}")
            last = frame
    return last


def first_frame(config: Config, view: View) -> Frame:
    """The configured source's first frame of the `view` camera."""
    return frame_at(config, view)


def calibration_frame(config: Config, view: View, board: Board, placement: BoardPlacement) -> CalibrationFrame:
    """The configured source's view of the board for `view`, by its kind's rule."""
    return kind_of(config).calibration_frame(config, view, board, placement)


def depth_view(config: Config, view: View) -> DepthView:
    """A depth frame of the configured source's `view` camera, by its kind's rule."""
    return kind_of(config).depth_view(config, view)


def placeholder_posed(config: Config, view: View) -> Config:
    """The config with a placeholder pose for `view`, so that a source whose pose is not known yet
    still delivers frames that carry the camera's intrinsics."""
    from dataclasses import replace

    camera = replace(config.cameras[view], eye_mm=(0.0, 0.0, 1.0), target_mm=(0.0, 0.0, 0.0), rotation=())
    return replace(config, cameras={**config.cameras, view: camera})


def posed_depth(config: Config, view: View) -> DepthView:
    """The first depth frame of a recording or live camera, read with a placeholder pose."""
    frame = first_frame(placeholder_posed(config, view), view)
    if frame.depth_mm is None or frame.camera is None:
        raise SourceError(f"the {view.value} camera's frames carry no depth (or no intrinsics: set "
                          f"cameras.{view.value}.intrinsics): the belt plane needs both")
    return DepthView(frame.depth_mm, frame.camera.intrinsics)
