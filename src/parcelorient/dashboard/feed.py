"""What the pipeline's processes send the dashboard, and how a camera worker makes its pictures.

Everything here crosses a process boundary, so it is small and plain: a camera's picture is a
JPEG of the frame scaled down, a few times a second; a frame's parcels are dicts of the values the
page draws. Senders never wait: a message that does not fit its queue is dropped, so a slow or
closed browser never slows the pipeline (the CSV files have every row).
"""

from __future__ import annotations

import queue
import time
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.types import Decision, Frame, FrameObservations, ParcelObservation, ParcelRecord, View

JPEG_QUALITY = 80


@dataclass(frozen=True, slots=True)
class Picture:
    """A camera worker's frame as the page shows it: `jpeg` is `width` pixels wide; `size` is the
    frame's own (w, h), in whose pixels overlays and regions of interest are given. `roi_uv` is
    the region of interest the worker applies now."""

    view: View
    frame_index: int
    timestamp_s: float
    jpeg: bytes
    size: tuple[int, int]
    roi_uv: tuple[tuple[float, float], ...]


@dataclass(frozen=True, slots=True)
class Tracked:
    """One camera frame's parcels, numbered by their parcel ids (after tracking)."""

    view: View
    frame_index: int
    timestamp_s: float
    parcels: tuple[dict, ...]


@dataclass(frozen=True, slots=True)
class Decided:
    """The history rows of one merged pair of frames, and the parcel records that ended with it."""

    decisions: tuple[Decision, ...]
    records: tuple[ParcelRecord, ...]


@dataclass(frozen=True, slots=True)
class RoiChange:
    """A new region of interest for one camera ([] for none), full-frame pixels."""

    view: View
    roi_uv: tuple[tuple[float, float], ...]


def send(q, item) -> bool:
    """Put without waiting; False (the item dropped) when the queue is full."""
    try:
        q.put_nowait(item)
        return True
    except queue.Full:
        return False


def parcel_dict(p: ParcelObservation) -> dict:
    """What the page draws of one observed parcel."""
    return {
        "id": p.box_number, "box": list(p.box_xyxy), "outline": [list(q) for q in p.outline_uv],
        "confidence": round(p.confidence, 3), "angle": p.angle_deg, "angle_type": p.angle_type.value,
        "arrow": None if not p.arrow.found else {
            "position": p.arrow.position.value, "direction": p.arrow.direction.value,
            "deg": p.arrow.direction_deg, "tip": None if p.arrow.tip_uv is None else list(p.arrow.tip_uv)},
    }


def tracked(obs: FrameObservations) -> Tracked:
    return Tracked(obs.view, obs.frame_index, obs.timestamp_s, tuple(parcel_dict(p) for p in obs.parcels))


class PicturePublisher:
    """Sends a camera worker's frames as Pictures, at most `per_s` a second (wall clock)."""

    def __init__(self, out_q, per_s: float, width: int) -> None:
        self.out_q, self.every_s, self.width = out_q, 1.0 / per_s, width
        self._last = -1e9

    def offer(self, frame: Frame, roi_uv: tuple[tuple[float, float], ...], now: float | None = None) -> bool:
        """Send this frame if it is time to (by `now`, seconds; default the wall clock); True if it was sent."""
        now = time.monotonic() if now is None else now
        if now - self._last < self.every_s:
            return False
        self._last = now
        h, w = frame.color.shape[:2]
        small = frame.color if w <= self.width else cv2.resize(
            frame.color, (self.width, max(1, round(h * self.width / w))), interpolation=cv2.INTER_AREA)
        ok, jpeg = cv2.imencode(".jpg", np.ascontiguousarray(small), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        return bool(ok) and send(self.out_q, Picture(frame.view, frame.index, frame.timestamp_s, jpeg.tobytes(),
                                                     (w, h), roi_uv))
