"""`parcelorient evaluate`: the thesis's lab and field tests on the simulator, and labelled real images
(parcelorient.evaluate.run); the summary tables on the console."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from parcelorient.cli.options import add_detector_arguments, choices, with_detector
from parcelorient.config import load_config
from parcelorient.sim.suites import Suite
from parcelorient.types import Method

if TYPE_CHECKING:
    from rich.console import Console

    from parcelorient.evaluate.run import EvaluationRequest

BOTH = "both"  # --method: every method
STAGE_ROWS = (  # label, the figure of one method, its key in the thesis's Table 7.1
    ("parcel detection", lambda f: f["stages"]["detection"], "detection"),
    ("angle within 5 deg", lambda f: f["stages"]["angle"], "angle"),
    ("arrow position + direction", lambda f: f["stages"]["arrow"], "arrow"),
    ("overall (mean of the three)", lambda f: f["overall"], "overall"),
    ("top/side association (tracked)", lambda f: f["association"]["accuracy"], None),
    ("good (end to end)", lambda f: f["good"], None),
    ("medium", lambda f: f["medium"], None), ("bad", lambda f: f["bad"], None))
PARCEL_COLUMNS = ("", "parcels", "missed", "duplicated", "id switches", "spurious", "top/side association",
                  "record right", "unknown (expected)")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("evaluate",
                              help="the thesis's lab and field tests on the simulator, and labelled real images")
    p.add_argument("--suite", choices=choices(Suite),
                   help="built-in scenario suite: thesis Table 6.2 (lab), 6.3 (field), both (thesis), parcels close "
                        "together at speed (tracking), real cartons under a real depth camera (realistic), or all "
                        "(lab, field and tracking; the default unless --scenario or --dataset is given)")
    p.add_argument("--scenario", nargs="+", default=[], metavar="FILE",
                   help="scenario files (or built-in names) to evaluate")
    p.add_argument("--dataset", metavar="DIR",
                   help="labelled real images (YOLO-OBB or labelme, and/or arrows.csv), or RGB-D frames (rgbd.json)")
    p.add_argument("--marks", metavar="FILE",
                   help="crops of real printed marks (JSON: boxes on photos under --dataset DIR, or beside the file), "
                        "each read in four turns")
    p.add_argument("--method", choices=choices(Method) + [BOTH], default=BOTH, help="default: both")
    p.add_argument("--seed", type=int, help="override every scenario's seed")
    p.add_argument("--step-mm", type=float, default=None, metavar="MM",
                   help="belt travel between frames judged one by one (default 250; 0: every frame)")
    p.add_argument("--groups", type=int, default=None, metavar="N",
                   help="passages (groups of parcels) per scenario, every frame through the line (default 8)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: one per CPU)")
    add_detector_arguments(p)
    p.add_argument("--config", help="TOML config file")
    p.add_argument("--report", metavar="DIR", help="write DIR/report.md with its plots")
    p.add_argument("--json", metavar="FILE", help="write every figure as JSON (schema in docs/EVALUATION.md)")


def command(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    from parcelorient.evaluate.run import evaluate

    request = _request(args)
    config = with_detector(load_config(args.config), args)
    console = Console(stderr=True)
    with Progress(TextColumn("simulated frames"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TimeRemainingColumn(), console=console, transient=True) as bar:
        task = bar.add_task("frames", total=None)
        result = evaluate(request, config, progress=lambda done, total: bar.update(task, completed=done, total=total))
    print_summary(result, console=Console())
    if "report" in result:
        console.print(f"report written to {result['report']}")
    return 0


def _request(args: argparse.Namespace) -> EvaluationRequest:
    """The EvaluationRequest the options ask for (every suite unless scenarios or a dataset are named)."""
    from parcelorient.evaluate.frames import STEP_MM
    from parcelorient.evaluate.run import EvaluationRequest
    from parcelorient.evaluate.simrun import DEFAULT_GROUPS

    suite = args.suite or (None if args.scenario or args.dataset or args.marks else Suite.ALL.value)
    return EvaluationRequest(
        suite=None if suite is None else Suite(suite), scenarios=tuple(args.scenario),
        dataset=Path(args.dataset) if args.dataset else None, marks=Path(args.marks) if args.marks else None,
        methods=tuple(Method) if args.method == BOTH else (Method(args.method),), seed=args.seed,
        step_mm=STEP_MM if args.step_mm is None else args.step_mm,
        groups=DEFAULT_GROUPS if args.groups is None else args.groups, workers=args.workers,
        json_path=Path(args.json) if args.json else None, report_dir=Path(args.report) if args.report else None)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def print_summary(result: dict, console: Console) -> None:
    """The stage accuracies of each method beside the thesis's Table 7.1, then the worst buckets;
    the per-parcel figures; the labelled images' figures."""
    if result.get("per_method"):
        _print_stages(result, console)
    for m, f in result.get("per_parcel", {}).items():
        _print_parcels(m, f, result["run"]["groups_per_scenario"], console)
    for m, f in result.get("dataset", {}).get("per_method", {}).items():
        d, a, r = f["detection"], f["angle"], f["arrow"]
        console.print(f"dataset, {m}: detection precision {_pct(d['precision'])} recall {_pct(d['recall'])}; "
                      f"angle within 5 deg {_pct(a['within_5deg'])}; arrows on crops {_pct(r['accuracy'])} "
                      f"of {r['n']}")
    for m, f in result.get("marks", {}).get("per_method", {}).items():
        k, p = f["marks"], f["panels"]
        console.print(f"real marks, {m}: direction right {_pct(f['direction_right'])} of {k['n']} "
                      f"(missed {k['missed']}, another way {k['wrong']}); false marks {_pct(f['false_marks'])} "
                      f"of {p['n']} crops without the mark")
    if "rgbd" in result:
        g = result["rgbd"]
        console.print(f"RGB-D frames ({g['frames']}, {g['faces']} labelled top faces): separated {g['separated']}, "
                      f"merged {g['merged']}, split {g['split']}, missed {g['missed']}, false {g['false']}; "
                      f"angle within 5 deg {_pct(g['angle']['within_5deg'])} of {g['angle']['n']}; size error median "
                      f"{g['size']['median_error_mm']} mm of {g['size']['n']}")


