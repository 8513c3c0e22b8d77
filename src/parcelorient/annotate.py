"""Draw what a camera stage found onto its frame (boxes, face outlines, numbers, angles, arrows),
a depth picture, and a camera worker's annotated frames to files (`run --annotate DIR`)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from pathlib import Path

from parcelorient.line.angle_type import AngleTypes
from parcelorient.types import Frame, FrameObservations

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


def depth_image(depth_mm: np.ndarray, near_mm: float = 500.0, far_mm: float = 2500.0) -> np.ndarray:
    """A colour picture of a z16 depth image: near is red, far is blue, no data is black."""
    scaled = np.clip((far_mm - depth_mm.astype(np.float32)) / (far_mm - near_mm) * 255.0, 0, 255).astype(np.uint8)
    img = cv2.applyColorMap(scaled, cv2.COLORMAP_JET)
    img[depth_mm == 0] = 0
    return img


class FrameAnnotator:
    """A camera worker's every `every`-th frame, annotated with what its stage found (numbered as
    the camera numbers its boxes, downstream first: the tracked parcel ids are the dashboard's),
    written as DIR/<view>_<frame>.jpg."""

    def __init__(self, out_dir: Path, every: int, angle_types: AngleTypes) -> None:
        if every < 1:
            raise ValueError(f"annotate every {every} frames: must be at least 1")
        self.out_dir, self.every, self.angle_types = out_dir, every, angle_types
        self.written = 0

    def offer(self, frame: Frame, obs: FrameObservations, roi_uv: np.ndarray | None = None) -> Path | None:
        """Write the frame annotated if it is one of every `every`; the file written, or None."""
        if frame.index % self.every:
            return None
        path = self.out_dir / f"{frame.view.value}_{frame.index:06d}.jpg"
        if not cv2.imwrite(str(path), annotate(frame.color, obs, roi_uv, self.angle_types)):
            raise OSError(f"cannot write {path}")
        self.written += 1
        return path
