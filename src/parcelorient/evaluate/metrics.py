"""The metrics of thesis chapter 6, made precise.

Convention: boxes are (x0, y0, x1, y1) in pixels, x1/y1 exclusive; angles follow
parcelorient.types.ParcelObservation (degrees in [0, 180), counter-clockwise from the belt's
running direction); an angle error is taken modulo the face's symmetry (180 degrees for an oblong
top face, 90 for a square one), so 179 against 1 is 2 degrees off, and 89 against 1 on a square
face is 2 degrees off too.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from enum import Enum

from parcelorient.detect.base import Box, covered, iou  # noqa: F401  (iou and covered are metrics too)

WITHIN_DEG = 5.0  # the thesis's threshold between a right and a wrong angle (Table 6.1)


@dataclass(frozen=True, slots=True)
class Matching:
    """One-to-one pairs (truth index, detection index), and what stayed unpaired."""

    pairs: tuple[tuple[int, int], ...]
    missed: tuple[int, ...]  # truth indices with no detection
    extra: tuple[int, ...]  # detection indices with no truth (false positives, duplicates among them)


def match(truth: Sequence[Box], detected: Sequence[Box], min_iou: float = 0.5,
          ignored: Collection[int] = ()) -> Matching:
    """Greedy one-to-one matching by IoU, highest first (as in the PASCAL VOC and COCO protocols):
    a second detection of the same parcel is an extra, not a second hit. The truths `ignored`
    (indices: parcels hardly in view) take only the detections that no other truth takes, as
    COCO's ignored ground truth does: a detection of a parcel in view is its hit, even where it
    overlaps one hardly in view more."""
    used_t: set[int] = set()
    used_d: set[int] = set()
    pairs = []
    for judged in (True, False):
        candidates = sorted(((iou(t, d), ti, di) for ti, t in enumerate(truth) if (ti not in ignored) is judged
                             for di, d in enumerate(detected)), reverse=True)
        for overlap, ti, di in candidates:
            if overlap < min_iou:
                break
            if ti in used_t or di in used_d:
                continue
            used_t.add(ti)
            used_d.add(di)
            pairs.append((ti, di))
    return Matching(tuple(sorted(pairs)), tuple(i for i in range(len(truth)) if i not in used_t),
                    tuple(i for i in range(len(detected)) if i not in used_d))


def angle_error_deg(detected_deg: float, actual_deg: float, symmetry_deg: float = 180.0) -> float:
    """Signed error detected - actual in [-symmetry/2, symmetry/2), modulo the face's symmetry."""
    if symmetry_deg <= 0:
        raise ValueError(f"symmetry_deg must be positive, got {symmetry_deg}")
    half = symmetry_deg / 2.0
    return (detected_deg - actual_deg + half) % symmetry_deg - half


@dataclass(slots=True)
class Confusion:
    """A confusion matrix over a closed set of labels (an enum's members): counts[truth][predicted]."""

    labels: tuple[Enum, ...]
    counts: dict[Enum, dict[Enum, int]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for t in self.labels:
            self.counts.setdefault(t, {})
            for p in self.labels:
                self.counts[t].setdefault(p, 0)

    def add(self, truth: Enum, predicted: Enum, n: int = 1) -> None:
        if truth not in self.counts or predicted not in self.counts:
            raise ValueError(f"label {truth!r} or {predicted!r} is not one of {self.labels}")
        self.counts[truth][predicted] += n

    @property
    def total(self) -> int:
        return sum(sum(row.values()) for row in self.counts.values())

    def accuracy(self) -> float | None:
        n = self.total
        return None if n == 0 else sum(self.counts[x][x] for x in self.labels) / n

    def precision(self, label: Enum) -> float | None:
        """Of the samples predicted `label`, the share that truly are; None when none was predicted."""
        predicted = sum(self.counts[t][label] for t in self.labels)
        return None if predicted == 0 else self.counts[label][label] / predicted

    def recall(self, label: Enum) -> float | None:
        """Of the samples that truly are `label`, the share predicted so; None when there are none."""
        actual = sum(self.counts[label].values())
        return None if actual == 0 else self.counts[label][label] / actual


class Grade(Enum):
    """Thesis Table 6.1, with its two open cases closed: an angle within 5 degrees with a wrong arrow
    is Bad, and so is a parcel the method did not detect."""

    GOOD = "good"
    MEDIUM = "medium"
    BAD = "bad"


def grade(detected: bool, angle_error: float | None, position_ok: bool, direction_ok: bool) -> Grade:
    """Good: arrow position and direction right and the angle within 5 degrees. Medium: the arrow
    right, the angle off by more (or not measured). Bad: everything else."""
    if not detected or not (position_ok and direction_ok):
        return Grade.BAD
    if angle_error is not None and abs(angle_error) <= WITHIN_DEG:
        return Grade.GOOD
    return Grade.MEDIUM
