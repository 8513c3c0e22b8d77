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
from parcelorient.lens import Lens, LensError, undistortion
from parcelorient.pose_matrix import AxesConvention, Units, camera_pose, read_pose_matrix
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
    found_by: str = ""  # how, in words (the board's corners, the belt plane's points, a file)


def calibrate_camera(config: Config, view: View, board: Board, placement: BoardPlacement,
                     image_path: Path | None = None, intrinsics: Intrinsics | None = None) -> CameraCalibration:
    """The camera's pose from the board in the image the module docstring says; CalibrationError
    where the board is not found or the pose cannot be trusted."""
    truth, lens = None, None
    if image_path is not None:  # as the camera took it: through its configured lens
        image, k = _image_file(config, view, image_path, intrinsics)
        store = kind_of(config).INTRINSICS_FROM_CONFIG
        lens = np.asarray(config.cameras[view].distortion) if config.cameras[view].distortion else None
    else:  # a source's frame, undistorted as every frame it delivers
        frame = calibration_frame(config, view, board, placement)
        image, k, truth, store = frame.image, frame.intrinsics, frame.truth, frame.store_intrinsics
    found = calibrate(image, k, board, placement, distortion=lens)
    centre_error, angle_error = (None, None) if truth is None else pose_error(found.camera, truth)
    return CameraCalibration(view, found.camera, found.corners, found.rms_px, centre_error, angle_error,
                             k if store else None,
                             f"{found.corners} corners, reprojection error {found.rms_px:.3f} px RMS")


def calibrate_from_plane(config: Config, view: View, belt_axis_deg: float,
                         camera_xy_mm: tuple[float, float] = (0.0, 0.0), depth_path: Path | None = None,
                         intrinsics: Intrinsics | None = None) -> CameraCalibration:
    """The camera's pose from the belt plane in a depth frame (parcelorient.belt_plane): a 16-bit
    PNG in mm with its intrinsics (stored with the pose), or a frame of the configured source.
    The search region is the camera's region of interest where one is set."""
    from parcelorient.belt_plane import band_region, fit_belt_plane, pose_from_plane, region_points
    from parcelorient.sources.factory import depth_view

    truth, store = None, False
    if depth_path is not None:
        depth = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
        if depth is None or depth.dtype != np.uint16 or depth.ndim != 2:
            raise SourceError(f"{depth_path} is not a 16-bit depth PNG (millimetres, 0 = no depth)")
        k, store = _given_intrinsics(config, view, intrinsics, "--depth"), True
        depth = _undistorted_depth(config, view, depth, k, depth_path)
    else:
        seen = depth_view(config, view)
        depth, k, truth = seen.depth_mm, seen.intrinsics, seen.truth
    roi = config.cameras[view].roi
    region = np.asarray(roi, dtype=np.float64) if roi else band_region(k, belt_axis_deg)
    plane = fit_belt_plane(region_points(depth, k, region))
    camera = pose_from_plane(plane, k, belt_axis_deg, camera_xy_mm)
    centre_error, angle_error = (None, None) if truth is None else pose_error(camera, truth)
    return CameraCalibration(view, camera, 0, float("nan"), centre_error, angle_error, k if store else None,
                             f"the belt plane through {plane.inliers} of {plane.points} depth points, "
                             f"{plane.rms_mm:.1f} mm RMS off it")


def import_pose(config: Config, view: View, path: Path, units: Units, axes: AxesConvention,
                intrinsics: Intrinsics | None = None) -> CameraCalibration:
    """The camera's pose from a 4 x 4 camera-to-world matrix file (parcelorient.pose_matrix);
    intrinsics given or configured are stored with it (a RealSense camera reports its own)."""
    rotation, centre = camera_pose(read_pose_matrix(path), units, axes)
    k = intrinsics
    if k is None and config.cameras[view].intrinsics:
        k = Intrinsics.from_values(config.cameras[view].intrinsics)
    # only the pose is written; a camera whose intrinsics are not known yet gets a stand-in to hold it
    camera = CameraModel(k or Intrinsics(1280, 720, 900.0, 900.0, 639.5, 359.5), rotation, centre)
    return CameraCalibration(view, camera, 0, float("nan"), stored_intrinsics=intrinsics,
                             found_by=f"imported from {path} (camera-to-world, {units.value}, {axes.value} axes)")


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
    return image, _given_intrinsics(config, view, intrinsics, "--image")


def _undistorted_depth(config: Config, view: View, depth: np.ndarray, k: Intrinsics, path: Path) -> np.ndarray:
    """A depth file as the camera's source would deliver it: undone through its configured lens."""
    lens = undistortion(Lens(config.cameras[view].distortion), k) if config.cameras[view].distortion else None
    try:
        return depth if lens is None else lens.depth(depth)
    except LensError as e:
        raise SourceError(f"{path}: {e}") from None


def _given_intrinsics(config: Config, view: View, intrinsics: Intrinsics | None, option: str) -> Intrinsics:
    if intrinsics is not None:
        return intrinsics
    if not config.cameras[view].intrinsics:
        raise ConfigError(f"{option} needs the camera's intrinsics: --intrinsics W H FX FY CX CY, or "
                          f"cameras.{view.value}.intrinsics in the config")
    return Intrinsics.from_values(config.cameras[view].intrinsics)
