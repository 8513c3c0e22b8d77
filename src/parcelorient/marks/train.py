"""`parcelorient train-marks`: the mark reader's network, trained here from scratch and exported to ONNX.

Needs PyTorch (the `train` extra); the runtime runs the exported file with ONNX Runtime and never
imports this module. Plain PyTorch is BSD-licensed, so the model it makes is the project's own
(MIT), unlike the YOLO detector trained with Ultralytics (docs/MODEL.md).

The network (parcelorient.marks): a body of 3x3 convolutions at strides 1, 2 and 4 (width, 2x
and 4x channels, each with batch norm and ReLU, a max-pool after each: "plain"; or "separable",
about twice as fast: the first at stride 2 instead of its max-pool, the other two depthwise,
each followed by a pointwise 1x1 to its channels), then, on the window's 6 x 6 cells
of STRIDE_PX, two unpadded 3x3 convolutions (6 -> 4 -> 2 cells) and an unpadded 2x2 one (-> 1,
6x channels) that together span the window's cells, and a 1 x 1 one to the five
classes. "light" is "separable" with these three depthwise too, each followed by a pointwise
1x1: a fifth of the weights and about half the time, but it read far fewer real marks, so it
was not shipped (docs/MODEL.md). On a WINDOW_PX window it answers once; on a larger picture,
once every STRIDE_PX pixels.

Training, in rounds: the windows drawn (parcelorient.marks.data) into the run folder, each
batch turned by a random quarter and mirrored at random (the class turned along); cross-entropy,
the mark classes weighed MARK_WEIGHT. Read over whole faces, the network sees thousands of
windows per face, so a window wrongly read as a mark one time in a hundred is a false mark on
every face: after each round it reads whole drawn faces (parcelorient.marks.reader's pyramid)
and every window it took for a mark where there is none (`data.near`) joins the training set,
HARD_REPEAT times, for the next round. AdamW with a one-cycle rate per round. After the last,
the threshold from which the reader reports a mark is chosen on whole validation faces (the
lowest of THRESHOLDS at which at most MAX_FALSE_FACES of those without a mark show one) and
written into the ONNX file's metadata, where MarkNet reads it.

Training may start from the weights of an earlier run (`init`, its marks.pt) rather than from
scratch: the network then already reads marks, so its hard negatives are mined before the first
round too, and every round runs at the later rounds' rate.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from parcelorient.marks import MARK_PX, STRIDE_PX, WINDOW_PX
from parcelorient.marks.reader import TURNED
from parcelorient.train import TrainingError

INSTALL = "pip install 'parcelorient[train]' (make setup-train)"
MARK_WEIGHT = 2.0  # marks are a quarter of the windows drawn: their classes weigh this much more
HARD_REPEAT = 3  # each hard negative found is trained on this many times as often as a drawn window
HARD_SCORE = 0.3  # a window read as a mark at this score where there is none is a hard negative
HARD_PER_LEVEL = 6  # at most this many of them per level of a face
MINED_SHARE = 40  # whole faces read for them after a round: the training faces over this
MIRRORED = np.array([0, 3, 2, 1, 4])  # the class after mirroring left to right
THRESHOLDS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95)  # the scores a trained model's threshold is chosen from ...
MAX_FALSE_FACES = 0.05  # ... the lowest at which at most this share of drawn faces without a mark show one


def _torch():
    try:
        import torch
    except ImportError:
        raise TrainingError(f"training needs PyTorch: {INSTALL}") from None
    return torch


NETS = ("plain", "separable", "light")  # the networks build_network makes (module docstring)


def build_network(width: int = 16, kind: str = "separable"):
    """The window classifier (module docstring): `kind` one of NETS."""
    nn = _torch().nn
    if kind not in NETS:
        raise TrainingError(f"unknown network {kind!r}: one of {', '.join(NETS)}")

    def conv(cin: int, cout: int, k: int = 3, pad: int = 1, stride: int = 1, groups: int = 1):
        return [nn.Conv2d(cin, cout, k, padding=pad, stride=stride, groups=groups, bias=False), nn.BatchNorm2d(cout),
                nn.ReLU(inplace=True)]

    w = width
    if kind == "plain":
        body = [*conv(3, w), nn.MaxPool2d(2), *conv(w, 2 * w), nn.MaxPool2d(2), *conv(2 * w, 4 * w), nn.MaxPool2d(2)]
    else:  # a strided first 3x3, then depthwise 3x3s each followed by a pointwise 1x1
        body = [*conv(3, w, stride=2), *conv(w, w, groups=w), *conv(w, 2 * w, 1, pad=0), nn.MaxPool2d(2),
                *conv(2 * w, 2 * w, groups=2 * w), *conv(2 * w, 4 * w, 1, pad=0), nn.MaxPool2d(2)]
    def unpadded(cin: int, cout: int, k: int):  # "light": depthwise, then a pointwise 1x1
        if kind != "light":
            return conv(cin, cout, k, pad=0)
        return [*conv(cin, cin, k, pad=0, groups=cin), *conv(cin, cout, 1, pad=0)]

    # on a window: 6 x 6 cells after the body, 4 x 4 and 2 x 2 after the unpadded 3x3s, one after the 2x2
    return nn.Sequential(*body, *unpadded(4 * w, 4 * w, 3), *unpadded(4 * w, 4 * w, 3), *unpadded(4 * w, 6 * w, 2),
                         nn.Conv2d(6 * w, 5, 1))


def _draw_chunk(args: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    from parcelorient.marks.data import windows

    seed, chunk, faces = args
    return windows(np.random.default_rng([seed, chunk]), faces)


def draw(folder: Path, faces: int, seed: int, workers: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """The windows of `faces` printed faces, drawn into `folder` (kept: drawn again only when
    asked for other ones)."""
    from parcelorient.marks.data import VERSION

    folder.mkdir(parents=True, exist_ok=True)
    meta = {"faces": faces, "seed": seed, "window": WINDOW_PX, "mark": MARK_PX, "version": VERSION}
    tag = folder / "drawn.json"
    if not (tag.exists() and json.loads(tag.read_text()) == meta):
        per = 25
        jobs = [(seed, a, min(per, faces - a * per)) for a in range(-(-faces // per))]
        with mp.get_context("spawn").Pool(workers) as pool:
            parts = pool.map(_draw_chunk, jobs)
        np.save(folder / "windows.npy", np.concatenate([x for x, _ in parts]))
        np.save(folder / "classes.npy", np.concatenate([y for _, y in parts]))
        tag.write_text(json.dumps(meta))
    return np.load(folder / "windows.npy", mmap_mode="r"), np.load(folder / "classes.npy")


@dataclass(frozen=True, slots=True)
class MarkTraining:
    onnx: Path
    weights: Path
    rounds: int
    seconds: float
    figures: dict


def train_marks(out: Path, faces: int = 32000, rounds: int = 4, steps: int = 3000, batch: int = 128,
                seed: int = 0, width: int = 16, val_faces: int = 200, progress=print,
                net_kind: str = "separable", init: Path | None = None) -> MarkTraining:
    """Draw the training windows, train the network in `rounds` (hard negatives between them),
    from scratch or from the weights in `init`; export ONNX to out/marks.onnx; the figures of
    each round in out/history.json."""
    torch = _torch()
    net = build_network(width, net_kind)  # an unknown kind fails before anything is drawn
    if faces < 1 or rounds < 1 or steps < 4 or batch < 2:
        raise TrainingError("need at least one face, one round, four steps a round and a batch of two")
    if init is not None:
        _load(torch, net, init, width, net_kind)
    torch.manual_seed(seed)
    torch.set_num_threads(2)
    started = time.perf_counter()
    x, y = draw(out / "train", faces, seed)
    vx, vy = draw(out / "val", val_faces, seed + 1_000_003)
    progress(f"drew {len(y)} training windows ({int((y > 0).sum())} marks) and {len(vy)} validation ones "
             f"in {time.perf_counter() - started:.0f} s")
    hard = np.zeros((0, 3, WINDOW_PX, WINDOW_PX), np.float16)
    history: list[dict] = []
    rng = np.random.default_rng(seed)
    if init is not None:  # a network that reads marks already: its hard negatives before the first round
        hard = mine(torch, net, np.random.default_rng([seed, 12]), max(1, faces // MINED_SHARE))
        progress(f"from {init}: {len(hard)} hard negatives before the first round")
    for r in range(rounds):
        _fit(torch, net, x, y, hard, steps, batch, rng, lr=3e-3 if r == 0 and init is None else 1.5e-3)
        figures = {"round": r + 1, "hard_negatives": len(hard)} | validate(torch, net, vx, vy)
        if r == 0 and init is not None:
            figures["init"] = str(init)
        if r + 1 < rounds:
            found = mine(torch, net, np.random.default_rng([seed, 11, r]), max(1, faces // MINED_SHARE))
            hard = np.concatenate([hard, found])
            figures["hard_negatives_found"] = len(found)
        else:
            net.eval()
            scores = face_scores(_runner(torch, net), np.random.default_rng([seed, 7]), val_faces)
            threshold = choose_threshold(scores)
            figures |= {"threshold": threshold} | judged_at(scores, threshold)
        figures["elapsed_s"] = round(time.perf_counter() - started)
        history.append(figures)
        progress(json.dumps(figures))
        (out / "history.json").write_text(json.dumps(history, indent=1) + "\n")
    weights = out / "marks.pt"
    torch.save(net.state_dict(), weights)
    onnx = export(torch, net, out / "marks.onnx", threshold)
    return MarkTraining(onnx, weights, rounds, time.perf_counter() - started, history[-1])


def _load(torch, net, path: Path, width: int, kind: str) -> None:
    """The weights of an earlier run (its marks.pt) into `net`, or a TrainingError that says why not."""
    if not Path(path).is_file():
        raise TrainingError(f"--init {path}: no such file (an earlier train-marks run's marks.pt)")
    try:
        state = torch.load(str(path), map_location="cpu", weights_only=True)
        net.load_state_dict(state)
    except Exception as e:  # torch raises RuntimeError, pickle and zip errors for a foreign or damaged file
        raise TrainingError(f"--init {path} is not the weights of a {kind} network of width {width} "
                            f"(train-marks' marks.pt; --net and --width as it was trained): "
                            f"{str(e).splitlines()[0][:200]}") from None


def _fit(torch, net, x: np.ndarray, y: np.ndarray, hard: np.ndarray, steps: int, batch: int,
         rng: np.random.Generator, lr: float) -> None:
    """`steps` batches drawn from the windows and, HARD_REPEAT times as often each, the hard negatives."""
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-3)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, lr, total_steps=steps, pct_start=max(0.1, 2.0 / steps))
    weight = torch.tensor([1.0] + [MARK_WEIGHT] * 4)
    share = HARD_REPEAT * len(hard) / (len(y) + HARD_REPEAT * len(hard))
    net.train()
    for _ in range(steps):
        n_hard = int(rng.binomial(batch, share)) if len(hard) else 0
        idx = np.sort(rng.choice(len(y), batch - n_hard))
        xb = np.concatenate([x[idx], hard[rng.choice(len(hard), n_hard)] if n_hard else x[:0]]).astype(np.float32)
        yb = np.concatenate([y[idx], np.zeros(n_hard, np.int8)]).astype(np.int64)
        k = int(rng.integers(0, 4))
        xb, yb = np.rot90(xb, k, axes=(2, 3)), TURNED[k][yb]
        if rng.random() < 0.5:
            xb, yb = xb[..., ::-1], MIRRORED[yb]
        logits = net(torch.from_numpy(np.ascontiguousarray(xb))).flatten(1)
        loss = torch.nn.functional.cross_entropy(logits, torch.from_numpy(yb), weight=weight, label_smoothing=0.02)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()


def _runner(torch, net):
    def run(picture: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.from_numpy(picture)).numpy()
    return run


def mine(torch, net, rng: np.random.Generator, faces: int) -> np.ndarray:
    """The hard negatives of `faces` whole drawn faces (module docstring)."""
    from parcelorient.marks.data import face, near
    from parcelorient.marks.reader import pyramid

    net.eval()
    found: list[np.ndarray] = []
    for _ in range(faces):
        picture, marks = face(rng, int(rng.choice([160, 224, 288])))
        for lv in pyramid(picture, _runner(torch, net)):
            score = lv.score
            cells = np.argwhere(score > HARD_SCORE)
            cells = cells[np.argsort(-score[cells[:, 0], cells[:, 1]])][:HARD_PER_LEVEL]
            for i, j in cells:
                centre = np.array([STRIDE_PX * j, STRIDE_PX * i]) / lv.scale
                if not any(near(m, centre, lv.scale) for m in marks):
                    top, left = STRIDE_PX * i, STRIDE_PX * j
                    window = lv.picture[top:top + WINDOW_PX, left:left + WINDOW_PX]
                    found.append(window.transpose(2, 0, 1).astype(np.float16))
    net.train()
    return np.array(found, np.float16).reshape(-1, 3, WINDOW_PX, WINDOW_PX)


def validate(torch, net, x: np.ndarray, y: np.ndarray, threshold: float = 0.5) -> dict:
    """Per validation window: a mark's read right (scored >= threshold, the right class); a
    window without one taken for a mark."""
    net.eval()
    with torch.no_grad():
        probs = np.concatenate([torch.softmax(net(torch.from_numpy(x[a:a + 512].astype(np.float32))).flatten(1), 1)
                                .numpy() for a in range(0, len(y), 512)])
    net.train()
    found = 1.0 - probs[:, 0] >= threshold
    right = found & (1 + probs[:, 1:].argmax(axis=1) == y)
    marked = y > 0
    return {"windows_marked": int(marked.sum()), "windows_read_right": round(float(right[marked].mean()), 4),
            "windows_false": round(float(found[~marked].mean()), 4)}


def face_scores(run, rng: np.random.Generator, faces: int) -> list[tuple[float, bool | None]]:
    """Whole drawn faces read as the reader reads them (parcelorient.marks.reader.read, the
    network being `run`), from the lowest of THRESHOLDS: per face, the score of the mark read and
    whether it is right (a legible mark's place and way: data.read_right), None for a face without
    a mark; faces whose marks are all illegible are left out."""
    from parcelorient.marks.data import face, legible, read_right
    from parcelorient.marks.reader import read

    out: list[tuple[float, bool | None]] = []
    for _ in range(faces):
        picture, marks = face(rng, int(rng.choice([160, 224, 288])))
        score, cls, u, v, _ = read(picture, np.ones(picture.shape[:2], bool), run, floor=min(THRESHOLDS))
        if not marks:
            out.append((score, None))
        elif legible(marks):
            out.append((score, read_right(marks, cls, u, v)))
    return out


def judged_at(scores: list[tuple[float, bool | None]], threshold: float) -> dict:
    """Of the faces (`face_scores`) with a legible mark, the share read right from `threshold`;
    of those with none, the share with a false mark."""
    marked = [right for _, right in scores if right is not None]
    right = sum(s >= threshold and bool(ok) for s, ok in scores if ok is not None)
    unmarked = sum(ok is None for _, ok in scores)
    false = sum(s >= threshold for s, ok in scores if ok is None)
    return {"faces_marked": len(marked), "faces_read_right": round(right / max(len(marked), 1), 4),
            "faces_unmarked": unmarked, "faces_false": round(false / max(unmarked, 1), 4)}


def choose_threshold(scores: list[tuple[float, bool | None]]) -> float:
    """The lowest of THRESHOLDS at which at most MAX_FALSE_FACES of the faces without a mark show
    one (`face_scores`); the highest where none does."""
    return next((t for t in THRESHOLDS if judged_at(scores, t)["faces_false"] <= MAX_FALSE_FACES), THRESHOLDS[-1])


def read_faces(run, rng: np.random.Generator, faces: int, threshold: float | None = None) -> dict:
    """`judged_at` the reader's THRESHOLD, or `threshold` (no lower than the lowest of THRESHOLDS,
    from which `face_scores` reads), of `faces` drawn faces."""
    from parcelorient.marks.reader import THRESHOLD

    return judged_at(face_scores(run, rng, faces), THRESHOLD if threshold is None else threshold)


def export(torch, net, path: Path, threshold: float) -> Path:
    """The network as ONNX (opset 17), any input size: input "window" (1, 3, H, W) normalised
    (parcelorient.marks.reader.normalised), output "classes" (1, 5, h, w) logits; the score from
    which the reader reports a mark in its metadata (`stamp`)."""
    net.eval()
    dummy = torch.zeros(1, 3, 2 * WINDOW_PX, 2 * WINDOW_PX)
    torch.onnx.export(net, dummy, str(path), input_names=["window"], output_names=["classes"], opset_version=17,
                      dynamic_axes={"window": {2: "h", 3: "w"}, "classes": {2: "gh", 3: "gw"}}, dynamo=False)
    return stamp(path, threshold)


def stamp(path: Path, threshold: float) -> Path:
    """Write `threshold` into the ONNX file's metadata (key THRESHOLD_KEY), where MarkNet reads it."""
    import onnx

    from parcelorient.marks.reader import THRESHOLD_KEY

    model = onnx.load(str(path))
    kept = [p for p in model.metadata_props if p.key != THRESHOLD_KEY]
    del model.metadata_props[:]
    model.metadata_props.extend(kept)
    model.metadata_props.add(key=THRESHOLD_KEY, value=f"{threshold:g}")
    onnx.save(model, str(path))
    return path
