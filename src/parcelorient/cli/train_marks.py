"""`parcelorient train-marks`: the mark reader's network trained on printed faces (from scratch, or on from an
earlier run's weights), exported to ONNX."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("train-marks",
                              help="train the mark reader's network on simulated printed faces and export it to "
                                   "ONNX (train extra)")
    p.add_argument("--out", default="runs/marks", help="where the drawn windows, the weights and marks.onnx go")
    p.add_argument("--faces", type=int, default=32000, help="printed faces the training windows are cut from")
    p.add_argument("--val-faces", type=int, default=200,
                   help="whole faces, drawn with another seed, read as the reader reads them after the last round")
    p.add_argument("--rounds", type=int, default=4, help="training rounds, hard negatives found between them")
    p.add_argument("--steps", type=int, default=3000, help="batches per round")
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--width", type=int, default=16, help="the network's channels at full resolution")
    p.add_argument("--net", choices=("plain", "separable", "light"), default="separable",
                   help="the network: a strided first 3x3 and depthwise-separable ones in the body (separable), "
                        "in the head too (light), or plain 3x3s")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--init", type=Path, default=None,
                   help="start from these weights (an earlier run's marks.pt, of the same --net and --width)")


def command(args: argparse.Namespace) -> int:
    from parcelorient.marks.train import train_marks

    result = train_marks(Path(args.out), args.faces, args.rounds, args.steps, args.batch, args.seed, args.width,
                         args.val_faces, net_kind=args.net, init=args.init)
    print(f"trained {result.rounds} rounds in {result.seconds:.0f} s: {result.figures}")
    print(f"onnx {result.onnx}")
    return 0
