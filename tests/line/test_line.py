"""The Line: what a full `parcelorient run` writes is what the Line makes of the same frames, and
its pairing by time on hand-made frames."""

from __future__ import annotations

import csv
import re

from parcelorient.cli import main
from parcelorient.config import Config
from parcelorient.line import Line
from parcelorient.line.track import TrackSettings
from parcelorient.line.angle_type import AngleTypes
from parcelorient.observe import CameraStage
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import load_scenario
from parcelorient.sinks.csv import COLUMNS, PARCEL_COLUMNS, decision_row, record_row
from parcelorient.types import FrameObservations, View

SCENARIO, SECONDS = "lab/parcels_2", 6


def _rows(path) -> list[list[str]]:
    with open(path, newline="") as f:
        return list(csv.reader(f))[1:]


def test_a_run_writes_what_the_line_makes_of_the_same_frames(tmp_path, capsys):
    history, parcels = tmp_path / "h.csv", tmp_path / "p.csv"
    assert main(["run", "--scenario", SCENARIO, "--duration", str(SECONDS), "--no-realtime", "--quiet",
                 "--no-dashboard", "--history", str(history), "--parcels", str(parcels)]) == 0
    err = capsys.readouterr().err
    # the same frames, measured by the same camera stages, pushed into a Line in this process
    config = Config()
    sim = ConveyorSim(load_scenario(SCENARIO))
    stages = {v: CameraStage.from_config(config, config.cameras[v]) for v in View}
    line = Line.from_config(config)
    steps = []
    frames = round(SECONDS * sim.scenario.cameras.fps)
    for i in range(frames):
        for view in View:
            steps += line.push(stages[view].process(sim.render(view, i)[0])[0])
    steps += line.finish()
    decisions = [d for s in steps for d in s.decisions]
    records = [r for s in steps for r in s.records]
    written_time = COLUMNS.index("data_write_time")
    assert [r[:written_time] for r in _rows(history)] == [decision_row(d)[:written_time] for d in decisions]
    written_time = PARCEL_COLUMNS.index("data_write_time")
    assert [r[:written_time] for r in _rows(parcels)] == [record_row(r)[:written_time] for r in records]
    assert len(records) >= 2 and len(decisions) > 100  # a test of something: parcels passed and were recorded
    stats = line.stats
    assert stats.frames == {View.TOP: frames, View.SIDE: frames} and stats.pairs == frames
    assert re.search(rf"\b{stats.records} parcel records written", err)
    assert re.search(rf"\b{stats.decisions} history rows written .*frames top {frames}, side {frames}\b", err)


def _frame(view: View, index: int, t: float) -> FrameObservations:
    return FrameObservations(view, index, t, ())


def _line() -> Line:
    return Line(TrackSettings(), AngleTypes(), pair_tolerance_s=0.01, stall_s=1.0)


def test_frames_are_paired_by_time_whichever_camera_comes_first():
    line = _line()
    assert line.push(_frame(View.SIDE, 0, 0.000)) == ()  # its partner may still come
    (step,) = line.push(_frame(View.TOP, 0, 0.004))
    assert (step.top.frame_index, step.side.frame_index) == (0, 0)
    assert line.push(_frame(View.TOP, 1, 0.033)) == ()
    # the side camera missed frame 1: its frame 2 lets the top's frame 1 be decided alone, then waits
    (alone,) = line.push(_frame(View.SIDE, 2, 0.067))
    assert alone.top.frame_index == 1 and alone.side is None
    (pair,) = line.push(_frame(View.TOP, 2, 0.066))
    assert (pair.top.frame_index, pair.side.frame_index) == (2, 2)
    assert line.stats.pairs == 3 and line.stats.frames == {View.TOP: 3, View.SIDE: 2}


def test_a_stalled_camera_lets_the_other_go_on_and_an_ended_one_too():
    """Stalled is silent for 1 s of the stream's time while the other camera goes on."""
    line = _line()
    line.push(_frame(View.SIDE, 0, 0.0))
    line.push(_frame(View.TOP, 0, 0.0))
    assert line.push(_frame(View.TOP, 1, 0.5)) == ()  # the side camera is late, not yet stalled
    steps = line.push(_frame(View.TOP, 2, 1.1))  # silent for 1.1 s: the top's frames are decided alone
    assert [s.top.frame_index for s in steps] == [1, 2] and all(s.side is None for s in steps)
    assert line.push(_frame(View.SIDE, 3, 1.2)) == ()  # the side camera is back: its frame waits for its partner
    (pair,) = line.push(_frame(View.TOP, 3, 1.2))
    assert (pair.top.frame_index, pair.side.frame_index) == (3, 3)
    assert line.push(_frame(View.TOP, 4, 1.233)) == ()
    (step,) = line.tick(now_s=2.5)  # a caller with a clock of the same time may say so first
    assert step.top.frame_index == 4 and step.side is None
    assert not line.ended
    line.push(_frame(View.TOP, 5, 2.6))
    line.end(View.SIDE)
    (step,) = line.push(_frame(View.TOP, 6, 2.633))  # nothing to wait for
    assert step.top.frame_index == 6 and step.side is None
    line.end(View.TOP)
    assert line.ended


def test_a_slow_push_never_stalls_a_camera():
    """However long the machine takes between two pushes, only the stream's time counts."""
    line = _line()
    line.push(_frame(View.TOP, 0, 0.0))
    assert line.tick() == ()
    (step,) = line.push(_frame(View.SIDE, 0, 0.0))
    assert step.top is not None and step.side is not None


def test_finish_decides_what_waits():
    line = _line()
    line.push(_frame(View.TOP, 0, 0.0))
    (step,) = line.finish()
    assert step.top.frame_index == 0 and step.side is None and step.records == ()
