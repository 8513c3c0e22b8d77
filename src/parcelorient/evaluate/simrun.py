"""Scenarios on the simulator, through the line as it runs: every method on the very same frames.

Each job is one passage: one group of parcels of a scenario, from the frame its front enters the
widest view to the frame its back has left it (the next group is more than a view's width behind,
so a passage holds only its own parcels). Every frame of both cameras is rendered once, and for
each method goes through that method's camera stages and its own Line (parcelorient.line), the
very objects `parcelorient run` runs: pairing by time, tracking, the per-frame decision and the
fused records. So the thesis method is tracked here as it is in a run.

From the line's steps come both kinds of figure: every frame one `step_mm` of belt travel apart
is judged as a merged pair (parcelorient.evaluate.frames), and every parcel of the passage by its
record (parcelorient.evaluate.parcels). Passages are shared out to worker processes and their
results come back to the parent.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2

from parcelorient.config import Config
from parcelorient.evaluate.frames import STEP_MM, frame_stride, judge_frame
from parcelorient.evaluate.parcels import ParcelLedger, PassageResult
from parcelorient.evaluate.pool import run_jobs
from parcelorient.evaluate.samples import Sample
from parcelorient.line import Line, Step
from parcelorient.observe import CameraStage
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import Scenario
from parcelorient.sim.scene import ParcelStream, view_span_x_mm
from parcelorient.sim.truth import FrameTruth
from parcelorient.types import FrameObservations, Method, View

DEFAULT_GROUPS = 8


@dataclass(frozen=True, slots=True)
class Passage:
    """One group of a scenario crossing the views: frames [start, stop) of both cameras, judged
    per frame every `stride` frames, for each of `methods`."""

    scenario: Scenario
    bucket: str
    suite: str
    group: int
    start: int
    stop: int
    stride: int
    methods: tuple[Method, ...]


@dataclass(frozen=True, slots=True)
class PassageRun:
    """What one passage gave: per-frame samples of every method, and per-parcel results by method."""

    samples: tuple[Sample, ...]
    parcels: dict[Method, PassageResult]


def passages(scenario: Scenario, groups: int, methods: tuple[Method, ...] = (Method.DEFAULT,),
             step_mm: float = STEP_MM) -> list[Passage]:
    """The first `groups` passages of a scenario."""
    speed, fps = scenario.belt.speed_mm_s, scenario.cameras.fps
    span = view_span_x_mm(scenario)
    bucket = scenario.bucket or scenario.name
    suite = scenario.name.split("/")[0] if "/" in scenario.name else "custom"
    stride = frame_stride(scenario, step_mm)
    out = []
    for g, group in enumerate(ParcelStream(scenario).groups(groups)):
        front = max(p.x0_mm + p.half_extents_belt[0] for p in group)
        back = min(p.x0_mm - p.half_extents_belt[0] for p in group)
        start = max(0, math.floor((-span - front) / speed * fps))
        stop = math.ceil((span - back) / speed * fps) + 2
        out.append(Passage(scenario, bucket, suite, g, start, stop, stride, methods))
    return out


class _MethodRun:
    """One method on one passage: its camera stages, its line, and what is judged of its steps."""

    def __init__(self, job: Passage, config: Config, method: Method, sim: ConveyorSim) -> None:
        cfg = replace(config, method=method)
        self.job, self.name = job, method.value
        self.stages = {v: CameraStage.from_config(cfg, cfg.cameras[v]) for v in View}
        self.line = Line.from_config(cfg)
        self.k = sim.cameras[View.TOP].intrinsics
        self.ledger = ParcelLedger(job.bucket, job.suite, self.k, float(sim.cameras[View.SIDE].centre_mm[1]))
        self.samples: list[Sample] = []

    def push(self, rendered: dict, truths: dict[tuple[View, int], FrameTruth]) -> None:
        for view in View:
            self.take(self.line.push(self.stages[view].process(rendered[view])[0]), truths)

    def take(self, steps: tuple[Step, ...], truths: dict[tuple[View, int], FrameTruth]) -> None:
        for step in steps:
            self.ledger.add(step, truths)
            frames = step.frames
            if frames and frames[0].frame_index % self.job.stride == 0:
                i, t = frames[0].frame_index, frames[0].timestamp_s
                obs = {v: step.frame(v) or FrameObservations(v, i, t, ()) for v in View}
                self.samples += judge_frame(self.name, self.job.bucket, self.job.suite, obs, step.decisions,
                                            {v: truths[(v, i)] for v in View}, self.k)


def run_passage(job: Passage, config: Config) -> PassageRun:
    """Render every frame of the passage once, run each method's stages and line on it, judge."""
    cv2.setNumThreads(1)
    sim = ConveyorSim(job.scenario)
    runs = [_MethodRun(job, config, m, sim) for m in job.methods]
    truths: dict[tuple[View, int], FrameTruth] = {}
    for i in range(job.start, job.stop):
        rendered = {}
        for view in View:
            rendered[view], truths[(view, i)] = sim.render(view, i)
        for run in runs:
            run.push(rendered, truths)
    for run in runs:
        run.take(run.line.finish(), truths)
    return PassageRun(tuple(s for r in runs for s in r.samples),
                      {m: r.ledger.result() for m, r in zip(job.methods, runs, strict=True)})


def run_scenarios(scenarios: list[Scenario], groups: int, methods: tuple[Method, ...], config: Config,
                  workers: int | None = None, progress: Callable[[int, int], None] | None = None,
                  step_mm: float = STEP_MM) -> list[PassageRun]:
    """Every passage of every scenario, computed by `workers` processes (default: one per CPU);
    `progress(done, total)` is called in this process, in frames."""
    jobs = [j for s in scenarios for j in passages(s, groups, methods, step_mm)]
    return run_jobs(run_passage, jobs, lambda j: j.stop - j.start, config, workers, progress)
