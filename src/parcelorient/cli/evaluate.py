"""`parcelorient evaluate`: the thesis's lab and field tests on the simulator, and labelled real images
(parcelorient.evaluate.command)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from parcelorient.cli.options import add_detector_arguments, choices, with_detector
from parcelorient.config import load_config
from parcelorient.sim.suites import Suite
from parcelorient.types import Method

if TYPE_CHECKING:
    from parcelorient.evaluate.command import EvaluationRequest

BOTH = "both"  # --method: every method


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("evaluate",
                              help="the thesis's lab and field tests on the simulator, and labelled real images")
    p.add_argument("--suite", choices=choices(Suite),
                   help="built-in scenario suite: thesis Table 6.2 (lab), 6.3 (field), both (thesis), parcels close "
                        "together at speed (tracking) or every one (default: all, unless --scenario or --dataset "
                        "is given)")
    p.add_argument("--scenario", nargs="+", default=[], metavar="FILE",
                   help="scenario files (or built-in names) to evaluate")
    p.add_argument("--dataset", metavar="DIR", help="labelled real images (YOLO-OBB or labelme, and/or arrows.csv)")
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

    from parcelorient.evaluate.command import evaluate, print_summary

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
    from parcelorient.evaluate.command import EvaluationRequest
    from parcelorient.evaluate.frames import STEP_MM
    from parcelorient.evaluate.simrun import DEFAULT_GROUPS

    suite = args.suite or (None if args.scenario or args.dataset else Suite.ALL.value)
    return EvaluationRequest(
        suite=None if suite is None else Suite(suite), scenarios=tuple(args.scenario),
        dataset=Path(args.dataset) if args.dataset else None,
        methods=tuple(Method) if args.method == BOTH else (Method(args.method),), seed=args.seed,
        step_mm=STEP_MM if args.step_mm is None else args.step_mm,
        groups=DEFAULT_GROUPS if args.groups is None else args.groups, workers=args.workers,
        json_path=Path(args.json) if args.json else None, report_dir=Path(args.report) if args.report else None)
