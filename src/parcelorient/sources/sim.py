"""The simulated conveyor as a frame source: one camera of a scenario, on simulated time."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import Scenario, load_scenario
from parcelorient.sim.truth import FrameTruth
from parcelorient.sources.base import SourceBase
from parcelorient.types import Frame, View

if TYPE_CHECKING:
    from parcelorient.calibrate import Board, BoardPlacement
    from parcelorient.config import Config
    from parcelorient.sources.factory import CalibrationFrame, DepthView


class SimSource(SourceBase):
    """Frames of one simulated camera. Each camera process builds its own; the same scenario and
    seed give both the same parcels at the same simulated times.

    realtime: wait for the wall clock to reach a frame's simulated time (as a live camera would);
    when rendering falls behind, frames come as fast as they can and the simulated clock stretches.
    frames: number of frames to give (None: the scenario's duration_s, or endless when that is 0).
    """

    def __init__(self, view: View, scenario: Scenario, realtime: bool = True, frames: int | None = None) -> None:
        self.view = view
        self.scenario = scenario
        self.realtime = realtime
        if frames is None and scenario.duration_s > 0:
            frames = int(round(scenario.duration_s * scenario.cameras.fps))
        self._frames = frames
        self._sim: ConveyorSim | None = None
        self._index = 0
        self._t0 = 0.0
        self.last_truth: FrameTruth | None = None

    @property
    def description(self) -> str:
        return f"sim:{self.scenario.name} (seed {self.scenario.seed})"

    @property
    def length(self) -> int | None:
        return self._frames

    def open(self) -> None:
        self._sim = ConveyorSim(self.scenario)
        self._sim.renderer(self.view)
        self._index = 0
        self._t0 = time.monotonic()

    def read(self) -> Frame | None:
        if self._sim is None:
            raise RuntimeError("SimSource.read() before open()")
        if self._frames is not None and self._index >= self._frames:
            return None
        frame, truth = self._sim.render(self.view, self._index)
        self.last_truth = truth
        self._index += 1
        if self.realtime:
            wait = self._t0 + frame.timestamp_s - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        return frame

    def close(self) -> None:
        self._sim = None


# -- the kind's entries (parcelorient.sources.factory) ------------------------------------------------
INTRINSICS_FROM_CONFIG = True  # an image of the board with intrinsics given: a camera of one's own


def preflight(config: Config) -> dict[View, str | None]:
    """The scenario loads (a bad one raises ScenarioError, which says what to do)."""
    load_scenario(config.scenario)
    return {v: None for v in config.views}


def open_camera(config: Config, view: View, serial: str | None = None) -> SimSource:
    scenario = load_scenario(config.scenario)
    return SimSource(view, scenario, realtime=config.realtime, frames=duration_frames(config))


def duration_frames(config: Config) -> int | None:
    """`duration_s` is simulated time: exactly duration x fps frames."""
    return int(round(config.duration_s * load_scenario(config.scenario).cameras.fps)) if config.duration_s > 0 else None


def describe(config: Config) -> str:
    return f"sim ({config.scenario})"


def calibration_frame(config: Config, view: View, board: Board, placement: BoardPlacement) -> CalibrationFrame:
    """The board rendered into the simulator's view of an empty belt; the simulator's own camera is the truth."""
    from parcelorient.calibrate import render_board
    from parcelorient.sources.factory import CalibrationFrame

    sim = ConveyorSim(load_scenario(config.scenario), parcels=[])
    camera = sim.cameras[view]
    image = render_board(camera, board, placement, sim.render(view, 0)[0].color)
    return CalibrationFrame(image, camera.intrinsics, truth=camera)


def depth_view(config: Config, view: View) -> DepthView:
    """The simulator's first depth frame of the camera; its own camera is the truth."""
    from parcelorient.sources.factory import DepthView

    sim = ConveyorSim(load_scenario(config.scenario))
    frame, _ = sim.render(view, 0)
    assert frame.depth_mm is not None  # the simulator renders depth
    return DepthView(frame.depth_mm, sim.cameras[view].intrinsics, truth=sim.cameras[view])
