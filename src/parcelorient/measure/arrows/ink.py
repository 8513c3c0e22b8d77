"""Step 1 of the mark finder: the face to search, and the ink on it (see parcelorient.measure.arrows).

The face is the detection's crop, inside its mask and its face polygon eroded a little; ink is what
differs from the paper's local level, darker or lighter, by more than the face's own noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.measure.base import face_region
from parcelorient.types import Detection, Frame

Vec = tuple[float, float]  # an image point or vector (u right, v down), pixels

LOCAL_RATIO = 0.35  # ink must reach this fraction of the strongest ink near it


@dataclass(frozen=True, slots=True)
class Face:
    """The searched part of the detection: grey crop, the pixels to search, crop origin in the frame."""

    gray: np.ndarray  # the crop in grey
    region: np.ndarray  # uint8, 255 where searched, crop-sized
    origin: Vec
    short_side: int  # the shorter side of the region's smallest enclosing rectangle, pixels
    channel: np.ndarray | None = None  # for a strongly coloured face, its brightest colour channel


def face_of(frame: Frame, detection: Detection, erosion_frac: float) -> Face | None:
    """The detection's crop in grey with the pixels to search: the mask and the eroded face polygon."""
    (x0, y0, x1, y1), inside = face_region(detection, *frame.color.shape[:2])
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    color = frame.color[y0:y1, x0:x1]
    region: np.ndarray = inside.astype(np.uint8) * 255
    _, _, rw, rh = cv2.boundingRect(region)
    e = max(1, round(erosion_frac * min(rw, rh)))
    region = cv2.erode(region, cv2.getStructuringElement(cv2.MORPH_RECT, (2 * e + 1, 2 * e + 1)))
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    short_side = min(cv2.minAreaRect(max(contours, key=cv2.contourArea))[1])
    if short_side < 8:
        return None
    gray = cv2.cvtColor(color, cv2.COLOR_BGR2GRAY)
    return Face(gray, region, (float(x0), float(y0)), int(short_side), _colour_channel(color, region))


def _colour_channel(color: np.ndarray, region: np.ndarray) -> np.ndarray | None:
    """The brightest channel of a strongly coloured face (more than 25 degrees from grey), in which
    dark ink stands out more than in grey (black ink on blue: 145 grey levels in blue, 56 in grey)."""
    paper = np.array(cv2.mean(color, mask=region)[:3])
    norm = float(np.linalg.norm(paper))
    if norm < 1 or paper.sum() / (math.sqrt(3) * norm) > math.cos(math.radians(25)):
        return None
    return np.ascontiguousarray(color[:, :, int(np.argmax(paper))])


def _background(tone: np.ndarray, region: np.ndarray, stroke_px: float) -> np.ndarray:
    """The paper's grey level under each pixel: a median over half the face (ink and clutter are the
    minority there), held between the image with its dark strokes up to `stroke_px` wide removed and
    the image with its light ones removed (a closing and an opening), so that it follows what is
    wider than a mark's strokes: tape, labels, shading, the edges of shadows."""
    filled = tone.copy()
    filled[region == 0] = round(cv2.mean(tone, mask=region)[0])
    h, w = region.shape
    f = max(1, round(stroke_px / 6))
    small = cv2.resize(filled, (max(1, w // f), max(1, h // f)), interpolation=cv2.INTER_AREA)
    k = max(3, 2 * round(stroke_px / f / 2) + 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))  # a disk: bands at any slant are followed
    upper = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REPLICATE)
    lower = cv2.morphologyEx(small, cv2.MORPH_OPEN, kernel, borderType=cv2.BORDER_REPLICATE)
    median = cv2.medianBlur(small, min(2 * k + 1, max(3, (min(small.shape) // 2) | 1)))
    paper = cv2.min(cv2.max(median, lower), upper)
    return cv2.resize(paper, (w, h), interpolation=cv2.INTER_LINEAR)


def _paper_noise(smooth: np.ndarray, paper: np.ndarray, region: np.ndarray) -> float:
    """The robust standard deviation (1.4826 MAD) of the image about its paper level over the face.
    Ink and narrow clutter are a minority of the pixels, so this is the paper's own texture and noise."""
    d = smooth[::2, ::2].astype(np.int16) - paper[::2, ::2].astype(np.int16)
    values = d[region[::2, ::2] > 0]
    if values.size == 0:
        return 0.0
    half = values.size / 2
    median = int(np.searchsorted(np.cumsum(np.bincount(values + 255, minlength=511)), half)) - 255
    spread = np.bincount(np.abs(values - median), minlength=256)
    return 1.4826 * max(int(np.searchsorted(np.cumsum(spread), half)), 1)


def ink_masks(face: Face, stroke_px: float, k_sigma: float, min_contrast: float,
              ratio: float = LOCAL_RATIO) -> tuple[np.ndarray, np.ndarray]:
    """(dark, light) uint8 masks of ink: pixels that differ from the paper around them by more than
    the paper's noise and by at least `ratio` times the strongest ink near them (a local half-maximum,
    which keeps the shapes of blurred marks and of marks beside darker clutter)."""
    paper = _background(face.gray, face.region, stroke_px)
    smooth = cv2.GaussianBlur(face.gray, (3, 3), 0)
    window = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * (face.short_side // 8) + 1,) * 2)
    floor = max(k_sigma * _paper_noise(smooth, paper, face.region), min_contrast)
    masks = []
    for c in (cv2.subtract(paper, smooth), cv2.subtract(smooth, paper)):
        strong = cv2.compare(c, cv2.multiply(cv2.dilate(c, window), ratio), cv2.CMP_GT)
        above = cv2.compare(c, floor, cv2.CMP_GT)  # type: ignore[call-overload]  # cv2 stubs: no scalar src2
        ink = cv2.bitwise_and(strong, above)
        masks.append(cv2.bitwise_and(ink, face.region))
    return masks[0], masks[1]
