"""What each evaluated frame contributes, and how the contributions add up to the published figures.

Three kinds of sample, each tagged with its method, parameter bucket and suite (lab, field, or
the folder of a user's own scenario):
  DetectionSample  one camera frame: true positives, false positives and misses at IoU >= 0.5,
                   and the detection confidences of the true positives (for the thesis's MAPE);
  ArrowSample      one matched detection in one camera: that camera's own arrow reading against
                   that camera's truth (position top/side/none, direction in its image);
  ParcelSample     one parcel in one pair of frames: the final decision (thesis 4.3.12.2) that the
                   method made for it against the truth, with the angle from the top camera;
  AssociationSample one parcel both cameras detected in one pair of frames: were the top and
                   side detections merged as one parcel?

`figures(samples)` turns samples into the figures of the JSON schema (docs/EVALUATION.md).
"""

from __future__ import annotations

import statistics
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from parcelorient.evaluate.metrics import WITHIN_DEG, Confusion, Grade, angle_error_deg, grade
from parcelorient.types import ArrowDirection, ArrowPosition, View

POSITIONS = (ArrowPosition.TOP, ArrowPosition.SIDE, ArrowPosition.NONE)
DIRECTIONS = (ArrowDirection.NONE, ArrowDirection.LEFT, ArrowDirection.RIGHT, ArrowDirection.UP, ArrowDirection.DOWN)


@dataclass(frozen=True, slots=True)
class DetectionSample:
    method: str
    bucket: str
    view: View
    tp: int
    fp: int
    fn: int
    confidences: tuple[float, ...] = ()  # of the true positives, in [0, 1]
    suite: str = ""


@dataclass(frozen=True, slots=True)
class ArrowSample:
    method: str
    bucket: str
    view: View
    truth: tuple[ArrowPosition, ArrowDirection]
    predicted: tuple[ArrowPosition, ArrowDirection]
    suite: str = ""


@dataclass(frozen=True, slots=True)
class ParcelSample:
    """`angle_deg` is None when the method gave no angle; `detected` False when the top camera did
    not detect the parcel at all (then the prediction is meaningless and the parcel counts Bad)."""

    method: str
    bucket: str
    detected: bool
    actual_angle_deg: float
    symmetry_deg: float
    angle_deg: float | None
    truth: tuple[ArrowPosition, ArrowDirection]
    predicted: tuple[ArrowPosition, ArrowDirection]
    suite: str = ""

    @property
    def angle_error_deg(self) -> float | None:
        if not self.detected or self.angle_deg is None:
            return None
        return angle_error_deg(self.angle_deg, self.actual_angle_deg, self.symmetry_deg)

    @property
    def grade(self) -> Grade:
        return grade(self.detected, self.angle_error_deg, self.predicted[0] is self.truth[0],
                     self.predicted[1] is self.truth[1])


@dataclass(frozen=True, slots=True)
class AssociationSample:
    """One parcel detected by both cameras in one pair of frames: were the two detections joined?"""

    method: str
    bucket: str
    joined: bool
    suite: str = ""


Sample = DetectionSample | ArrowSample | ParcelSample | AssociationSample


def _ratio(a: float, b: float) -> float | None:
    return None if b == 0 else round(a / b, 4)


def _mean(values: list[float]) -> float | None:
    return None if not values else round(statistics.fmean(values), 4)


def _std(values: list[float]) -> float | None:
    """The sample standard deviation; None for fewer than two values."""
    return None if len(values) < 2 else round(statistics.stdev(values), 4)


def _confusion_dict(c: Confusion) -> dict:
    return {"labels": [x.value for x in c.labels],
            "counts": [[c.counts[t][p] for p in c.labels] for t in c.labels],
            "precision": {x.value: _round(c.precision(x)) for x in c.labels},
            "recall": {x.value: _round(c.recall(x)) for x in c.labels}}


def _round(x: float | None) -> float | None:
    return None if x is None else round(x, 4)


def detection_figures(samples: list[DetectionSample]) -> dict:
    tp, fp, fn = (sum(getattr(s, k) for s in samples) for k in ("tp", "fp", "fn"))
    confidences = [c for s in samples for c in s.confidences]
    return {"precision": _ratio(tp, tp + fp), "recall": _ratio(tp, tp + fn),
            "accuracy": _ratio(tp, tp + fp + fn), "mape": _mean([1.0 - c for c in confidences]),
            "tp": tp, "fp": fp, "fn": fn}


