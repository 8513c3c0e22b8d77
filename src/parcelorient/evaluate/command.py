"""The evaluation as one call: the chosen scenarios (and dataset), their figures, the JSON and the report; the summary."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table

from parcelorient.config import Config
from parcelorient.evaluate import EvaluationError
from parcelorient.evaluate.frames import STEP_MM
from parcelorient.evaluate.parcels import summarise_parcels
from parcelorient.evaluate.samples import DetectionSample, summarise
from parcelorient.evaluate.simrun import DEFAULT_GROUPS, run_scenarios
from parcelorient.evaluate.thesis import PUBLISHED, TABLE_7_1
from parcelorient.sim.suites import Suite, load, suite_scenarios
from parcelorient.types import Method, View

SCHEMA_VERSION = 2  # 2: per-frame figures judged on the passages' frames, through the line; per_parcel per method


@dataclass(frozen=True, slots=True)
class EvaluationRequest:
    """What to evaluate: built-in `suite` scenarios and `scenarios` files (or built-in names), each
    with `groups` passages judged per frame every `step_mm` of belt; labelled real images in
    `dataset`; by `methods`; figures to `json_path` and a report into `report_dir` (both checked
    writable before any work starts, so that no result is lost to them)."""

    suite: Suite | None = Suite.ALL
    scenarios: tuple[str, ...] = ()
    dataset: Path | None = None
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
                         "judged_frames": sum(1 for run in runs for s in run.samples
                                              if isinstance(s, DetectionSample) and s.view is View.TOP) // len(r.methods),
                         "passages": len(runs)}
    if r.dataset:
        from parcelorient.evaluate.dataset import evaluate_dataset

        result["dataset"] = evaluate_dataset(r.dataset, r.methods, config)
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


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def print_summary(result: dict, console: Console) -> None:
    """The stage accuracies of each method beside the thesis's Table 7.1, then the worst buckets."""
    per_method = result.get("per_method", {})
    if per_method:
        run = result["run"]
        table = Table(caption="thesis: its algorithms on these frames, tracked as in a run; Table 7.1: as published",
                      title=f"simulated conveyor: {len(run['scenarios'])} scenarios, {run['passages']} passages, "
                            f"{run['judged_frames']} pairs of frames judged")
        table.add_column("")
        for m in per_method:
            table.add_column(m, justify="right")
        table.add_column("thesis, Table 7.1", justify="right")
        rows = [("parcel detection", lambda f: f["stages"]["detection"], "detection"),
                ("angle within 5 deg", lambda f: f["stages"]["angle"], "angle"),
                ("arrow position + direction", lambda f: f["stages"]["arrow"], "arrow"),
                ("overall (mean of the three)", lambda f: f["overall"], "overall"),
                ("top/side association (tracked)", lambda f: f["association"]["accuracy"], None),
                ("good (end to end)", lambda f: f["good"], None),
                ("medium", lambda f: f["medium"], None), ("bad", lambda f: f["bad"], None)]
        for label, get, key in rows:
            table.add_row(label, *[_pct(get(f)) for f in per_method.values()],
                          _pct(TABLE_7_1["final"][key]) if key else "-")
        table.add_row("parcels judged", *[str(f["parcels"]) for f in per_method.values()], "")
        console.print(table)
        for m, f in per_method.items():
            worst = sorted(f["per_bucket"].items(), key=lambda kv: kv[1]["good"] if kv[1]["good"] is not None else 2)[:3]
            console.print(f"{m}: weakest buckets by good share: " +
                          ", ".join(f"{b} {_pct(v['good'])}" for b, v in worst))
    for m, f in result.get("per_parcel", {}).items():
        table = Table(title=f"per parcel ({m}): {result['run']['groups_per_scenario']} passages per scenario, every frame")
        for col in ("", "parcels", "missed", "duplicated", "id switches", "spurious", "top/side association",
                    "record right", "unknown (expected)"):
            table.add_column(col, justify="left" if not col else "right")
        for name, g in [("all", f)] + sorted(f["per_suite"].items()):
            table.add_row(name, str(g["parcels"]), str(g["missed"]), str(g["duplicated"]), str(g["id_switches"]),
                          str(g["spurious"]), _pct(g["association_accuracy"]), _pct(g["record_accuracy"]),
                          f"{_pct(g['unknown'])} ({_pct(g['unknown_expected'])})")
        console.print(table)
        worst = sorted(f["per_bucket"].items(), key=lambda kv: kv[1]["record_accuracy"] if kv[1]["record_accuracy"] is not None else 2)[:3]
        console.print(f"{m}: weakest buckets by per-parcel record accuracy: " +
                      ", ".join(f"{b} {_pct(v['record_accuracy'])}" for b, v in worst))
    for m, f in result.get("dataset", {}).get("per_method", {}).items():
        d, a, r = f["detection"], f["angle"], f["arrow"]
        console.print(f"dataset, {m}: detection precision {_pct(d['precision'])} recall {_pct(d['recall'])}; "
                      f"angle within 5 deg {_pct(a['within_5deg'])}; arrows on crops {_pct(r['accuracy'])} "
                      f"of {r['n']}")
