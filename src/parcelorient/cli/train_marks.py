"""`parcelorient train-marks`: the mark reader's network trained from scratch on printed faces, exported to ONNX."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("train-marks",
                              help="train the mark reader's network on simulated printed faces and export it to "
                                   "ONNX (train extra)")
    p.add_argument("--out", default="runs/marks", help="where the drawn samples, the weights and marks.onnx go")
    p.add_argument("--samples", type=int, default=24000, help="training faces drawn (default 24000)")
    p.add_argument("--val-samples", type=int, default=1000, help="validation faces, drawn with another seed")
    p.add_argument("--epochs", type=int, default=12)
    p.add_argument("--canvas", type=int, default=192, help="side of a training picture, pixels (a multiple of 32)")
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--width", type=int, default=24, help="the network's channels at stride 4")
    p.add_argument("--seed", type=int, default=0)


def command(args: argparse.Namespace) -> int:
    from parcelorient.marks.train import train_marks

    result = train_marks(Path(args.out), args.samples, args.epochs, args.canvas, args.batch, args.seed, args.width,
                         args.val_samples)
    print(f"trained {result.epochs} epochs in {result.seconds:.0f} s: {result.figures}")
    print(f"onnx {result.onnx}")
    return 0
