"""`parcelorient model ...`: model files; the thesis's darknet YOLOv3 converted to ONNX."""

from __future__ import annotations

import argparse
from pathlib import Path

from parcelorient.detect.yolo import ModelError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("model", help="model files: convert the thesis's darknet YOLOv3 to ONNX")
    msub = p.add_subparsers(dest="model_command", required=True)
    c = msub.add_parser("convert-darknet", help="a darknet .cfg + .weights as one ONNX file (YOLOv5 output layout)")
    c.add_argument("cfg")
    c.add_argument("weights")
    c.add_argument("out", help="the .onnx file to write")


def command(args: argparse.Namespace) -> int:
    import onnx

    from parcelorient.detect.darknet import convert

    model = convert(Path(args.cfg), Path(args.weights))
    out = Path(args.out)
    try:
        onnx.save(model, str(out))
    except OSError as e:
        raise ModelError(f"cannot write {out}: {e.strerror}") from None
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0