def angle_figures(parcels: list[ParcelSample]) -> dict:
    """Over the detected parcels whose top face was in full view of the top camera."""
    detected = [p for p in parcels if p.detected]
    measured = [p for p in detected if p.angle_deg is not None]
    errors = [e for p in measured if (e := p.angle_error_deg) is not None]  # one per measured parcel
    actual = [p.actual_angle_deg for p in measured]
    # detected angles unwrapped next to the actual ones, so that 179 and 1 average to 0, not 90
    unwrapped = [a + e for a, e in zip(actual, errors, strict=True)]
    within = sum(1 for e in errors if abs(e) <= WITHIN_DEG)
    return {"n": len(detected), "measured": _ratio(len(measured), len(detected)),
            "within_5deg": _ratio(within, len(detected)),
            "mae_deg": _mean([abs(e) for e in errors]),
            "mape": _mean([abs(e) / max(a, WITHIN_DEG) for e, a in zip(errors, actual, strict=True)]),
            "mean_deg": _mean(unwrapped), "actual_mean_deg": _mean(actual),
            "std_deg": _std(unwrapped), "actual_std_deg": _std(actual), "error_std_deg": _std(errors)}


def arrow_figures(
    pairs: list[tuple[tuple[ArrowPosition, ArrowDirection], tuple[ArrowPosition, ArrowDirection]]],
) -> dict:
    position, direction = Confusion(POSITIONS), Confusion(DIRECTIONS)
    both = unmarked = false = 0
    for truth, predicted in pairs:
        position.add(truth[0], predicted[0])
        direction.add(truth[1], predicted[1])
        both += truth == predicted
        if truth[1] is ArrowDirection.NONE:
            unmarked += 1
            false += predicted[1] is not ArrowDirection.NONE
    return {"n": len(pairs), "accuracy": _ratio(both, len(pairs)),
            "unmarked": unmarked, "false_marks": _ratio(false, unmarked),
            "position_accuracy": _round(position.accuracy()), "direction_accuracy": _round(direction.accuracy()),
            "position_confusion": _confusion_dict(position), "direction_confusion": _confusion_dict(direction)}


def figures(samples: Iterable[Sample]) -> dict:
    """Every figure of one set of samples (one method, all buckets or one bucket)."""
    samples = list(samples)
    det = [s for s in samples if isinstance(s, DetectionSample)]
    arrows = [s for s in samples if isinstance(s, ArrowSample)]
    parcels = [s for s in samples if isinstance(s, ParcelSample)]
    joins = [s.joined for s in samples if isinstance(s, AssociationSample)]
    grades = [p.grade for p in parcels]
    out: dict[str, Any] = {
        "detection": detection_figures([s for s in det if s.view is View.TOP]),
        "detection_per_camera": {v.value: detection_figures([s for s in det if s.view is v]) for v in View},
        "angle": angle_figures(parcels),
        "arrow": arrow_figures([(p.truth, p.predicted) for p in parcels if p.detected]),
        "arrow_per_camera": {v.value: arrow_figures([(a.truth, a.predicted) for a in arrows if a.view is v])
                             for v in View},
        "parcels": len(parcels),
        "association": {"n": len(joins), "accuracy": _ratio(sum(joins), len(joins))},
    }
    for g in Grade:
        out[g.value] = _ratio(grades.count(g), len(grades))
    stages = {"detection": out["detection"]["accuracy"], "angle": out["angle"]["within_5deg"],
              "arrow": out["arrow"]["accuracy"]}
    out["stages"] = stages
    out["overall"] = None if None in stages.values() else round(statistics.fmean(stages.values()), 4)
    out["end_to_end"] = out["good"]
    return out


def _by(samples: Iterable[Sample], key) -> dict[str, list[Sample]]:
    groups: dict[str, list[Sample]] = defaultdict(list)
    for s in samples:
        groups[key(s)].append(s)
    return groups


def _with_buckets(samples: list[Sample]) -> dict:
    buckets = _by(samples, lambda s: s.bucket)
    return figures(samples) | {"per_bucket": {b: figures(buckets[b]) for b in sorted(buckets)}}


def summarise(samples: Iterable[Sample]) -> dict:
    """{"per_method": {method: {figures..., "per_bucket": {bucket: {figures...}},
    "per_suite": {suite: {figures..., "per_bucket": {...}}}}}}."""
    out = {}
    for method, group in _by(samples, lambda s: s.method).items():
        suites = _by(group, lambda s: s.suite)
        out[method] = _with_buckets(group) | {"per_suite": {k: _with_buckets(suites[k]) for k in sorted(suites)}}
    return {"per_method": out}
