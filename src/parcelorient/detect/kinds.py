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
from parcelorient.types import Face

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


def _shipped() -> Path:
    from parcelorient.detect.yolo import SHIPPED_MODEL, ModelError

    if not SHIPPED_MODEL.is_file():
        raise ModelError(f"the shipped model {SHIPPED_MODEL} is missing from this install; reinstall parcelorient, "
                         "or train one (docs/MODEL.md) and use detector = \"onnx\" with its file")
    return SHIPPED_MODEL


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
    DetectorKind.ONNX: Kind(lambda config, camera: _yolo(config, camera, Path(camera.model)),
                            _session_check(lambda camera: Path(camera.model))),
    DetectorKind.DARKNET: Kind(_darknet, _darknet_check),
}


def build_detector(config: Config, camera: CameraConfig) -> Detector:
    """The camera's detector as its config names it (ModelError for a bad model file)."""
    return KINDS[camera.detector].build(config, camera)


def check_detector(config: Config, camera: CameraConfig) -> None:
    """Raise ModelError now if the camera's detector could not be built."""
    KINDS[camera.detector].check(config, camera)
