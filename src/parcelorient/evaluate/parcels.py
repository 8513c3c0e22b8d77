"""Per-parcel figures: the tracker and the fused records against the simulator's truth.

Each job is one passage: one group of parcels of a scenario, from the frame its front enters the
widest view to the frame its back has left it, every frame of both cameras (tracking needs
consecutive frames; the next group is more than a view's width behind, so a passage holds only
its own parcels). Both cameras' observations go through the pipeline's tracker and fusion.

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
The truth of the orientation type follows the fusion's own rule (parcelorient.fuse) on what each
camera could really read in each frame (parcelorient.sim.truth) over the frames where the parcel
was in view (not cut by the image's edge, and at least half of it seen or its mark readable):
where a perfect reader could not tell, the right answer is Unknown.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from parcelorient.config import Config
from parcelorient.evaluate.metrics import WITHIN_DEG, angle_error_deg, match
from parcelorient.evaluate.pool import run_jobs
from parcelorient.fuse import arrow_vote, decide_orientation, fuse
from parcelorient.observe import CameraStage
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import Scenario
from parcelorient.sim.scene import view_span_x_mm
from parcelorient.sim.truth import ParcelViewTruth
from parcelorient.track import Tracker
from parcelorient.types import ArrowPosition, BeltDirection, OrientationType, ParcelRecord, UpDirection, View

MIN_WHOLE = 0.5  # as the detection judging of parcelorient.evaluate.simrun: less is hardly in view
# a record may name a belt direction for the parcel's up side when its up axis lies this near it:
# the nearest, or either of two where the axis is within the angle's own tolerance of the diagonal
UP_TOLERANCE_DEG = 45.0 + WITHIN_DEG
DEFAULT_GROUPS = 4


@dataclass(frozen=True, slots=True)
class Passage:
    """One group of a scenario crossing the views: frames [start, stop) of both cameras."""

    scenario: Scenario
    bucket: str
    suite: str
    group: int
    start: int
    stop: int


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


def passages(scenario: Scenario, groups: int = DEFAULT_GROUPS) -> list[Passage]:
    """The first `groups` passages of a scenario."""
    from parcelorient.sim.scene import ParcelStream

    speed, fps = scenario.belt.speed_mm_s, scenario.cameras.fps
    span = view_span_x_mm(scenario)
    bucket = scenario.bucket or scenario.name
    suite = scenario.name.split("/")[0] if "/" in scenario.name else "custom"
    out = []
    for g, group in enumerate(ParcelStream(scenario).groups(groups)):
        front = max(p.x0_mm + p.half_extents_belt[0] for p in group)
        back = min(p.x0_mm - p.half_extents_belt[0] for p in group)
        start = max(0, math.floor((-span - front) / speed * fps))
        stop = math.ceil((span - back) / speed * fps) + 2
        out.append(Passage(scenario, bucket, suite, g, start, stop))
    return out


def run_passage(job: Passage, config: Config) -> PassageResult:
    """Render and measure every frame of the passage, track, fuse, and judge (module docstring)."""
    cv2.setNumThreads(1)
    sim = ConveyorSim(job.scenario)
    stages = {v: CameraStage.from_config(config, config.cameras[v]) for v in View}
    tracker = Tracker(config.tracking)
    finished = []
    owner: dict[tuple[View, int, int], int] = {}  # (camera, frame, parcel id) -> truth parcel
    ids_of: dict[int, list[int]] = defaultdict(list)  # truth parcel -> parcel ids on its top observations
    views: dict[tuple[View, int], list[ParcelViewTruth]] = defaultdict(list)  # (camera, truth) -> whole views
    truths: dict[int, ParcelViewTruth] = {}
    top_whole: set[int] = set()
    k = sim.cameras[View.TOP].intrinsics
    for i in range(job.start, job.stop):
        for view in View:
            frame, truth = sim.render(view, i)
            obs, done = tracker.update(stages[view].process(frame)[0])
            finished.extend(done)
            judged = [t for t in truth.parcels if t.box_xyxy is not None]
            m = match([t.box_xyxy for t in judged], [p.box_xyxy for p in obs.parcels])
            for ti, di in m.pairs:
                pid = judged[ti].parcel_id
                owner[(view, i, obs.parcels[di].box_number)] = pid
                if view is View.TOP:
                    ids_of[pid].append(obs.parcels[di].box_number)
            for t in judged:
                truths.setdefault(t.parcel_id, t)
                if _in_view(t, k.width, k.height):
                    views[(view, t.parcel_id)].append(t)
                if view is View.TOP and _whole(t, k.width, k.height):
                    top_whole.add(t.parcel_id)
    finished.extend(tracker.finish())
    records = {f.parcel_id: (fuse(f, config.angle_types), f) for f in finished}
    made_of: dict[int, list[int]] = defaultdict(list)  # truth parcel -> its records
    spurious = side_joined = side_right = 0
    for rid, (_, track) in records.items():
        parts = Counter(owner[(s.view, s.frame_index, rid)] for s in track.sightings
                        if (s.view, s.frame_index, rid) in owner)
        if not parts:
            spurious += 1
            continue
        pid = parts.most_common(1)[0][0]
        made_of[pid].append(rid)
        for s in track.sightings:
            who = owner.get((s.view, s.frame_index, rid))
            if s.view is View.SIDE and who is not None:
                side_joined += 1
                side_right += who == pid
    side_y = float(sim.cameras[View.SIDE].centre_mm[1])
    outcomes = []
    for pid in sorted(top_whole):
        expected = _expected(views, pid)
        truth = truths[pid]
        mine = made_of.get(pid, [])
        record = records[mine[0]][0] if mine else None
        ids = ids_of.get(pid, [])
        up_axis = np.asarray(truth.rotation)[:, 2]
        up_physical = UpDirection.of(BeltDirection.from_vector(up_axis), side_y)
        up_expected = up_physical if expected not in (OrientationType.NONE, OrientationType.UNKNOWN) else UpDirection.UNKNOWN
        outcomes.append(ParcelOutcome(
            job.bucket, job.suite, records=len(mine), id_switches=sum(a != b for a, b in zip(ids, ids[1:])),
            expected=expected, got=None if record is None else record.orientation_type,
            angle_error_deg=_angle_error(record, truth), up_expected=up_expected, up_physical=up_physical,
            up_near=up_directions(up_axis, side_y),
            up_got=None if record is None else record.up, size_error_mm=_size_error(record, truth),
            marked=bool(truth.marked_faces)))
    return PassageResult(tuple(outcomes), spurious, side_joined, side_right, job.bucket, job.suite)


def up_directions(axis, side_camera_y_mm: float) -> frozenset[UpDirection]:
    """The up directions within UP_TOLERANCE_DEG of a parcel's up axis (belt frame)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / max(float(np.linalg.norm(a)), 1e-12)
    axes = np.vstack([np.eye(3), -np.eye(3)])  # the six belt directions
    near = axes[axes @ a >= math.cos(math.radians(UP_TOLERANCE_DEG))]
    return frozenset(UpDirection.of(BeltDirection.from_vector(e), side_camera_y_mm) for e in near)


def _inside(t: ParcelViewTruth, width: int, height: int) -> bool:
    """Not cut by the image's edge."""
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
    """What the fusion's rule makes of what each camera could really read of the parcel."""
    arrows = {v: arrow_vote([(t.arrow_direction, BeltDirection.NONE) for t in views.get((v, pid), [])], v) for v in View}
    return decide_orientation(arrows)[0]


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
    return float(max(abs(a - b) for a, b in zip(record.size_mm, lying_size_mm(truth))))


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



def run_passages(scenarios: list[Scenario], groups: int, config: Config, workers: int | None = None,
                 progress: Callable[[int, int], None] | None = None) -> list[PassageResult]:
    """Every passage of every scenario, computed by `workers` processes; `progress(done, total)` in frames."""
    jobs = [j for s in scenarios for j in passages(s, groups)]
    return run_jobs(run_passage, jobs, lambda j: j.stop - j.start, config, workers, progress)
