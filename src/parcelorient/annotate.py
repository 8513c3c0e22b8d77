"""Draw what a camera stage found onto its frame: boxes, face outlines, numbers, angles, arrows."""

from __future__ import annotations

import math

import cv2
import numpy as np

from parcelorient.line.angle_type import AngleTypes
from parcelorient.types import FrameObservations

GREEN = (60, 220, 60)
RED = (40, 40, 230)
YELLOW = (0, 220, 255)


def annotate(color: np.ndarray, obs: FrameObservations, roi_uv: np.ndarray | None = None,
             angle_types: AngleTypes | None = None) -> np.ndarray:
    """A copy of the frame with every observed parcel drawn on it, angles named by `angle_types`."""
    names = angle_types or AngleTypes()
    img = color.copy()
    if roi_uv is not None and len(roi_uv) >= 3:
        cv2.polylines(img, [np.round(roi_uv).astype(np.int32)], True, (255, 160, 0), 1, cv2.LINE_AA)
    for p in obs.parcels:
        x0, y0, x1, y1 = p.box_xyxy
        cv2.rectangle(img, (x0, y0), (x1, y1), GREEN, 2)
        if p.outline_uv:
            cv2.polylines(img, [np.round(np.array(p.outline_uv)).astype(np.int32)], True, RED, 2, cv2.LINE_AA)
        label = f"#{p.box_number} {p.confidence * 100:.0f}%"
        if p.angle_deg is not None:
            label += f" {p.angle_deg:.1f}deg {names.classify(p.angle_deg).value}"
        if p.arrow.found:
            label += f" arrow {p.arrow.position.value}-{p.arrow.direction.value}"
        _text(img, label, (x0 + 4, max(18, y0 - 6)))
        if p.arrow.found and p.arrow.tip_uv is not None and p.arrow.direction_deg is not None:
            tip = np.array(p.arrow.tip_uv)
            a = math.radians(p.arrow.direction_deg)
            tail = tip - 60 * np.array([math.cos(a), -math.sin(a)])
            cv2.arrowedLine(img, tuple(np.round(tail).astype(int)), tuple(np.round(tip).astype(int)), YELLOW, 3,
                            cv2.LINE_AA, tipLength=0.35)
            cv2.circle(img, tuple(np.round(tip).astype(int)), 5, YELLOW, -1, cv2.LINE_AA)
    _text(img, f"{obs.view.value} camera  frame {obs.frame_index}  t={obs.timestamp_s:.2f}s  "
               f"{len(obs.parcels)} parcel(s)  {obs.process_ms:.1f} ms", (10, img.shape[0] - 12))
    return img


def _text(img: np.ndarray, text: str, org: tuple[int, int]) -> None:
    """White text on a dark band (an outline drawn with a thicker stroke would not line up: OpenCV 5
    lays text out differently at different thicknesses)."""
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.6, 1)
    x, y = org
    band = img[max(0, y - h - 4):y + base + 2, max(0, x - 3):x + w + 3]
    band[:] = (band * 0.35).astype(np.uint8)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
