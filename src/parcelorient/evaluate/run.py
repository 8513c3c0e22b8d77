"""The evaluation as one call: the chosen scenarios (and dataset), their figures, the JSON and the report."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from parcelorient.config import Config
from parcelorient.evaluate import EvaluationError
from parcelorient.evaluate.frames import STEP_MM
from parcelorient.evaluate.parcels import summarise_parcels
from parcelorient.evaluate.samples import DetectionSample, summarise
from parcelorient.evaluate.simrun import DEFAULT_GROUPS, run_scenarios
from parcelorient.evaluate.thesis import PUBLISHED
from parcelorient.sim.suites import Suite, load, suite_scenarios
from parcelorient.types import Method, View

SCHEMA_VERSION = 2  # 2: per-frame figures judged on the passages' frames, through the line; per_parcel per method


@dataclass(frozen=True, slots=True)
class EvaluationRequest:
    """What to evaluate: built-in `suite` scenarios and `scenarios` files (or built-in names), each
    with `groups` passages judged per frame every `step_mm` of belt; labelled real images in
    `dataset`, and crops of real marks listed in `marks` (their photos under `dataset`, or beside
    the file); by `methods`; figures to `json_path` and a report into `report_dir` (both checked
    writable before any work starts, so that no result is lost to them)."""

    suite: Suite | None = Suite.ALL
    scenarios: tuple[str, ...] = ()
    dataset: Path | None = None
    marks: Path | None = None
    methods: tuple[Method, ...] = (Method.DEFAULT, Method.THESIS)
    seed: int | None = None
    step_mm: float = STEP_MM
    groups: int = DEFAULT_GROUPS
    workers: int | None = None
    json_path: Path | None = None
    report_dir: Path | None = None

    def __post_init__(self) -> None:
        if self.step_mm < 0:
            raise EvaluationError(f"--step-mm {self.step_mm:g} must be >= 0 (0: every frame)")
        if self.groups < 1:
            raise EvaluationError(f"--groups {self.groups} must be at least 1")
        if self.workers is not None and self.workers < 1:
            raise EvaluationError(f"--workers {self.workers} must be at least 1")
        if not self.methods:
            raise EvaluationError("no method to evaluate")


def evaluate(request: EvaluationRequest, config: Config, progress: Callable[[int, int], None] | None = None) -> dict:
    """Every figure of the request (keys in docs/EVALUATION.md), written to its JSON file and report."""
    r = request
    json_path = _writable(r.json_path, "--json") if r.json_path else None
    report_dir = None
    if r.report_dir:
        from parcelorient.evaluate.report import require_matplotlib

        require_matplotlib()
        report_dir = _writable(r.report_dir / "report.md", "--report").parent
    if r.dataset and not r.dataset.is_dir():
        raise EvaluationError(f"--dataset {r.dataset} is not a folder")
    paths = ([str(p) for p in suite_scenarios(r.suite)] if r.suite else []) + list(r.scenarios)
    scenarios = [load(p, r.seed) for p in paths]  # every file checked before any work starts
    started = time.perf_counter()
    result: dict = {"schema_version": SCHEMA_VERSION}
    if scenarios:
        runs = run_scenarios(scenarios, r.groups, r.methods, config, r.workers, progress=progress, step_mm=r.step_mm)
        result |= summarise([s for run in runs for s in run.samples])
        result["per_parcel"] = {m.value: summarise_parcels([run.parcels[m] for run in runs]) for m in r.methods}
        result["run"] = {"suite": None if r.suite is None else r.suite.value, "scenarios": [s.name for s in scenarios],
                         "buckets": sorted({s.bucket or s.name for s in scenarios}), "groups_per_scenario": r.groups,
                         "step_mm": r.step_mm, "seed": r.seed, "methods": [m.value for m in r.methods],
                         "judged_frames": sum(1 for run in runs for s in run.samples if isinstance(s, DetectionSample)
                                              and s.view is View.TOP) // len(r.methods),
                         "passages": len(runs)}
    rgbd = r.dataset is not None and ((r.dataset / "rgbd.json").exists() or (r.dataset / "camera.json").exists())
    if r.dataset and rgbd:  # real RGB-D frames, labelled
        from parcelorient.evaluate.rgbd import evaluate_rgbd

        result["rgbd"] = evaluate_rgbd(r.dataset, config, report_dir)
    if r.dataset and not rgbd:
        from parcelorient.evaluate.dataset import evaluate_dataset, labelled_images

        if not r.marks or labelled_images(r.dataset) or (r.dataset / "arrows.csv").exists():
            result["dataset"] = evaluate_dataset(r.dataset, r.methods, config)
    if r.marks:
        from parcelorient.evaluate.marks import evaluate_mark_crops

        result["marks"] = evaluate_mark_crops(r.marks, r.dataset or r.marks.parent, r.methods, config)
    result.setdefault("run", {})["elapsed_s"] = round(time.perf_counter() - started, 1)
    result["thesis"] = PUBLISHED
    if json_path:
        json_path.write_text(json.dumps(result, indent=1) + "\n")
    if report_dir:
        from parcelorient.evaluate.report import write_report

        result["report"] = str(write_report(result, report_dir))
    return result


def _writable(path: Path, option: str) -> Path:
    """`path`, its folder created, checked before any work is done so that no result is lost."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("a"):
            pass
    except OSError as e:
        raise EvaluationError(f"{option} {path}: cannot write there ({e.strerror}); give a writable path") from None
    return path
