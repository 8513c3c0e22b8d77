"""One record per parcel: everything the cameras saw of it over its passage, fused.

Only usable sightings count (the parcel whole in the image, not merged with a touching one, not
reaching above its top face: parcelorient.line.track);
for the arrows, a view of less than half the parcel (hidden behind another) counts only where it
found a mark.

Angle (top camera): a robust circular mean of the readings, weighted by detection confidence, on
the face's symmetry: the mean, then the mean again over the readings within 10 degrees of it. The
symmetry is 180 degrees (the long edge), or 90 for a top face square to within 8% whose readings
do not agree on its long edge (fewer than 3 in 4 of them within 10 degrees of their mean on 180:
a face 410 x 390 mm has a long edge the camera tells every frame, a square one has none). Its
spread is their circular standard deviation. Unknown when the top camera never saw the whole top
face, or when fewer than half the readings agree with the mean.

Arrows, per camera: a mark is seen when it was read in at least two and a fifth of the camera's
usable sightings (a mark on a side face turned from the camera comes into legible view for part
of the passage only), and then its direction is the vote of those readings, which must agree at
least 3 to 1 - in the image, or else on the belt (a mark on a parcel's end face, or the marks on
its two end faces, seen as it comes into view and as it leaves, point one way on the belt and
two ways in the image: then the direction is the one most of those readings give that agrees
with where they point on the belt - for the side camera, up or down in the image for up or down
on the belt, left or right for along or across it, so that the type does not contradict the
record's up); no mark,
when the camera had at least MIN_VIEWS usable sightings and read one in fewer; otherwise that
camera cannot tell. The thesis's rule then picks: the top camera's mark, else the side camera's,
else none; where the camera it needs cannot tell, the type is UNKNOWN with the reason.

The record says how many of the deciding camera's views counted and how many of them read the
direction given (for no mark: both cameras' views, and those that read none).

Up: where the chosen mark's arrows point in the belt frame (the vote of the readings behind it),
told relative to the side camera. Size: the median of the top camera's measurements.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from parcelorient.line.decide import orientation_type
from parcelorient.line.angle_type import AngleTypes
from parcelorient.line.sightings import FinishedTrack, Sighting
from parcelorient.types import (ArrowDirection, ArrowPosition, BeltDirection, OrientationType, ParcelRecord,
                                UpDirection, View)

SQUARE_RATIO = 1.08
LONG_EDGE_SHARE = 0.75  # of a near-square top's angle readings agreeing on 180 degrees: it has a long edge
ANGLE_INLIER_DEG = 10.0
MARK_SHARE = 0.2
MIN_MARK_READINGS = 2
AGREEMENT = 0.75
MIN_VIEWS = 2
# a view of at least half the parcel (the truth's "in view") in terms of Sighting.coverage, which
# compares the seen surface's box (the 8th to 92nd percentiles of its points) with the parcel's, so
# that a parcel seen whole from the side reads about 0.6: on the simulator, 0.25 parts side views
# of more and of less than half the parcel best (93% agree, 883 views of four scenarios)
MIN_COVERAGE = 0.25


@dataclass(frozen=True, slots=True)
class CameraArrow:
    """What one camera's sightings say of the mark: `seen` (a direction), no mark, or cannot tell (`reason`)."""

    direction: ArrowDirection | None  # NONE: no mark; None: cannot tell
    up: BeltDirection
    confidence: float | None
    reason: str = ""
    views: int = 0  # the camera's views that counted
    agreed: int = 0  # ... and of them, those that read `direction` (a mark's, or none)


