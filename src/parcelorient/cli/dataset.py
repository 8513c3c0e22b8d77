"""`parcelorient dataset ...`: simulator frames with YOLO labels for training (parcelorient.datasets.export),
and other label formats converted to YOLO's (parcelorient.datasets.convert)."""

from __future__ import annotations

import argparse

from parcelorient.cli.options import choices
from parcelorient.sim.suites import Suite


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("dataset", help="training data: simulator frames with YOLO labels; label conversions")
    dsub = p.add_subparsers(dest="dataset_command", required=True)
    e = dsub.add_parser("export", help="simulator frames of both cameras with YOLO or YOLO-OBB labels and a data.yaml")
    e.add_argument("--scenario", nargs="+", default=[], metavar="FILE", help="scenario files or built-in names")
    e.add_argument("--suite", choices=choices(Suite),
                   help="built-in suite (thesis: lab and field; default: all, unless --scenario)")
    e.add_argument("--frames", type=int, default=100,
                   help="frames per scenario, one every 250 mm of belt (default 100)")
    e.add_argument("--out", required=True, help="a new or empty folder")
    e.add_argument("--format", choices=("yolo", "yolo-obb"), default="yolo-obb", help="label format (default yolo-obb)")
    e.add_argument("--val-fraction", type=float, default=0.2,
                   help="last share of each scenario's frames for validation")
    e.add_argument("--seed", type=int, help="override every scenario's seed")
    e.add_argument("--all-colours", action="store_true",
                   help="parcels of every colour (kraft, white, black, blue, printed) in every scenario")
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
    from parcelorient.datasets.command import dataset

    return dataset(args)
