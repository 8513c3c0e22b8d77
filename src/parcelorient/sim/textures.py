"""Procedural textures: belt, cardboard faces, tape, shipping labels, clutter.

All are made from a seeded numpy Generator, so a scenario renders the same every time, and none
needs a file, a font or a download (labels use OpenCV's built-in Hershey fonts).
"""

from __future__ import annotations

import cv2
import numpy as np

from parcelorient.iso780 import draw_mark

BASE_BGR = {
    "kraft": (72, 122, 172),  # "bourbon" brown corrugated board
    "white": (222, 224, 226),
    "black": (38, 38, 40),
    "blue": (150, 92, 38),
    "printed": (205, 210, 214),
}
MARK_INK = {"black": (232, 232, 232)}  # white ink on black boxes; black ink everywhere else
DEFAULT_INK = (22, 22, 24)


def smooth_noise(rng: np.random.Generator, h: int, w: int, scale_px: float, channels: int = 1) -> np.ndarray:
    """Zero-mean, unit-ish noise with features about `scale_px` across (float32, HxW or HxWxC)."""
    sh, sw = max(2, int(h / scale_px) + 2), max(2, int(w / scale_px) + 2)
    small = rng.standard_normal((sh, sw, channels)).astype(np.float32)
    big = cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    return big if channels > 1 else big.reshape(h, w)


def _clip(img: np.ndarray) -> np.ndarray:
    return np.clip(img, 0, 255).astype(np.uint8)


def belt_texture(rng: np.random.Generator, width_px: int, length_px: int, mm_per_px: float,
                 clutter: str) -> np.ndarray:
    """A grey/silver belt strip (rows across the belt, columns along it) with grain, longitudinal
    wear streaks, splice seams and, for clutter "medium"/"hard", stains, stickers and loose paper."""
    h, w = width_px, length_px
    base = np.array([142, 144, 148], np.float32)
    img = np.empty((h, w, 3), np.float32)
    img[:] = base
    grain = rng.normal(0, 7.0, (h, w)).astype(np.float32)
    streaks: np.ndarray = np.repeat(rng.normal(0, 6.0, (h, 1)).astype(np.float32), w, axis=1)
    streaks = cv2.GaussianBlur(streaks, (0, 0), 1.2)
    wear = smooth_noise(rng, h, w, 120.0 / mm_per_px) * 9.0
    img += (grain + streaks + wear)[..., None]
    seam_every = int(1800 / mm_per_px)
    for x in range(int(rng.integers(200, 600)), w, seam_every):
        cv2.line(img, (x, 0), (x + int(rng.integers(-8, 8)), h - 1), (92, 94, 98), max(2, int(4 / mm_per_px)))
        cv2.line(img, (x + 4, 0), (x + 4, h - 1), (160, 162, 166), 1)
    n = {"clean": 0, "medium": 14, "hard": 40}[clutter]
    for _ in range(n):
        _belt_decal(img, rng, mm_per_px, clutter)
    return _clip(img)


def _belt_decal(img: np.ndarray, rng: np.random.Generator, mm_per_px: float, clutter: str) -> None:
    h, w = img.shape[:2]
    cx, cy = int(rng.integers(0, w)), int(rng.integers(0, h))
    kind = rng.choice(["stain", "sticker", "paper"] if clutter == "hard" else ["stain", "sticker"])
    if kind == "stain":
        axes = (int(rng.uniform(15, 70) / mm_per_px), int(rng.uniform(10, 40) / mm_per_px))
        overlay = img.copy()
        cv2.ellipse(overlay, (cx, cy), axes, float(rng.uniform(0, 180)), 0, 360,
                    tuple(float(c) for c in rng.uniform(40, 90, 3)), -1, cv2.LINE_AA)
        cv2.addWeighted(overlay, 0.45, img, 0.55, 0, dst=img)
    elif kind == "sticker":
        colour = tuple(float(c) for c in rng.choice([[40, 40, 220], [40, 200, 240], [60, 180, 60], [230, 230, 230]]))
        s = rng.uniform(20, 60) / mm_per_px
        box = cv2.boxPoints(((cx, cy), (s, s * rng.uniform(0.5, 1.0)), float(rng.uniform(0, 90))))
        cv2.fillConvexPoly(img, box.astype(np.int32), colour, cv2.LINE_AA)
    else:  # loose paper: a sheet lying flat on the belt
        s = rng.uniform(120, 260) / mm_per_px
        box = cv2.boxPoints(((cx, cy), (s, s * 1.41), float(rng.uniform(0, 180))))
        cv2.fillConvexPoly(img, box.astype(np.int32), (236, 238, 240), cv2.LINE_AA)
        for k in range(4):
            a, b = box[k], box[(k + 1) % 4]
            cv2.line(img, tuple(a.astype(int)), tuple(b.astype(int)), (200, 200, 205), 1, cv2.LINE_AA)


def flat_texture(rng: np.random.Generator, h: int, w: int, bgr, grain: float = 6.0, blotch: float = 8.0) -> np.ndarray:
    """A plain surface (floor, wall, metal) with grain and soft blotches."""
    img = np.empty((h, w, 3), np.float32)
    img[:] = np.array(bgr, np.float32)
    img += (rng.normal(0, grain, (h, w)).astype(np.float32)
            + smooth_noise(rng, h, w, max(h, w) / 6) * blotch)[..., None]
    return _clip(img)


