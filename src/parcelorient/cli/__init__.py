"""The `parcelorient` command line: main(argv) -> exit code.

One module per subcommand (COMMANDS): its add_parser(subparsers) adds the command's options, its
command(args) -> int turns them into typed values, calls the library and prints what came of it.
Errors a user can act on (USER_ERRORS) end as one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from types import ModuleType

from parcelorient import __version__
from parcelorient.belt_plane import PlaneError
from parcelorient.calibrate import CalibrationError
from parcelorient.cli import (bench, calibrate, cameras, config, dataset, evaluate, model, run, sim, snapshot, train,
                              train_marks)
from parcelorient.config import ConfigError
from parcelorient.datasets import DatasetError
from parcelorient.detect.yolo import ModelError
from parcelorient.evaluate import EvaluationError
from parcelorient.pose_matrix import PoseError
from parcelorient.sim.scenario import ScenarioError
from parcelorient.sinks.csv import HistoryError
from parcelorient.sources.base import SourceError
from parcelorient.train import TrainingError

USER_ERRORS = (ConfigError, ScenarioError, SourceError, HistoryError, EvaluationError, ModelError, DatasetError,
               TrainingError, CalibrationError, PlaneError, PoseError)
COMMANDS: dict[str, ModuleType] = {
    "run": run, "sim": sim, "cameras": cameras, "bench": bench, "evaluate": evaluate, "dataset": dataset,
    "train": train, "train-marks": train_marks, "model": model, "calibrate": calibrate, "config": config,
    "snapshot": snapshot,
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="parcelorient", description="How each parcel lies on a conveyor belt.")
    parser.add_argument("--version", action="version", version=f"parcelorient {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMANDS.values():
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        return COMMANDS[args.command].command(args)
    except USER_ERRORS as e:
        print(f"parcelorient: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("parcelorient: interrupted", file=sys.stderr)
        return 130
