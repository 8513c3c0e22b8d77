"""`parcelorient snapshot`: one frame of each camera of the line, from any source, annotated
(parcelorient.snapshot)."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from parcelorient.cli.options import add_detector_arguments, choices, with_detector
from parcelorient.config import ConfigError, load_config, parse_method
from parcelorient.sources.base import SourceKind
from parcelorient.types import Method, View


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("snapshot", help="one frame of each camera from any source, annotated, to files")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--frame", type=int, default=0, help="frame index of the source (default 0)")
    p.add_argument("--config", help="TOML config file")
    p.add_argument("--source", choices=choices(SourceKind), help="frame source (default: the config's)")
    p.add_argument("--scenario", help="sim: the scenario (default: the config's)")
    p.add_argument("--top", metavar="PATH", help="top camera recording; implies --source video")
    p.add_argument("--side", metavar="PATH", help="side camera recording; implies --source video")
    p.add_argument("--only", choices=choices(View), metavar="CAMERA", help="this camera only, top or side")
    p.add_argument("--method", choices=choices(Method), help="measurement method (default: default)")
    add_detector_arguments(p)


def command(args: argparse.Namespace) -> int:
    from parcelorient.snapshot import write_source_snapshot

    if args.frame < 0:
        raise ConfigError(f"--frame {args.frame} must be >= 0")
    config = load_config(args.config)
    cameras = dict(config.cameras)
    for view, path in ((View.TOP, args.top), (View.SIDE, args.side)):
        if path:
            cameras[view] = replace(cameras[view], path=path)
    if args.only:
        cameras = {v: replace(c, enabled=v is View(args.only)) for v, c in cameras.items()}
    source = SourceKind(args.source) if args.source else (SourceKind.VIDEO if args.top or args.side else None)
    config = with_detector(config, args).with_overrides(
        cameras=cameras, source=source, scenario=args.scenario,
        method=parse_method(args.method) if args.method else None)
    for path in write_source_snapshot(config, Path(args.out), args.frame):
        print(path)
    return 0
