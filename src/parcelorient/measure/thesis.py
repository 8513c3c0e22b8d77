"""The thesis's own measurement algorithms (thesis 5.4.1 and 5.4.2), selectable as `Method.THESIS`.

ThesisAngle (5.4.1, the angle detection of the top view): crop the detected box, convert it to HSV,
keep the pixels inside a colour range tuned for the thesis's brown ("bourbon") parcels, take the
largest contour of that mask, its extreme points (leftmost, rightmost, topmost, bottommost, by
argmin/argmax) and the centre of its boundingRect.

How the thesis turns those points into an angle, and how this module reads it:
    The thesis draws a line from the centre to the extreme top point and one from the centre to
    the "middle vertical point" above it, takes the slopes ("momentum") m1, m2 of the two lines,
    and atan of their ratio (m2 - m1) / (1 + m1 m2) in degrees; a negative value is folded by 180
    ("minus the value from 180": 180 - |value|) into [0, 180). With the second line vertical that
    is the direction of centre -> topmost, counter-clockwise from image-up: `thesis_raw_angle_deg`.
    For a rectangle that direction is a half-diagonal, not an edge: it depends on the face's aspect
    ratio and is not the project's convention (types.ParcelObservation). The most faithful sensible
    reading keeps the thesis's features and uses them as they are: the extreme points of a turned
    rectangle are its corners, so topmost -> rightmost and topmost -> leftmost are two sides of the
    top face; the longer of the two (in image pixels) is the long edge, and `belt_angle_deg` turns
    it into the belt angle. Near 0 and 90 degrees the extreme points are ambiguous: argmin takes
    the first pixel of the top row's run (about cot(offset) pixels long), not the corner, and at
    0/90 itself a whole edge is extreme and the answer can be tens of degrees off; the thesis had
    the same weakness. (The thesis also thresholds the binary mask, a no-op left out here.)
    The colour range is the thesis's weak point: a white, grey or blue parcel is not found.

ThesisArrows (5.4.2, getArrow): crop, grey, GaussianBlur 5x5, Canny, dilate (3x3 ones, 2 iterations),
erode, findContours; the first contour whose polygon approximation (0.025 x perimeter) has
3 < hull sides < 6 and exactly two vertices more than its hull, and whose two concave vertices
both lie two steps from one vertex (the tip), is the arrow. Its direction is the tip against the
contour's centre (thesis Fig. 5.10); of the two axes the larger difference decides (the thesis does
not say how they combine). The thesis names no findContours mode: RETR_TREE, so that a mark inside a
parcel's closed outline is seen. Like the thesis, it has no filter against false arrows.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.measure.base import belt_angle_deg, image_direction_deg
from parcelorient.types import ArrowDirection, Detection, Frame

logger = logging.getLogger(__name__)

Point = tuple[float, float]


def _crop(frame: Frame, detection: Detection) -> tuple[np.ndarray, tuple[int, int]]:
    """The detection's box (x1, y1 exclusive, clipped to the frame) and its top-left corner."""
    h, w = frame.color.shape[:2]
    x0, y0, x1, y1 = detection.box_xyxy
    x0, y0 = max(0, int(x0)), max(0, int(y0))
    x1, y1 = min(w, int(x1)), min(h, int(y1))
    return frame.color[y0:y1, x0:x1], (x0, y0)


def _slope(p0: Point, p1: Point) -> float:
    """dv / du of the image line p0 -> p1; inf for a vertical line."""
    du, dv = p1[0] - p0[0], p1[1] - p0[1]
    return math.inf if du == 0 else dv / du


def thesis_raw_angle_deg(centre: Point, top: Point) -> float:
    """The thesis's literal three-point angle (5.4.1), in [0, 180): between centre -> top and the
    vertical line from the centre to the point above it, by atan((m2 - m1) / (1 + m1 m2)).

    The vertical line's infinite slope is taken in the limit, where the ratio becomes 1 / m1.

    >>> thesis_raw_angle_deg((10, 10), (5, 5)), thesis_raw_angle_deg((10, 10), (15, 5))
    (45.0, 135.0)
    """
    m1 = _slope(centre, top)
    if math.isinf(m1):
        return 0.0
    ratio = math.inf if m1 == 0 else 1.0 / m1
    deg = math.degrees(math.atan(ratio))
    return 180.0 + deg if deg < 0 else deg


