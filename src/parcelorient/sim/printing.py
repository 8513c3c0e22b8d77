"""Print as real cartons carry it: corrugated board, and one-colour flexo print on it.

A real carton's handling marks are not the crisp vector mark of parcelorient.iso780 on flat
colour. They are printed in one colour (black, red, green, blue) of low or high contrast on
fluted board with stains; the ISO 780 "this way up" symbol comes with or without its bar, in
proportions that differ between printers, alone or framed in a panel beside other handling
pictograms (keep dry, fragile, no hooks, stacking limit), often with a caption; the ink is worn
or smudged; tape or a label may cover part of it. Beside it other graphics show arrow-like
shapes that are no mark: a recycling loop, an "open here" arrow, a logo.

`printed_face` makes one such face (texture pixels, float BGR) and says where its marks are. The
simulator prints parcels with it where a scenario asks for real print (`[print] style = "real"`),
and the mark reader's training data (parcelorient.marks.data) is drawn from it; the runtime
reads marks without this module.

Angles follow parcelorient.iso780.draw_mark: `up_deg` is where the arrows point, counter-clockwise
from the texture's +u axis, image-up positive (90: to the texture's top).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.sim.textures import smooth_noise

INKS = {  # one-colour flexo inks, BGR at full strength
    "black": (28, 28, 30),
    "red": (40, 36, 186),
    "green": (66, 120, 40),
    "blue": (150, 70, 30),
    "teal": (150, 150, 60),
}
BOARDS = {  # corrugated board, BGR
    "kraft": (72, 122, 172),
    "light kraft": (120, 165, 200),
    "white": (222, 224, 226),
    "grey": (160, 162, 160),
}
LEGIBLE = 0.5  # a mark with less of its ink uncovered is not one a reader is asked to read
PICTOGRAMS = ("umbrella", "glass", "hook", "stack", "sun")
DISTRACTORS = ("recycle", "open", "logo", "text", "arrow")


@dataclass(frozen=True, slots=True)
class PrintedMark:
    """One "this way up" mark on a face: centre (u, v) and side in texture pixels, where its
    arrows point (`up_deg`), and the share of its ink left uncovered by tape or labels."""

    centre: tuple[float, float]
    side: float
    up_deg: float
    visible: float = 1.0


@dataclass(frozen=True, slots=True)
class PrintStyle:
    """What a face's print may hold. mark_px: [min, max] of a mark's side; marks: [min, max]
    marks on the face; panel: share of marks printed in a panel of pictograms; distractors:
    [min, max] arrow-like graphics that are no mark; cover: chance that tape or a label
    covers part of a mark; any_angle: marks at any angle, else square to the face's edges;
    up_deg: where every mark's arrows point (a parcel's marks all point to its top), or None:
    each its own way. Distractors turn any way."""

    mark_px: tuple[float, float] = (20.0, 150.0)
    marks: tuple[int, int] = (1, 2)
    panel: float = 0.5
    distractors: tuple[int, int] = (0, 3)
    cover: float = 0.25
    any_angle: bool = False
    up_deg: float | None = None
    inks: tuple[str, ...] = ("black", "red", "green", "blue", "teal")
    contrast: tuple[float, float] = (0.35, 1.0)
    wear: float = 0.6


def corrugated(rng: np.random.Generator, h: int, w: int, bgr: tuple[float, float, float] | None = None) -> np.ndarray:
    """Corrugated board (float32 BGR): its colour, fibre grain, the flutes showing through as
    faint parallel bands, soft blotches and a few stains."""
    if bgr is None:
        bgr = BOARDS[str(rng.choice(list(BOARDS)))]
    base = np.array(bgr, np.float32) * rng.uniform(0.85, 1.12) * rng.uniform(0.96, 1.04, 3).astype(np.float32)
    img: np.ndarray = np.empty((h, w, 3), np.float32)
    img[:] = base
    img += (rng.normal(0, rng.uniform(2.0, 7.0), (h, w)).astype(np.float32)
            + smooth_noise(rng, h, w, max(8.0, min(h, w) / rng.uniform(3, 8))) * rng.uniform(3, 10))[..., None]
    period = rng.uniform(4.0, 9.0)
    along = np.arange(h if rng.random() < 0.5 else w, dtype=np.float32)
    flutes = np.sin(along * (2 * np.pi / period)) * rng.uniform(0.5, 3.5)
    img += flutes[:, None, None] if len(along) == h else flutes[None, :, None]
    for _ in range(int(rng.integers(0, 4))):  # water or grease stains: darker, soft-edged blots
        mask: np.ndarray = np.zeros((h, w), np.float32)
        axes = (int(rng.uniform(0.03, 0.2) * w) + 2, int(rng.uniform(0.03, 0.2) * h) + 2)
        cv2.ellipse(mask, (int(rng.integers(0, w)), int(rng.integers(0, h))), axes, float(rng.uniform(0, 180)),
                    0, 360, 1.0, -1)
        mask = cv2.GaussianBlur(mask, (0, 0), max(1.0, min(axes) / 3))
        img *= (1.0 - rng.uniform(0.08, 0.25) * mask)[..., None]
    return img


def _poly(draw: np.ndarray, pts: np.ndarray) -> None:
    cv2.fillPoly(draw, [np.round(pts * 16).astype(np.int32)], 1.0, cv2.LINE_AA, shift=4)


def _line(draw: np.ndarray, ends: np.ndarray, width: float) -> None:
    """A stroke between the two points `ends` (2 x 2)."""
    (u0, v0), (u1, v1) = np.round(np.asarray(ends) * 16).astype(int)
    cv2.line(draw, (int(u0), int(v0)), (int(u1), int(v1)), 1.0, max(1, round(width)), cv2.LINE_AA, shift=4)


class _Frame:
    """A symbol's own frame: x right, y up, in units of the symbol's side, centred; mapped into
    the texture at `centre`, `side` pixels, turned so that the symbol's +y points `up_deg`."""

    def __init__(self, centre: tuple[float, float], side: float, up_deg: float) -> None:
        a = math.radians(up_deg - 90.0)
        self.c, self.s = np.asarray(centre, np.float64), float(side)
        self.rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])

    def __call__(self, xy) -> np.ndarray:
        p = np.asarray(xy, np.float64).reshape(-1, 2) @ self.rot.T * self.s
        return np.column_stack([self.c[0] + p[:, 0], self.c[1] - p[:, 1]])


