"""A line with one camera: its frames are decided alone, its records say what only the missing
camera could tell, and a top-only recording runs from a config that `calibrate --plane` made."""

from __future__ import annotations

import csv

import cv2
import pytest

from conftest import sim_with
from parcelorient.cli import main
from parcelorient.config import Config, ConfigError, config_from_dict
from parcelorient.line import Line
from parcelorient.line.angle_type import AngleTypes
from parcelorient.line.fuse import fuse
from parcelorient.line.sightings import FinishedTrack, Sighting
from parcelorient.line.track import TrackSettings
from parcelorient.types import (ArrowDirection, ArrowPosition, ArrowReading, BeltDirection, FrameObservations,
                                OrientationType, ParcelObservation, UpDirection, View)


def test_a_one_camera_line_decides_each_frame_as_it_comes():
    line = Line(TrackSettings(), AngleTypes(), views=(View.TOP,))
    (step,) = line.push(FrameObservations(View.TOP, 0, 0.0, ()))
    assert step.top is not None and step.side is None
    with pytest.raises(ValueError, match="not one of this line's"):
        line.push(FrameObservations(View.SIDE, 0, 0.0, ()))
    assert not line.ended
    line.end(View.TOP)
    assert line.ended


def test_the_config_says_which_cameras_the_line_has():
    assert Config().views == (View.TOP, View.SIDE)
    assert config_from_dict({"cameras": {"side": {"enabled": False}}}).views == (View.TOP,)
    with pytest.raises(ConfigError, match="a line needs a camera"):
        config_from_dict({"cameras": {"top": {"enabled": False}, "side": {"enabled": False}}})


def _sightings(view: View, arrow: ArrowReading, n: int = 6) -> tuple[Sighting, ...]:
    obs = ParcelObservation(1, (0, 0, 10, 10), 0.9, 30.0 if view is View.TOP else None, arrow)
    return tuple(Sighting(view, i, i / 30.0, obs, True) for i in range(n))


UP_MARK = ArrowReading(ArrowPosition.SIDE, ArrowDirection.UP, 0.9, 90.0, (5.0, 5.0), BeltDirection.UP)
NO_MARK = ArrowReading()


def test_without_a_side_camera_a_top_without_a_mark_is_unknown_and_says_why():
    track = FinishedTrack(1, _sightings(View.TOP, NO_MARK), {}, "left the views")
    record = fuse(track, AngleTypes(), frozenset({View.TOP}))
    assert record.orientation_type is OrientationType.UNKNOWN
    assert "arrow: no side camera on this line" in record.unknown_reason
    assert record.rotate_angle_deg == pytest.approx(30.0)


def test_without_a_top_camera_the_type_is_unknown_but_a_side_mark_says_where_up_is():
    track = FinishedTrack(1, _sightings(View.SIDE, UP_MARK), {View.SIDE: (0.0, -1300.0, 450.0)}, "left the views")
    record = fuse(track, AngleTypes(), frozenset({View.SIDE}))
    assert record.orientation_type is OrientationType.UNKNOWN and record.up is UpDirection.UP and record.upright
    for what in ("angle", "arrow", "size"):
        assert f"{what}: no top camera on this line" in record.unknown_reason
    both = fuse(track, AngleTypes())  # on a line with both cameras, a top camera that saw nothing cannot tell
    assert both.up is UpDirection.UNKNOWN and "the top camera saw the parcel whole 0 times" in both.unknown_reason


def test_a_top_only_recording_runs_from_a_config_calibrate_plane_made(tmp_path, capsys):
    """Frames of the top camera only, written as a recording (colour, depth in mm); its pose from
    the belt plane in its first depth frame; then the run, with no side camera."""
    sim = sim_with({"family": "vertical", "yaw_deg": 60.0, "x0_mm": -400.0})
    folder = tmp_path / "top"
    (folder / "depth").mkdir(parents=True)
    for i in range(24):
        frame, _ = sim.render(View.TOP, i)
        cv2.imwrite(str(folder / f"{i:04d}.png"), frame.color)
        cv2.imwrite(str(folder / "depth" / f"{i:04d}.png"), frame.depth_mm)
    k = sim.cameras[View.TOP].intrinsics
    config = tmp_path / "line.toml"
    assert main(["calibrate", "--camera", "top", "--plane", "--depth", str(folder / "depth" / "0000.png"),
                 "--intrinsics", *map(str, k.values), "--config", str(config), "--write"]) == 0
    parcels, history = tmp_path / "p.csv", tmp_path / "h.csv"
    assert main(["run", "--config", str(config), "--top", str(folder), "--only", "top", "--quiet", "--no-dashboard",
                 "--history", str(history), "--parcels", str(parcels)]) == 0
    assert "frames top 24;" in capsys.readouterr().err
    with open(parcels, newline="") as f:
        (record,) = list(csv.DictReader(f))
    # on its side, turned 60 degrees: the top camera reads the mark and the angle; no side camera was needed
    assert record["orientation_type"].startswith("Vertical-") and record["sightings_side"] == "0"
    assert abs(float(record["rotate_angle"]) - 60.0) < 2.0