@dataclass(frozen=True, slots=True)
class ThesisAngleFeatures:
    """The points the thesis extracts from the parcel's largest colour contour, in frame pixels."""

    left: Point
    right: Point
    top: Point
    bottom: Point
    centre: Point
    area_px: float

    @property
    def long_edge(self) -> tuple[Point, Point]:
        """The longer of topmost -> rightmost and topmost -> leftmost (two sides of a turned rectangle)."""
        to_right = math.dist(self.top, self.right)
        to_left = math.dist(self.top, self.left)
        return (self.top, self.right) if to_right >= to_left else (self.top, self.left)

    @property
    def raw_angle_deg(self) -> float:
        """The thesis's own angle (see thesis_raw_angle_deg)."""
        return thesis_raw_angle_deg(self.centre, self.top)


class ThesisAngle:
    """The thesis's angle detection (5.4.1): HSV colour mask, largest contour, extreme points.

    `hsv_lower`/`hsv_upper`: OpenCV HSV range (H 0-179, S and V 0-255) of the parcel's top face;
    the defaults select kraft-brown cardboard, not a grey belt. `min_area_px`: the smallest contour
    area (pixels) taken as a parcel. `belt_axis_deg`: the belt's running direction in the image,
    counter-clockwise from +u, used only when the frame has no calibrated camera.
    """

    def __init__(self, hsv_lower: tuple[int, int, int] = (5, 60, 60), hsv_upper: tuple[int, int, int] = (30, 255, 255),
                 min_area_px: float = 100.0, belt_axis_deg: float = 0.0) -> None:
        if any(lo > hi for lo, hi in zip(hsv_lower, hsv_upper, strict=True)):
            raise ValueError(f"hsv_lower {hsv_lower} must not exceed hsv_upper {hsv_upper} in any channel")
        if min_area_px < 0:
            raise ValueError(f"min_area_px {min_area_px} must be >= 0")
        self.hsv_lower = np.array(hsv_lower, dtype=np.uint8)
        self.hsv_upper = np.array(hsv_upper, dtype=np.uint8)
        self.min_area_px = float(min_area_px)
        self.belt_axis_deg = float(belt_axis_deg)

    def features(self, frame: Frame, detection: Detection) -> ThesisAngleFeatures | None:
        """The thesis's points of the largest contour in the colour range, or None if there is none."""
        crop, (ox, oy) = _crop(frame, detection)
        if crop.size == 0:
            return None
        mask = cv2.inRange(cv2.cvtColor(crop, cv2.COLOR_BGR2HSV), self.hsv_lower, self.hsv_upper)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return None
        c = max(contours, key=cv2.contourArea)
        area = float(cv2.contourArea(c))
        if area < self.min_area_px:
            logger.debug("largest colour contour %.0f px is below min_area_px %.0f", area, self.min_area_px)
            return None
        pts = c[:, 0, :].astype(np.float64) + (ox, oy)
        x, y, w, h = cv2.boundingRect(c)

        def pt(i: int) -> Point:
            return float(pts[i, 0]), float(pts[i, 1])

        return ThesisAngleFeatures(
            left=pt(int(pts[:, 0].argmin())), right=pt(int(pts[:, 0].argmax())),
            top=pt(int(pts[:, 1].argmin())), bottom=pt(int(pts[:, 1].argmax())),
            centre=(ox + x + w / 2.0, oy + y + h / 2.0), area_px=area,
        )

    def measure(self, frame: Frame, detection: Detection) -> float | None:
        """The long-edge angle of the parcel's top face (types.ParcelObservation convention), or None."""
        f = self.features(frame, detection)
        if f is None:
            return None
        p0, p1 = f.long_edge
        plane_z_mm = detection.face_height_mm or 0.0
        return belt_angle_deg(p0, p1, frame.camera, plane_z_mm, self.belt_axis_deg)


def _find_tip(approx: np.ndarray, hull_idx: np.ndarray) -> Point | None:
    """The tip of an arrow-shaped polygon: the vertex two steps after one concave vertex and two
    steps before the other (indices wrapping around); None if no vertex is both."""
    n = len(approx)
    concave = sorted(set(range(n)) - {int(i) for i in np.ravel(hull_idx)})
    if len(concave) != 2:
        return None
    a, b = concave
    for first, second in ((a, b), (b, a)):
        j = (first + 2) % n
        if j == (second - 2) % n:
            return float(approx[j, 0]), float(approx[j, 1])
    return None


