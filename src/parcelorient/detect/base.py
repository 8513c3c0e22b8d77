"""The detector interface: one frame in, the parcels found in it out."""

from __future__ import annotations

import enum
from typing import Protocol

from parcelorient.types import Detection, Frame

Box = tuple[float, float, float, float]  # (x0, y0, x1, y1) pixels, x1/y1 exclusive


class DetectorKind(enum.Enum):
    """How a camera finds its parcels (how each is built: parcelorient.detect.kinds)."""

    BELT = "belt"  # model-free, from depth (colour without it)
    MODEL = "model"  # the shipped ONNX model (belt frames)
    CARTONS = "cartons"  # the shipped colour model for cartons (belt frames and stacked cartons)
    ONNX = "onnx"  # a YOLO .onnx file of one's own
    DARKNET = "darknet"  # the thesis's darknet YOLOv3 .cfg + .weights, converted here


class Detector(Protocol):
    def detect(self, frame: Frame) -> list[Detection]:
        """Every parcel found in the frame (inside the detector's region of interest)."""
        ...


def iou(a: Box, b: Box) -> float:
    """Intersection over union of two boxes; 0 for boxes that do not overlap (or are empty)."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def covered(inner: Box, outer: Box) -> float:
    """The share of box `inner` that lies inside box `outer` (0 for an empty `inner`)."""
    w = min(inner[2], outer[2]) - max(inner[0], outer[0])
    h = min(inner[3], outer[3]) - max(inner[1], outer[1])
    area = (inner[2] - inner[0]) * (inner[3] - inner[1])
    return 0.0 if w <= 0 or h <= 0 or area <= 0 else w * h / area
