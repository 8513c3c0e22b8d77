"""Scenarios on the simulator: both methods on the very same frames, judged against the exact truth.

Frames are sampled every `step_mm` of belt travel (250 mm: every 8th frame at 1 m/s, every 25th
at 0.3 m/s, every 4th at 2 m/s), so every scenario sees about the same length of belt, and so
about as many parcels, whatever its speed; a parcel is then judged in 3 to 6 frames, in different
places under the cameras, rather than in 30 nearly identical ones. Each scenario's frames are cut
into chunks that worker processes render and measure independently (the simulator renders any
frame of its stream on its own), and the samples come back to the parent.

Who is judged on what:
  detection   every parcel with at least MIN_VISIBLE of its visible faces in a camera's image
              must be detected there (IoU >= 0.5); a parcel less in view is ignored, and so is a
              detection matched to it or lying mostly (half its box) on it: neither a hit nor a
              false positive, as in the COCO protocol's ignore regions.
  final       every parcel whose top face lies entirely inside the top camera's image and is
              MIN_TOP_VISIBLE unoccluded: the decision of the box number its top detection got
              (box numbers of the two cameras are paired: the thesis numbers boxes by their
              order in each frame, ours by the parcel the tracker places them on), against the
              truth of both cameras for that parcel, merged by the same rule.
  association every parcel both cameras detected: were its two detections given one number?
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import cv2

from parcelorient.camera import Intrinsics
from parcelorient.config import Config
from parcelorient.decide import decide_frame, orientation_type
from parcelorient.evaluate import EvaluationError
from parcelorient.evaluate.metrics import covered, match
from parcelorient.evaluate.pool import run_jobs
from parcelorient.evaluate.samples import ArrowSample, AssociationSample, DetectionSample, ParcelSample, Sample
from parcelorient.observe import CameraStage
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import BUILTIN_DIR, Scenario, load_scenario
from parcelorient.sim.truth import FrameTruth, ParcelViewTruth
from parcelorient.track import Tracker
from parcelorient.types import ArrowDirection, ArrowPosition, FrameObservations, Method, View

MIN_VISIBLE = 0.5
MIN_TOP_VISIBLE = 0.9
STEP_MM = 250.0
DEFAULT_FRAMES = 200
CHUNK_FRAMES = 20
SUITES = ("lab", "field", "tracking")


def suite_scenarios(suite: str) -> list[Path]:
    """The scenario files of a built-in suite (thesis Table 6.2 for "lab", 6.3 for "field", parcels
    close together at speed for "tracking"), without the base they vary; "thesis" is lab and
    field, "all" every suite."""
    names = {"all": SUITES, "thesis": ("lab", "field")}.get(suite, (suite,))
    if any(n not in SUITES for n in names):
        raise EvaluationError(f"--suite {suite!r} must be lab, field, tracking, thesis (lab and field) or all")
    return [p for n in names for p in sorted((BUILTIN_DIR / n).glob("*.toml")) if p.stem != "base"]


def frame_indices(scenario: Scenario, frames: int, step_mm: float = STEP_MM) -> list[int]:
    """`frames` frame indices, one every `step_mm` of belt travel (0: every frame)."""
    mm_per_frame = scenario.belt.speed_mm_s / scenario.cameras.fps
    stride = max(1, round(step_mm / mm_per_frame))
    return [i * stride for i in range(frames)]


@dataclass(frozen=True, slots=True)
class Job:
    """A chunk of one scenario's frames, for one worker."""

    scenario: Scenario
    bucket: str
    suite: str
    indices: tuple[int, ...]
    methods: tuple[Method, ...]


def jobs_for(scenario: Scenario, frames: int, methods: tuple[Method, ...], chunk: int = CHUNK_FRAMES,
             step_mm: float = STEP_MM) -> list[Job]:
    bucket = scenario.bucket or scenario.name
    suite = scenario.name.split("/")[0] if "/" in scenario.name else "custom"
    idx = frame_indices(scenario, frames, step_mm)
    return [Job(scenario, bucket, suite, tuple(idx[k:k + chunk]), methods) for k in range(0, len(idx), chunk)]


def load(path: str | Path, seed: int | None) -> Scenario:
    s = load_scenario(path)
    return s if seed is None else s.with_seed(seed)


def run_job(job: Job, config: Config) -> list[Sample]:
    """Render the job's frames of both cameras once and judge every method on them."""
    cv2.setNumThreads(1)
    sim = ConveyorSim(job.scenario)
    stages = {m: {v: CameraStage.from_config(replace(config, method=m), config.cameras[v]) for v in View}
              for m in job.methods}
    out: list[Sample] = []
    for i in job.indices:
        rendered = {v: sim.render(v, i) for v in View}
        truths = {v: rendered[v][1] for v in View}
        for method, by_view in stages.items():
            obs = {v: by_view[v].process(rendered[v][0])[0] for v in View}
            if method is Method.DEFAULT:  # ours joins the cameras by belt position; the thesis by box number
                obs = associated(obs, config)
            out.extend(judge_frame(method.value, job.bucket, job.suite, obs, truths, config,
                                   sim.cameras[View.TOP].intrinsics))
    return out


