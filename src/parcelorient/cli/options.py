"""Options more than one command shares, and turning them into typed config values."""

from __future__ import annotations

import argparse
import enum

from parcelorient.config import Config
from parcelorient.detect.base import DetectorKind


def choices(kind: type[enum.Enum]) -> list[str]:
    """The command-line spellings of a closed set: its members' values."""
    return [member.value for member in kind]


def add_detector_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--detector", choices=choices(DetectorKind),
                        help="both cameras' detector: belt (model-free, default), model (the shipped one), "
                             "onnx, darknet")
    parser.add_argument("--model", metavar="FILE", help="--detector onnx: a YOLO .onnx file; darknet: its .cfg")
    parser.add_argument("--weights", metavar="FILE", help="--detector darknet: its .weights file")


def with_detector(config: Config, args: argparse.Namespace) -> Config:
    """The config with both cameras on the --detector (and --model, --weights) given, if any."""
    detector = DetectorKind(args.detector) if args.detector else None
    return config.with_detector(detector, args.model, args.weights)
