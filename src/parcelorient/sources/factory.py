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


def first_frame(config: Config, view: View) -> Frame:
    """One frame of the configured source's `view` camera (to calibrate from)."""
    with open_source(config, view) as source:
        frame = source.read()
    if frame is None:
        raise SourceError(f"the {view.value} camera gave no frame to calibrate from")
    return frame


def calibration_frame(config: Config, view: View, board: Board, placement: BoardPlacement) -> CalibrationFrame:
    """The configured source's view of the board for `view`, by its kind's rule."""
    return kind_of(config).calibration_frame(config, view, board, placement)
