"""Darknet files made here: the cfg of the thesis's YOLOv3, and weights of random values for a
cfg (its cost does not depend on its weights: `bench`; tests need weights to compare)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from parcelorient.detect.darknet import parse_cfg, plan


def write_weights(path: Path, cfg_text: str, rng: np.random.Generator, scale: float = 0.05) -> int:
    """A darknet weights file (header version 0.2, seen 0) of random values for a cfg: the thesis
    network's cost does not depend on its weights (bench), and tests need weights to compare.
    Batch-norm variances are made positive. Returns the number of values written."""
    p = plan(parse_cfg(cfg_text))
    parts = []
    for s, n in zip(p.layers, p.weight_counts, strict=True):
        if n == 0:
            continue
        values = rng.normal(0.0, scale, n).astype(np.float32)
        if s.integer("batch_normalize", 0):
            f = s.integer("filters")
            values[f:2 * f] = 1.0 + values[f:2 * f]  # scales near 1
            values[3 * f:4 * f] = np.abs(values[3 * f:4 * f]) + 0.5  # variances
        parts.append(values)
    data = np.concatenate(parts) if parts else np.zeros(0, np.float32)
    path.write_bytes(np.array([0, 2, 0], np.int32).tobytes() + np.int64(0).tobytes() + data.tobytes())
    return int(data.size)


YOLOV3_ANCHORS = "10,13, 16,30, 33,23, 30,61, 62,45, 59,119, 116,90, 156,198, 373,326"


def yolov3_cfg(classes: int = 1, size: int = 416) -> str:
    """The cfg of darknet's YOLOv3 (Darknet-53 backbone and three yolo heads, thesis Figure 4.14),
    layer for layer as darknet's yolov3.cfg, for `classes` classes (the thesis: 1, "Box")."""
    out = [f"[net]\nwidth={size}\nheight={size}\nchannels=3\n"]

    def conv(filters: int, k: int, stride: int = 1, activation: str = "leaky", bn: bool = True) -> None:
        out.append(f"[convolutional]\n{'batch_normalize=1' if bn else ''}\nfilters={filters}\nsize={k}\n"
                   f"stride={stride}\npad=1\nactivation={activation}\n")

    def head(filters: int, mask: str) -> None:
        for _ in range(3):  # 1x1, 3x3 three times; the route 4 layers back takes the last 1x1
            conv(filters, 1)
            conv(2 * filters, 3)
        conv(3 * (5 + classes), 1, activation="linear", bn=False)
        out.append(f"[yolo]\nmask={mask}\nanchors={YOLOV3_ANCHORS}\nclasses={classes}\nnum=9\n")

    conv(32, 3)
    for filters, blocks in ((64, 1), (128, 2), (256, 8), (512, 8), (1024, 4)):
        conv(filters, 3, 2)
        for _ in range(blocks):
            conv(filters // 2, 1)
            conv(filters, 3)
            out.append("[shortcut]\nfrom=-3\nactivation=linear\n")
    head(512, "6,7,8")
    out.append("[route]\nlayers=-4\n")
    conv(256, 1)
    out.append("[upsample]\nstride=2\n[route]\nlayers=-1, 61\n")
    head(256, "3,4,5")
    out.append("[route]\nlayers=-4\n")
    conv(128, 1)
    out.append("[upsample]\nstride=2\n[route]\nlayers=-1, 36\n")
    head(128, "0,1,2")
    return "\n".join(out)