def this_way_up(draw: np.ndarray, f: _Frame, rng: np.random.Generator, bar: bool) -> None:
    """The ISO 780 symbol in one printer's proportions: two arrows side by side, with or without
    the bar under their tails (iso780's geometry varied: shafts, heads and spacing)."""
    shaft, head_w, head_l = rng.uniform(0.08, 0.16), rng.uniform(0.24, 0.38), rng.uniform(0.2, 0.34)
    gap = rng.uniform(max(0.3, head_w + 0.02), 0.5)
    tail, tip = (-0.22 if bar else -0.4), 0.4
    neck = tip - head_l
    for cx in (-gap / 2, gap / 2):
        hw, hh = shaft / 2, head_w / 2
        _poly(draw, f([[cx - hw, tail], [cx + hw, tail], [cx + hw, neck], [cx + hh, neck], [cx, tip],
                       [cx - hh, neck], [cx - hw, neck]]))
    if bar:
        bw, bh = rng.uniform(0.36, 0.46), rng.uniform(0.07, 0.12)
        y0 = tail - rng.uniform(0.05, 0.1)
        _poly(draw, f([[-bw, y0 - bh], [bw, y0 - bh], [bw, y0], [-bw, y0]]))


def pictogram(draw: np.ndarray, f: _Frame, kind: str, rng: np.random.Generator) -> None:
    """One of ISO 780's other handling pictograms, in the symbol's unit square."""
    stroke = f.s * rng.uniform(0.05, 0.09)
    if kind == "umbrella":  # keep dry: a canopy on a hooked handle, rain drops above
        arc = [[0.38 * math.cos(t), 0.05 + 0.3 * math.sin(t)] for t in np.linspace(0, math.pi, 16)]
        _poly(draw, f(arc + [[0.38, 0.05]]))
        _line(draw, f([[0, 0.05], [0, -0.3]]), stroke)
        _line(draw, f([[0, -0.3], [-0.1, -0.36]]), stroke)
        for x in (-0.2, 0.0, 0.2):
            _line(draw, f([[x, 0.42], [x - 0.03, 0.36]]), stroke * 0.7)
    elif kind == "glass":  # fragile: a wine glass
        _poly(draw, f([[-0.22, 0.4], [0.22, 0.4], [0.16, 0.05], [0.04, -0.02], [-0.04, -0.02], [-0.16, 0.05]]))
        _line(draw, f([[0, -0.02], [0, -0.32]]), stroke)
        _poly(draw, f([[-0.18, -0.32], [0.18, -0.32], [0.18, -0.4], [-0.18, -0.4]]))
    elif kind == "hook":  # no hooks: a hook, crossed out
        turn = np.linspace(math.pi, 2.4 * math.pi, 14)
        pts = f([[0.05 + 0.16 * math.cos(t), -0.1 + 0.16 * math.sin(t)] for t in turn])
        for p0, p1 in zip(pts[:-1], pts[1:], strict=True):
            _line(draw, np.array([p0, p1]), stroke)
        _line(draw, f([[0.05 + 0.16 * math.cos(2.4 * math.pi), -0.1], [0.2, 0.38]]), stroke)
        _line(draw, f([[-0.38, 0.38], [0.38, -0.38]]), stroke)
        _line(draw, f([[-0.38, -0.38], [0.38, 0.38]]), stroke)
    elif kind == "stack":  # stacking limit: boxes under a weight
        for y in (-0.38, -0.14):
            _poly(draw, f([[-0.3, y], [0.3, y], [0.3, y + 0.2], [-0.3, y + 0.2]]))
        _poly(draw, f([[-0.25, 0.1], [0.25, 0.1], [0.15, 0.4], [-0.15, 0.4]]))
        _line(draw, f([[0, 0.1], [0, 0.0]]), stroke)
    else:  # "sun", keep away from heat: a disc with rays, over a small house
        c = f([[0, 0.12]])[0]
        cv2.circle(draw, (round(c[0]), round(c[1])), max(1, round(0.12 * f.s)), 1.0, -1, cv2.LINE_AA)
        for t in np.linspace(0, 2 * math.pi, 10, endpoint=False):
            _line(draw, f([[0.18 * math.cos(t), 0.12 + 0.18 * math.sin(t)],
                            [0.34 * math.cos(t), 0.12 + 0.3 * math.sin(t)]]), stroke * 0.6)
        _poly(draw, f([[-0.2, -0.4], [0.2, -0.4], [0.2, -0.2], [0.0, -0.1], [-0.2, -0.2]]))


