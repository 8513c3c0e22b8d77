"""Step 2 of the mark finder: affine fits of the mark to blobs of ink (see parcelorient.measure.arrows).

A blob (or a pair of blobs) is whitened by its second moments, which undoes any affine distortion
and leaves a rotation; the rotation is found by correlating its canonical raster with the mark's
own parts, whitened and rasterised the same way at 72 rotations. Each good correlation gives a Fit,
an affine map from the template frame into the crop, for verification to judge.

Template frame: the mark's, in units of its side, u right and v down, arrows pointing to -v.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.iso780 import mark_polygons
from parcelorient.measure.arrows.ink import Vec

_RASTER = 32  # side of the canonical raster, pixels
_EXTENT = 3.2  # half-side of the canonical raster in whitened units (a lone arrow reaches 3.06)
_N_ROT = 72  # rotations tried per template (5 degree steps)
UP = np.array([0.0, -1.0])  # the mark's pointing direction in its template frame (v down)
_MAX_SOLIDITY = 0.95  # blobs more convex than this (bars, tape, labels, dots) are not fitted
_ARROW_SIMILARITY = 0.8  # a blob this similar to one arrow may pair with another such blob
_SURE_ARROW_SIMILARITY = 0.9  # ... and this similar, with any neighbour (e.g. the other arrow merged with the bar)
_GROUP_SIMILARITY = 0.6  # fits this similar to the two arrows (with or without bar) are verified

# the templates of a Bank made by Bank.of_mark, in its order
ONE_ARROW, TWO_ARROWS, WHOLE_MARK = 0, 1, 2

Canon = tuple[np.ndarray, np.ndarray, np.ndarray]  # a shape's canonical raster, W^-1 and centroid: see canonical


@dataclass(frozen=True, slots=True)
class Template:
    """One part set of the mark (e.g. the two arrows), whitened and rasterised at every rotation."""

    rasters: np.ndarray  # (n_rot, R*R) float32, coverage less its mean (zero-mean rows)
    norms: np.ndarray  # (n_rot,) Euclidean norm of each row
    whiten: np.ndarray  # 2x2, W_t: template frame -> whitened
    centre: np.ndarray  # (2,) the parts' centroid in the template frame


@dataclass(frozen=True, slots=True)
class Fit:
    """An affine map from the template frame to the face crop (p_crop = a @ p + b), with its fit."""

    a: np.ndarray
    b: np.ndarray
    similarity: float  # correlation of the canonical rasters, in [-1, 1]


def rotation(theta: float) -> np.ndarray:
    """The 2x2 matrix rotating by `theta` radians."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def singular_values(a: np.ndarray) -> tuple[float, float]:
    """The singular values (largest first) of a 2x2 matrix, in closed form."""
    p, q = math.hypot(a[0, 0] + a[1, 1], a[1, 0] - a[0, 1]), math.hypot(a[0, 0] - a[1, 1], a[1, 0] + a[0, 1])
    return (p + q) / 2, abs(p - q) / 2


def direction(fit: Fit) -> np.ndarray:
    """The unit vector, in the crop, in which the fitted mark points."""
    d = fit.a @ UP
    return d / max(float(np.linalg.norm(d)), 1e-9)


def template_parts() -> list[np.ndarray]:
    """The mark's polygons (arrow, arrow, bar) in the template frame."""
    return [p * np.array([1.0, -1.0]) for p in mark_polygons(1.0)]


def _whitening(m: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
    """(W, W^-1, centroid, largest standard deviation) of a shape's moments, W = cov^(-1/2), in
    closed form for the 2x2 case; None for a degenerate (line-thin) shape."""
    if m["m00"] <= 0:
        return None
    a, b, d = m["mu20"] / m["m00"], m["mu11"] / m["m00"], m["mu02"] / m["m00"]
    mean, half = (a + d) / 2, math.hypot((a - d) / 2, b)
    lo, hi = mean - half, mean + half
    if lo < 0.2:
        return None
    theta = 0.5 * math.atan2(2 * b, a - d)  # the direction of the largest spread
    c, s = math.cos(theta), math.sin(theta)
    evecs = np.array([[c, -s], [s, c]])
    evals = np.array([hi, lo])
    w = (evecs * evals ** -0.5) @ evecs.T
    w_inv = (evecs * evals ** 0.5) @ evecs.T
    return w, w_inv, np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]]), math.sqrt(hi)