def _thesis_direction(du: float, dv: float) -> ArrowDirection:
    """Thesis Fig. 5.10: tip left of the centre is Left else Right, above is Up else Down; the thesis
    does not say how the two combine, so the axis with the larger difference decides (ties: x)."""
    if abs(du) >= abs(dv):
        return ArrowDirection.LEFT if du < 0 else ArrowDirection.RIGHT
    return ArrowDirection.UP if dv < 0 else ArrowDirection.DOWN


class ThesisArrows:
    """The thesis's arrow detection (5.4.2, getArrow): edges, contours, and a 7-gon with a tip.

    `canny_low`/`canny_high`: Canny hysteresis thresholds (the thesis gives none; 50/50).
    `blur_sigma`: sigma of the 5x5 Gaussian blur (the thesis gives none). `approx_frac`: the
    polygon approximation's epsilon as a fraction of the contour's perimeter (thesis: 0.025).
    `contour_mode`: findContours retrieval mode. The thesis does not name one; RETR_TREE sees marks
    inside a parcel's closed outline, which the thesis's top-view results (crops from its detector,
    belt included) need; RETR_EXTERNAL would hide them. Confidence: the thesis has none; a found
    arrow reports `found_confidence`, no arrow `none_confidence`.
    """

    def __init__(self, canny_low: float = 50.0, canny_high: float = 50.0, blur_sigma: float = 1.0,
                 approx_frac: float = 0.025, contour_mode: int = cv2.RETR_TREE,
                 found_confidence: float = 1.0, none_confidence: float = 0.5) -> None:
        if not (0.0 <= found_confidence <= 1.0 and 0.0 <= none_confidence <= 1.0):
            raise ValueError(f"confidences {found_confidence}, {none_confidence} must be in [0, 1]")
        if approx_frac <= 0:
            raise ValueError(f"approx_frac {approx_frac} must be positive")
        self.canny_low, self.canny_high = float(canny_low), float(canny_high)
        self.blur_sigma = float(blur_sigma)
        self.approx_frac = float(approx_frac)
        self.contour_mode = int(contour_mode)
        self.found_confidence, self.none_confidence = float(found_confidence), float(none_confidence)

    def _edges(self, crop: np.ndarray) -> np.ndarray:
        grey = cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY)
        blur = cv2.GaussianBlur(grey, (5, 5), self.blur_sigma)
        edges = cv2.Canny(blur, self.canny_low, self.canny_high)
        kernel = np.ones((3, 3), np.uint8)
        return cv2.erode(cv2.dilate(edges, kernel, iterations=2), kernel)

    def _arrow(self, contour: np.ndarray) -> tuple[Point, Point] | None:
        """(tip, centre) in crop pixels if the contour passes the thesis's test, else None."""
        approx = cv2.approxPolyDP(contour, self.approx_frac * cv2.arcLength(contour, True), True)
        hull = cv2.convexHull(approx, returnPoints=False)
        sides = len(hull)
        if not (3 < sides < 6 and len(approx) == sides + 2):
            return None
        tip = _find_tip(approx[:, 0, :], hull.squeeze())
        m = cv2.moments(contour)
        if tip is None or m["m00"] == 0:  # a zero-area contour has no centre (the thesis would divide by 0)
            return None
        return tip, (m["m10"] / m["m00"], m["m01"] / m["m00"])

    def find(self, frame: Frame, detection: Detection) -> tuple[ArrowDirection, float, float | None, Point | None]:
        """The first arrow-shaped contour on the parcel, as (direction, confidence, direction_deg, tip_uv)."""
        crop, (ox, oy) = _crop(frame, detection)
        if crop.size == 0:
            return ArrowDirection.NONE, self.none_confidence, None, None
        contours, _ = cv2.findContours(self._edges(crop), self.contour_mode, cv2.CHAIN_APPROX_NONE)
        for contour in contours:
            found = self._arrow(contour)
            if found is None:
                continue
            (tu, tv), (cx, cy) = found
            du, dv = tu - cx, tv - cy
            return _thesis_direction(du, dv), self.found_confidence, image_direction_deg(du, dv), (tu + ox, tv + oy)
        return ArrowDirection.NONE, self.none_confidence, None, None