def cardboard(rng: np.random.Generator, h: int, w: int, colour: str) -> np.ndarray:
    """A face of a carton: the colour's base, fibre grain, soft blotches, faint flute lines and
    slightly darker edges (real carton edges are worn and catch less light)."""
    base = np.array(BASE_BGR[colour], np.float32) * rng.uniform(0.93, 1.07)
    img = np.empty((h, w, 3), np.float32)
    img[:] = base
    strength = 0.45 if colour == "black" else 1.0
    img += (rng.normal(0, 5.0 * strength, (h, w)).astype(np.float32)
            + smooth_noise(rng, h, w, max(8.0, min(h, w) / 5)) * 7.0 * strength)[..., None]
    if colour == "kraft":
        flutes = (np.sin(np.arange(h, dtype=np.float32) * (2 * np.pi / 7.0)) * 2.0)[:, None, None]
        img += flutes
    if colour == "printed":
        _print_graphics(img, rng)
    edge = max(2, min(h, w) // 60)
    img[:edge] *= 0.86
    img[-edge:] *= 0.86
    img[:, :edge] *= 0.86
    img[:, -edge:] *= 0.86
    return _clip(img)


def _print_graphics(img: np.ndarray, rng: np.random.Generator) -> None:
    h, w = img.shape[:2]
    palette = [(40, 40, 200), (200, 120, 30), (40, 170, 60), (30, 190, 230), (150, 40, 150)]
    for _ in range(int(rng.integers(2, 6))):
        colour = palette[int(rng.integers(len(palette)))]
        if rng.random() < 0.5:
            p0 = (int(rng.integers(0, w)), int(rng.integers(0, h)))
            p1 = (int(p0[0] + rng.integers(w // 8, w // 2)), int(p0[1] + rng.integers(h // 10, h // 3)))
            cv2.rectangle(img, p0, p1, colour, -1, cv2.LINE_AA)
        else:
            cv2.circle(img, (int(rng.integers(0, w)), int(rng.integers(0, h))),
                       int(rng.integers(min(h, w) // 10, min(h, w) // 3 + 2)), colour, -1, cv2.LINE_AA)


def add_tape(img: np.ndarray, rng: np.random.Generator, px_per_mm: float, along_rows: bool = False) -> None:
    """Packing tape across the face's middle (along its columns, or its rows): brown or clear."""
    h, w = img.shape[:2]
    width = int(48 * px_per_mm)
    overlay = img.copy()
    brown = rng.random() < 0.6
    colour = (60, 118, 178) if brown else (236, 236, 232)
    if along_rows:
        c = w // 2
        cv2.rectangle(overlay, (c - width // 2, 0), (c + width // 2, h), colour, -1)
    else:
        c = h // 2
        cv2.rectangle(overlay, (0, c - width // 2), (w, c + width // 2), colour, -1)
    cv2.addWeighted(overlay, 0.55 if brown else 0.22, img, 0.45 if brown else 0.78, 0, dst=img)


def add_label(img: np.ndarray, rng: np.random.Generator, px_per_mm: float) -> None:
    """A shipping label: white, a barcode, lines of text and a thick rule."""
    h, w = img.shape[:2]
    lw, lh = int(100 * px_per_mm), int(150 * px_per_mm)
    if lw >= w * 0.8 or lh >= h * 0.8:
        lw, lh = int(w * 0.45), int(h * 0.5)
    if lw < 20 or lh < 20:
        return
    x0, y0 = int(rng.integers(0, max(1, w - lw))), int(rng.integers(0, max(1, h - lh)))
    cv2.rectangle(img, (x0, y0), (x0 + lw, y0 + lh), (244, 246, 246), -1)
    bx, by, bh = x0 + lw // 10, y0 + int(lh * 0.62), int(lh * 0.25)
    x = bx
    while x < x0 + lw * 0.9:
        bar = int(rng.integers(1, 4))
        if rng.random() < 0.55:
            cv2.rectangle(img, (x, by), (x + bar, by + bh), (25, 25, 25), -1)
        x += bar + int(rng.integers(1, 3))
    scale = max(0.25, lh / 400)
    for k in range(4):
        text = "".join(rng.choice(list("ABCDEFGHJKLMNPRSTUVWXYZ0123456789 "), int(rng.integers(6, 14))))
        cv2.putText(img, text, (x0 + lw // 12, y0 + int(lh * (0.12 + 0.11 * k))), cv2.FONT_HERSHEY_SIMPLEX,
                    scale, (30, 30, 30), 1, cv2.LINE_AA)
    cv2.line(img, (x0 + 4, y0 + int(lh * 0.55)), (x0 + lw - 4, y0 + int(lh * 0.55)), (30, 30, 30), max(1, lh // 60))


def add_mark(img: np.ndarray, px_per_mm: float, colour: str, rng: np.random.Generator) -> tuple[float, float, float]:
    """Print the ISO 780 mark near the face's upper left corner, arrows towards the texture's top.

    Its side is 20 to 42% of the face's shorter side, at most 130 mm (ISO 780 symbols are printed
    100 to 200 mm tall on large boxes, a third of a small box's side on small ones).
    Returns the mark's centre (column, row) and its side, in texture pixels.
    """
    h, w = img.shape[:2]
    side = min(rng.uniform(0.2, 0.42) * min(h, w), 0.38 * w, 130 * px_per_mm)
    cu = side * 0.5 + max(0.06 * w, 12 * px_per_mm)
    cv = side * 0.5 + max(0.08 * h, 12 * px_per_mm)
    cu += rng.uniform(0, max(0.0, 0.5 * w - cu - side / 2))
    ink = MARK_INK.get(colour, DEFAULT_INK)
    if colour in ("white", "printed") and rng.random() < 0.2:
        ink = (30, 30, 200)  # red ink is common too
    draw_mark(img, (cu, cv), side, 90.0, ink)
    return cu, cv, side
