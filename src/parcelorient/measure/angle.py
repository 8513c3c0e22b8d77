"""Our rotation angle: the long edge of the top face's minimum-area rectangle, measured on the belt.

A parcel the image or the region of interest cuts off gets no angle (its outline is not its face).
The detector outlines the top face from depth, so this does not depend on the parcel's colour.
With a calibrated camera, the outline is cast onto the plane of the top face (its height from
depth) and the rectangle is fitted there, in millimetres: perspective and the camera's mounting
drop out, and a parcel square to the belt reads 0 or 90 wherever it is in the image. Without
calibration, the rectangle is fitted in the image and its angle taken relative to the belt's
running direction in the image (`belt_axis_deg`, per camera in the config).

OpenCV's minAreaRect angle convention changed between versions and swaps width and height with
the angle; we never use that angle, only the rectangle's corner points.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from parcelorient.measure.base import belt_angle_deg
from parcelorient.types import Detection, Frame


def long_edge_angle_deg(points_xy: np.ndarray) -> float:
    """Angle in [0, 180) of the long edge of the points' minimum-area rectangle, counter-clockwise
    from +x in the points' own (x, y) frame."""
    box = cv2.boxPoints(cv2.minAreaRect(np.asarray(points_xy, dtype=np.float32).reshape(-1, 1, 2)))
    e0, e1 = box[1] - box[0], box[2] - box[1]
    edge = e0 if np.hypot(*e0) >= np.hypot(*e1) else e1
    return math.degrees(math.atan2(float(edge[1]), float(edge[0]))) % 180.0 % 180.0


class OutlineAngle:
    """AngleMeasure on the detector's top-face outline (see module docstring)."""

    def __init__(self, belt_axis_deg: float = 0.0) -> None:
        self.belt_axis_deg = belt_axis_deg

    def measure(self, frame: Frame, detection: Detection) -> float | None:
        """None for a parcel cut off by the image or ROI edge: its outline is not its top face."""
        outline = np.asarray(detection.outline_uv, dtype=np.float64).reshape(-1, 2)
        if len(outline) < 3 or detection.truncated:
            return None
        if frame.camera is not None and detection.face_height_mm is not None:
            on_plane = frame.camera.to_plane(outline, detection.face_height_mm)
            if np.all(np.isfinite(on_plane)):
                return long_edge_angle_deg(on_plane[:, :2])
        box = cv2.boxPoints(cv2.minAreaRect(outline.astype(np.float32).reshape(-1, 1, 2)))
        e0, e1 = box[1] - box[0], box[2] - box[1]
        p0, p1 = (box[0], box[1]) if np.hypot(*e0) >= np.hypot(*e1) else (box[1], box[2])
        return belt_angle_deg(tuple(p0), tuple(p1), None, 0.0, self.belt_axis_deg)
