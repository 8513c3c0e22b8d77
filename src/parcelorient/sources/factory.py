"""Build the configured source for one camera (the only place that knows every kind)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.config import Config
from parcelorient.sim.scenario import ScenarioError, load_scenario
from parcelorient.sources.base import Source, SourceError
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


def open_source(config: Config, view: View, serial: str | None = None) -> Source:
    """The source for `view` (not yet opened). Raises SourceError with what to do on bad settings."""
    cam = config.cameras[view]
    if config.source == "sim":
        try:
            scenario = load_scenario(config.scenario)
        except ScenarioError as e:
            raise SourceError(str(e)) from None
        from parcelorient.sources.sim import SimSource

        frames = int(round(config.duration_s * scenario.cameras.fps)) if config.duration_s > 0 else None
        return SimSource(view, scenario, realtime=config.realtime, frames=frames)
    if config.source == "realsense":
        from parcelorient.sources.realsense import RealSenseSource

        return RealSenseSource(view, serial=serial or cam.serial or None, pose=pose_of(config, view))
    if not cam.path:
        raise SourceError(f"--source video needs a recording for the {view.value} camera: --{view.value} PATH "
                          f"(a video file, an image folder or a RealSense .bag)")
    path = Path(cam.path)
    if path.suffix.lower() in (".bag", ".db3"):
        from parcelorient.sources.realsense import RealSenseSource

        return RealSenseSource(view, bag_path=path, pose=pose_of(config, view))
    from parcelorient.sources.video import VideoSource

    return VideoSource(view, path, camera=recorded_camera(config, view))
