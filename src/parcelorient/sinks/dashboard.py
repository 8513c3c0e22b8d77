"""What the line sends the live dashboard (parcelorient.dashboard): pictures from the camera
workers, and from the decision process every frame's tracked parcels, the rows and the records.

Everything is sent without waiting (parcelorient.messages.send): a message that does not fit its
queue is dropped, so a slow or closed browser never slows the line (the CSV files have every row).
A camera's picture is a JPEG of the frame scaled down, a few times a second.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from parcelorient.line.angle_type import AngleTypes
from parcelorient.line.line import Step
from parcelorient.messages import Decided, Picture, Tracked, send
from parcelorient.types import Frame, FrameObservations, ParcelObservation

JPEG_QUALITY = 80


def parcel_dict(p: ParcelObservation, angle_types: AngleTypes) -> dict:
    """What the page draws of one observed parcel."""
    return {
        "id": p.box_number, "box": list(p.box_xyxy), "outline": [list(q) for q in p.outline_uv],
        "confidence": round(p.confidence, 3), "angle": p.angle_deg,
        "angle_type": angle_types.classify(p.angle_deg).value,
        "arrow": None if not p.arrow.found else {
            "position": p.arrow.position.value, "direction": p.arrow.direction.value,
            "deg": p.arrow.direction_deg, "tip": None if p.arrow.tip_uv is None else list(p.arrow.tip_uv)},
    }


def tracked(obs: FrameObservations, angle_types: AngleTypes) -> Tracked:
    return Tracked(obs.view, obs.frame_index, obs.timestamp_s, tuple(parcel_dict(p, angle_types) for p in obs.parcels))


class DashboardSink:
    """The decision process's sink for the dashboard: each step's frames (tracked), rows and records."""

    def __init__(self, events_q, angle_types: AngleTypes) -> None:
        self.events_q, self.angle_types = events_q, angle_types

    def write(self, step: Step) -> None:
        for obs in step.frames:
            send(self.events_q, tracked(obs, self.angle_types))
        if step.decisions or step.records:
            send(self.events_q, Decided(step.decisions, step.records))

    def close(self) -> None:
        """Nothing to close: the queue belongs to the process that made it."""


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
