"""A recorded or live camera's calibration from the config: its pose in the belt frame, and
(for recordings) its intrinsics and lens."""

from __future__ import annotations

import numpy as np

from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.config import Config
from parcelorient.lens import Lens, Undistortion, undistortion
from parcelorient.types import View


def pose_of(config: Config, view: View) -> tuple[np.ndarray, np.ndarray] | None:
    """(rotation, centre) of a camera from its configured eye and rotation (or target), or None."""
    cam = config.cameras[view]
    if not cam.eye_mm:
        return None
    if cam.rotation:
        return np.asarray(cam.rotation, dtype=np.float64), np.asarray(cam.eye_mm, dtype=np.float64)
    model = CameraModel.look_at(Intrinsics(1280, 720, 900.0, 900.0, 640.0, 360.0), cam.eye_mm, cam.target_mm)
    return model.rotation, model.centre_mm


def recorded_camera(config: Config, view: View) -> CameraModel | None:
    """The calibrated model of a recorded camera: its configured intrinsics and pose, or None."""
    cam = config.cameras[view]
    pose = pose_of(config, view)
    if pose is None or not cam.intrinsics:
        return None
    w, h, fx, fy, cx, cy = cam.intrinsics
    return CameraModel(Intrinsics(int(w), int(h), fx, fy, cx, cy), pose[0], pose[1])


def recorded_lens(config: Config, view: View) -> Undistortion | None:
    """The undistortion of a recorded camera's frames, from its configured lens and intrinsics."""
    cam = config.cameras[view]
    if not cam.distortion:
        return None
    w, h, fx, fy, cx, cy = cam.intrinsics
    return undistortion(Lens(cam.distortion), Intrinsics(int(w), int(h), fx, fy, cx, cy))
