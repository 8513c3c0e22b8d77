"""`parcelorient calibrate`: a known camera pose recovered from a board rendered into the simulator's view."""

import numpy as np
import pytest

from parcelorient.calibrate import Board, BoardPlacement, CalibrationError, calibrate, pose_error, render_board
from parcelorient.cli import main
from parcelorient.config import load_config, write_pose
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import load_scenario
from parcelorient.sources.poses import pose_of
from parcelorient.types import View


@pytest.fixture(scope="module")
def sim():
    return ConveyorSim(load_scenario("default"), parcels=[])


@pytest.mark.parametrize("kind", ["charuco", "checkerboard"])
@pytest.mark.parametrize("view, placement", [
    (View.TOP, BoardPlacement((120.0, -40.0, 0.0), 15.0, "flat")),
    (View.TOP, BoardPlacement((-200.0, 60.0, 0.0), -30.0, "flat")),
    (View.SIDE, BoardPlacement((80.0, -250.0, 137.5), 0.0, "standing")),
])
def test_a_known_pose_is_recovered_from_a_rendered_board(sim, kind, view, placement):
    board = Board(kind)
    truth = sim.cameras[view]
    image = render_board(truth, board, placement, sim.render(view, 0)[0].color)
    found = calibrate(image, truth.intrinsics, board, placement)
    distance, angle = pose_error(found.camera, truth)
    assert distance < 10.0 and angle < 0.5
    assert found.rms_px < 0.5 and found.corners >= 20


def test_the_belt_frame_follows_the_board():
    """Saying the board lies 100 mm further downstream than it does moves the camera 100 mm upstream."""
    board = Board()
    sim = ConveyorSim(load_scenario("default"), parcels=[])
    truth = sim.cameras[View.TOP]
    real = BoardPlacement((0.0, 0.0, 0.0))
    image = render_board(truth, board, real, sim.render(View.TOP, 0)[0].color)
    told = calibrate(image, truth.intrinsics, board, BoardPlacement((100.0, 0.0, 0.0)))
    assert told.camera.centre_mm[0] == pytest.approx(truth.centre_mm[0] + 100.0, abs=10.0)


def test_no_board_in_view_is_a_clear_error(sim):
    frame = sim.render(View.TOP, 0)[0]
    with pytest.raises(CalibrationError, match="was not found"):
        calibrate(frame.color, frame.camera.intrinsics, Board(), BoardPlacement())


@pytest.mark.parametrize("kwargs", [dict(kind="dots"), dict(cols=2), dict(marker_mm=60.0),
                                    dict(dictionary="DICT_NOPE")])
def test_bad_boards_are_refused(kwargs):
    with pytest.raises(ValueError):
        Board(**kwargs)


def test_the_pose_is_written_into_the_config_keeping_its_comments(tmp_path, capsys):
    path = tmp_path / "line.toml"
    assert main(["config"]) == 0
    path.write_text(capsys.readouterr().out)
    assert main(["calibrate", "--camera", "side", "--standing", "--config", str(path), "--write"]) == 0
    out = capsys.readouterr().out
    assert "against the simulator's own calibration" in out and "wrote cameras.side.eye_mm" in out
    text = path.read_text()
    assert "# RealSense serial" in text  # the comments are still there
    rotation, centre = pose_of(load_config(path), View.SIDE)
    truth = ConveyorSim(load_scenario("default"), parcels=[]).cameras[View.SIDE]
    assert np.linalg.norm(centre - truth.centre_mm) < 10.0 and np.allclose(rotation, truth.rotation, atol=0.01)


def test_a_pose_that_is_not_a_rotation_is_refused(tmp_path):
    from parcelorient.config import ConfigError

    with pytest.raises(ConfigError, match="rotation"):
        write_pose(tmp_path / "c.toml", View.TOP, (0, 0, 1200), np.eye(3) * 2.0)
    assert not (tmp_path / "c.toml").exists()


@pytest.mark.parametrize("args, message", [
    (["--write"], "--write needs --config"),
    (["--image", "missing.png", "--intrinsics", "1280", "720", "900", "900", "640", "360"], "cannot read image"),
    (["--board-size", "seven"], "COLSxROWS"),
])
def test_bad_input_is_one_line_and_exit_2(args, message, capsys):
    assert main(["calibrate", "--camera", "top", *args]) == 2
    assert message in capsys.readouterr().err