def distractor(draw: np.ndarray, f: _Frame, kind: str, rng: np.random.Generator) -> None:
    """A graphic with arrow-like shapes that is no "this way up" mark."""
    stroke = f.s * rng.uniform(0.05, 0.1)
    if kind == "recycle":  # three arrows chasing round a triangle
        corners = [[0.4 * math.cos(t), 0.4 * math.sin(t)] for t in np.radians([90, 210, 330])]
        for k in range(3):
            a, b = np.asarray(corners[k]), np.asarray(corners[(k + 1) % 3])
            p0, p1 = a + 0.15 * (b - a), a + 0.7 * (b - a)
            _line(draw, f([p0, p1]), stroke)
            d = (b - a) / np.linalg.norm(b - a)
            n = np.array([-d[1], d[0]])
            _poly(draw, f([p1 + 0.18 * d, p1 + 0.1 * n, p1 - 0.1 * n]))
    elif kind == "open":  # "open here": one arrow, usually with a line of text
        _line(draw, f([[-0.4, 0], [0.2, 0]]), stroke)
        _poly(draw, f([[0.42, 0], [0.18, 0.14], [0.18, -0.14]]))
        _text_block(draw, f, rng, -0.35, 0.35, -0.32, 1)
    elif kind == "logo":  # a ring with letters, or a circled triangle
        c = f([[0, 0]])[0]
        cv2.circle(draw, (round(c[0]), round(c[1])), max(2, round(0.4 * f.s)), 1.0, max(1, round(stroke)), cv2.LINE_AA)
        if rng.random() < 0.5:
            _poly(draw, f([[0, 0.28], [0.25, -0.18], [-0.25, -0.18]]))
        else:
            _text_block(draw, f, rng, -0.25, 0.25, 0.0, 1)
    elif kind == "text":
        _text_block(draw, f, rng, -0.5, 0.5, 0.3, int(rng.integers(2, 5)))
    else:  # "arrow": one plain arrow, as on a "this side" or a conveyor direction print
        _poly(draw, f([[-0.06, -0.4], [0.06, -0.4], [0.06, 0.1], [0.18, 0.1], [0, 0.4], [-0.18, 0.1], [-0.06, 0.1]]))


def _text_block(draw: np.ndarray, f: _Frame, rng: np.random.Generator, x0: float, x1: float, y: float,
                lines: int) -> None:
    """Lines of print like small text: runs of short strokes (no font needed)."""
    for k in range(lines):
        x = x0
        while x < x1:
            n = rng.uniform(0.03, 0.12)
            _poly(draw, f([[x, y - 0.12 * k], [x + n, y - 0.12 * k], [x + n, y - 0.12 * k - 0.07],
                           [x, y - 0.12 * k - 0.07]]))
            x += n + rng.uniform(0.02, 0.05)


