"""`parcelorient dataset ...`: export simulator frames for training, convert other labels to YOLO's."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from parcelorient.evaluate.simrun import load, suite_scenarios


def dataset(args) -> int:
    if args.dataset_command == "export":
        return _export(args)
    raise AssertionError(args.dataset_command)


def _export(args) -> int:
    from parcelorient.datasets.export import export

    paths = list(args.scenario) or [str(p) for p in suite_scenarios(args.suite or "all")]
    scenarios = [load(p, args.seed) for p in paths]  # every file checked before anything is written
    console = Console(stderr=True)
    with Progress(TextColumn("frames"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("frames", total=None)
        summary = export(scenarios, args.frames, Path(args.out), args.format, args.val_fraction,
                         progress=lambda done, total: bar.update(task, completed=done, total=total))
    for split in ("train", "val"):
        print(f"{split}: {summary.images[split]} images, {summary.labels[split]} parcels labelled")
    print(f"wrote {summary.out / 'data.yaml'}")
    return 0
