"""`parcelorient dataset ...`: simulator frames with YOLO labels for training (parcelorient.datasets.export),
and other label formats converted to YOLO's (parcelorient.datasets.convert)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from parcelorient.cli.options import choices
from parcelorient.datasets import FORMATS
from parcelorient.sim.suites import Suite

if TYPE_CHECKING:
    from parcelorient.datasets import DatasetSummary


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("dataset", help="training data: simulator frames with YOLO labels; label conversions")
    dsub = p.add_subparsers(dest="dataset_command", required=True)
    e = dsub.add_parser("export", help="simulator frames of both cameras with YOLO or YOLO-OBB labels and a data.yaml")
    e.add_argument("--scenario", nargs="+", default=[], metavar="FILE", help="scenario files or built-in names")
    e.add_argument("--suite", choices=choices(Suite),
                   help="built-in suite (thesis: lab and field; default: all, unless --scenario)")
    e.add_argument("--frames", type=int, default=100,
                   help="frames per scenario, one every 250 mm of belt (default 100; 0: none, with --stacks)")
    e.add_argument("--out", required=True, help="a new or empty folder")
    e.add_argument("--format", choices=FORMATS, default="yolo-obb", help="label format (default yolo-obb)")
    e.add_argument("--val-fraction", type=float, default=0.2,
                   help="last share of each scenario's frames for validation")
    e.add_argument("--seed", type=int, help="override every scenario's seed")
    e.add_argument("--all-colours", action="store_true",
                   help="parcels of every colour (kraft, white, black, blue, printed) in every scenario")
    e.add_argument("--stacks", type=int, default=0, metavar="N",
                   help="also N scenes of cartons stacked as in a container or on pallets, seen from the front, "
                        "drawn from --seed (default 0): colour training data beyond the belt")
    e.add_argument("--close-ups", type=int, default=0, metavar="N",
                   help="also N such scenes photographed close to one carton, which fills half the picture or more")
    o = dsub.add_parser("from-openimages", help="Open Images v6 box annotations (CSV) of one class as a YOLO dataset")
    o.add_argument("csv", help="an Open Images box annotation CSV (e.g. oidv6-train-annotations-bbox.csv)")
    o.add_argument("--images", required=True, help="the folder of its images, IMAGEID.jpg")
    o.add_argument("--out", required=True, help="a new or empty folder")
    o.add_argument("--label", default="/m/025dyy", help="the class's LabelName (default /m/025dyy, Box)")
    o.add_argument("--val-every", type=int, default=5, help="every Nth image goes to validation (default 5)")
    lm = dsub.add_parser("from-labelme", help="labelme polygons as a YOLO-OBB dataset")
    lm.add_argument("folder", help="a folder with labelme JSON files (searched below)")
    lm.add_argument("--out", required=True, help="a new or empty folder")
    lm.add_argument("--val-every", type=int, default=5, help="every Nth image goes to validation (default 5)")


def command(args: argparse.Namespace) -> int:
    if args.dataset_command == "export":
        return _export(args)
    from parcelorient.datasets import convert

    if args.dataset_command == "from-openimages":
        summary = convert.from_open_images(Path(args.csv), Path(args.images), Path(args.out), args.label,
                                           args.val_every)
    else:
        summary = convert.from_labelme(Path(args.folder), Path(args.out), args.val_every)
    _print(summary)
    if summary.skipped:
        print(f"skipped: {summary.skipped} (images not found, or shapes that are not polygons)")
    return 0


def _export(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    from parcelorient.datasets.export import export, with_all_colours
    from parcelorient.sim.suites import load, suite_scenarios

    paths = list(args.scenario) or [str(p) for p in suite_scenarios(Suite(args.suite or Suite.ALL.value))]
    scenarios = [load(p, args.seed) for p in paths]  # every file checked before anything is written
    if args.all_colours:
        scenarios = [with_all_colours(s) for s in scenarios]
    console = Console(stderr=True)
    with Progress(TextColumn("frames"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("frames", total=None)
        summary = export(scenarios, args.frames, Path(args.out), args.format, args.val_fraction,
                         progress=lambda done, total: bar.update(task, completed=done, total=total),
                         stacks=args.stacks, stack_seed=args.seed or 0, close_ups=args.close_ups)
    _print(summary)
    return 0


def _print(summary: DatasetSummary) -> None:
    for split in ("train", "val"):
        print(f"{split}: {summary.images[split]} images, {summary.labels[split]} parcels labelled")
    print(f"wrote {summary.out / 'data.yaml'}")
