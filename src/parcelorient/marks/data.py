"""The mark reader's training data: printed faces (parcelorient.sim.printing) as a camera sees them.

Each sample is one face on a square canvas, as the reader gets it (parcelorient.marks.reader):
scaled so that its longer side nearly fills the canvas, the rest of the canvas filled with the
face's own median colour or with whatever lies beside a parcel (belt, another carton). Then what
cameras do to it, each drawn at random: a perspective turn (the face seen obliquely), lens blur,
motion blur along any line (the belt at 2 to 3 m/s with a long exposure), a low-resolution copy
scaled back up, gain and gamma (dim light, auto-exposure), a colour cast, sensor noise and JPEG.
Faces with no mark and faces with arrow-like graphics that are no mark come in their share.

Targets, every STRIDE_PX canvas pixels: a Gaussian peak at each mark's centre (sigma from its
size), where its arrows point (unit vector, u right and v down) and log of its side in pixels
at and next to the centre; a mark too small to read (under MIN_SIDE_PX) or mostly covered
(under MIN_VISIBLE of its ink seen) is neither a mark nor its absence: it is left out of the loss.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.marks import STRIDE_PX
from parcelorient.sim.printing import LEGIBLE, PrintedMark, PrintStyle, corrugated, printed_face
from parcelorient.sim.textures import flat_texture

VERSION = 2  # of what `sample` draws: a drawn set of another version is drawn again
MIN_SIDE_PX = 8.0  # smaller marks (canvas pixels) are not asked for
MIN_VISIBLE = LEGIBLE  # ... nor marks with less of their ink uncovered


@dataclass(frozen=True, slots=True)
class Sample:
    image: np.ndarray  # (C, C, 3) uint8 BGR
    heat: np.ndarray  # (C/S, C/S) float32 in [0, 1]
    weight: np.ndarray  # (C/S, C/S) float32: 0 where the loss ignores the cell
    vector: np.ndarray  # (2, C/S, C/S) float32: arrows' direction (u, v), where `fit` is 1
    log_side: np.ndarray  # (C/S, C/S) float32
    fit: np.ndarray  # (C/S, C/S) float32: 1 at and beside a mark's centre
    marks: tuple[PrintedMark, ...]  # in canvas pixels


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
    area = abs(float(np.cross(out[2] - out[0], out[3] - out[0]))) / (step * step)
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


def sample(rng: np.random.Generator, canvas: int, style: PrintStyle | None = None) -> Sample:
    """One training face on a `canvas` x `canvas` picture, with its targets (module docstring)."""
    aspect = float(np.exp(rng.uniform(-0.9, 0.9)))
    long_px = int(rng.uniform(160, 520))
    th, tw = (long_px, max(40, int(long_px / aspect))) if aspect > 1 else (max(40, int(long_px * aspect)), long_px)
    scale = canvas * rng.uniform(0.6, 1.4) / max(th, tw)  # over 1: the canvas shows part of the face
    if style is None:  # marks from 6% of the face's shorter side (and MIN_SIDE_PX on the canvas) to 45%
        short = min(th, tw)
        style = PrintStyle(mark_px=(max(0.9 * MIN_SIDE_PX / scale, 0.06 * short), 0.45 * short), marks=(0, 2),
                           panel=0.45, distractors=(0, 3), cover=0.25, any_angle=rng.random() < 0.5)
    texture, marks = printed_face(rng, th, tw, style)
    fw, fh = tw * scale, th * scale
    x0 = rng.uniform(min(0.0, canvas - fw), max(0.0, canvas - fw))
    y0 = rng.uniform(min(0.0, canvas - fh), max(0.0, canvas - fh))
    warp = np.array([[scale, 0, x0], [0, scale, y0], [0, 0, 1]], np.float64)  # texture -> canvas
    if rng.random() < 0.6:  # seen obliquely
        warp = _homography(rng, canvas, canvas, 0.1) @ warp
    img = _surround(rng, canvas, texture)
    inside = cv2.warpPerspective(np.ones((th, tw), np.float32), warp, (canvas, canvas), flags=cv2.INTER_AREA)
    sheet = cv2.warpPerspective(texture, warp, (canvas, canvas), flags=cv2.INTER_AREA)
    img = img * (1 - inside[..., None]) + sheet * inside[..., None]
    return _targets(_camera(rng, img.astype(np.float32)), tuple(_map_mark(m, warp) for m in marks))


def _targets(image: np.ndarray, marks: tuple[PrintedMark, ...]) -> Sample:
    c = image.shape[0]
    n = c // STRIDE_PX
    heat = np.zeros((n, n), np.float32)
    weight = np.ones((n, n), np.float32)
    vector = np.zeros((2, n, n), np.float32)
    log_side = np.zeros((n, n), np.float32)
    fit = np.zeros((n, n), np.float32)
    ys, xs = np.mgrid[0:n, 0:n].astype(np.float32)
    for m in marks:
        cu, cv_ = (m.centre[0] + 0.5) / STRIDE_PX - 0.5, (m.centre[1] + 0.5) / STRIDE_PX - 0.5
        if not (-0.5 <= cu < n - 0.5 and -0.5 <= cv_ < n - 0.5):
            continue
        d2 = (xs - round(cu)) ** 2 + (ys - round(cv_)) ** 2  # peaks at 1 on the cell nearest the centre
        radius = m.side / STRIDE_PX / 2
        if m.side < MIN_SIDE_PX or m.visible < MIN_VISIBLE:
            weight[d2 <= max(1.5, radius) ** 2] = 0.0
            continue
        sigma = max(0.8, radius / 3)
        heat = np.maximum(heat, np.exp(-d2 / (2 * sigma * sigma)))
        near = d2 <= 1.5 ** 2
        a = math.radians(m.up_deg)
        vector[0][near], vector[1][near] = math.cos(a), -math.sin(a)
        log_side[near] = math.log(m.side)
        fit[near] = 1.0
    return Sample(image, heat, weight, vector, log_side, fit, marks)