def _print_stages(result: dict, console: Console) -> None:
    from rich.table import Table

    from parcelorient.evaluate.thesis import TABLE_7_1

    per_method, run = result["per_method"], result["run"]
    table = Table(caption="thesis: its algorithms on these frames, tracked as in a run; Table 7.1: as published",
                  title=f"simulated conveyor: {len(run['scenarios'])} scenarios, {run['passages']} passages, "
                        f"{run['judged_frames']} pairs of frames judged")
    table.add_column("")
    for m in per_method:
        table.add_column(m, justify="right")
    table.add_column("thesis, Table 7.1", justify="right")
    for label, get, key in STAGE_ROWS:
        table.add_row(label, *[_pct(get(f)) for f in per_method.values()],
                      _pct(TABLE_7_1["final"][key]) if key else "-")
    table.add_row("parcels judged", *[str(f["parcels"]) for f in per_method.values()], "")
    console.print(table)
    for m, f in per_method.items():
        worst = sorted(f["per_bucket"].items(), key=lambda kv: kv[1]["good"] if kv[1]["good"] is not None else 2)[:3]
        console.print(f"{m}: weakest buckets by good share: " +
                      ", ".join(f"{b} {_pct(v['good'])}" for b, v in worst))
        if len(f["per_bucket"]) <= 10:
            console.print(f"{m}: arrow position + direction (false marks where none is) per bucket: " + ", ".join(
                f"{b} {_pct(v['arrow']['accuracy'])} ({_pct(v['arrow']['false_marks'])} of {v['arrow']['unmarked']})"
                for b, v in sorted(f["per_bucket"].items())))


def _print_parcels(method: str, f: dict, groups: int, console: Console) -> None:
    from rich.table import Table

    table = Table(title=f"per parcel ({method}): {groups} passages per scenario, every frame")
    for col in PARCEL_COLUMNS:
        table.add_column(col, justify="left" if not col else "right")
    for name, g in [("all", f)] + sorted(f["per_suite"].items()):
        table.add_row(name, str(g["parcels"]), str(g["missed"]), str(g["duplicated"]), str(g["id_switches"]),
                      str(g["spurious"]), _pct(g["association_accuracy"]), _pct(g["record_accuracy"]),
                      f"{_pct(g['unknown'])} ({_pct(g['unknown_expected'])})")
    console.print(table)
    worst = sorted(f["per_bucket"].items(),
                   key=lambda kv: kv[1]["record_accuracy"] if kv[1]["record_accuracy"] is not None else 2)[:3]
    console.print(f"{method}: weakest buckets by per-parcel record accuracy: " +
                  ", ".join(f"{b} {_pct(v['record_accuracy'])}" for b, v in worst))