def fuse(track: FinishedTrack, angle_types: AngleTypes, views: frozenset[View] = frozenset(View)) -> ParcelRecord:
    """The parcel record of a finished track (see module docstring); `views`: the cameras the line
    has (what only a missing one could tell is Unknown, with that reason)."""
    top = [s for s in track.sightings if s.view is View.TOP]
    side = [s for s in track.sightings if s.view is View.SIDE]
    usable_top = [s for s in top if s.usable]
    size = _size(usable_top)
    square = size is not None and size[0] / max(size[1], 1e-6) < SQUARE_RATIO
    angle, spread, angle_reason = fuse_angle(usable_top, square)
    usable = {View.TOP: usable_top, View.SIDE: [s for s in side if s.usable]}
    arrows = {v: camera_arrow(usable[v], v) if v in views else CameraArrow(None, BeltDirection.NONE, None, _absent(v))
              for v in View}
    kind, position, direction, chosen, arrow_reason = decide_orientation(arrows)
    side_y = track.cameras_mm.get(View.SIDE, (0.0, -1.0, 0.0))[1]  # no side camera: "toward" it is the belt's right
    if chosen is None and View.TOP not in views and arrows[View.SIDE].direction not in (None, ArrowDirection.NONE):
        chosen = View.SIDE  # without a top camera the type cannot be told, but the side's mark says where up is
    up = UpDirection.UNKNOWN if chosen is None else UpDirection.of(arrows[chosen].up, side_y)
    arrow_views, arrow_agreed = _agreement(arrows, chosen, kind)
    up_reason = ""
    if up is UpDirection.UNKNOWN and not arrow_reason:
        up_reason = ("up: no mark seen" if kind is OrientationType.NONE
                     else "up: the mark's direction on the belt was not measured")
    if View.TOP not in views:
        angle_reason = "angle: " + _absent(View.TOP)
    reasons = [r for r in (angle_reason, arrow_reason, up_reason) if r]
    if size is None:
        reasons.append("size: " + (_absent(View.TOP) if View.TOP not in views
                                   else "the top camera never saw the whole top face with depth"))
    return ParcelRecord(
        parcel_id=track.parcel_id, first_seen_s=track.first_seen_s, last_seen_s=track.last_seen_s,
        sightings_top=len(top), sightings_side=len(side), rotate_angle_deg=angle, angle_spread_deg=spread,
        angle_type=angle_types.classify(angle), arrow_position=position, arrow_direction=direction,
        orientation_type=kind, up=up, upright=None if up is UpDirection.UNKNOWN else up is UpDirection.UP,
        size_mm=size, confidence_top=_mean_confidence(top), confidence_side=_mean_confidence(side),
        arrow_confidence=None if chosen is None else arrows[chosen].confidence,
        arrow_views=arrow_views, arrow_agreed=arrow_agreed,
        unknown_reason="; ".join(reasons), ended=track.reason, resting_on_mm=_resting_on(usable_top),
    )


def _agreement(arrows: dict[View, CameraArrow], chosen: View | None,
               kind: OrientationType) -> tuple[int | None, int | None]:
    """(views, agreed) behind the record's arrow: the deciding camera's; for no mark, both
    cameras' views and those that read none; (None, None) where the arrow is unknown."""
    if chosen is not None:
        return arrows[chosen].views, arrows[chosen].agreed
    if kind is OrientationType.NONE:
        return sum(a.views for a in arrows.values()), sum(a.agreed for a in arrows.values())
    return None, None


def _absent(view: View) -> str:
    return f"no {view.value} camera on this line"


def fuse_angle(sightings: list[Sighting], square: bool) -> tuple[float | None, float | None, str]:
    """(angle in [0, 180), spread, reason when unknown) from the top camera's usable sightings;
    `square`: the top face is square to within SQUARE_RATIO (see module docstring)."""
    readings = [(s.observation.angle_deg, s.observation.confidence) for s in sightings
                if s.observation.angle_deg is not None]
    if not readings:
        return None, None, "angle: the top camera never saw the whole top face"
    angle, spread, share = _robust_mean(readings, 180.0)
    if square and share < LONG_EDGE_SHARE:
        angle, spread, share = _robust_mean(readings, 90.0)
    if share < 0.5:
        return None, None, f"angle: the top camera's {len(readings)} readings disagree"
    return angle, spread, ""


def _robust_mean(readings: list[tuple[float, float]], symmetry_deg: float) -> tuple[float, float, float]:
    """(angle in [0, 180), spread, share of the readings within ANGLE_INLIER_DEG of the mean) of
    (angle, confidence) readings on `symmetry_deg`."""
    k = 360.0 / symmetry_deg
    angles = np.radians(np.array([a for a, _ in readings]) * k)
    weights = np.array([max(c, 1e-3) for _, c in readings])
    mean = _circular_mean(angles, weights)
    off = np.abs(np.angle(np.exp(1j * (angles - mean)))) / k
    inliers = off <= math.radians(ANGLE_INLIER_DEG)
    share = float(inliers.sum()) / len(readings)
    if not inliers.any():
        return 0.0, 0.0, share
    mean = _circular_mean(angles[inliers], weights[inliers])
    r = abs(np.average(np.exp(1j * angles[inliers]), weights=weights[inliers]))
    spread = math.degrees(math.sqrt(max(0.0, -2.0 * math.log(max(r, 1e-12))))) / k
    angle = (math.degrees(mean) / k) % symmetry_deg % 180.0
    return round(angle, 2) % 180.0, round(spread, 2), share


def _circular_mean(angles: np.ndarray, weights: np.ndarray) -> float:
    return float(np.angle(np.sum(weights * np.exp(1j * angles))))


def camera_arrow(sightings: list[Sighting], view: View) -> CameraArrow:
    """What one camera's usable sightings say of the mark (see module docstring); a view of less
    than MIN_COVERAGE of the parcel counts only where it found a mark: not seeing one on a
    parcel mostly hidden says nothing."""
    return arrow_vote([(s.observation.arrow.direction, s.observation.arrow.up) for s in sightings
                       if s.coverage is None or s.coverage >= MIN_COVERAGE or s.observation.arrow.found], view)


