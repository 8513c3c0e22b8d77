"""Every detector kind, how it is built for a camera and how it is checked before a run starts
(one registry: KINDS). A new detector is one module and one line here."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from parcelorient.detect.base import Detector, DetectorKind
from parcelorient.detect.belt import BeltDetector
from parcelorient.types import Detection, Face, Frame

if TYPE_CHECKING:
    from parcelorient.config import CameraConfig, Config


@dataclass(frozen=True, slots=True)
class Kind:
    """`build` makes the camera's detector (in its worker); `check` finds, cheaply and once in the
    main process, what would make `build` fail (ModelError)."""

    build: Callable[[Config, CameraConfig], Detector]
    check: Callable[[Config, CameraConfig], None]


def _roi(camera: CameraConfig) -> np.ndarray | None:
    return np.array(camera.roi, dtype=np.float64) if camera.roi else None


def _belt(config: Config, camera: CameraConfig) -> Detector:
    return BeltDetector(replace(config.detect, face=camera.face), roi_uv=_roi(camera))


def _shipped(cartons: bool = False) -> Path:
    from parcelorient.detect.yolo import CARTONS_MODEL, SHIPPED_MODEL, ModelError

    path = CARTONS_MODEL if cartons else SHIPPED_MODEL
    if not path.is_file():
        raise ModelError(f"the shipped model {path} is missing from this install; reinstall parcelorient, "
                         "or train one (docs/MODEL.md) and use detector = \"onnx\" with its file")
    return path


def _yolo(config: Config, camera: CameraConfig, path: Path, **darknet) -> Detector:
    from parcelorient.detect.yolo import YoloDetector

    return YoloDetector(path, config.model, horizontal_face=camera.face is Face.HORIZONTAL, roi_uv=_roi(camera),
                        refine=_belt(config, camera), **darknet)  # the belt detector outlines upright boxes


def _darknet(config: Config, camera: CameraConfig) -> Detector:
    from parcelorient.detect import darknet

    session = darknet.darknet_session(Path(camera.model), Path(camera.weights), config.model)
    return _yolo(config, camera, Path(camera.model), session=session, pad_grey=darknet.PAD_GREY)


def _session_check(path: Callable[[CameraConfig], Path]) -> Callable[[Config, CameraConfig], None]:
    def check(config: Config, camera: CameraConfig) -> None:
        from parcelorient.detect.yolo import open_session

        open_session(path(camera), config.model)
    return check


def _darknet_check(config: Config, camera: CameraConfig) -> None:
    from parcelorient.detect import darknet

    darknet.check(Path(camera.model), Path(camera.weights))


KINDS: dict[DetectorKind, Kind] = {
    DetectorKind.BELT: Kind(_belt, lambda config, camera: None),
    DetectorKind.MODEL: Kind(lambda config, camera: _yolo(config, camera, _shipped()),
                             _session_check(lambda camera: _shipped())),
    DetectorKind.CARTONS: Kind(lambda config, camera: _yolo(config, camera, _shipped(cartons=True)),
                               _session_check(lambda camera: _shipped(cartons=True))),
    DetectorKind.ONNX: Kind(lambda config, camera: _yolo(config, camera, Path(camera.model)),
                            _session_check(lambda camera: Path(camera.model))),
    DetectorKind.DARKNET: Kind(_darknet, _darknet_check),
}


@dataclass(frozen=True, slots=True)
class ByDepth:
    """A frame with depth and a calibrated camera goes to `with_depth`; any other (a colour camera,
    a recording without depth or without a pose) to `without`."""

    with_depth: Detector
    without: Detector

    def detect(self, frame: Frame) -> list[Detection]:
        has_depth = frame.depth_mm is not None and frame.camera is not None
        return (self.with_depth if has_depth else self.without).detect(frame)


def build_detector(config: Config, camera: CameraConfig) -> Detector:
    """The camera's detector as its config names it (ModelError for a bad model file)."""
    detector = KINDS[camera.detector].build(config, camera)
    if camera.detector is not DetectorKind.BELT or camera.without_depth is DetectorKind.BELT:
        return detector  # a learned detector reads colour, with depth or without
    return ByDepth(detector, KINDS[camera.without_depth].build(config, camera))


def check_detector(config: Config, camera: CameraConfig) -> None:
    """Raise ModelError now if the camera's detector could not be built."""
    KINDS[camera.detector].check(config, camera)
    if camera.detector is DetectorKind.BELT:
        KINDS[camera.without_depth].check(config, camera)
