"""A parcel's mark read once every few frames, not in every frame it is in view.

A parcel stays in a camera's view for about 30 frames and its mark does not change on the way;
reading it in every frame is most of a camera's work (docs/BENCHMARKS.md). ArrowMemory links
each parcel to itself in the camera's previous frame and carries that frame's reading over
(the tip moved with the parcel) until the reading is `every` frames old, then reads it afresh.
Ages differ from parcel to parcel, so the fresh readings spread over the frames. A reading less
sure than `sure` (its confidence) is not carried: a face the reader nearly took for a mark, or
whose mark it nearly missed, is read again in the next frame, where the parcel stands a little
further in view, rather than `every` - 1 frames later. That is for the record, which counts
whole views only: a cut view's reading is carried however sure it is.

A parcel that runs out of the image is carried over the same way while one of its ends moves
with the belt (the free end; the cut one stays at the image's edge): its reading moves with that
end, a mark only while its tip stays inside the box by TIP_MARGIN of it (leaving, the box shrinks
towards the cut end). Entering, more of it comes into view frame by frame, and a mark that comes
in with it is read when the reading is next renewed, at most `every` - 1 frames late: a cut view
never counts in the parcel's record (parcelorient.line.fuse counts whole views only), and reading
every entering face afresh was most of a learned reader's work (docs/BENCHMARKS.md). A cut view's
reading is renewed only where more of the parcel is in view than when it was read (its seen part
longer or wider on the belt by ADVANCE_MM): leaving, or wider than the view and wholly in it
along the belt, nothing new comes into view, and its reading is carried for as long as it is
linked. A parcel cut at both ends is read in every frame; a reading of the parcel whole is never
carried to a cut view, nor back.

The link is made only where it cannot name another parcel: in belt coordinates (a detection
without them, from an uncalibrated camera, is read in every frame), within `max_gap_s` of the
previous frame, and only where exactly one parcel of each frame fits the other: the same place
across and above the belt within `tolerance_mm`, and downstream by no more than the belt can have
carried it (`max_speed_mm_s`) in the time between the frames. Between two cut views the height
is not compared: the centre of what is seen of a tall parcel at the image's edge rises or falls
as more or less of its side is in view (the uniqueness still holds: a parcel stacked on another
fits both, and neither is linked). Everything else is read afresh.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from parcelorient.measure.base import ArrowFinder
from parcelorient.types import ArrowDirection, Detection, Frame

Answer = tuple[ArrowDirection, float, float | None, tuple[float, float] | None]
Extent = tuple[tuple[float, float, float], tuple[float, float, float]]

ADVANCE_MM = 5.0  # a cut parcel's end moved on by more than this (depth noise): it is its free end
TIP_MARGIN = 0.1  # a carried mark's tip stays this share of the box's larger side inside it


@dataclass(frozen=True, slots=True)
class _Reading:
    """What was answered for one parcel in the previous frame, and how many frames ago it was read."""

    centre_mm: tuple[float, float, float]
    answer: Answer
    age: int
    whole: bool  # read with the parcel wholly in view
    box: tuple[int, int, int, int]
    face_uv: tuple[float, float]  # the middle of its outlined face in the image (_face_centre)
    extent_mm: Extent | None
    read_span_mm: tuple[float, float] | None  # how far the seen part reached along and across the belt when read


def _face_centre(d: Detection) -> tuple[float, float]:
    """The middle of the detection's outlined face in the image (of its box, without an outline):
    a mark on it moves with it, while the box also holds the sides seen in perspective, which
    widen or narrow as the parcel moves."""
    outline = np.asarray(d.outline_uv, dtype=np.float64).reshape(-1, 2)
    if len(outline) == 0:
        x0, y0, x1, y1 = d.box_xyxy
        return (x0 + x1) / 2.0, (y0 + y1) / 2.0
    low, high = outline.min(axis=0), outline.max(axis=0)
    return float(low[0] + high[0]) / 2.0, float(low[1] + high[1]) / 2.0


class ArrowMemory:
    """Reads the mark of each detection of a frame with `finder`, or carries the reading of the
    same parcel in the previous frame over while it is younger than `every` frames (1: every
    frame is read). Keeps the previous frame's readings: one ArrowMemory per camera."""

    def __init__(self, finder: ArrowFinder, every: int = 1, *, max_speed_mm_s: float = 2500.0,
                 tolerance_mm: float = 30.0, max_gap_s: float = 0.1, sure: float = 0.0) -> None:
        if every < 1:
            raise ValueError(f"every = {every} must be at least 1")
        self.finder, self.every, self.sure = finder, every, sure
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
            carried = None if before is None else self._carried(before, d)
            if before is not None and carried is not None:
                answer, age, span = carried, before.age + 1, before.read_span_mm
            else:
                answer, age, span = self.finder.find(frame, d), 0, _span(d)
            answers.append(answer)
            if d.centre_mm is not None:
                readings.append(_Reading(d.centre_mm, answer, age, not d.truncated, d.box_xyxy, _face_centre(d),
                                         d.extent_mm, span))
        self._previous, self._previous_s = readings, frame.timestamp_s
        return answers

    def _carried(self, before: _Reading, d: Detection) -> Answer | None:
        """The previous frame's reading carried over to `d`, the same parcel; None where it must
        be read afresh: too old (unless `d` is cut and shows no more of the parcel than when it
        was read: nothing new to read), too unsure for a whole view, or whole on one side and cut
        on the other."""
        if before.age + 1 >= self.every and not (d.truncated and not _more_in_view(before, d)):
            return None
        if before.answer[1] < self.sure and not d.truncated:
            return None
        if before.whole and not d.truncated:  # the tip moves as the face does
            (u, v), (u0, v0) = _face_centre(d), before.face_uv
            return _moved(before.answer, u - u0, v - v0)
        if not before.whole and d.truncated:
            return _cut(before, d)
        return None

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
                       if -tol <= x - r.centre_mm[0] <= reach + tol and abs(y - r.centre_mm[1]) <= tol
                       and (abs(z - r.centre_mm[2]) <= tol or d.truncated and not r.whole)]
        taken: dict[int, int] = {}
        for ks in fits.values():
            for k in ks:
                taken[k] = taken.get(k, 0) + 1
        return {i: self._previous[ks[0]] for i, ks in fits.items() if len(ks) == 1 and taken[ks[0]] == 1}


