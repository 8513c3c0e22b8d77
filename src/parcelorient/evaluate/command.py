"""`parcelorient evaluate`: run the chosen scenarios (and dataset), print the summary, write JSON and report."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from parcelorient.config import Config
from parcelorient.evaluate import EvaluationError
from parcelorient.evaluate.parcels import DEFAULT_GROUPS
from parcelorient.evaluate.samples import summarise
from parcelorient.evaluate.simrun import DEFAULT_FRAMES, STEP_MM, load, run_scenarios, suite_scenarios
from parcelorient.evaluate.thesis import PUBLISHED, TABLE_7_1
from parcelorient.types import Method

SCHEMA_VERSION = 1


def _methods(name: str) -> tuple[Method, ...]:
    return (Method.DEFAULT, Method.THESIS) if name == "both" else (Method(name),)


def evaluate(args, config: Config) -> int:
    frames = DEFAULT_FRAMES if args.frames is None else args.frames
    if frames < 1:
        raise EvaluationError(f"--frames {frames} must be at least 1")
    step_mm = STEP_MM if args.step_mm is None else args.step_mm
    if step_mm < 0:
        raise EvaluationError(f"--step-mm {step_mm:g} must be >= 0 (0: every frame)")
    groups = DEFAULT_GROUPS if args.groups is None else args.groups
    if groups < 0:
        raise EvaluationError(f"--groups {groups} must be >= 0 (0: no per-parcel run)")
    if args.workers is not None and args.workers < 1:
        raise EvaluationError(f"--workers {args.workers} must be at least 1")
    # everything that could fail at the end is checked now, so that no result is lost to it
    json_path = _writable(Path(args.json), "--json") if args.json else None
    report_dir = None
    if args.report:
        from parcelorient.evaluate.report import require_matplotlib

        require_matplotlib()
        report_dir = _writable(Path(args.report) / "report.md", "--report").parent
    if args.dataset and not Path(args.dataset).is_dir():
        raise EvaluationError(f"--dataset {args.dataset} is not a folder")
    suite = args.suite or (None if args.scenario or args.dataset else "all")
    paths = ([str(p) for p in suite_scenarios(suite)] if suite else []) + list(args.scenario)
    scenarios = [load(p, args.seed) for p in paths]  # every file checked before any work starts
    methods = _methods(args.method)
    console = Console(stderr=True)
    started = time.perf_counter()
    result: dict = {"schema_version": SCHEMA_VERSION}
    if scenarios:
        with Progress(TextColumn("simulated frames"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                      TimeRemainingColumn(), console=console, transient=True) as bar:
            task = bar.add_task("frames", total=None)
            samples = run_scenarios(scenarios, frames, methods, config, args.workers,
                                    progress=lambda done, total: bar.update(task, completed=done, total=total), step_mm=step_mm)
        result |= summarise(samples)
        result["run"] = {"suite": suite, "scenarios": [s.name for s in scenarios],
                         "buckets": sorted({s.bucket or s.name for s in scenarios}), "frames_per_scenario": frames,
                         "step_mm": step_mm, "seed": args.seed, "methods": [m.value for m in methods],
                         "groups_per_scenario": groups}
        if groups and Method.DEFAULT in methods:
            from parcelorient.evaluate.parcels import run_passages, summarise_parcels

            with Progress(TextColumn("per-parcel passages"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                          TimeRemainingColumn(), console=console, transient=True) as bar:
                task = bar.add_task("frames", total=None)
                passed = run_passages(scenarios, groups, replace(config, method=Method.DEFAULT), args.workers,
                                      progress=lambda done, total: bar.update(task, completed=done, total=total))
            result["per_parcel"] = {Method.DEFAULT.value: summarise_parcels(passed)}
    if args.dataset:
        from parcelorient.evaluate.dataset import evaluate_dataset

        result["dataset"] = evaluate_dataset(Path(args.dataset), methods, config)
    result.setdefault("run", {})["elapsed_s"] = round(time.perf_counter() - started, 1)
    result["thesis"] = PUBLISHED
    print_summary(result, console=Console())
    if json_path:
        json_path.write_text(json.dumps(result, indent=1) + "\n")
    if report_dir:
        from parcelorient.evaluate.report import write_report

        console.print(f"report written to {write_report(result, report_dir)}")
    return 0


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
        table = Table(caption="thesis: its algorithms on these frames; Table 7.1: as published",
                      title=f"simulated conveyor: {len(result['run']['scenarios'])} scenarios, "
                            f"{result['run']['frames_per_scenario']} frames each")
        table.add_column("")
        for m in per_method:
            table.add_column(m, justify="right")
        table.add_column("thesis, Table 7.1", justify="right")
        rows = [("parcel detection", lambda f: f["stages"]["detection"], "detection"),
                ("angle within 5 deg", lambda f: f["stages"]["angle"], "angle"),
                ("arrow position + direction", lambda f: f["stages"]["arrow"], "arrow"),
                ("overall (mean of the three)", lambda f: f["overall"], "overall"),
                ("top/side association", lambda f: f["association"]["accuracy"], None),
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
