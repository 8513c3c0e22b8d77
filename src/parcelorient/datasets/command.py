"""`parcelorient dataset ...`: export simulator frames for training, convert other labels to YOLO's."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from parcelorient.sim.suites import Suite, load, suite_scenarios


def dataset(args) -> int:
    if args.dataset_command == "export":
        return _export(args)
    from parcelorient.datasets import convert

    if args.dataset_command == "from-openimages":
        summary = convert.from_open_images(Path(args.csv), Path(args.images), Path(args.out), args.label, args.val_every)
    else:
        summary = convert.from_labelme(Path(args.folder), Path(args.out), args.val_every)
    _print(summary)
    if summary.skipped:
        print(f"skipped: {summary.skipped} (images not found, or shapes that are not polygons)")
    return 0


def _print(summary) -> None:
    for split in ("train", "val"):
        print(f"{split}: {summary.images[split]} images, {summary.labels[split]} parcels labelled")
    print(f"wrote {summary.out / 'data.yaml'}")


def _export(args) -> int:
    from parcelorient.datasets.export import export

    paths = list(args.scenario) or [str(p) for p in suite_scenarios(Suite(args.suite or "all"))]
    scenarios = [load(p, args.seed) for p in paths]  # every file checked before anything is written
    if args.all_colours:
        from parcelorient.datasets.export import with_all_colours

        scenarios = [with_all_colours(s) for s in scenarios]
    console = Console(stderr=True)
    with Progress(TextColumn("frames"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("frames", total=None)
        summary = export(scenarios, args.frames, Path(args.out), args.format, args.val_fraction,
                         progress=lambda done, total: bar.update(task, completed=done, total=total))
    _print(summary)
    return 0
