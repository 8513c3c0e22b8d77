"""A configured camera calibrated from one image of a printed board (the board and its pose
math: parcelorient.calibrate), and the result written into the config file.

The image is a file, with the intrinsics given or else the config's cameras.<view>.intrinsics;
or else the configured source's view of the board, by its kind's rule
(parcelorient.sources.factory.calibration_frame): on the simulator the board rendered into the
camera's view (the simulator's own camera is then the truth the result is compared with), a
recording's first frame with its configured intrinsics, a RealSense camera's frame with the
intrinsics it reports. The intrinsics stored with the pose are those of an image file or a
recording; a RealSense camera and the simulator know theirs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from parcelorient.calibrate import Board, BoardPlacement, calibrate, pose_error
from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.config import Config, ConfigError, write_pose
from parcelorient.sources.base import SourceError
from parcelorient.sources.factory import calibration_frame, kind_of
from parcelorient.types import View


@dataclass(frozen=True, slots=True)
class CameraCalibration:
    """The `camera` found for `view` (intrinsics and pose in the belt frame) from `corners` board
    corners, `rms_px` its reprojection error; how far it is from the simulator's own camera, where
    that is known (else None); and the intrinsics to store with the pose (None: none to store)."""

    view: View
    camera: CameraModel
    corners: int
    rms_px: float
    centre_error_mm: float | None = None
    angle_error_deg: float | None = None
    stored_intrinsics: Intrinsics | None = None


def calibrate_camera(config: Config, view: View, board: Board, placement: BoardPlacement,
                     image_path: Path | None = None, intrinsics: Intrinsics | None = None) -> CameraCalibration:
    """The camera's pose from the board in the image the module docstring says; CalibrationError
    where the board is not found or the pose cannot be trusted."""
    truth = None
    if image_path is not None:
        image, k = _image_file(config, view, image_path, intrinsics)
        store = kind_of(config).INTRINSICS_FROM_CONFIG
    else:
        frame = calibration_frame(config, view, board, placement)
        image, k, truth, store = frame.image, frame.intrinsics, frame.truth, frame.store_intrinsics
    found = calibrate(image, k, board, placement)
    centre_error, angle_error = (None, None) if truth is None else pose_error(found.camera, truth)
    return CameraCalibration(view, found.camera, found.corners, found.rms_px, centre_error, angle_error,
                             k if store else None)


def write_calibration(path: Path, calibration: CameraCalibration) -> None:
    """Set cameras.<view>.eye_mm and rotation (and the intrinsics to store) in the config file at
    `path`, keeping the rest of it and its comments."""
    k = calibration.stored_intrinsics
    write_pose(path, calibration.view, calibration.camera.centre_mm, calibration.camera.rotation,
               None if k is None else k.values)


def _image_file(config: Config, view: View, path: Path, intrinsics: Intrinsics | None) -> tuple[np.ndarray, Intrinsics]:
    image = cv2.imread(str(path))
    if image is None:
        raise SourceError(f"cannot read image {path}; give a PNG or JPEG of the board")
    if intrinsics is not None:
        return image, intrinsics
    if not config.cameras[view].intrinsics:
        raise ConfigError(f"--image needs the camera's intrinsics: --intrinsics W H FX FY CX CY, or "
                          f"cameras.{view.value}.intrinsics in the config")
    return image, Intrinsics.from_values(config.cameras[view].intrinsics)