def arrow_vote(readings: list[tuple[ArrowDirection, BeltDirection]], view: View) -> CameraArrow:
    """The rule of the module docstring on one camera's readings (direction in its image, and in
    the belt frame), one per usable sighting; NONE directions are sightings without a mark."""
    n = len(readings)
    found = [(d, up) for d, up in readings if d is not ArrowDirection.NONE]
    if n < MIN_VIEWS:
        return CameraArrow(None, BeltDirection.NONE, None,
                           f"the {view.value} camera saw the parcel whole {n} time{'s' * (n != 1)}")
    if len(found) < max(MIN_MARK_READINGS, MARK_SHARE * n):
        return CameraArrow(ArrowDirection.NONE, BeltDirection.NONE, round(1.0 - len(found) / n, 3), "", n,
                           n - len(found))
    votes = Counter(d for d, _ in found)
    direction, count = votes.most_common(1)[0]
    if count >= AGREEMENT * len(found):
        ups = Counter(up for d, up in found if d is direction and up is not BeltDirection.NONE)
        up = ups.most_common(1)[0][0] if ups else BeltDirection.NONE
        return CameraArrow(direction, up, round(count / n, 3), "", n, count)
    # the image's directions disagree; where the arrows point on the belt may not: one mark seen
    # from both ends of the view, or the marks of two faces, point one way on the belt and two in the image
    placed = Counter(up for _, up in found if up is not BeltDirection.NONE)
    if placed:
        up, count = placed.most_common(1)[0]
        if count >= AGREEMENT * len(found):
            return CameraArrow(_image_direction(found, up, view), up, round(count / n, 3), "", n, count)
    told = ", ".join(f"{c} {d.value}" for d, c in votes.most_common())
    return CameraArrow(None, BeltDirection.NONE, None, f"the {view.value} camera's arrow readings disagree ({told})")


def _image_direction(found: Sequence[tuple[ArrowDirection, BeltDirection]], up: BeltDirection,
                     view: View) -> ArrowDirection:
    """The image direction to name for a mark told by where it points on the belt (`up`): the
    most common among the readings that point there and agree with it - for the side camera, up
    or down in the image when up is up or down on the belt, left or right when it lies along or
    across the belt (the type says which: Z-Horizontal or Horizontal); any of them otherwise."""
    there = [d for d, u in found if u is up]
    if view is View.SIDE:
        vertical = up in (BeltDirection.UP, BeltDirection.DOWN)
        agreeing = [d for d in there if (d in (ArrowDirection.UP, ArrowDirection.DOWN)) == vertical]
        there = agreeing or there
    return Counter(there).most_common(1)[0][0]


def decide_orientation(
    arrows: dict[View, CameraArrow],
) -> tuple[OrientationType, ArrowPosition, ArrowDirection, View | None, str]:
    """The thesis's rule on both cameras' fused arrows: (type, position, direction, deciding camera, reason)."""
    top, side = arrows[View.TOP], arrows[View.SIDE]
    if top.direction is None:
        return OrientationType.UNKNOWN, ArrowPosition.NONE, ArrowDirection.NONE, None, "arrow: " + top.reason
    if top.direction is not ArrowDirection.NONE:
        kind, position, direction = orientation_type((ArrowPosition.TOP, top.direction),
                                                     (ArrowPosition.NONE, ArrowDirection.NONE))
        return kind, position, direction, View.TOP, ""
    if side.direction is None:
        return OrientationType.UNKNOWN, ArrowPosition.NONE, ArrowDirection.NONE, None, "arrow: " + side.reason
    if side.direction is ArrowDirection.NONE:
        return OrientationType.NONE, ArrowPosition.NONE, ArrowDirection.NONE, None, ""
    kind, position, direction = orientation_type((ArrowPosition.NONE, ArrowDirection.NONE),
                                                 (ArrowPosition.SIDE, side.direction))
    return kind, position, direction, View.SIDE, ""


def _size(sightings: list[Sighting]) -> tuple[float, float, float] | None:
    sizes = [s.observation.belt.size_mm for s in sightings if s.observation.belt and s.observation.belt.size_mm]
    if not sizes:
        return None
    x, y, z = (round(float(statistics.median(v)), 1) for v in zip(*sizes, strict=True))
    return x, y, z


def _resting_on(sightings: list[Sighting]) -> float | None:
    """The median height of what the whole top faces stood on (parcelorient.detect.belt.stacks)."""
    rests = [s.observation.belt.rests_on_mm for s in sightings if s.observation.belt and s.observation.belt.size_mm]
    return round(float(statistics.median(rests)), 1) if rests else None


def _mean_confidence(sightings: list[Sighting]) -> float | None:
    return None if not sightings else round(statistics.fmean(s.observation.confidence for s in sightings), 4)
