"""The two measurement stages, as interfaces with one implementation each for ours and the thesis's.

An AngleMeasure gives the rotation angle of one detected parcel (convention in
parcelorient.types.ParcelObservation); an ArrowFinder finds the "this way up" mark on it.
Both are pure: they read the frame and the detection and return new values.
"""

from __future__ import annotations

import enum
import math
from dataclasses import replace
from typing import Protocol

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.types import ArrowDirection, Detection, Frame


class MarkReader(enum.Enum):
    """Which ArrowFinder the default method reads marks with."""

    LEARNED = "learned"  # a network from `parcelorient train-marks` (parcelorient.marks.reader)
    STRUCTURAL = "structural"  # the mark's structure fitted to the face's ink (parcelorient.measure.arrows)


class AngleMeasure(Protocol):
    def measure(self, frame: Frame, detection: Detection) -> float | None:
        """The parcel's rotation angle in degrees, in [0, 180), or None if it cannot be measured."""
        ...


class ArrowFinder(Protocol):
    def find(self, frame: Frame,
             detection: Detection) -> tuple[ArrowDirection, float, float | None, tuple[float, float] | None]:
        """(direction, confidence in [0, 1], direction_deg, tip_uv) of the mark on the parcel.

        direction_deg follows parcelorient.types.ArrowReading; (ArrowDirection.NONE, c, None, None)
        when there is no mark, c being the confidence that there is none.
        """
        ...


def belt_angle_deg(p0_uv, p1_uv, camera: CameraModel | None, plane_z_mm: float, belt_axis_deg: float = 0.0) -> float:
    """The angle of the image segment p0 -> p1, as a direction on the belt, in [0, 180).

    With a calibrated camera both points are cast onto the horizontal plane z = plane_z_mm (the
    parcel's top face) and the angle is measured there, counter-clockwise from +x, so perspective
    and the camera's mounting drop out. Without one, the image angle (counter-clockwise, image-up
    positive) is taken relative to `belt_axis_deg`, the belt's running direction in the image.
    """
    if camera is not None:
        pts = camera.to_plane(np.array([p0_uv, p1_uv], dtype=np.float64), plane_z_mm)
        if np.all(np.isfinite(pts)):
            dx, dy = pts[1, 0] - pts[0, 0], pts[1, 1] - pts[0, 1]
            return math.degrees(math.atan2(dy, dx)) % 180.0 % 180.0
    du, dv = p1_uv[0] - p0_uv[0], p1_uv[1] - p0_uv[1]
    return (math.degrees(math.atan2(-dv, du)) - belt_axis_deg) % 180.0 % 180.0


def image_direction_deg(du: float, dv: float) -> float:
    """The image vector (du right, dv down) as an angle counter-clockwise from +u with image-up
    positive, in [0, 360)."""
    return math.degrees(math.atan2(-dv, du)) % 360.0


def face_region(detection: Detection, height: int, width: int) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """The detection's box clipped to a height x width frame, and which of its pixels are the
    face's (bool, box-sized): inside its outline (where that has three corners or more) and its
    mask."""
    bx0, by0, bx1, by1 = (int(round(v)) for v in detection.box_xyxy)
    x0, y0, x1, y1 = max(0, bx0), max(0, by0), min(width, bx1), min(height, by1)
    region = np.ones((max(0, y1 - y0), max(0, x1 - x0)), bool)
    if detection.mask is not None:
        if detection.mask.shape != (by1 - by0, bx1 - bx0):
            raise ValueError(f"detection mask {detection.mask.shape} does not match its box {detection.box_xyxy}")
        region &= detection.mask[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0].astype(bool)
    outline = np.asarray(detection.outline_uv, dtype=np.float64).reshape(-1, 2)
    if len(outline) >= 3 and region.size:
        poly = np.zeros(region.shape, np.uint8)
        cv2.fillPoly(poly, [np.round((outline - (x0, y0)) * 16).astype(np.int32)], 1, shift=4)
        region &= poly > 0
    return (x0, y0, x1, y1), region