def panel(draw: np.ndarray, centre: tuple[float, float], cell: float, up_deg: float, rng: np.random.Generator,
          with_mark: bool, bar: bool, n: int, captions: bool) -> tuple[float, float] | None:
    """A framed row of `n` pictogram cells (2 to 5, a caption under each with `captions`), the
    mark first when `with_mark`; returns the mark's centre, or None."""
    kinds = list(rng.choice(PICTOGRAMS, n - with_mark, replace=False))
    f = _Frame(centre, cell, up_deg)
    stroke = max(1.0, cell * rng.uniform(0.025, 0.05))
    height = 1.25 if captions else 1.0
    mark_at = None
    for k in range(n):
        x = (k - (n - 1) / 2) * 1.04
        box = f([[x - 0.5, -height / 2], [x + 0.5, -height / 2], [x + 0.5, height / 2], [x - 0.5, height / 2]])
        for a, b in zip(box, np.roll(box, -1, axis=0), strict=True):
            _line(draw, np.array([a, b]), stroke)
        cy = (height - 1.0) / 2
        inner = _Frame(tuple(f([[x, cy]])[0]), cell * 0.82, up_deg)
        if with_mark and k == 0:
            this_way_up(draw, inner, rng, bar)
            mark_at = tuple(float(v) for v in f([[x, cy]])[0])
        else:
            pictogram(draw, inner, kinds.pop(), rng)
        if captions:
            _text_block(draw, f, rng, x - 0.3, x + 0.3, -height / 2 + 0.17, 1)
    return mark_at  # type: ignore[return-value]


def _wear(alpha: np.ndarray, rng: np.random.Generator, chance: float) -> np.ndarray:
    """Worn and smudged ink, each with `chance`: patches rubbed off, pin-holes where the flutes'
    valleys took no ink, the whole a little spread."""
    h, w = alpha.shape
    if rng.random() < chance:
        rub = smooth_noise(rng, h, w, rng.uniform(4.0, 20.0))
        alpha = alpha * np.clip(1.0 - rng.uniform(0.0, 0.8) * np.clip(rub, 0, None), 0, 1)
    if rng.random() < chance:
        alpha = alpha * (rng.random((h, w)) > rng.uniform(0.0, 0.25))
    if rng.random() < chance:
        alpha = cv2.GaussianBlur(alpha, (0, 0), rng.uniform(0.5, 2.0))
        alpha = np.clip(alpha * rng.uniform(1.0, 1.5), 0, 1)
    return alpha


def _cover(img: np.ndarray, rng: np.random.Generator, centre: tuple[float, float], side: float) -> np.ndarray:
    """Tape or a label over part of a mark; returns the covered area (1: hidden)."""
    h, w = img.shape[:2]
    hidden = np.zeros((h, w), np.float32)
    if rng.random() < 0.6:  # a band of packing tape, clear or brown, at any angle
        a = rng.uniform(0, math.pi)
        d = np.array([math.cos(a), math.sin(a)])
        c = np.asarray(centre) + rng.uniform(-0.5, 0.5, 2) * side
        half = rng.uniform(0.2, 0.6) * side
        n = np.array([-d[1], d[0]]) * half
        far = d * (h + w)
        band = np.array([c - far - n, c + far - n, c + far + n, c - far + n])
        cv2.fillConvexPoly(hidden, np.round(band).astype(np.int32), 1.0, cv2.LINE_AA)
        clear = rng.random() < 0.5
        colour = np.array((236, 236, 232) if clear else (60, 118, 178), np.float32)
        strength = rng.uniform(0.15, 0.35) if clear else rng.uniform(0.5, 0.75)
        img += (colour - img) * (hidden * strength)[..., None]
        if clear:  # clear tape glints in streaks
            glint = np.clip(smooth_noise(rng, h, w, side / 4), 0, None) * hidden
            img += glint[..., None] * rng.uniform(10, 40)
        return hidden * (0.5 if clear else 0.8)
    lw, lh = rng.uniform(0.4, 1.2, 2) * side
    c = np.asarray(centre) + rng.uniform(-0.7, 0.7, 2) * side
    box = cv2.boxPoints(((float(c[0]), float(c[1])), (float(lw), float(lh)), float(rng.uniform(-10, 10))))
    cv2.fillConvexPoly(hidden, np.round(box).astype(np.int32), 1.0, cv2.LINE_AA)
    img += (np.array((244, 246, 246), np.float32) - img) * hidden[..., None]
    return hidden


