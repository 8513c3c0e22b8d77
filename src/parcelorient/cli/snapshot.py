"""`parcelorient snapshot`: one frame of each camera of the line, from any source, annotated
(parcelorient.snapshot)."""

from __future__ import annotations

import argparse
from pathlib import Path

from parcelorient.cli.options import add_camera_arguments, add_detector_arguments, choices, with_cameras, with_detector
from parcelorient.config import ConfigError, load_config, parse_method
from parcelorient.types import Method


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("snapshot", help="one frame of each camera from any source, annotated, to files")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--frame", type=int, default=0, help="frame index of the source (default 0)")
    p.add_argument("--config", help="TOML config file")
    p.add_argument("--scenario", help="sim: the scenario (default: the config's)")
    add_camera_arguments(p)
    p.add_argument("--method", choices=choices(Method), help="measurement method (default: default)")
    add_detector_arguments(p)


def command(args: argparse.Namespace) -> int:
    from parcelorient.snapshot import write_source_snapshot

    if args.frame < 0:
        raise ConfigError(f"--frame {args.frame} must be >= 0")
    config = with_detector(with_cameras(load_config(args.config), args), args).with_overrides(
        scenario=args.scenario, method=parse_method(args.method) if args.method else None)
    for path in write_source_snapshot(config, Path(args.out), args.frame):
        print(path)
    return 0