def shrink(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """`image` resized down to `size` (w, h), area-averaged: halvings by OpenCV's exact 2x2 area
    path (ten times faster than its general area resampling), then one bilinear step of less than
    2x, which averages enough at that ratio not to alias."""
    w, h = size
    while image.shape[1] >= 2 * w and image.shape[0] >= 2 * h:
        hh, ww = image.shape[0] // 2, image.shape[1] // 2
        image = cv2.resize(image[:2 * hh, :2 * ww], (ww, hh), interpolation=cv2.INTER_AREA)
    if (image.shape[1], image.shape[0]) == (w, h):
        return image
    return cv2.resize(image, (w, h), interpolation=cv2.INTER_LINEAR)


class Rescaled:
    """An ArrowFinder that reads each face at a resolution fit for its mark.

    A mark fills a fair share of its face (ISO 780 marks are typically 10 to 40% of the face's short
    side). A face larger than `max_side_px` across carries more pixels than finding the mark needs:
    the crop around the detection is scaled down first (area-averaged, see `shrink`). A face smaller
    than `min_side_px` puts its mark at 10 to 30 px, its shafts one or two pixels wide, below what
    the finder's ink threshold, blob shapes and tolerances resolve: the crop is scaled up
    (bicubic, at most `max_up` times), where the face is wholly in view (a face cut by the image's
    edge, mostly a sliver coming into view, is what parcel records leave out; scaled up it would
    cost the most). The tip is mapped back to the frame.
    """

    def __init__(self, finder: ArrowFinder, max_side_px: int = 224, min_side_px: int = 120,
                 max_up: float = 3.0) -> None:
        if not 0 <= min_side_px <= max_side_px or max_up < 1.0:
            raise ValueError("Rescaled needs 0 <= min_side_px <= max_side_px and max_up >= 1")
        self.finder = finder
        self.max_side_px, self.min_side_px, self.max_up = max_side_px, min_side_px, max_up

    def find(self, frame: Frame, detection: Detection):
        h, w = frame.color.shape[:2]
        bx0, by0, bx1, by1 = detection.box_xyxy
        x0, y0, x1, y1 = max(0, bx0), max(0, by0), min(w, bx1), min(h, by1)
        outline = np.asarray(detection.outline_uv, dtype=np.float64).reshape(-1, 2)
        span = float((outline.max(axis=0) - outline.min(axis=0)).min() if len(outline) else min(x1 - x0, y1 - y0))
        span = max(span, 1.0)
        if span > self.max_side_px:
            scale = self.max_side_px / span
        elif span < self.min_side_px and not detection.truncated:
            scale = min(self.max_up, self.min_side_px / span)
        else:
            return self.finder.find(frame, detection)
        if x1 - x0 < 2 or y1 - y0 < 2:
            return self.finder.find(frame, detection)
        size = max(1, round((x1 - x0) * scale)), max(1, round((y1 - y0) * scale))
        crop = frame.color[y0:y1, x0:x1]
        image = shrink(crop, size) if scale < 1.0 else cv2.resize(crop, size, interpolation=cv2.INTER_CUBIC)
        sx, sy = size[0] / (x1 - x0), size[1] / (y1 - y0)
        mask = None
        if detection.mask is not None:
            inside = detection.mask[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0].view(np.uint8)
            mask = cv2.resize(inside, size, interpolation=cv2.INTER_NEAREST) > 0
        moved = replace(detection, box_xyxy=(0, 0, size[0], size[1]), mask=mask, other_faces_uv=(),
                        outline_uv=np.column_stack([(outline[:, 0] - x0) * sx, (outline[:, 1] - y0) * sy]))
        scaled = replace(frame, color=image, depth_mm=None, camera=None)
        direction, confidence, direction_deg, tip = self.finder.find(scaled, moved)
        if tip is not None:
            tip = (tip[0] / sx + x0, tip[1] / sy + y0)
        return direction, confidence, direction_deg, tip


class EveryFace:
    """An ArrowFinder that reads every face of the parcel the camera sees, not only the outlined one.

    A parcel turned on the belt shows the side camera two side faces; its mark may be on either.
    The outlined face is read first, then `Detection.other_faces_uv`; the first mark found is the
    answer. With none found, the answer is "none" with the least of the faces' confidences.
    """

    def __init__(self, finder: ArrowFinder) -> None:
        self.finder = finder

    def find(self, frame: Frame, detection: Detection):
        answer = self.finder.find(frame, detection)
        for outline in detection.other_faces_uv:
            if answer[0] is not ArrowDirection.NONE:
                break
            other = self.finder.find(frame, replace(detection, outline_uv=outline, other_faces_uv=()))
            answer = other if other[0] is not ArrowDirection.NONE else min(answer, other, key=lambda a: a[1])
        return answer