def printed_face(rng: np.random.Generator, h: int, w: int, style: PrintStyle = PrintStyle(),
                 board: np.ndarray | None = None) -> tuple[np.ndarray, list[PrintedMark]]:
    """A face of `h` x `w` texture pixels printed in one colour: board (or `board`, float BGR),
    its marks and arrow-like graphics, worn; tape or labels over some marks. Returns the
    texture (float32 BGR) and its marks."""
    img = corrugated(rng, h, w) if board is None else board.astype(np.float32).copy()
    paper = img.reshape(-1, 3).mean(axis=0)
    ink_name = str(rng.choice(list(style.inks)))
    ink = np.array(INKS[ink_name], np.float32)
    if np.abs(paper - ink).sum() < 120:  # dark board: light ink, as white print on black boxes
        ink = np.array((230, 232, 232), np.float32)
    alpha = np.zeros((h, w), np.float32)
    taken: list[tuple[float, float, float]] = []
    marks: list[tuple[tuple[float, float], float, float]] = []
    short = min(h, w)

    def place(side: float, aspect: float) -> tuple[float, float] | None:
        """Somewhere for a graphic `side` tall and `aspect` times as wide, at any turn, wholly on
        the face and clear of the others; None where there is no such place."""
        reach = 0.5 * side * math.hypot(1.0, aspect)
        if 2 * reach >= short:
            return None
        for _ in range(20):
            u, v = rng.uniform(reach, w - reach), rng.uniform(reach, h - reach)
            if all(math.hypot(u - a, v - b) > 0.9 * (reach + r) for a, b, r in taken):
                taken.append((u, v, reach))
                return u, v
        return None

    def side_px() -> float:
        lo, hi = style.mark_px
        return min(float(np.exp(rng.uniform(math.log(lo), math.log(max(lo, hi))))), 0.45 * short)

    def angle() -> float:
        return float(rng.uniform(0, 360)) if style.any_angle else float(rng.choice([0.0, 90.0, 180.0, 270.0]))

    for _ in range(int(rng.integers(style.marks[0], style.marks[1] + 1))):
        side = side_px()
        if side < 8:
            continue
        up, bar = (angle() + 90.0 if style.up_deg is None else style.up_deg), rng.random() < 0.6
        if rng.random() < style.panel:
            cell, n, captions = side / 0.82, int(rng.integers(2, 6)), rng.random() < 0.5
            where = place(cell * (1.25 if captions else 1.0), 1.04 * n)
            if where is not None:
                at = panel(alpha, where, cell, up, rng, True, bar, n, captions)
                if at is not None:
                    marks.append((at, side, up % 360.0))
            continue
        where = place(side, 1.0)
        if where is not None:
            this_way_up(alpha, _Frame(where, side, up), rng, bar)
            marks.append((where, side, up % 360.0))
    for _ in range(int(rng.integers(style.distractors[0], style.distractors[1] + 1))):
        side = side_px()
        kind = str(rng.choice(DISTRACTORS + ("panel",)))
        n = int(rng.integers(2, 5))
        where = place(side, 1.04 * n if kind == "panel" else 1.0)
        if where is None or side < 8:
            continue
        if kind == "panel":
            panel(alpha, where, side, angle() + 90.0, rng, False, False, n, rng.random() < 0.5)
        else:
            distractor(alpha, _Frame(where, side, angle() + 90.0), kind, rng)
    inked = alpha.copy()
    alpha = _wear(np.clip(alpha, 0, 1), rng, style.wear)
    contrast = rng.uniform(*style.contrast)
    img += (ink - img) * (alpha * contrast)[..., None]
    hidden = np.zeros((h, w), np.float32)
    for (u, v), side, _ in marks:
        if rng.random() < style.cover:
            hidden = np.maximum(hidden, _cover(img, rng, (u, v), side))
    out = []
    for (u, v), side, up in marks:
        r = int(side / 2)
        y0, y1, x0, x1 = max(0, int(v) - r), min(h, int(v) + r + 1), max(0, int(u) - r), min(w, int(u) + r + 1)
        ink_area = float(inked[y0:y1, x0:x1].sum())
        seen = float((inked[y0:y1, x0:x1] * (1 - hidden[y0:y1, x0:x1])).sum())
        out.append(PrintedMark((u, v), side, up, round(seen / ink_area, 3) if ink_area > 0 else 0.0))
    return img, out


