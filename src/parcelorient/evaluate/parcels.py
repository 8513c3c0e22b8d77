"""Per-parcel figures: the line's tracking and fused records against the simulator's truth.

A passage (parcelorient.evaluate.simrun) runs every frame of one group of parcels through the
line; its steps are collected here (ParcelLedger) and judged when it is over.

Judged (for every parcel whose top face was wholly in the top camera's view at least once):
  missed       no record is mostly made of its observations;
  duplicated   more than one record is;
  id switches  times the parcel id on its matched observations changed from one frame to the next;
  spurious     records made of no parcel's observations;
  association  the share of side-camera observations filed under a record that are of that
               record's parcel;
  record right its record's orientation type is the one the truth gives (or it names where the
               parcel's up side is, rightly: see ParcelOutcome.type_right) and its angle is within
               5 degrees of the truth (a missed parcel counts wrong).
The truth of the orientation type is the truth's own table (parcelorient.sim.truth.true_type) on
the marks each camera could really read in each frame, over the frames where the parcel was in
view (not cut by the image's edge, and at least half of it seen or its mark readable), voted by
the fusion's rule of how many views tell a mark (parcelorient.line.fuse.arrow_vote): where a
perfect reader could not tell, the right answer is Unknown.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from dataclasses import dataclass

import numpy as np

from parcelorient.camera import Intrinsics
from parcelorient.evaluate.frames import pair_views
from parcelorient.evaluate.metrics import WITHIN_DEG, angle_error_deg
from parcelorient.line import Step
from parcelorient.line.fuse import arrow_vote
from parcelorient.line.sightings import FinishedTrack
from parcelorient.sim.truth import FrameTruth, ParcelViewTruth, true_type
from parcelorient.types import (ArrowDirection, ArrowPosition, BeltDirection, FrameObservations, OrientationType,
                                ParcelRecord, UpDirection, View)

MIN_WHOLE = 0.5  # as the detection judging of parcelorient.evaluate.frames: less is hardly in view
# a record may name a belt direction for the parcel's up side when its up axis lies this near it:
# the nearest, or either of two where the axis is within the angle's own tolerance of the diagonal
UP_TOLERANCE_DEG = 45.0 + WITHIN_DEG


@dataclass(frozen=True, slots=True)
class ParcelOutcome:
    """How one truth parcel came out of a passage."""

    bucket: str
    suite: str
    records: int
    id_switches: int
    expected: OrientationType
    got: OrientationType | None  # None: missed
    angle_error_deg: float | None
    up_expected: UpDirection  # where the truth's readable mark says up is; UNKNOWN without one
    up_got: UpDirection | None
    size_error_mm: float | None
    up_physical: UpDirection = UpDirection.UNKNOWN  # where the parcel's up axis really points

    marked: bool = True  # the parcel bears a mark at all
    up_near: frozenset[UpDirection] = frozenset()  # the up directions its up axis lies near (see up_directions)

    @property
    def type_right(self) -> bool:
        """The type the truth's rule gives, or a type that says where up is and is right about it:
        the per-frame truth calls a mark unreadable in some views a reader does read (14 px, the
        mark's centre unhidden), and a record that then tells the parcel's real pose is no error."""
        if self.got is None:
            return False
        if self.got is self.expected:
            return True
        if self.got in (OrientationType.NONE, OrientationType.UNKNOWN) or not self.marked:
            return False
        vertical_up = self.up_got in (UpDirection.UP, UpDirection.DOWN)
        return self.up_right and (self.got.family == "z-horizontal") == vertical_up

    @property
    def up_right(self) -> bool:
        """The record names where the parcel's up axis points: its nearest belt direction, or one
        it lies near (a parcel turned 45 degrees on the belt, within 5 degrees, points both ways)."""
        return self.up_got is self.up_physical or self.up_got in self.up_near

    @property
    def right(self) -> bool:
        return self.type_right and self.angle_error_deg is not None and abs(self.angle_error_deg) <= WITHIN_DEG


@dataclass(frozen=True, slots=True)
class PassageResult:
    outcomes: tuple[ParcelOutcome, ...]
    spurious: int
    side_joined: int  # side observations of a parcel filed under a record
    side_right: int  # ... under that parcel's record
    bucket: str
    suite: str


class ParcelLedger:
    """What one method's line made of one passage, collected step by step, then judged
    (`result`; see the module docstring)."""

    def __init__(self, bucket: str, suite: str, top_intrinsics: Intrinsics, side_camera_y_mm: float) -> None:
        self.bucket, self.suite = bucket, suite
        self._k = top_intrinsics
        self._side_y = side_camera_y_mm
        self._owner: dict[tuple[View, int, int], int] = {}  # (camera, frame, parcel id) -> truth parcel
        self._ids_of: dict[int, list[int]] = defaultdict(list)  # truth parcel -> parcel ids on its top observations
        self._views: dict[tuple[View, int], list[ParcelViewTruth]] = defaultdict(list)  # (camera, truth) -> views
        self._truths: dict[int, ParcelViewTruth] = {}
        self._top_whole: set[int] = set()
        self._records: dict[int, tuple[ParcelRecord, FinishedTrack]] = {}

    def add(self, step: Step, truths: dict[tuple[View, int], FrameTruth]) -> None:
        """One step of the line, with the truth of its frames (by camera and frame index)."""
        for obs in step.frames:
            self._frame(obs, truths[(obs.view, obs.frame_index)])
        for record, track in zip(step.records, step.tracks, strict=True):
            self._records[record.parcel_id] = (record, track)

    def _frame(self, obs: FrameObservations, truth: FrameTruth) -> None:
        k, view = self._k, obs.view
        judged = [t for t in truth.parcels if t.box_xyxy is not None]
        m, _ = pair_views(judged, obs.parcels)
        for ti, di in m.pairs:
            pid = judged[ti].parcel_id
            self._owner[(view, obs.frame_index, obs.parcels[di].box_number)] = pid
            if view is View.TOP:
                self._ids_of[pid].append(obs.parcels[di].box_number)
        for t in judged:
            self._truths.setdefault(t.parcel_id, t)
            if _in_view(t, k.width, k.height):
                self._views[(view, t.parcel_id)].append(t)
            if view is View.TOP and _whole(t, k.width, k.height):
                self._top_whole.add(t.parcel_id)

    def result(self) -> PassageResult:
        made_of: dict[int, list[int]] = defaultdict(list)  # truth parcel -> its records
        spurious = side_joined = side_right = 0
        for rid, (_, track) in self._records.items():
            parts = Counter(self._owner[key] for s in track.sightings
                            if (key := (s.view, s.frame_index, rid)) in self._owner)
            if not parts:
                spurious += 1
                continue
            pid = parts.most_common(1)[0][0]
            made_of[pid].append(rid)
            for s in track.sightings:
                who = self._owner.get((s.view, s.frame_index, rid))
                if s.view is View.SIDE and who is not None:
                    side_joined += 1
                    side_right += who == pid
        outcomes = tuple(self._outcome(pid, made_of.get(pid, [])) for pid in sorted(self._top_whole))
        return PassageResult(outcomes, spurious, side_joined, side_right, self.bucket, self.suite)

    def _outcome(self, pid: int, mine: list[int]) -> ParcelOutcome:
        expected = _expected(self._views, pid)
        truth = self._truths[pid]
        record = self._records[mine[0]][0] if mine else None
        ids = self._ids_of.get(pid, [])
        up_axis = np.asarray(truth.rotation)[:, 2]
        up_physical = UpDirection.of(BeltDirection.from_vector(up_axis), self._side_y)
        marked_type = expected not in (OrientationType.NONE, OrientationType.UNKNOWN)
        return ParcelOutcome(
            self.bucket, self.suite, records=len(mine),
            id_switches=sum(a != b for a, b in zip(ids, ids[1:], strict=False)),  # each id and the next
            expected=expected, got=None if record is None else record.orientation_type,
            angle_error_deg=_angle_error(record, truth),
            up_expected=up_physical if marked_type else UpDirection.UNKNOWN,
            up_physical=up_physical, up_near=up_directions(up_axis, self._side_y),
            up_got=None if record is None else record.up, size_error_mm=_size_error(record, truth),
            marked=bool(truth.marked_faces))


def up_directions(axis, side_camera_y_mm: float) -> frozenset[UpDirection]:
    """The up directions within UP_TOLERANCE_DEG of a parcel's up axis (belt frame)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / max(float(np.linalg.norm(a)), 1e-12)
    axes = np.vstack([np.eye(3), -np.eye(3)])  # the six belt directions
    near = axes[axes @ a >= math.cos(math.radians(UP_TOLERANCE_DEG))]
    return frozenset(UpDirection.of(BeltDirection.from_vector(e), side_camera_y_mm) for e in near)


def _inside(t: ParcelViewTruth, width: int, height: int) -> bool:
    """Not cut by the image's edge."""
    assert t.box_xyxy is not None, "only views with a box are judged"
    x0, y0, x1, y1 = t.box_xyxy
    return x0 > 1 and y0 > 1 and x1 < width - 2 and y1 < height - 2


def _whole(t: ParcelViewTruth, width: int, height: int) -> bool:
    """At least MIN_WHOLE of the parcel seen, and not cut by the image's edge."""
    return t.visible_fraction >= MIN_WHOLE and _inside(t, width, height)


def _in_view(t: ParcelViewTruth, width: int, height: int) -> bool:
    """A view that counts for the arrow truth, by the rule the fusion uses: the parcel whole, or
    less of it but its mark readable."""
    return _inside(t, width, height) and (t.visible_fraction >= MIN_WHOLE or t.arrow_position is not ArrowPosition.NONE)


def _expected(views: dict[tuple[View, int], list[ParcelViewTruth]], pid: int) -> OrientationType:
    """The type the truth's own table gives (parcelorient.sim.truth.true_type) for the marks each
    camera could really read of the parcel, voted over its views by the fusion's rule (how many
    views it takes to tell a mark, or no mark); Unknown where the camera the type rests on could
    not tell."""
    arrows = {v: arrow_vote([(t.arrow_direction, BeltDirection.NONE) for t in views.get((v, pid), [])], v)
              for v in View}
    top, side = arrows[View.TOP], arrows[View.SIDE]
    if top.direction is None or (top.direction is ArrowDirection.NONE and side.direction is None):
        return OrientationType.UNKNOWN
    return true_type((ArrowPosition.TOP, top.direction), (ArrowPosition.SIDE, side.direction or ArrowDirection.NONE))[0]


def _angle_error(record: ParcelRecord | None, truth: ParcelViewTruth) -> float | None:
    if record is None or record.rotate_angle_deg is None:
        return None
    return angle_error_deg(record.rotate_angle_deg, truth.rotate_angle_deg, truth.angle_symmetry_deg)


def lying_size_mm(truth: ParcelViewTruth) -> tuple[float, float, float]:
    """(length >= width, height) of the parcel as it lies: its top face's sides and its height."""
    r = np.abs(np.asarray(truth.rotation))
    vertical = int(np.argmax(r[2]))
    flat = sorted((truth.size_mm[j] for j in range(3) if j != vertical), reverse=True)
    return flat[0], flat[1], truth.size_mm[vertical]


def _size_error(record: ParcelRecord | None, truth: ParcelViewTruth) -> float | None:
    if record is None or record.size_mm is None:
        return None
    return float(max(abs(a - b) for a, b in zip(record.size_mm, lying_size_mm(truth), strict=True)))


def _ratio(a: float, b: float) -> float | None:
    return None if b == 0 else round(a / b, 4)


def parcel_figures(results: list[PassageResult]) -> dict:
    """The per-parcel figures of a set of passages (keys in docs/EVALUATION.md)."""
    outcomes = [o for r in results for o in r.outcomes]
    n = len(outcomes)
    found = [o for o in outcomes if o.got is not None]
    marked = [o for o in found if o.up_expected is not UpDirection.UNKNOWN]
    claims = [o for o in found if o.up_got is not UpDirection.UNKNOWN]
    sizes = [o.size_error_mm for o in found if o.size_error_mm is not None]
    joined = sum(r.side_joined for r in results)
    return {
        "parcels": n,
        "missed": sum(o.records == 0 for o in outcomes),
        "duplicated": sum(o.records > 1 for o in outcomes),
        "id_switches": sum(o.id_switches for o in outcomes),
        "spurious": sum(r.spurious for r in results),
        "record_accuracy": _ratio(sum(o.right for o in outcomes), n),
        "orientation_accuracy": _ratio(sum(o.type_right for o in found), n),
        "orientation_as_truth_rule": _ratio(sum(o.got is o.expected for o in found), n),
        "angle_within_5deg": _ratio(sum(o.angle_error_deg is not None and abs(o.angle_error_deg) <= WITHIN_DEG
                                        for o in found), n),
        "up_accuracy": _ratio(sum(o.up_got is o.up_expected for o in marked), len(marked)),
        # of the records that say where up is, the share that point where the parcel's up axis does
        "up_claims_right": _ratio(sum(o.up_right for o in claims), len(claims)),
        "up_claims": len(claims),
        "unknown": _ratio(sum(o.got is OrientationType.UNKNOWN for o in found), n),
        "unknown_expected": _ratio(sum(o.expected is OrientationType.UNKNOWN for o in outcomes), n),
        "association_accuracy": _ratio(sum(r.side_right for r in results), joined),
        "side_observations_joined": joined,
        "size_error_median_mm": None if not sizes else round(float(np.median(sizes)), 1),
    }


def summarise_parcels(results: list[PassageResult]) -> dict:
    """{figures..., "per_bucket": {...}, "per_suite": {suite: {figures..., "per_bucket": {...}}}}."""
    def with_buckets(rs: list[PassageResult]) -> dict:
        buckets: dict[str, list[PassageResult]] = defaultdict(list)
        for r in rs:
            buckets[r.bucket].append(r)
        return parcel_figures(rs) | {"per_bucket": {b: parcel_figures(buckets[b]) for b in sorted(buckets)}}

    suites: dict[str, list[PassageResult]] = defaultdict(list)
    for r in results:
        suites[r.suite].append(r)
    return with_buckets(results) | {"per_suite": {s: with_buckets(suites[s]) for s in sorted(suites)}}
