"""A configured camera calibrated from the image the config points to, and the result written."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from parcelorient.calibrate import (Board, BoardKind, BoardPlacement, BoardPose, CalibrationError, default_centre_mm,
                                    render_board)
from parcelorient.camera import Intrinsics
from parcelorient.camera_calibration import calibrate_camera, write_calibration
from parcelorient.config import Config, ConfigError, load_config
from parcelorient.lens import Lens
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import load_scenario
from parcelorient.sources.base import SourceError, SourceKind
from parcelorient.sources.poses import pose_of
from parcelorient.types import View


@pytest.fixture(scope="module")
def truth():
    return ConveyorSim(load_scenario("default"), parcels=[]).cameras


@pytest.fixture(scope="module")
def board_png(tmp_path_factory, truth):
    """The top camera's view of a flat ChArUco board at the origin, as a file."""
    sim = ConveyorSim(load_scenario("default"), parcels=[])
    path = tmp_path_factory.mktemp("board") / "top.png"
    cv2.imwrite(str(path), render_board(truth[View.TOP], Board(), BoardPlacement(), sim.render(View.TOP, 0)[0].color))
    return path


def test_on_the_simulator_the_board_is_rendered_and_compared_with_its_camera(truth):
    board = Board()
    placement = BoardPlacement(default_centre_mm(board, BoardPose.STANDING), 0.0, BoardPose.STANDING)
    found = calibrate_camera(Config(), View.SIDE, board, placement)
    assert found.view is View.SIDE and found.corners >= 20 and found.rms_px < 0.5
    assert found.centre_error_mm < 10.0 and found.angle_error_deg < 0.5
    assert np.linalg.norm(found.camera.centre_mm - truth[View.SIDE].centre_mm) == pytest.approx(found.centre_error_mm)
    assert found.stored_intrinsics is None  # the simulator knows its own


def test_an_image_file_keeps_its_intrinsics_and_has_no_truth(tmp_path, board_png, truth):
    k = truth[View.TOP].intrinsics
    found = calibrate_camera(Config(), View.TOP, Board(), BoardPlacement(), image_path=board_png, intrinsics=k)
    assert found.centre_error_mm is None and found.angle_error_deg is None
    assert found.stored_intrinsics == k
    path = tmp_path / "line.toml"
    write_calibration(path, found)
    config = load_config(path)
    assert config.cameras[View.TOP].intrinsics == pytest.approx(k.values, abs=1e-3)
    _, centre = pose_of(config, View.TOP)
    assert np.linalg.norm(centre - truth[View.TOP].centre_mm) < 10.0


def test_an_image_file_takes_the_configured_intrinsics(board_png, truth):
    k = truth[View.TOP].intrinsics
    config = Config()
    config = config.with_overrides(cameras={**config.cameras,
                                            View.TOP: replace(config.cameras[View.TOP], intrinsics=k.values)})
    found = calibrate_camera(config, View.TOP, Board(), BoardPlacement(), image_path=board_png)
    assert found.stored_intrinsics == k


def test_an_image_from_a_realsense_config_stores_no_intrinsics(board_png, truth):
    k = truth[View.TOP].intrinsics
    config = Config().with_overrides(source=SourceKind.REALSENSE)
    found = calibrate_camera(config, View.TOP, Board(), BoardPlacement(), image_path=board_png, intrinsics=k)
    assert found.stored_intrinsics is None  # the camera reports its own


def test_a_board_seen_through_a_lens_is_calibrated_with_the_configured_distortion(tmp_path, truth):
    """The board 450 mm downstream and 150 mm across, as a lens with barrel distortion (about 5%
    there) takes it: with the lens in the config the pose is as good as through a pinhole lens
    (within 10 mm, RMS < 0.5 px); without, the camera comes out over 100 mm off."""
    k = truth[View.TOP].intrinsics
    placement = BoardPlacement((450.0, 150.0, 0.0))
    background = ConveyorSim(load_scenario("default"), parcels=[]).render(View.TOP, 0)[0].color
    pinhole = render_board(truth[View.TOP], Board(), placement, background)
    lens = (-0.2, 0.06, 0.0, 0.0, 0.0)
    through = tmp_path / "through.png"
    cv2.imwrite(str(through), cv2.remap(pinhole, *Lens(lens).pinhole_of(k), cv2.INTER_LINEAR))
    camera = replace(Config().cameras[View.TOP], intrinsics=k.values, distortion=lens)
    config = Config().with_overrides(cameras={**Config().cameras, View.TOP: camera})
    found = calibrate_camera(config, View.TOP, Board(), placement, image_path=through)
    assert found.rms_px < 0.5
    assert np.linalg.norm(found.camera.centre_mm - truth[View.TOP].centre_mm) < 10.0
    ignored = config.with_overrides(cameras={**config.cameras, View.TOP: replace(camera, distortion=())})
    wrong = calibrate_camera(ignored, View.TOP, Board(), placement, image_path=through)
    assert np.linalg.norm(wrong.camera.centre_mm - truth[View.TOP].centre_mm) > 100.0


@pytest.mark.parametrize("make, error, message", [
    (lambda png: dict(image_path=png.parent / "missing.png"), SourceError, "cannot read image"),
    (lambda png: dict(image_path=png), ConfigError, "--image needs the camera's intrinsics"),
    (lambda png: dict(image_path=png, intrinsics=Intrinsics(640, 480, 500.0, 500.0, 320.0, 240.0)),
     CalibrationError, "intrinsics are for 640 x 480"),
])
def test_bad_input_is_a_clear_error(board_png, make, error, message):
    with pytest.raises(error, match=message):
        calibrate_camera(Config(), View.TOP, Board(), BoardPlacement(), **make(board_png))


def test_board_kinds_and_poses_are_enums_their_strings_accepted():
    assert Board("checkerboard").kind is BoardKind.CHECKERBOARD
    assert BoardPlacement(pose="standing").pose is BoardPose.STANDING
    with pytest.raises(ValueError, match="must be one of flat, standing"):
        BoardPlacement(pose="hanging")
    assert default_centre_mm(Board(), BoardPose.STANDING) == (0.0, -250.0, 137.5)

