"""Options more than one command shares, and turning them into typed config values."""

from __future__ import annotations

import argparse
import enum
from dataclasses import replace

from parcelorient.config import Config
from parcelorient.detect.base import DetectorKind
from parcelorient.sources.base import SourceKind
from parcelorient.types import View


def choices(kind: type[enum.Enum]) -> list[str]:
    """The command-line spellings of a closed set: its members' values."""
    return [member.value for member in kind]


def add_detector_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--detector", choices=choices(DetectorKind),
                        help="both cameras' detector: belt (model-free, default), model (the shipped one), "
                             "cartons (the shipped colour model for cartons), onnx, darknet")
    parser.add_argument("--model", metavar="FILE", help="--detector onnx: a YOLO .onnx file; darknet: its .cfg")
    parser.add_argument("--weights", metavar="FILE", help="--detector darknet: its .weights file")


def with_detector(config: Config, args: argparse.Namespace) -> Config:
    """The config with both cameras on the --detector (and --model, --weights) given, if any."""
    detector = DetectorKind(args.detector) if args.detector else None
    return config.with_detector(detector, args.model, args.weights)


def add_camera_arguments(parser: argparse.ArgumentParser) -> None:
    """--source, --top, --side, --only: where the frames come from and which cameras the line has."""
    parser.add_argument("--source", choices=choices(SourceKind), help="frame source (default: the config's, sim)")
    parser.add_argument("--top", metavar="PATH",
                        help="top camera recording (video, image folder or .bag); implies --source video")
    parser.add_argument("--side", metavar="PATH", help="side camera recording; implies --source video")
    parser.add_argument("--only", choices=choices(View), metavar="CAMERA",
                        help="a line with this camera only, top or side (cameras.<other>.enabled = false)")


def with_cameras(config: Config, args: argparse.Namespace) -> Config:
    """The config with --source, the recordings --top/--side (which imply --source video) and --only."""
    cameras = dict(config.cameras)
    for view, path in ((View.TOP, args.top), (View.SIDE, args.side)):
        if path:
            cameras[view] = replace(cameras[view], path=path)
    if args.only:
        cameras = {v: replace(c, enabled=v is View(args.only)) for v, c in cameras.items()}
    source = SourceKind(args.source) if args.source else (SourceKind.VIDEO if args.top or args.side else None)
    return config.with_overrides(cameras=cameras, source=source)
