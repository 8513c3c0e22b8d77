"""Per-frame judging: one merged pair of frames, as the line decided it, against the exact truth.

Frames are judged one every `step_mm` of belt travel (250 mm: every 8th frame at 1 m/s, every 25th
at 0.3 m/s, every 4th at 2 m/s), so every scenario is judged on about the same length of belt,
and a parcel in 3 to 6 frames, in different places under the cameras, rather than in 30 nearly
identical ones. The line itself sees every frame, as it does on a belt.

Who is judged on what:
  detection   every parcel with at least MIN_VISIBLE of its visible faces in a camera's image
              must be detected there (IoU >= 0.5); a parcel less in view is ignored, and so is a
              detection matched to it or lying mostly (half its box) on it: neither a hit nor a
              false positive, as in the COCO protocol's ignore regions; and as there, it takes
              only a detection that no parcel in view takes (pair_views).
  final       every parcel whose top face lies entirely inside the top camera's image and is
              MIN_TOP_VISIBLE unoccluded: the decision of the parcel id its top detection got (the
              line numbers both cameras' observations by the parcel it tracks them to), against
              the truth of both cameras for that parcel (parcelorient.sim.truth.true_type).
  association every parcel both cameras detected: were its two detections given one number?
A mark the camera sees but is not asked to read (parcelorient.sim.truth: its excused direction)
may be read rightly or not: where the reading, or the decision, names it, that is the truth it is
judged against; read the wrong way, it is wrong; not read, no mark is right.
"""

from __future__ import annotations

from parcelorient.camera import Intrinsics
from parcelorient.evaluate.metrics import Matching, covered, match
from parcelorient.evaluate.samples import ArrowSample, AssociationSample, DetectionSample, ParcelSample, Sample
from parcelorient.sim.scenario import Scenario
from parcelorient.sim.truth import FrameTruth, ParcelViewTruth, true_type
from parcelorient.types import ArrowDirection, ArrowPosition, Decision, FrameObservations, ParcelObservation, View

MIN_VISIBLE = 0.5
MIN_TOP_VISIBLE = 0.9
STEP_MM = 250.0


def frame_stride(scenario: Scenario, step_mm: float = STEP_MM) -> int:
    """Frames between two judged frames: one every `step_mm` of belt travel (0: every frame)."""
    mm_per_frame = scenario.belt.speed_mm_s / scenario.cameras.fps
    return max(1, round(step_mm / mm_per_frame))


def frame_indices(scenario: Scenario, frames: int, step_mm: float = STEP_MM) -> list[int]:
    """`frames` frame indices, one every `step_mm` of belt travel (0: every frame)."""
    stride = frame_stride(scenario, step_mm)
    return [i * stride for i in range(frames)]


def _arrow(t: ParcelViewTruth | None, view: View,
           read: tuple[ArrowPosition, ArrowDirection]) -> tuple[ArrowPosition, ArrowDirection]:
    """The truth of one camera's mark, judged against what was `read` (module docstring)."""
    if t is None:
        return ArrowPosition.NONE, ArrowDirection.NONE
    excused = (ArrowPosition.TOP if view is View.TOP else ArrowPosition.SIDE, t.excused_direction)
    if read == excused and t.excused_direction is not ArrowDirection.NONE:
        return excused
    return t.arrow_position, t.arrow_direction


def _top_face_in_view(t: ParcelViewTruth, width: int, height: int) -> bool:
    return t.visible_fraction >= MIN_TOP_VISIBLE and all(0 <= u < width and 0 <= v < height for u, v in t.top_face_uv)


def pair_views(judged: list[ParcelViewTruth], parcels: tuple[ParcelObservation, ...]) -> tuple[Matching, list[bool]]:
    """The detections of a camera's frame paired with the truths of the parcels in it (each with a
    box), and which of these must be detected (MIN_VISIBLE in view): the others are ignored, and
    take a detection only where none of those must (metrics.match)."""
    expected = [t.visible_fraction >= MIN_VISIBLE for t in judged]
    m = match([t.box_xyxy for t in judged if t.box_xyxy is not None], [p.box_xyxy for p in parcels],
              ignored={ti for ti, e in enumerate(expected) if not e})
    return m, expected


def _camera_samples(method: str, bucket: str, suite: str, view: View, obs: FrameObservations,
                    truth: FrameTruth) -> tuple[list[Sample], dict[int, int]]:
    """One camera's detection and arrow samples; {truth parcel id: index of its observation}."""
    judged = [t for t in truth.parcels if t.box_xyxy is not None]
    boxes = [t.box_xyxy for t in truth.parcels if t.box_xyxy is not None]  # the judged truths' boxes
    parcels = obs.parcels
    m, expected = pair_views(judged, parcels)
    tp = [(ti, di) for ti, di in m.pairs if expected[ti]]
    # a detection mostly on a parcel that is hardly in view is ignored, like the parcel itself
    fp = [di for di in m.extra if not any(not expected[ti] and covered(parcels[di].box_xyxy, box) >= 0.5
                                          for ti, box in enumerate(boxes))]
    out: list[Sample] = [DetectionSample(method, bucket, view, tp=len(tp), fp=len(fp),
                                         fn=sum(1 for ti in m.missed if expected[ti]),
                                         confidences=tuple(parcels[di].confidence for _, di in tp), suite=suite)]
    for ti, di in tp:
        a = parcels[di].arrow
        read = (a.position, a.direction)
        out.append(ArrowSample(method, bucket, view, _arrow(judged[ti], view, read), read, suite))
    return out, {judged[ti].parcel_id: di for ti, di in m.pairs}


def judge_frame(method: str, bucket: str, suite: str, obs: dict[View, FrameObservations],
                decisions: tuple[Decision, ...], truths: dict[View, FrameTruth],
                top_intrinsics: Intrinsics) -> list[Sample]:
    """The samples of one merged pair of frames (see the module docstring for who is judged on what)."""
    out: list[Sample] = []
    matched: dict[View, dict[int, int]] = {}
    for view in View:
        samples, matched[view] = _camera_samples(method, bucket, suite, view, obs[view], truths[view])
        out += samples
    top, side = obs[View.TOP].parcels, obs[View.SIDE].parcels
    for pid, di in matched[View.SIDE].items():
        if pid in matched[View.TOP]:
            out.append(AssociationSample(method, bucket, top[matched[View.TOP][pid]].box_number == side[di].box_number,
                                         suite))
    by_number = {d.box_number: d for d in decisions}
    side_truth = truths[View.SIDE].by_id()
    for t in truths[View.TOP].parcels:
        if not _top_face_in_view(t, top_intrinsics.width, top_intrinsics.height):
            continue
        top_di = matched[View.TOP].get(t.parcel_id)
        decision = by_number.get(top[top_di].box_number) if top_di is not None else None
        predicted = ((decision.arrow_position, decision.arrow_direction) if decision is not None
                     else (ArrowPosition.NONE, ArrowDirection.NONE))
        _, position, direction = true_type(_arrow(t, View.TOP, predicted),
                                           _arrow(side_truth.get(t.parcel_id), View.SIDE, predicted))
        out.append(ParcelSample(method, bucket, detected=decision is not None, actual_angle_deg=t.rotate_angle_deg,
                                symmetry_deg=t.angle_symmetry_deg,
                                angle_deg=None if decision is None else decision.rotate_angle_deg,
                                truth=(position, direction), predicted=predicted, suite=suite))
    return out
