"""`parcelorient train-marks`: the mark reader's network, trained here from scratch and exported to ONNX.

Needs PyTorch (the `train` extra); the runtime runs the exported file with ONNX Runtime and never
imports this module. Plain PyTorch is BSD-licensed, so the model it makes is the project's own
(MIT), unlike the YOLO detector trained with Ultralytics (docs/MODEL.md).

The network (MarkNet): four stages of 3x3 convolutions, each halving the resolution (strides 2,
4, 8, 16, 32: its deepest cells see about 200 input pixels, a large mark and the paper around
it), merged back top-down to stride 4 (a feature pyramid), then a head of four outputs per cell:
the centre heat map's logit, the arrows' direction (u, v) and log of the mark's side. Losses:
the centre-net focal loss on the heat map, L1 on the direction and the side where a mark's
centre is (parcelorient.marks.data), the direction's weighed DIRECTION_WEIGHT times and taken
only on marks of MIN_DIRECTION_PX and more. AdamW at 2e-3 for 60% of the steps, then a cosine to 0.

Training samples are drawn once into memory-mapped arrays in the run folder (drawing a printed
face costs about 20 ms, training on it about 2), in worker processes, each with its own seed.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from parcelorient.marks import STRIDE_PX
from parcelorient.marks.reader import standardised
from parcelorient.train import TrainingError

INSTALL = "pip install 'parcelorient[train]' (make setup-train)"
# the direction's loss weighs this much beside the heat map's: where a mark points is learnt late
# (after where marks are), and a heavier weight brings it forward (on 2000 printed faces, to 90% of
# the directions right after 4 epochs instead of 5)
DIRECTION_WEIGHT = 4.0
MIN_DIRECTION_PX = 14.0  # smaller marks teach where marks are, not where they point (too few pixels)


def _torch():
    try:
        import torch
    except ImportError:
        raise TrainingError(f"training needs PyTorch: {INSTALL}") from None
    return torch


def build_network(width: int = 24):
    """MarkNet (module docstring), `width` channels at stride 4."""
    torch = _torch()
    nn = torch.nn

    def conv(cin: int, cout: int, stride: int = 1):
        return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout),
                             nn.ReLU(inplace=True))

    w = width

    class MarkNet(nn.Module):  # type: ignore[name-defined]
        def __init__(self) -> None:
            super().__init__()
            self.s4 = nn.Sequential(conv(3, w // 2, 2), conv(w // 2, w, 2), conv(w, w))
            self.s8 = nn.Sequential(conv(w, 2 * w, 2), conv(2 * w, 2 * w))
            self.s16 = nn.Sequential(conv(2 * w, 3 * w, 2), conv(3 * w, 3 * w))
            self.s32 = nn.Sequential(conv(3 * w, 4 * w, 2), conv(4 * w, 4 * w))
            self.l16, self.l8, self.l4 = (nn.Conv2d(c, w, 1) for c in (3 * w, 2 * w, w))
            self.t32 = nn.Conv2d(4 * w, w, 1)
            self.head = nn.Sequential(conv(w, w), nn.Conv2d(w, 4, 1))
            self.head[-1].bias.data[0] = -4.0  # marks are rare: start from a low heat everywhere

        def forward(self, x):
            f4 = self.s4(x)
            f8 = self.s8(f4)
            f16 = self.s16(f8)
            f32 = self.s32(f16)
            up = nn.functional.interpolate
            t = self.t32(f32)
            t = self.l16(f16) + up(t, size=f16.shape[-2:], mode="nearest")
            t = self.l8(f8) + up(t, size=f8.shape[-2:], mode="nearest")
            t = self.l4(f4) + up(t, size=f4.shape[-2:], mode="nearest")
            return self.head(t)

    return MarkNet()


@dataclass(frozen=True, slots=True)
class Arrays:
    """A drawn training set, memory-mapped: images (N, C, C, 3) uint8 and the targets stacked
    (N, 6, C/S, C/S) float16: heat, weight, vector u, vector v, log side, fit."""

    images: np.ndarray
    targets: np.ndarray


def _draw_chunk(args: tuple[Path, int, int, int, int]) -> None:
    from parcelorient.marks.data import sample

    folder, seed, start, stop, canvas = args
    images = np.load(folder / "images.npy", mmap_mode="r+")
    targets = np.load(folder / "targets.npy", mmap_mode="r+")
    rng = np.random.default_rng([seed, start])
    for i in range(start, stop):
        s = sample(rng, canvas)
        images[i] = s.image
        targets[i] = np.stack([s.heat, s.weight, s.vector[0], s.vector[1], s.log_side, s.fit]).astype(np.float16)
    images.flush()
    targets.flush()


def draw(folder: Path, n: int, canvas: int, seed: int, workers: int = 2) -> Arrays:
    """`n` samples on a `canvas` px square, drawn into `folder` (kept: drawn again only when asked
    for more or other samples)."""
    from parcelorient.marks.data import VERSION

    folder.mkdir(parents=True, exist_ok=True)
    meta = {"n": n, "canvas": canvas, "seed": seed, "stride": STRIDE_PX, "version": VERSION}
    tag = folder / "drawn.json"
    if not (tag.exists() and json.loads(tag.read_text()) == meta):
        cells = canvas // STRIDE_PX
        np.lib.format.open_memmap(folder / "images.npy", "w+", np.uint8, (n, canvas, canvas, 3))
        np.lib.format.open_memmap(folder / "targets.npy", "w+", np.float16, (n, 6, cells, cells))
        chunk = 256
        jobs = [(folder, seed, a, min(n, a + chunk), canvas) for a in range(0, n, chunk)]
        with mp.get_context("spawn").Pool(workers) as pool:
            for _ in pool.imap_unordered(_draw_chunk, jobs):
                pass
        tag.write_text(json.dumps(meta))
    return Arrays(np.load(folder / "images.npy", mmap_mode="r"), np.load(folder / "targets.npy", mmap_mode="r"))


def losses(torch, out, targets):
    """(heat, direction, side) losses of a batch: the focal loss of CenterNet on the heat map,
    normalised by the number of marks; L1 where marks are."""
    heat, weight, vec, log_side, fit = targets[:, 0], targets[:, 1], targets[:, 2:4], targets[:, 4], targets[:, 5]
    p = torch.sigmoid(out[:, 0]).clamp(1e-4, 1 - 1e-4)
    peak = (heat > 0.99).float()
    pos = -torch.log(p) * (1 - p) ** 2 * peak
    neg = -torch.log(1 - p) * p ** 2 * (1 - heat) ** 4 * (1 - peak)
    n = peak.sum().clamp(min=1.0)
    heat_loss = ((pos + neg) * weight).sum() / n
    m = fit.sum().clamp(min=1.0)
    legible = fit * (log_side >= math.log(MIN_DIRECTION_PX))
    unit = out[:, 1:3] / (out[:, 1:3].norm(dim=1, keepdim=True) + 1e-6)
    direction_loss = ((unit - vec).abs().sum(dim=1) * legible).sum() / legible.sum().clamp(min=1.0)
    side_loss = ((out[:, 3] - log_side).abs() * fit).sum() / m
    return heat_loss, direction_loss, side_loss


@dataclass(frozen=True, slots=True)
class MarkTraining:
    onnx: Path
    weights: Path
    epochs: int
    seconds: float
    figures: dict


def train_marks(out: Path, samples: int = 24000, epochs: int = 12, canvas: int = 192, batch: int = 32,
                seed: int = 0, width: int = 24, val_samples: int = 1000, progress=print) -> MarkTraining:
    """Draw the training and validation sets, train MarkNet on them, export ONNX to
    out/marks.onnx; figures of the validation set per epoch in out/history.json."""
    torch = _torch()
    if samples < batch or epochs < 1:
        raise TrainingError(f"need at least one batch ({batch}) of samples and one epoch")
    torch.manual_seed(seed)
    torch.set_num_threads(2)
    started = time.perf_counter()
    train_set = draw(out / "train", samples, canvas, seed)
    val_set = draw(out / "val", val_samples, canvas, seed + 1_000_003)
    progress(f"drew {samples} + {val_samples} samples in {time.perf_counter() - started:.0f} s")
    net = build_network(width)
    steps = epochs * (samples // batch)
    opt = torch.optim.AdamW(net.parameters(), lr=2e-3, weight_decay=1e-2)
    hold = int(0.6 * steps)  # the full rate, then a cosine down to nothing
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: 1.0 if k < hold else 0.5 * (1 + math.cos(math.pi * (k - hold) / max(1, steps - hold))))
    rng = np.random.default_rng(seed)
    history = []
    for epoch in range(epochs):
        net.train()
        order = rng.permutation(samples)
        total = [0.0, 0.0, 0.0]
        for k in range(samples // batch):
            idx = np.sort(order[k * batch:(k + 1) * batch])
            x = torch.from_numpy(standardised(train_set.images[idx]))
            t = torch.from_numpy(train_set.targets[idx].astype(np.float32))
            parts = losses(torch, net(x), t)
            loss = parts[0] + DIRECTION_WEIGHT * parts[1] + 0.5 * parts[2]
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total = [a + float(b.detach()) for a, b in zip(total, parts, strict=True)]
        n = samples // batch
        figures = validate(torch, net, val_set)
        figures |= {"epoch": epoch + 1, "loss_heat": round(total[0] / n, 4), "loss_direction": round(total[1] / n, 4),
                    "loss_side": round(total[2] / n, 4), "elapsed_s": round(time.perf_counter() - started)}
        history.append(figures)
        progress(json.dumps(figures))
        (out / "history.json").write_text(json.dumps(history, indent=1) + "\n")
    weights = out / "marks.pt"
    torch.save(net.state_dict(), weights)
    onnx = export(torch, net, out / "marks.onnx", canvas)
    return MarkTraining(onnx, weights, epochs, time.perf_counter() - started, history[-1])


def validate(torch, net, val: Arrays, threshold: float = 0.5) -> dict:
    """Per validation face: is its strongest peak a mark (>= threshold) where a mark is, and
    does it point the right quarter? Faces with no mark: is any peak reported?"""
    net.eval()
    marked = right = false = unmarked = 0
    with torch.no_grad():
        for a in range(0, len(val.images), 64):
            out = net(torch.from_numpy(standardised(val.images[a:a + 64]))).numpy()
            tg = val.targets[a:a + 64].astype(np.float32)
            for o, t in zip(out, tg, strict=True):
                heat = 1 / (1 + np.exp(-o[0]))
                has_mark = bool((t[0] > 0.99).any())
                cell = np.unravel_index(int(np.argmax(heat)), heat.shape)
                found = heat[cell] >= threshold
                if has_mark:
                    marked += 1
                    peaks = np.argwhere(t[0] > 0.99)
                    near = np.abs(peaks - np.asarray(cell)).max(axis=1).min() <= 2
                    if found and near:
                        j = peaks[np.abs(peaks - np.asarray(cell)).max(axis=1).argmin()]
                        du, dv = o[1][cell], o[2][cell]
                        tu, tv = t[2][tuple(j)], t[3][tuple(j)]
                        right += math.cos(math.atan2(dv, du) - math.atan2(tv, tu)) > math.cos(math.radians(45))
                elif t[1].min() > 0:  # a face with no mark, none hidden or too small
                    unmarked += 1
                    false += bool(found)
    return {"marked": marked, "read_right": round(right / max(marked, 1), 4), "unmarked": unmarked,
            "false": round(false / max(unmarked, 1), 4)}


def export(torch, net, path: Path, canvas: int) -> Path:
    """The network as ONNX (opset 17), any input size: input "image" (1, 3, H, W) standardised,
    output "maps" (1, 4, H/4, W/4)."""
    net.eval()
    dummy = torch.zeros(1, 3, canvas, canvas)
    torch.onnx.export(net, dummy, str(path), input_names=["image"], output_names=["maps"], opset_version=17,
                      dynamic_axes={"image": {2: "h", 3: "w"}, "maps": {2: "h4", 3: "w4"}}, dynamo=False)
    return path