def _build_template(parts: Sequence[np.ndarray], n_rot: int = _N_ROT) -> Template:
    """Whiten the union of `parts` and rasterise it at n_rot rotations."""
    big = 800
    canvas = np.zeros((big, big), np.uint8)
    fill = [np.round((p * 0.7 * big + big / 2) * 16).astype(np.int32) for p in parts]
    cv2.fillPoly(canvas, fill, 1, shift=4)
    whitened = _whitening(cv2.moments(canvas, binaryImage=True))
    assert whitened is not None, "the mark's template is no thin line"
    w, _, c, _ = whitened
    w_t, c_t = w * (0.7 * big), (c - big / 2) / (0.7 * big)  # back to template units
    sup, k = 8, _RASTER / (2 * _EXTENT)
    rasters = np.empty((n_rot, _RASTER * _RASTER), np.float32)
    for i in range(n_rot):
        m = rotation(2 * math.pi * i / n_rot) @ w_t
        pts = [((p - c_t) @ m.T * k + (_RASTER - 1) / 2 + 0.5) * sup - 0.5 for p in parts]
        hi = np.zeros((_RASTER * sup, _RASTER * sup), np.float32)
        cv2.fillPoly(hi, [np.round(q * 16).astype(np.int32) for q in pts], 1.0, shift=4)
        rasters[i] = cv2.resize(hi, (_RASTER, _RASTER), interpolation=cv2.INTER_AREA).ravel()
    rasters -= rasters.mean(axis=1, keepdims=True)
    return Template(rasters, np.linalg.norm(rasters, axis=1), w_t, c_t)


def canonical(mask: np.ndarray, origin: Vec) -> Canon | None:
    """(raster (R*R,), W_c^-1, centroid in crop pixels) of a binary shape whose top-left is at `origin`."""
    wc = _whitening(cv2.moments(mask, binaryImage=True))
    if wc is None:
        return None
    w, w_inv, c, spread = wc
    k = _RASTER / (2 * _EXTENT)
    m = k * w
    shrink = min(1.0, 2.0 * k / spread)  # keep the raster no finer than half a pixel of the mask
    src: np.ndarray = mask.astype(np.float32)
    if shrink < 1.0:
        size = (max(1, round(mask.shape[1] * shrink)), max(1, round(mask.shape[0] * shrink)))
        src = cv2.resize(src, size, interpolation=cv2.INTER_AREA)
        sx, sy = size[0] / mask.shape[1], size[1] / mask.shape[0]
        # a pixel p of the small image sits at (p + 0.5) / s - 0.5 in the mask
        m = m @ np.diag([1 / sx, 1 / sy])
        c_small = (c + 0.5) * np.array([sx, sy]) - 0.5
    else:
        c_small = c
    t = (_RASTER - 1) / 2 - m @ c_small
    raster = cv2.warpAffine(src, np.hstack([m, t[:, None]]), (_RASTER, _RASTER), flags=cv2.INTER_LINEAR)
    return raster.ravel(), w_inv, c + np.asarray(origin, dtype=np.float64)


def _parabolic(y0: float, y1: float, y2: float) -> float:
    """Offset in (-0.5, 0.5) of the peak of a parabola through three samples centred on the middle one."""
    den = y0 - 2 * y1 + y2
    return 0.0 if den >= 0 else float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))


@dataclass(frozen=True, slots=True)
class Bank:
    """Templates stacked for one matrix product against a canonical raster: row t * n_rot + i is
    template t at rotation i."""

    templates: tuple[Template, ...]
    rasters: np.ndarray
    norms: np.ndarray

    @classmethod
    def of(cls, templates: tuple[Template, ...]) -> Bank:
        return cls(templates, np.vstack([t.rasters for t in templates]), np.concatenate([t.norms for t in templates]))

    @classmethod
    def of_mark(cls, parts: Sequence[np.ndarray]) -> Bank:
        """The mark's templates from its parts in the template frame (arrow, arrow, bar): one
        arrow, the two arrows, the whole mark (ONE_ARROW, TWO_ARROWS, WHOLE_MARK)."""
        return cls.of(tuple(_build_template(parts[:n]) for n in (1, 2, 3)))

    def similarities(self, raster: np.ndarray) -> np.ndarray:
        """(n_templates, n_rot) correlations of the raster with every template at every rotation."""
        spread = max(float(np.linalg.norm(raster - raster.mean())), 1e-6)
        return ((self.rasters @ raster) / (self.norms * spread)).reshape(len(self.templates), -1)


def best_fit(cos: np.ndarray, canon: Canon, tpl: Template) -> Fit:
    """The best rotation of `tpl` (correlations `cos` over rotations) as an affine map template -> crop."""
    _, w_inv, c_c = canon
    i = int(np.argmax(cos))
    n = len(cos)
    step = _parabolic(float(cos[i - 1]), float(cos[i]), float(cos[(i + 1) % n]))
    a = w_inv @ rotation(2 * math.pi * (i + step) / n) @ tpl.whiten
    return Fit(a, c_c - a @ tpl.centre, float(cos[i]))


