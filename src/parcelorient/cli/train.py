"""`parcelorient train`: a YOLO model trained offline on a dataset and exported to ONNX (train extra)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("train",
                              help="train a YOLO model offline on a dataset and export it to ONNX (train extra)")
    p.add_argument("--data", required=True, help="a dataset folder with data.yaml (parcelorient dataset export)")
    p.add_argument("--out", default="runs/train", help="where the run, its weights and the ONNX file go")
    p.add_argument("--model", default="yolo11n-obb",
                   help="architecture trained from scratch, or a local .pt checkpoint")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--imgsz", type=int, default=320, help="input size (a multiple of 32; default 320)")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-steps", type=int, default=0, help="a smoke run: about this many batches per epoch")


def command(args: argparse.Namespace) -> int:
    from parcelorient.train import train

    result = train(Path(args.data), Path(args.out), args.model, args.epochs, args.imgsz, args.batch,
                   seed=args.seed, max_steps=args.max_steps)
    shown = {k: round(v, 4) for k, v in result.metrics.items() if k.startswith("metrics/")}
    print(f"trained {result.epochs} epochs in {result.seconds:.0f} s: {shown}")
    print(f"weights {result.weights}")
    print(f"onnx {result.onnx}")
    return 0
