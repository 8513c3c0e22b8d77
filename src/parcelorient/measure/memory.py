"""A parcel's mark read once every few frames, not in every frame it is in view.

A parcel stays in a camera's view for about 30 frames and its mark does not change on the way;
reading it in every frame is most of a camera's work (docs/BENCHMARKS.md). ArrowMemory links
each parcel to itself in the camera's previous frame and carries that frame's reading over
(the tip moved with the parcel) until the reading is `every` frames old, then reads it afresh.
Ages differ from parcel to parcel, so the fresh readings spread over the frames. A parcel that
runs out of the image (entering or leaving) is read in every frame, and what was read of it then
is not carried over: more of it comes into view, or goes out of it, from one frame to the next,
and its mark with it.

The link is made only where it cannot name another parcel: in belt coordinates (a detection
without them, from an uncalibrated camera, is read in every frame), within `max_gap_s` of the
previous frame, and only where exactly one parcel of each frame fits the other: the same place
across and above the belt within `tolerance_mm`, and downstream by no more than the belt can have
carried it (`max_speed_mm_s`) in the time between the frames. Everything else is read afresh.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from parcelorient.measure.base import ArrowFinder
from parcelorient.types import ArrowDirection, Detection, Frame

Answer = tuple[ArrowDirection, float, float | None, tuple[float, float] | None]


@dataclass(frozen=True, slots=True)
class _Reading:
    """What was answered for one parcel in the previous frame, and how many frames ago it was read."""

    centre_mm: tuple[float, float, float]
    box_centre: tuple[float, float]
    answer: Answer
    age: int
    whole: bool  # read with the parcel wholly in view


def _box_centre(d: Detection) -> tuple[float, float]:
    x0, y0, x1, y1 = d.box_xyxy
    return (x0 + x1) / 2.0, (y0 + y1) / 2.0


class ArrowMemory:
    """Reads the mark of each detection of a frame with `finder`, or carries the reading of the
    same parcel in the previous frame over while it is younger than `every` frames (1: every
    frame is read). Keeps the previous frame's readings: one ArrowMemory per camera."""

    def __init__(self, finder: ArrowFinder, every: int = 1, *, max_speed_mm_s: float = 2500.0,
                 tolerance_mm: float = 30.0, max_gap_s: float = 0.1) -> None:
        if every < 1:
            raise ValueError(f"every = {every} must be at least 1")
        self.finder, self.every = finder, every
        self.max_speed_mm_s, self.tolerance_mm, self.max_gap_s = max_speed_mm_s, tolerance_mm, max_gap_s
        self._previous: list[_Reading] = []
        self._previous_s: float | None = None

    def find_all(self, frame: Frame, detections: Sequence[Detection]) -> list[Answer]:
        """One answer (as ArrowFinder.find gives it) per detection, in their order."""
        gap_s = None if self._previous_s is None else frame.timestamp_s - self._previous_s
        links = self._links(detections, gap_s) if self.every > 1 and gap_s is not None else {}
        answers: list[Answer] = []
        readings: list[_Reading] = []
        for i, d in enumerate(detections):
            before = links.get(i)
            if before is not None and before.whole and not d.truncated and before.age + 1 < self.every:
                answer, age = _moved(before.answer, before.box_centre, _box_centre(d)), before.age + 1
            else:
                answer, age = self.finder.find(frame, d), 0
            answers.append(answer)
            if d.centre_mm is not None:
                readings.append(_Reading(d.centre_mm, _box_centre(d), answer, age, not d.truncated))
        self._previous, self._previous_s = readings, frame.timestamp_s
        return answers

    def _links(self, detections: Sequence[Detection], gap_s: float) -> dict[int, _Reading]:
        """Detection index -> its reading in the previous frame, where exactly one fits each way."""
        if not 0.0 < gap_s <= self.max_gap_s or not self._previous:
            return {}
        reach, tol = self.max_speed_mm_s * gap_s, self.tolerance_mm
        fits: dict[int, list[int]] = {}
        for i, d in enumerate(detections):
            if d.centre_mm is None:
                continue
            x, y, z = d.centre_mm
            fits[i] = [k for k, r in enumerate(self._previous)
                       if -tol <= x - r.centre_mm[0] <= reach + tol
                       and abs(y - r.centre_mm[1]) <= tol and abs(z - r.centre_mm[2]) <= tol]
        taken: dict[int, int] = {}
        for ks in fits.values():
            for k in ks:
                taken[k] = taken.get(k, 0) + 1
        return {i: self._previous[ks[0]] for i, ks in fits.items() if len(ks) == 1 and taken[ks[0]] == 1}


def _moved(answer: Answer, before: tuple[float, float], now: tuple[float, float]) -> Answer:
    """The answer with its tip moved as the parcel's box moved in the image."""
    direction, confidence, direction_deg, tip = answer
    if tip is not None:
        tip = (tip[0] + now[0] - before[0], tip[1] + now[1] - before[1])
    return direction, confidence, direction_deg, tip