def associated(obs: dict[View, FrameObservations], config: Config) -> dict[View, FrameObservations]:
    """Both cameras' observations of one moment numbered by parcel, as the pipeline's tracker
    numbers them when it meets them first."""
    tracker = Tracker(config.tracking)
    return {v: tracker.update(obs[v])[0] for v in View}


def _arrow(t: ParcelViewTruth | None) -> tuple[ArrowPosition, ArrowDirection]:
    return (t.arrow_position, t.arrow_direction) if t is not None else (ArrowPosition.NONE, ArrowDirection.NONE)


def _top_face_in_view(t: ParcelViewTruth, width: int, height: int) -> bool:
    return t.visible_fraction >= MIN_TOP_VISIBLE and all(0 <= u < width and 0 <= v < height for u, v in t.top_face_uv)


def judge_frame(method: str, bucket: str, suite: str, obs: dict[View, FrameObservations], truths: dict[View, FrameTruth],
                config: Config, top_intrinsics: Intrinsics) -> list[Sample]:
    """The samples of one pair of frames (see the module docstring for who is judged on what)."""
    out: list[Sample] = []
    top_match: dict[int, int] = {}  # parcel id -> index of its top-camera observation
    for view in View:
        truth = [t for t in truths[view].parcels if t.box_xyxy is not None]
        parcels = obs[view].parcels
        m = match([t.box_xyxy for t in truth], [p.box_xyxy for p in parcels])
        expected = [t.visible_fraction >= MIN_VISIBLE for t in truth]
        tp = [(ti, di) for ti, di in m.pairs if expected[ti]]
        # a detection mostly on a parcel that is hardly in view is ignored, like the parcel itself
        fp = [di for di in m.extra if not any(not expected[ti] and covered(parcels[di].box_xyxy, t.box_xyxy) >= 0.5
                                              for ti, t in enumerate(truth))]
        out.append(DetectionSample(method, bucket, view, tp=len(tp), fp=len(fp),
                                   fn=sum(1 for ti in m.missed if expected[ti]),
                                   confidences=tuple(parcels[di].confidence for _, di in tp), suite=suite))
        for ti, di in tp:
            a = parcels[di].arrow
            out.append(ArrowSample(method, bucket, view, _arrow(truth[ti]), (a.position, a.direction), suite))
        if view is View.TOP:
            top_match = {truth[ti].parcel_id: di for ti, di in m.pairs}
        else:
            for ti, di in m.pairs:
                if truth[ti].parcel_id in top_match:
                    top_number = obs[View.TOP].parcels[top_match[truth[ti].parcel_id]].box_number
                    out.append(AssociationSample(method, bucket, top_number == parcels[di].box_number, suite))
    decisions = {d.box_number: d for d in decide_frame(obs[View.TOP], obs[View.SIDE], config.angle_types)}
    side_truth = truths[View.SIDE].by_id()
    for t in truths[View.TOP].parcels:
        if not _top_face_in_view(t, top_intrinsics.width, top_intrinsics.height):
            continue
        _, position, direction = orientation_type(_arrow(t), _arrow(side_truth.get(t.parcel_id)))
        di = top_match.get(t.parcel_id)
        decision = decisions.get(obs[View.TOP].parcels[di].box_number) if di is not None else None
        predicted = ((decision.arrow_position, decision.arrow_direction) if decision is not None
                     else (ArrowPosition.NONE, ArrowDirection.NONE))
        out.append(ParcelSample(method, bucket, detected=decision is not None, actual_angle_deg=t.rotate_angle_deg,
                                symmetry_deg=t.angle_symmetry_deg,
                                angle_deg=None if decision is None else decision.rotate_angle_deg,
                                truth=(position, direction), predicted=predicted, suite=suite))
    return out


def run_scenarios(scenarios: list[Scenario], frames: int, methods: tuple[Method, ...], config: Config,
                  workers: int | None = None, progress: Callable[[int, int], None] | None = None,
                  step_mm: float = STEP_MM) -> list[Sample]:
    """All samples of all scenarios, computed by `workers` processes (default: one per CPU).
    `progress(done, total)` is called in this process as frames complete."""
    jobs = [j for s in scenarios for j in jobs_for(s, frames, methods, step_mm=step_mm)]
    chunks = run_jobs(run_job, jobs, lambda j: len(j.indices), config, workers, progress)
    return [sample for chunk in chunks for sample in chunk]