@dataclass(frozen=True, slots=True)
class Blob:
    """One connected blob of ink in the crop."""

    contour: np.ndarray  # outer boundary, OpenCV contour in crop pixels
    box: tuple[int, int, int, int]  # x, y, w, h in crop pixels
    area: float  # inside the outer boundary, pixels
    centre: np.ndarray  # (2,) of the bounding box, crop pixels
    solidity: float  # area over the area of the convex hull

    @property
    def extent(self) -> float:
        return math.hypot(self.box[2], self.box[3])


def blobs(ink: np.ndarray, min_area: float, max_area: float, max_side: float) -> list[Blob]:
    """The blobs of ink of a size that a mark, or a part of a mark, can have."""
    contours, hierarchy = cv2.findContours(ink, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    found = []
    # outer boundaries, also of blobs inside holes
    outer = [c for c, h in zip(contours, hierarchy[0], strict=True) if h[3] < 0] if contours else []
    for c in outer:
        x, y, w, h = cv2.boundingRect(c)
        if max(w, h) > max_side or w * h < min_area:
            continue
        area = cv2.contourArea(c) + 0.5 * cv2.arcLength(c, True) + 1.0  # pixel area, boundary included
        if min_area <= area <= max_area:
            hull = cv2.convexHull(c)
            solidity = area / (cv2.contourArea(hull) + 0.5 * cv2.arcLength(hull, True) + 1.0)
            found.append(Blob(c, (x, y, w, h), area, np.array([x + w / 2, y + h / 2]), solidity))
    return found


def _union_box(group: list[Blob]) -> tuple[int, int, int, int]:
    x0 = min(b.box[0] for b in group)
    y0 = min(b.box[1] for b in group)
    x1 = max(b.box[0] + b.box[2] for b in group)
    y1 = max(b.box[1] + b.box[3] for b in group)
    return x0, y0, x1 - x0, y1 - y0


def _shape(ink: np.ndarray, group: list[Blob]) -> tuple[np.ndarray, Vec]:
    """The binary mask of the union of `group` in their common box, and that box's top-left corner."""
    x, y, w, h = _union_box(group)
    mask = np.zeros((h, w), np.uint8)
    cv2.drawContours(mask, [b.contour for b in group], -1, 1, thickness=cv2.FILLED, offset=(-x, -y))
    return mask & ink[y:y + h, x:x + w], (float(x), float(y))


def _pairs(found: list[Blob], arrows: dict[int, tuple[np.ndarray, float]]) -> list[tuple[int, int]]:
    """Pairs (i, j) of blobs that could be two parts of one mark: close together, of similar size,
    and either both fitting an arrow and pointing the same way, or i fitting an arrow very well."""
    if not arrows:
        return []
    centre = np.array([b.centre for b in found])
    area = np.array([b.area for b in found])
    extent = np.array([b.extent for b in found])
    pairs = []
    for i, (d, similarity) in arrows.items():
        ratio = np.maximum(area, area[i]) / np.minimum(area, area[i])
        dist = np.linalg.norm(centre - centre[i], axis=1)
        for j in np.flatnonzero((ratio <= 3.0) & (dist <= 0.9 * np.maximum(extent, extent[i]))).tolist():
            if j == i:
                continue
            if j in arrows:
                if j > i and float(d @ arrows[j][0]) >= 0.85:
                    pairs.append((i, j))
            elif similarity >= _SURE_ARROW_SIMILARITY:
                pairs.append((i, j))
    return pairs


def hypotheses(bank: Bank, ink: np.ndarray, found: list[Blob]) -> list[Fit]:
    """Affine fits of the two arrows (with or without bar) to single blobs and to pairs of blobs.

    Only blobs that are not convex (an arrow, or merged parts of the mark) are fitted; pairs are
    formed from a blob that fits one arrow well and a nearby blob of similar size.
    """
    fits: list[Fit] = []
    arrows: dict[int, tuple[np.ndarray, float]] = {}
    for i, blob in enumerate(found):
        canon = canonical(*_shape(ink, [blob])) if blob.solidity <= _MAX_SOLIDITY else None
        if canon is None:
            continue
        cos = bank.similarities(canon[0])
        if cos[ONE_ARROW].max() >= _ARROW_SIMILARITY:
            arrow = best_fit(cos[ONE_ARROW], canon, bank.templates[ONE_ARROW])
            arrows[i] = (direction(arrow), float(cos[ONE_ARROW].max()))
        fits.extend(_group_fits(bank, cos, canon))
    for i, j in _pairs(found, arrows):
        canon = canonical(*_shape(ink, [found[i], found[j]]))
        if canon is not None:
            fits.extend(_group_fits(bank, bank.similarities(canon[0]), canon))
    return fits


def _group_fits(bank: Bank, cos: np.ndarray, canon: Canon) -> list[Fit]:
    """Fits of the two arrows and of the whole mark, where similar enough to be verified."""
    return [best_fit(cos[t], canon, bank.templates[t]) for t in (TWO_ARROWS, WHOLE_MARK)
            if cos[t].max() >= _GROUP_SIMILARITY]