def _span(d: Detection) -> tuple[float, float] | None:
    """How far the seen part of the parcel reaches along and across the belt, mm."""
    if d.extent_mm is None:
        return None
    (x0, y0, _), (x1, y1, _) = d.extent_mm
    return x1 - x0, y1 - y0


def _more_in_view(before: _Reading, d: Detection) -> bool:
    """Whether more of a cut parcel is in view in `d` than when its reading was made: longer or
    wider on the belt by more than ADVANCE_MM (or not known)."""
    now = _span(d)
    if before.read_span_mm is None or now is None:
        return True
    return any(b - a > ADVANCE_MM for a, b in zip(before.read_span_mm, now, strict=True))


def _moved(answer: Answer, du: float, dv: float) -> Answer:
    """The answer with its tip moved by (du, dv) pixels."""
    direction, confidence, direction_deg, tip = answer
    if tip is not None:
        tip = (tip[0] + du, tip[1] + dv)
    return direction, confidence, direction_deg, tip


def _cut(before: _Reading, d: Detection) -> Answer | None:
    """The previous frame's reading of a cut parcel carried over to `d`, cut too, where one of
    its ends moved on with the belt (see the module docstring); None where it must be read afresh."""
    if before.extent_mm is None or d.extent_mm is None:
        return None
    upstream = d.extent_mm[0][0] - before.extent_mm[0][0]
    downstream = d.extent_mm[1][0] - before.extent_mm[1][0]
    if max(upstream, downstream) <= ADVANCE_MM:  # cut at both ends, or not moving
        return None
    # the box's free ends move with the parcel, its cut ends stay at the image's edge: the larger move
    shifts = [b - a for a, b in zip(before.box, d.box_xyxy, strict=True)]
    du = max(shifts[0], shifts[2], key=abs)
    dv = max(shifts[1], shifts[3], key=abs)
    answer = _moved(before.answer, du, dv)
    tip = answer[3]
    if answer[0] is not ArrowDirection.NONE:
        x0, y0, x1, y1 = d.box_xyxy
        m = TIP_MARGIN * max(x1 - x0, y1 - y0)
        if tip is None or not (x0 + m <= tip[0] <= x1 - m and y0 + m <= tip[1] <= y1 - m):
            return None
    return answer
