"""One camera's stage: a frame in, the observations of every parcel in it out.

The same code serves the top and the side camera; what differs (which face to outline, whether
to measure the angle, what an arrow seen here means) comes from that camera's config.
The method (ours or the thesis's) picks the implementations of the two measurement stages.
"""

from __future__ import annotations

import time

import numpy as np

from parcelorient.config import CameraConfig, Config
from parcelorient.detect.base import Detector
from parcelorient.detect.kinds import build_detector
from parcelorient.measure.angle import OutlineAngle
from parcelorient.measure.arrows import MarkArrows
from parcelorient.marks.reader import MarkNet
from parcelorient.measure.base import AngleMeasure, ArrowFinder, EveryFace, MarkReader, Rescaled
from parcelorient.measure.memory import Answer, ArrowMemory
from parcelorient.measure.thesis import ThesisAngle, ThesisArrows
from parcelorient.placement import arrow_in_belt, place, view_span_x
from parcelorient.types import (NO_ARROW, ArrowDirection, ArrowReading, BeltDirection, Detection, Frame,
                                FrameObservations, Method, ParcelObservation)


class CameraStage:
    """Detect, order by position along the belt (downstream first, as the thesis numbers its
    boxes), then measure each parcel."""

    def __init__(self, detector: Detector, angle: AngleMeasure | None, arrows: ArrowMemory,
                 camera: CameraConfig) -> None:
        self.detector, self.angle = detector, angle
        self.arrows = arrows
        self.camera = camera
        self._view: tuple | None = None

    @classmethod
    def from_config(cls, config: Config, camera: CameraConfig) -> CameraStage:
        detector = build_detector(config, camera)
        if config.method is Method.THESIS:
            angle: AngleMeasure = ThesisAngle(hsv_lower=config.thesis.hsv_lower, hsv_upper=config.thesis.hsv_upper,
                                              belt_axis_deg=camera.belt_axis_deg)
            arrows = ArrowMemory(ThesisArrows())  # the thesis reads every frame
        else:
            angle = OutlineAngle(belt_axis_deg=camera.belt_axis_deg)
            finder: ArrowFinder
            if config.measure.reader is MarkReader.LEARNED:
                net = MarkNet(config.measure.mark_model, smallest_mm=config.measure.smallest_mark_mm)
                finder, sure = net, 1.0 - net.threshold / 2  # not carried: "no mark" where a face scored half of it
            else:
                finder, sure = Rescaled(MarkArrows()), 0.0  # the structural finder's readings are all carried
            arrows = ArrowMemory(EveryFace(finder), config.measure.reread_every,
                                 max_speed_mm_s=config.measure.max_belt_speed_m_s * 1000.0, sure=sure)
        return cls(detector, angle if camera.measure_angle else None, arrows, camera)

    def process(self, frame: Frame) -> tuple[FrameObservations, list[Detection]]:
        start = time.perf_counter()
        detections = sorted(self.detector.detect(frame), key=_downstream_key, reverse=True)
        answers = self.arrows.find_all(frame, detections)
        parcels = tuple(self._observe(frame, i + 1, d, a)
                        for i, (d, a) in enumerate(zip(detections, answers, strict=True)))
        ms = (time.perf_counter() - start) * 1000.0
        camera_mm, span = self._where(frame)
        return FrameObservations(frame.view, frame.index, frame.timestamp_s, parcels, round(ms, 3), camera_mm,
                                 span), detections

    def _where(self, frame: Frame) -> tuple[tuple[float, float, float] | None, tuple[float, float] | None]:
        """The camera's centre and the stretch of belt it sees (worked out once per camera model)."""
        if frame.camera is None:
            return None, None
        if self._view is None or self._view[0] is not frame.camera:
            c = frame.camera.centre_mm
            self._view = (frame.camera, (float(c[0]), float(c[1]), float(c[2])), view_span_x(frame.camera))
        return self._view[1], self._view[2]

    def _observe(self, frame: Frame, number: int, detection: Detection, answer: Answer) -> ParcelObservation:
        angle = self.angle.measure(frame, detection) if self.angle is not None else None
        direction, confidence, direction_deg, tip = answer
        if direction is ArrowDirection.NONE:
            arrow = NO_ARROW if confidence == 0 else ArrowReading(confidence=float(confidence))
        else:
            tip_uv = None if tip is None else (float(tip[0]), float(tip[1]))
            up = (arrow_in_belt(frame, detection, tip_uv, direction_deg)
                  if tip_uv is not None and direction_deg is not None else BeltDirection.NONE)
            arrow = ArrowReading(self.camera.arrow_position, direction, float(confidence), direction_deg, tip_uv, up)
        outline = tuple((round(float(u), 1), round(float(v), 1))
                        for u, v in np.asarray(detection.outline_uv).reshape(-1, 2))
        return ParcelObservation(
            box_number=number, box_xyxy=detection.box_xyxy, confidence=detection.confidence,
            angle_deg=None if angle is None else round(float(angle), 2) % 180.0, arrow=arrow, outline_uv=outline,
            belt=place(frame, detection), truncated=detection.truncated,
        )


def _downstream_key(d: Detection) -> float:
    """Position along the belt: the belt-frame x of the parcel, or its image column uncalibrated."""
    if d.centre_mm is not None:
        return d.centre_mm[0]
    return (d.box_xyxy[0] + d.box_xyxy[2]) / 2.0
