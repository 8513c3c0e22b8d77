"""The mark reader's training data: printed faces (parcelorient.sim.printing) as a camera sees them.

A training window (parcelorient.marks) is cut from a printed face around a point, at a scale
that brings a mark there to about MARK_PX (drawn from 0.74x to 1.35x of it), turned by a few
degrees and sheared a little; then what cameras do to it, each drawn at random: lens blur,
motion blur along any line (the belt at 2 to 3 m/s with a long exposure), a low-resolution copy
scaled back up, gain and gamma (dim light, auto-exposure), a colour cast, a light gradient,
sensor noise and JPEG; then normalised as the reader normalises (its context, twice the window,
goes along so the local normalisation sees what it sees at run time). Its class: a legible mark
(MIN_VISIBLE of its ink seen) at the centre and where its arrows point, within TURN_LIMIT_DEG of
a quarter; or no mark: a random place, or beside a mark (a part of it in the window, the panel's
other pictograms, the arrow-like graphics that are no mark). Places near a mark that is covered,
or at a scale the reader's pyramid would not read it at, are not drawn.

Whole faces (`face`), as the reader gets them, are drawn for the hard negatives and the
validation: scaled onto a square canvas, the rest of it filled with the face's own median colour
or with whatever lies beside a parcel (belt, another carton), perhaps seen obliquely.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from parcelorient.marks import MARK_PX, SIZE_SPREAD, SMALLEST_PX, WINDOW_PX
from parcelorient.marks.reader import VECTORS, normalised
from parcelorient.sim.printing import LEGIBLE, PrintedMark, PrintStyle, corrugated, printed_face
from parcelorient.sim.textures import flat_texture

VERSION = 4  # of what `windows` draws: a drawn set of another version is drawn again
MIN_VISIBLE = LEGIBLE  # marks with less of their ink uncovered are not asked for
TURN_LIMIT_DEG = 30.0  # a mark turned further from a quarter is not one of the four classes


def _homography(rng: np.random.Generator, w: float, h: float, strength: float) -> np.ndarray:
    """A random perspective turn of a w x h image: each corner moved by up to `strength` of the size."""
    src = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32)
    dst = src + rng.uniform(-strength, strength, (4, 2)).astype(np.float32) * np.array([w, h], np.float32)
    return cv2.getPerspectiveTransform(src, dst)


def _map_mark(m: PrintedMark, matrix: np.ndarray) -> PrintedMark:
    """A mark moved by a 3x3 map: its centre, the way its arrows point and its size where it lands."""
    a = math.radians(m.up_deg)
    u, v = m.centre
    step = 0.25 * m.side
    pts = np.array([[u, v], [u + step * math.cos(a), v - step * math.sin(a)], [u + step, v], [u, v + step]],
                   np.float32)
    out = cv2.perspectiveTransform(pts[None], matrix)[0]
    du, dv = out[1] - out[0]
    (au, av), (bu, bv) = out[2] - out[0], out[3] - out[0]
    area = abs(float(au * bv - av * bu)) / (step * step)
    return PrintedMark((float(out[0, 0]), float(out[0, 1])), m.side * math.sqrt(area),
                       math.degrees(math.atan2(-dv, du)) % 360.0, m.visible)


def _surround(rng: np.random.Generator, c: int, face: np.ndarray) -> np.ndarray:
    """What the canvas shows around the face: its median colour (as the reader fills it), a belt
    or another carton."""
    pick = rng.random()
    if pick < 0.5:
        out = np.empty((c, c, 3), np.float32)
        out[:] = np.median(face.reshape(-1, 3), axis=0)
        return out
    if pick < 0.75:
        grey = float(rng.uniform(60, 170))
        return flat_texture(rng, c, c, (grey, grey, grey + rng.uniform(-6, 6)), 6.0, 8.0).astype(np.float32)
    return corrugated(rng, c, c)


def _camera(rng: np.random.Generator, img: np.ndarray) -> np.ndarray:
    """What a camera does to a picture (module docstring), on float BGR; returns uint8."""
    c = img.shape[0]
    if rng.random() < 0.7:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.6))
    if rng.random() < 0.4:  # motion blur: a line kernel at any angle
        n = int(rng.integers(3, 14))
        kernel = np.zeros((n, n), np.float32)
        a = rng.uniform(0, math.pi)
        r = (n - 1) / 2
        cv2.line(kernel, (round(r - r * math.cos(a)), round(r - r * math.sin(a))),
                 (round(r + r * math.cos(a)), round(r + r * math.sin(a))), 1.0, 1, cv2.LINE_AA)
        img = cv2.filter2D(img, -1, kernel / kernel.sum())
    if rng.random() < 0.3:
        k = rng.uniform(1.5, 3.0)
        small = cv2.resize(img, (max(8, int(c / k)), max(8, int(c / k))), interpolation=cv2.INTER_AREA)
        img = cv2.resize(small, (c, c), interpolation=cv2.INTER_LINEAR)
    gain = rng.uniform(0.35, 1.3)
    cast = rng.uniform(0.88, 1.12, 3).astype(np.float32)
    img = 255.0 * np.power(np.clip(img / 255.0, 0, 1), rng.uniform(0.7, 1.4)) * gain * cast
    img = img + smooth_light(rng, c) * rng.uniform(0, 40)
    img = img + rng.normal(0, rng.uniform(0.5, 9.0), img.shape).astype(np.float32)
    out: np.ndarray = np.clip(img, 0, 255).astype(np.uint8)
    if rng.random() < 0.5:
        ok, jpg = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(25, 95))])
        decoded = cv2.imdecode(jpg, cv2.IMREAD_COLOR) if ok else None
        out = out if decoded is None else decoded
    return out


def smooth_light(rng: np.random.Generator, c: int) -> np.ndarray:
    """A light gradient across the canvas (shading, a shadow's edge), zero-mean-ish, (c, c, 1)."""
    a = rng.uniform(0, 2 * math.pi)
    ramp = (np.cos(a) * np.arange(c)[None, :] + np.sin(a) * np.arange(c)[:, None]) / c - 0.5
    return ramp.astype(np.float32)[..., None]


def face(rng: np.random.Generator, canvas: int) -> tuple[np.ndarray, tuple[PrintedMark, ...]]:
    """One whole face on a `canvas` x `canvas` picture (uint8 BGR) and its marks in canvas pixels
    (module docstring)."""
    aspect = float(np.exp(rng.uniform(-0.9, 0.9)))
    long_px = int(rng.uniform(160, 520))
    th, tw = (long_px, max(40, int(long_px / aspect))) if aspect > 1 else (max(40, int(long_px * aspect)), long_px)
    scale = canvas * rng.uniform(0.6, 1.4) / max(th, tw)  # over 1: the canvas shows part of the face
    short = min(th, tw)  # marks from SMALLEST_PX on the canvas (or 6% of the face's shorter side) to 45%
    style = PrintStyle(mark_px=(max(0.9 * SMALLEST_PX / scale, 0.06 * short), 0.45 * short), marks=(0, 2),
                       panel=0.45, distractors=(0, 3), cover=0.25)
    texture, marks = printed_face(rng, th, tw, style)
    fw, fh = tw * scale, th * scale
    x0 = rng.uniform(min(0.0, canvas - fw), max(0.0, canvas - fw))
    y0 = rng.uniform(min(0.0, canvas - fh), max(0.0, canvas - fh))
    warp = np.array([[scale, 0, x0], [0, scale, y0], [0, 0, 1]], np.float64)  # texture -> canvas
    if rng.random() < 0.6:  # seen obliquely
        warp = _homography(rng, canvas, canvas, 0.06) @ warp
    img = _surround(rng, canvas, texture)
    inside = cv2.warpPerspective(np.ones((th, tw), np.float32), warp, (canvas, canvas), flags=cv2.INTER_AREA)
    sheet = cv2.warpPerspective(texture, warp, (canvas, canvas), flags=cv2.INTER_AREA)
    img = img * (1 - inside[..., None]) + sheet * inside[..., None]
    return _camera(rng, img.astype(np.float32)), tuple(_map_mark(m, warp) for m in marks)


def _window(rng: np.random.Generator, texture: np.ndarray, centre: np.ndarray, scale: float,
            turn_deg: float) -> np.ndarray:
    """The normalised window (3, WINDOW_PX, WINDOW_PX) float16 centred on texture point `centre`,
    the texture scaled by `scale` and turned by `turn_deg` (counter-clockwise), through a camera."""
    context = 2 * WINDOW_PX
    if scale < 0.8:  # against aliasing
        texture = cv2.GaussianBlur(texture, (0, 0), 0.45 / scale)
    a = math.radians(turn_deg)
    linear = scale * np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    linear = linear @ (np.eye(2) + rng.normal(0, 0.05, (2, 2)))
    shift = np.array([context / 2, context / 2]) - linear @ centre
    m = np.hstack([linear, shift[:, None]]).astype(np.float32)
    picture = cv2.warpAffine(texture, m, (context, context), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    x = normalised(_camera(rng, picture))
    a0 = (context - WINDOW_PX) // 2
    return x[a0:a0 + WINDOW_PX, a0:a0 + WINDOW_PX].transpose(2, 0, 1).astype(np.float16)


def windows(rng: np.random.Generator, faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Training windows cut from `faces` printed faces: (N, 3, WINDOW_PX, WINDOW_PX) float16 and
    their classes (N,) int8 (parcelorient.marks.CLASSES)."""
    xs: list[np.ndarray] = []
    ys: list[int] = []
    for _ in range(faces):
        h, w = int(rng.uniform(140, 360)), int(rng.uniform(140, 360))
        style = PrintStyle(mark_px=(24, 100), marks=(0, 3), panel=0.5, distractors=(0, 4), cover=0.25,
                           any_angle=rng.random() < 0.2)
        texture, marks = printed_face(rng, h, w, style)
        places: list[tuple[np.ndarray, PrintedMark | None]] = []
        for m in marks:
            if m.visible < MIN_VISIBLE:
                continue
            places += [(np.asarray(m.centre) + rng.normal(0, 0.05 * m.side, 2), m) for _ in range(2)]
            off, b = rng.uniform(0.45, 0.9) * m.side, rng.uniform(0, 2 * math.pi)
            places.append((np.asarray(m.centre) + off * np.array([math.cos(b), math.sin(b)]), None))
        places += [(np.array([rng.uniform(0, w), rng.uniform(0, h)]), None) for _ in range(4)]
        for centre, mark in places:
            side = mark.side if mark is not None else math.exp(rng.uniform(math.log(24), math.log(100)))
            scale = MARK_PX * math.exp(rng.uniform(-SIZE_SPREAD, SIZE_SPREAD)) / side
            turn = float(rng.normal(0, 8))
            if mark is None:
                if any(near(m, centre, scale) for m in marks):
                    continue
                label = 0
            else:
                up = (mark.up_deg - turn) % 360
                quarter = round(up / 90) % 4
                if abs((up - 90 * quarter + 180) % 360 - 180) > TURN_LIMIT_DEG:
                    continue
                label = 1 + quarter
            xs.append(_window(rng, texture, centre, scale, turn))
            ys.append(label)
    return np.array(xs, np.float16).reshape(-1, 3, WINDOW_PX, WINDOW_PX), np.array(ys, np.int8)


def near(m: PrintedMark, centre: np.ndarray, scale: float) -> bool:
    """Would a window at texture point `centre`, at `scale`, be taken for mark `m`'s? (Then it is
    no negative: it is the mark, or a covered one, at a scale the pyramid reads it at.)"""
    d = math.hypot(*(np.asarray(m.centre) - centre)) * scale
    return d < max(10.0, 0.4 * m.side * scale) and 12.0 < m.side * scale < 70.0


def legible(marks: tuple[PrintedMark, ...]) -> list[PrintedMark]:
    """The marks a reader is asked to read: MIN_VISIBLE of their ink seen, SMALLEST_PX or larger."""
    return [m for m in marks if m.visible >= MIN_VISIBLE and m.side >= SMALLEST_PX]


def read_right(marks: tuple[PrintedMark, ...], cls: int, u: float, v: float) -> bool:
    """Is a mark read at (u, v) pointing class `cls` (1 to 4) one of the legible `marks`: within
    half its side of its centre, pointing within 45 degrees of its arrows?"""
    du, dv = VECTORS[cls - 1]
    return any(math.hypot(m.centre[0] - u, m.centre[1] - v) < 0.5 * m.side
               and math.cos(math.radians(m.up_deg)) * du - math.sin(math.radians(m.up_deg)) * dv > math.sqrt(0.5)
               for m in legible(marks))
