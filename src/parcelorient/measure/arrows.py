"""The default arrow finder: the ISO 780 "this way up" mark, recognised by its structure.

Everything happens on the detection's crop, inside the parcel's mask and the face polygon (eroded a
little, so that box edges and the neighbouring faces are not searched):
  1. Ink. The paper's level under each pixel is a median of the face held between its morphological
     closing and opening, so it follows tape, labels and shading wider than a mark's strokes. Ink is
     what differs from it, darker or lighter (both polarities: dark print on kraft, white or blue
     faces, white print on black ones), by more than 4 robust standard deviations of the face's own
     texture and noise, and by at least 35% of the strongest ink nearby (a local half-maximum, which
     keeps blurred strokes in shape). So the face's colour and the light level drop out.
  2. Hypotheses. Each blob of ink that is not convex, and each pair of nearby blobs of similar size
     of which one fits an arrow, is brought to a canonical shape by whitening its second moments.
     That undoes any affine distortion (a face seen obliquely looks square-on), leaving a rotation,
     found by correlating with the mark's own parts whitened the same way at 72 rotations: the two
     arrows, and the two arrows with their bar. Parts merged by blur or small size (heads touching,
     the bar touching the tails) are still the same ink, so they fit as well as separate parts.
  3. Verification. Each good fit gives an affine map from the mark's geometry (parcelorient.iso780) into the
     image; the mark's model drawn there must have ink on its arrows (cover) and on the wings by
     which the heads are wider than the shafts, paper between the shafts (no ink, and grey like the
     paper around, not like the ink), and little other ink in the mark's square or merged with it
     (stray). The bar adds to the score and may be missing. score = cover / (1 + 4 stray)
     * (1 - gap ink) * wings * paper-like gap * (0.6 + 0.4 bar), each factor in [0, 1]. Tape, labels,
     text, barcodes, a lone arrow, stains and box edges fail one of these.
  4. Alignment. A small or obliquely seen mark is blurred beyond what ink masks hold: its shafts
     are a pixel wide and the gap between them is grey, not paper. Where no fit verifies, the two
     that came nearest (of marks up to 48 px across) are aligned in grey levels instead: the
     mark's model, drawn anti-aliased and blurred as the camera blurs, is fitted to the face's
     image by OpenCV's ECC (enhanced correlation coefficient) affine alignment, starting from the
     fit. The mark is accepted when the correlation reaches 0.85, with the aligned model in the
     face and of about the fitted size and shape, and when it correlates clearly better (by 0.05)
     than the model aligned from the fit turned a quarter or a half turn: a blur that fits the
     mark pointing any way tells no direction and is no arrow. Text, tape, barcodes and lone
     arrows do not correlate that well with the whole mark and its paper.

Convention: image vectors are (du right, dv down) in full-frame pixels; direction_deg follows
parcelorient.types.ArrowReading (counter-clockwise from +u, image-up positive, in [0, 360)); the
tip is the midpoint of the two arrows' tips.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from parcelorient.iso780 import mark_polygons
from parcelorient.measure.base import image_direction_deg
from parcelorient.types import ArrowDirection, Detection, Frame

logger = logging.getLogger(__name__)

Vec = tuple[float, float]

_RASTER = 32  # side of the canonical raster, pixels
_EXTENT = 3.2  # half-side of the canonical raster in whitened units (a lone arrow reaches 3.06)
_N_ROT = 72  # rotations tried per template (5 degree steps)
_UP = np.array([0.0, -1.0])  # the mark's pointing direction in its template frame (v down)
_MAX_SOLIDITY = 0.95  # blobs more convex than this (bars, tape, labels, dots) are not fitted
_ARROW_SIMILARITY = 0.8  # a blob this similar to one arrow may pair with another such blob
_SURE_ARROW_SIMILARITY = 0.9  # ... and this similar, with any neighbour (e.g. the other arrow merged with the bar)
_GROUP_SIMILARITY = 0.6  # fits this similar to the two arrows (with or without bar) are verified
_MAX_CHECKED = 5  # the most similar fits verified per polarity
_MIN_ASPECT = 0.42  # a fit may squash the mark this much (a face seen 65 degrees off, or sheared)
_LOCAL_RATIO = 0.35  # ink must reach this fraction of the strongest ink near it
_SURE_SCORE = 0.9  # a verified mark this good ends the search (no refit, no further fits, no light ink)
_ALIGN_ACCEPT = 0.85  # a fit the ink masks reject is a mark if its grey image correlates this well with the mark's
_ALIGN_MARGIN = 0.05  # ... and this much better than aligned from the fit turned by a quarter or half turn
_ALIGNED = 2  # the fits aligned per polarity where none verifies: those that came nearest
_ALIGN_MAX_PX = 48.0  # ... if no larger than this (mark side, pixels): larger marks' strokes resolve
_ALIGN_BLUR_PX = 0.8  # the camera's blur, as the standard deviation of a Gaussian, in pixels


@dataclass(frozen=True, slots=True)
class _Template:
    """One part set of the mark (e.g. the two arrows), whitened and rasterised at every rotation.

    Template frame: the mark's, in units of its side, u right and v down, arrows pointing to -v.
    """

    rasters: np.ndarray  # (n_rot, R*R) float32, coverage less its mean (zero-mean rows)
    norms: np.ndarray  # (n_rot,) Euclidean norm of each row
    whiten: np.ndarray  # 2x2, W_t: template frame -> whitened
    centre: np.ndarray  # (2,) the parts' centroid in the template frame


@dataclass(frozen=True, slots=True)
class _Fit:
    """An affine map from the template frame to the face crop (p_crop = a @ p + b), with its fit."""

    a: np.ndarray
    b: np.ndarray
    similarity: float  # correlation of the canonical rasters, in [-1, 1]


@dataclass(frozen=True, slots=True)
class _Face:
    """The searched part of the detection: grey crop, the pixels to search, crop origin in the frame."""

    gray: np.ndarray  # the crop in grey
    region: np.ndarray  # uint8, 255 where searched, crop-sized
    origin: Vec
    short_side: int  # the shorter side of the region's smallest enclosing rectangle, pixels
    channel: np.ndarray | None = None  # for a strongly coloured face, its brightest colour channel


@dataclass(frozen=True, slots=True)
class _Model:
    """The mark's model drawn in a window (x0, y0, x1, y1) of the crop: its arrows, its bar, and
    the pixels near either (within a tolerance for blur and threshold)."""

    fit: _Fit
    window: tuple[int, int, int, int]
    arrows: np.ndarray
    bar: np.ndarray
    near: np.ndarray
    gap: np.ndarray  # between the shafts, shrunk by the tolerance: must be paper
    wings: np.ndarray  # where the heads are wider than the shafts: must be ink
    square: np.ndarray  # the square the mark fills: other ink in it counts against the mark, ink
    # around it (an icon frame, text) only where it is merged with the mark


@dataclass(frozen=True, slots=True)
class _Found:
    """A verified mark: its score in [0, 1], pointing vector and tip in crop pixels."""

    score: float
    direction: Vec
    tip: Vec
    evidence: tuple[float, ...] = ()  # cover, stray, gap ink, bar, wings, paper-like gap: see the module doc


def _rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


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


def _template_parts() -> list[np.ndarray]:
    """The mark's polygons (arrow, arrow, bar) in the template frame."""
    return [p * np.array([1.0, -1.0]) for p in mark_polygons(1.0)]


def _build_template(parts: list[np.ndarray], n_rot: int = _N_ROT) -> _Template:
    """Whiten the union of `parts` and rasterise it at n_rot rotations."""
    big = 800
    canvas = np.zeros((big, big), np.uint8)
    fill = [np.round((p * 0.7 * big + big / 2) * 16).astype(np.int32) for p in parts]
    cv2.fillPoly(canvas, fill, 1, shift=4)
    w, _, c, _ = _whitening(cv2.moments(canvas, binaryImage=True))
    w_t, c_t = w * (0.7 * big), (c - big / 2) / (0.7 * big)  # back to template units
    sup, k = 8, _RASTER / (2 * _EXTENT)
    rasters = np.empty((n_rot, _RASTER * _RASTER), np.float32)
    for i in range(n_rot):
        m = _rotation(2 * math.pi * i / n_rot) @ w_t
        pts = [((p - c_t) @ m.T * k + (_RASTER - 1) / 2 + 0.5) * sup - 0.5 for p in parts]
        hi = np.zeros((_RASTER * sup, _RASTER * sup), np.float32)
        cv2.fillPoly(hi, [np.round(q * 16).astype(np.int32) for q in pts], 1.0, shift=4)
        rasters[i] = cv2.resize(hi, (_RASTER, _RASTER), interpolation=cv2.INTER_AREA).ravel()
    rasters -= rasters.mean(axis=1, keepdims=True)
    return _Template(rasters, np.linalg.norm(rasters, axis=1), w_t, c_t)


def _canonical(mask: np.ndarray, origin: Vec) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(raster (R*R,), W_c^-1, centroid in crop pixels) of a binary shape whose top-left is at `origin`."""
    wc = _whitening(cv2.moments(mask, binaryImage=True))
    if wc is None:
        return None
    w, w_inv, c, spread = wc
    k = _RASTER / (2 * _EXTENT)
    m = k * w
    shrink = min(1.0, 2.0 * k / spread)  # keep the raster no finer than half a pixel of the mask
    src = mask.astype(np.float32)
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


def _singular_values(a: np.ndarray) -> tuple[float, float]:
    """The singular values (largest first) of a 2x2 matrix, in closed form."""
    p, q = math.hypot(a[0, 0] + a[1, 1], a[1, 0] - a[0, 1]), math.hypot(a[0, 0] - a[1, 1], a[1, 0] + a[0, 1])
    return (p + q) / 2, abs(p - q) / 2


def _parabolic(y0: float, y1: float, y2: float) -> float:
    """Offset in (-0.5, 0.5) of the peak of a parabola through three samples centred on the middle one."""
    den = y0 - 2 * y1 + y2
    return 0.0 if den >= 0 else float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))


@dataclass(frozen=True, slots=True)
class _Bank:
    """Templates stacked for one matrix product against a canonical raster: row t * n_rot + i is
    template t at rotation i."""

    templates: tuple[_Template, ...]
    rasters: np.ndarray
    norms: np.ndarray

    @classmethod
    def of(cls, templates: tuple[_Template, ...]) -> _Bank:
        return cls(templates, np.vstack([t.rasters for t in templates]), np.concatenate([t.norms for t in templates]))

    def similarities(self, raster: np.ndarray) -> np.ndarray:
        """(n_templates, n_rot) correlations of the raster with every template at every rotation."""
        spread = max(float(np.linalg.norm(raster - raster.mean())), 1e-6)
        return ((self.rasters @ raster) / (self.norms * spread)).reshape(len(self.templates), -1)


def _fit(cos: np.ndarray, canon: tuple[np.ndarray, np.ndarray, np.ndarray], tpl: _Template) -> _Fit:
    """The best rotation of `tpl` (correlations `cos` over rotations) as an affine map template -> crop."""
    _, w_inv, c_c = canon
    i = int(np.argmax(cos))
    n = len(cos)
    step = _parabolic(float(cos[i - 1]), float(cos[i]), float(cos[(i + 1) % n]))
    a = w_inv @ _rotation(2 * math.pi * (i + step) / n) @ tpl.whiten
    return _Fit(a, c_c - a @ tpl.centre, float(cos[i]))


def _face(frame: Frame, detection: Detection, erosion_frac: float) -> _Face | None:
    """The detection's crop in grey with the pixels to search: the mask and the eroded face polygon."""
    h, w = frame.color.shape[:2]
    bx0, by0, bx1, by1 = (int(round(v)) for v in detection.box_xyxy)
    x0, y0, x1, y1 = max(0, bx0), max(0, by0), min(w, bx1), min(h, by1)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    color = frame.color[y0:y1, x0:x1]
    region = np.full(color.shape[:2], 255, np.uint8)
    if detection.mask is not None:
        if detection.mask.shape != (by1 - by0, bx1 - bx0):
            raise ValueError(f"detection mask {detection.mask.shape} does not match its box {detection.box_xyxy}")
        region[~detection.mask[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0]] = 0
    outline = np.asarray(detection.outline_uv, dtype=np.float64).reshape(-1, 2)
    if len(outline) >= 3:
        poly = np.zeros_like(region)
        cv2.fillPoly(poly, [np.round((outline - (x0, y0)) * 16).astype(np.int32)], 255, shift=4)
        region &= poly
    _, _, rw, rh = cv2.boundingRect(region)
    e = max(1, round(erosion_frac * min(rw, rh)))
    region = cv2.erode(region, cv2.getStructuringElement(cv2.MORPH_RECT, (2 * e + 1, 2 * e + 1)))
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    short_side = min(cv2.minAreaRect(max(contours, key=cv2.contourArea))[1])
    if short_side < 8:
        return None
    gray = cv2.cvtColor(color, cv2.COLOR_BGR2GRAY)
    return _Face(gray, region, (float(x0), float(y0)), int(short_side), _colour_channel(color, region))


def _colour_channel(color: np.ndarray, region: np.ndarray) -> np.ndarray | None:
    """The brightest channel of a strongly coloured face (more than 25 degrees from grey), in which
    dark ink stands out more than in grey (black ink on blue: 145 grey levels in blue, 56 in grey)."""
    paper = np.array(cv2.mean(color, mask=region)[:3])
    norm = float(np.linalg.norm(paper))
    if norm < 1 or paper.sum() / (math.sqrt(3) * norm) > math.cos(math.radians(25)):
        return None
    return np.ascontiguousarray(color[:, :, int(np.argmax(paper))])


def _background(tone: np.ndarray, region: np.ndarray, stroke_px: float) -> np.ndarray:
    """The paper's grey level under each pixel: a median over half the face (ink and clutter are the
    minority there), held between the image with its dark strokes up to `stroke_px` wide removed and
    the image with its light ones removed (a closing and an opening), so that it follows what is
    wider than a mark's strokes: tape, labels, shading, the edges of shadows."""
    filled = tone.copy()
    filled[region == 0] = round(cv2.mean(tone, mask=region)[0])
    h, w = region.shape
    f = max(1, round(stroke_px / 6))
    small = cv2.resize(filled, (max(1, w // f), max(1, h // f)), interpolation=cv2.INTER_AREA)
    k = max(3, 2 * round(stroke_px / f / 2) + 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))  # a disk: bands at any slant are followed
    upper = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REPLICATE)
    lower = cv2.morphologyEx(small, cv2.MORPH_OPEN, kernel, borderType=cv2.BORDER_REPLICATE)
    median = cv2.medianBlur(small, min(2 * k + 1, max(3, (min(small.shape) // 2) | 1)))
    paper = cv2.min(cv2.max(median, lower), upper)
    return cv2.resize(paper, (w, h), interpolation=cv2.INTER_LINEAR)


def _paper_noise(smooth: np.ndarray, paper: np.ndarray, region: np.ndarray) -> float:
    """The robust standard deviation (1.4826 MAD) of the image about its paper level over the face.
    Ink and narrow clutter are a minority of the pixels, so this is the paper's own texture and noise."""
    d = smooth[::2, ::2].astype(np.int16) - paper[::2, ::2].astype(np.int16)
    values = d[region[::2, ::2] > 0]
    if values.size == 0:
        return 0.0
    half = values.size / 2
    median = int(np.searchsorted(np.cumsum(np.bincount(values + 255, minlength=511)), half)) - 255
    spread = np.bincount(np.abs(values - median), minlength=256)
    return 1.4826 * max(int(np.searchsorted(np.cumsum(spread), half)), 1)


def _ink(face: _Face, stroke_px: float, k_sigma: float, min_contrast: float,
         ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """(dark, light) uint8 masks of ink: pixels that differ from the paper around them by more than
    the paper's noise and by at least `ratio` times the strongest ink near them (a local half-maximum,
    which keeps the shapes of blurred marks and of marks beside darker clutter)."""
    paper = _background(face.gray, face.region, stroke_px)
    smooth = cv2.GaussianBlur(face.gray, (3, 3), 0)
    window = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * (face.short_side // 8) + 1,) * 2)
    floor = max(k_sigma * _paper_noise(smooth, paper, face.region), min_contrast)
    masks = []
    for c in (cv2.subtract(paper, smooth), cv2.subtract(smooth, paper)):
        strong = cv2.compare(c, cv2.multiply(cv2.dilate(c, window), ratio), cv2.CMP_GT)
        ink = cv2.bitwise_and(strong, cv2.compare(c, floor, cv2.CMP_GT))
        masks.append(cv2.bitwise_and(ink, face.region))
    return masks[0], masks[1]


@dataclass(frozen=True, slots=True)
class _Blob:
    """One connected blob of ink in the crop."""

    contour: np.ndarray  # outer boundary, OpenCV contour in crop pixels
    box: tuple[int, int, int, int]  # x, y, w, h in crop pixels
    area: float  # inside the outer boundary, pixels
    centre: np.ndarray  # (2,) of the bounding box, crop pixels
    solidity: float  # area over the area of the convex hull

    @property
    def extent(self) -> float:
        return math.hypot(self.box[2], self.box[3])


def _blobs(ink: np.ndarray, min_area: float, max_area: float, max_side: float) -> list[_Blob]:
    """The blobs of ink of a size that a mark, or a part of a mark, can have."""
    contours, hierarchy = cv2.findContours(ink, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    blobs = []
    outer = [c for c, h in zip(contours, hierarchy[0]) if h[3] < 0] if contours else []  # also blobs inside holes
    for c in outer:
        x, y, w, h = cv2.boundingRect(c)
        if max(w, h) > max_side or w * h < min_area:
            continue
        area = cv2.contourArea(c) + 0.5 * cv2.arcLength(c, True) + 1.0  # pixel area, boundary included
        if min_area <= area <= max_area:
            hull = cv2.convexHull(c)
            solidity = area / (cv2.contourArea(hull) + 0.5 * cv2.arcLength(hull, True) + 1.0)
            blobs.append(_Blob(c, (x, y, w, h), area, np.array([x + w / 2, y + h / 2]), solidity))
    return blobs


def _union_box(blobs: list[_Blob]) -> tuple[int, int, int, int]:
    x0 = min(b.box[0] for b in blobs)
    y0 = min(b.box[1] for b in blobs)
    x1 = max(b.box[0] + b.box[2] for b in blobs)
    y1 = max(b.box[1] + b.box[3] for b in blobs)
    return x0, y0, x1 - x0, y1 - y0


def _shape(ink: np.ndarray, blobs: list[_Blob]) -> tuple[np.ndarray, Vec]:
    """The binary mask of the union of `blobs` in their common box, and that box's top-left corner."""
    x, y, w, h = _union_box(blobs)
    mask = np.zeros((h, w), np.uint8)
    cv2.drawContours(mask, [b.contour for b in blobs], -1, 1, thickness=cv2.FILLED, offset=(-x, -y))
    return mask & ink[y:y + h, x:x + w], (float(x), float(y))


def _direction(fit: _Fit) -> np.ndarray:
    d = fit.a @ _UP
    return d / max(float(np.linalg.norm(d)), 1e-9)


def _better(a: _Found | None, b: _Found | None) -> _Found | None:
    """The one with the higher score; None only if both are None."""
    if a is None or (b is not None and b.score > a.score):
        return b
    return a


def _filled(polygons: list[np.ndarray], shift: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """A bool image of `shape` with the polygons (crop pixels, less `shift`) filled."""
    canvas = np.zeros(shape, np.uint8)
    cv2.fillPoly(canvas, [np.round((p - shift) * 16).astype(np.int32) for p in polygons], 1, shift=4)
    return canvas > 0


def _attached(ink: np.ndarray, shape: np.ndarray) -> np.ndarray:
    """The ink connected to `shape`: what is merged with the mark counts against it wherever it is."""
    _, labels = cv2.connectedComponents(ink.view(np.uint8), connectivity=8)
    touching = np.unique(labels[ink & shape])
    return np.isin(labels, touching[touching > 0])


def _paper_gap(gray: np.ndarray, ink: np.ndarray, model: _Model) -> float:
    """How much the gap between the shafts looks like the paper around the mark rather than like
    its ink: 1 for paper, 0 for ink (as inside the rim of a dark patch, which the ink mask misses)."""
    arrows = gray[ink & model.arrows]
    paper = gray[~ink & ~model.near]
    gap = gray[model.gap]
    if min(arrows.size, paper.size, gap.size) < 3:
        return 1.0
    a, p = float(np.median(arrows)), float(np.median(paper))
    return 0.0 if abs(p - a) < 1.0 else (float(np.median(gap)) - a) / (p - a)


def _wings(arrow: np.ndarray) -> list[np.ndarray]:
    """The two triangles by which an arrow's head is wider than its shaft (vertex order as in
    mark_polygons: tail, tail, neck, wing tip, tip, wing tip, neck)."""
    tip = arrow[4]
    wings = []
    for neck, wing in ((arrow[2], arrow[3]), (arrow[6], arrow[5])):
        t = (neck[0] - wing[0]) / (tip[0] - wing[0])  # where the head's edge passes the shaft's edge
        wings.append(np.array([wing, neck, wing + t * (tip - wing)]))
    return wings


def _pairs(blobs: list[_Blob], arrows: dict[int, tuple[np.ndarray, float]]) -> list[tuple[int, int]]:
    """Pairs (i, j) of blobs that could be two parts of one mark: close together, of similar size,
    and either both fitting an arrow and pointing the same way, or i fitting an arrow very well."""
    if not arrows:
        return []
    centre = np.array([b.centre for b in blobs])
    area = np.array([b.area for b in blobs])
    extent = np.array([b.extent for b in blobs])
    pairs = []
    for i, (d, similarity) in arrows.items():
        ratio = np.maximum(area, area[i]) / np.minimum(area, area[i])
        dist = np.linalg.norm(centre - centre[i], axis=1)
        for j in np.flatnonzero((ratio <= 3.0) & (dist <= 0.9 * np.maximum(extent, extent[i]))):
            j = int(j)
            if j == i:
                continue
            if j in arrows:
                if j > i and float(d @ arrows[j][0]) >= 0.85:
                    pairs.append((i, j))
            elif similarity >= _SURE_ARROW_SIMILARITY:
                pairs.append((i, j))
    return pairs


class MarkArrows:
    """The default ArrowFinder: finds the ISO 780 mark on the detected face by its structure.

    Settings (all optional):
        min_mark_px: the smallest mark side searched for, pixels (default 18; marks of 21 px are found).
        max_mark_frac: the largest mark side, as a fraction of the face's shorter side (default 0.6).
        accept_score: the verification score in [0, 1] from which a mark is reported (default 0.55).
        k_sigma: ink must differ from the local paper by k_sigma times the face's noise (default 4).
        min_contrast: ... and by at least this many grey levels (default 8).
        face_erosion_frac: the face polygon is eroded by this fraction of its size (default 0.03),
            so that its edges and the neighbouring faces are not searched.
    """

    def __init__(self, *, min_mark_px: float = 18.0, max_mark_frac: float = 0.6, accept_score: float = 0.55,
                 k_sigma: float = 4.0, min_contrast: float = 8.0, face_erosion_frac: float = 0.03) -> None:
        if min_mark_px < 8:
            raise ValueError(f"min_mark_px {min_mark_px} must be at least 8 pixels")
        if not 0.0 < max_mark_frac <= 2.0:
            raise ValueError(f"max_mark_frac {max_mark_frac} must be in (0, 2]")
        if not 0.0 < accept_score < 1.0:
            raise ValueError(f"accept_score {accept_score} must be in (0, 1)")
        if k_sigma <= 0 or min_contrast < 0 or not 0.0 <= face_erosion_frac < 0.5:
            raise ValueError("k_sigma must be positive, min_contrast >= 0, face_erosion_frac in [0, 0.5)")
        self._min_mark_px = float(min_mark_px)
        self._max_mark_frac = float(max_mark_frac)
        self._accept = float(accept_score)
        self._k_sigma = float(k_sigma)
        self._min_contrast = float(min_contrast)
        self._erosion = float(face_erosion_frac)
        self._parts = _template_parts()
        self._tip = np.mean([p[4] for p in self._parts[:2]], axis=0)
        left, right = self._parts[:2]
        self._gap = np.array([left[1], right[0], right[6], left[2]])  # inner shaft edges, tail to neck
        self._gap_line = np.array([(left[1] + right[0]) / 2, (left[2] + right[6]) / 2])
        self._wings = [w for arrow in (left, right) for w in _wings(arrow)]
        self._square = 0.46 * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])  # the mark reaches 0.44
        # one arrow; the two arrows; the whole mark
        self._bank = _Bank.of(tuple(_build_template(self._parts[:n]) for n in (1, 2, 3)))

    def find(self, frame: Frame, detection: Detection) -> tuple[ArrowDirection, float, float | None, Vec | None]:
        """(direction, confidence, direction_deg, tip_uv) of the mark; see ArrowFinder."""
        face = _face(frame, detection, self._erosion)
        if face is None:
            return ArrowDirection.NONE, 0.5, None, None
        best = self._best(face)
        if (best is None or best.score < self._accept) and face.channel is not None:
            best = _better(best, self._best(replace(face, gray=face.channel)))
        if best is None or best.score < self._accept:
            score = 0.0 if best is None else best.score
            return ArrowDirection.NONE, 1.0 - 0.5 * score / self._accept, None, None
        du, dv = best.direction
        logger.debug("mark at %s, score %.2f, evidence %s", best.tip, best.score, [round(e, 2) for e in best.evidence])
        confidence = 0.5 + 0.5 * (best.score - self._accept) / (1.0 - self._accept)
        tip = (best.tip[0] + face.origin[0], best.tip[1] + face.origin[1])
        return ArrowDirection.from_image_vector(du, dv), float(confidence), image_direction_deg(du, dv), tip

    def _best(self, face: _Face) -> _Found | None:
        """The best verified mark in the face's grey image, dark or light ink, or None."""
        stroke_px = 0.3 * self._max_mark_frac * face.short_side  # the widest stroke of the largest mark
        dark, light = _ink(face, stroke_px, self._k_sigma, self._min_contrast, _LOCAL_RATIO)
        found = self._search(dark, face, True)
        if found is not None and found.score >= _SURE_SCORE:
            return found  # dark ink is the common case: a sure mark there needs no look at light ink
        return _better(found, self._search(light, face, False))

    def _search(self, ink: np.ndarray, face: _Face, dark: bool) -> _Found | None:
        """The best verified mark in one polarity's ink, or None."""
        max_px = self._max_mark_frac * face.short_side
        if max_px < self._min_mark_px:
            return None
        min_area = 0.04 * self._min_mark_px ** 2
        blobs = _blobs(ink, min_area, 0.6 * max_px ** 2, 2.5 * max_px)
        fits = sorted(self._hypotheses(ink, blobs), key=lambda f: f.similarity, reverse=True)
        best = None
        rejected: list[tuple[float, _Fit]] = []
        for fit in fits[:_MAX_CHECKED]:
            found = self._check(ink, face, fit, max_px)
            best = _better(best, found)
            if best is not None and best.score >= _SURE_SCORE:
                return best  # fits come most similar first: the rest would not do better than sure
            if found is not None:
                rejected.append((found.score, fit))
        if best is not None and best.score >= self._accept:
            return best
        for _, fit in sorted(rejected, key=lambda r: r[0], reverse=True)[:_ALIGNED]:  # the nearest misses
            best = _better(best, self._align(face, fit, max_px, dark))
            if best is not None and best.score >= self._accept:
                break
        return best

    def _check(self, ink: np.ndarray, face: _Face, fit: _Fit, max_px: float) -> _Found | None:
        """The better of the fit and of its refit to all the ink on its model, verified."""
        model = self._model(fit, ink, max_px)
        if model is None:
            return None
        first = self._verify(ink, face, model)
        if first is not None and first.score >= _SURE_SCORE:
            return first
        refit = self._refit(ink, model)
        second = self._model(refit, ink, max_px) if refit is not None else None
        return _better(first, self._verify(ink, face, second) if second is not None else None)

    def _align(self, face: _Face, fit: _Fit, max_px: float, dark: bool) -> _Found | None:
        """The mark's model aligned to the face's grey image from `fit` (see the module doc, step 4),
        if it correlates well enough, lies in the face, keeps about the fitted size and shape, and
        fits clearly better pointing its way than aligned from the fit turned by 90, 180 or 270
        degrees (a blur of ink that any of them fits as well tells no direction)."""
        sv = _singular_values(fit.a)
        size = math.sqrt(sv[0] * sv[1])
        if size > _ALIGN_MAX_PX:
            return None
        scale = max(size, 24.0)  # template pixels per mark side: at least 24, so that its parts resolve
        n = int(round(1.5 * scale)) | 1  # the mark (0.44 of its side from the centre) with paper around it
        c = (n - 1) / 2
        template = np.ones((n, n), np.float32)
        cv2.fillPoly(template, [np.round((p * scale + c) * 16).astype(np.int32) for p in self._parts], 0.0,
                     lineType=cv2.LINE_AA, shift=4)
        template = cv2.GaussianBlur(template, (0, 0), _ALIGN_BLUR_PX * scale / size)
        if not dark:
            template = 1.0 - template
        # the face around the mark's square, a mark's size wider each way (how far the alignment may move it)
        corners = self._square @ fit.a.T + fit.b
        h, w = face.gray.shape
        x0, y0 = np.maximum(np.floor(corners.min(axis=0) - size).astype(int), 0)
        x1, y1 = np.minimum(np.ceil(corners.max(axis=0) + size).astype(int) + 1, (w, h))
        if x1 - x0 < 8 or y1 - y0 < 8:
            return None
        gray = face.gray[y0:y1, x0:x1].astype(np.float32)
        region = np.ascontiguousarray(face.region[y0:y1, x0:x1])
        origin = np.array([x0, y0], np.float64)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-4)
        aligned = []
        for quarter in range(4):
            a = fit.a @ _rotation(quarter * math.pi / 2)
            # template pixel x -> template frame (x - c) / scale -> window a p + b - origin
            warp = np.hstack([a / scale, (fit.b - origin - a @ (c, c) / scale)[:, None]]).astype(np.float32)
            try:
                rho, warp = cv2.findTransformECC(template, gray, warp, cv2.MOTION_AFFINE, criteria, region, 1)
            except cv2.error:  # the alignment diverged or left the image
                rho = -1.0
            aligned.append((float(rho), warp))
            if quarter == 0 and rho < _ALIGN_ACCEPT:
                return None
        rho, warp = aligned[0]
        if rho - max(r for r, _ in aligned[1:]) < _ALIGN_MARGIN:
            return None
        a = warp[:, :2].astype(np.float64) * scale
        b = warp[:, :2].astype(np.float64) @ (c, c) + warp[:, 2] + origin
        sv2 = _singular_values(a)
        size2 = math.sqrt(sv2[0] * sv2[1])
        if not (0.7 * size <= size2 <= 1.5 * size and sv2[1] >= _MIN_ASPECT * sv2[0] and sv2[1] <= max_px):
            return None
        shape = _filled([p @ a.T + b for p in self._parts], np.zeros(2), face.region.shape)
        if not shape.any() or np.count_nonzero(shape & (face.region > 0)) < 0.9 * np.count_nonzero(shape):
            return None
        d = a @ _UP
        d = d / max(float(np.linalg.norm(d)), 1e-9)
        tip = a @ self._tip + b
        score = self._accept + (1.0 - self._accept) * (rho - _ALIGN_ACCEPT) / (1.0 - _ALIGN_ACCEPT)
        return _Found(float(score), (float(d[0]), float(d[1])), (float(tip[0]), float(tip[1])), (rho,))

    def _hypotheses(self, ink: np.ndarray, blobs: list[_Blob]) -> list[_Fit]:
        """Affine fits of the two arrows (with or without bar) to single blobs and to pairs of blobs.

        Only blobs that are not convex (an arrow, or merged parts of the mark) are fitted; pairs are
        formed from a blob that fits one arrow well and a nearby blob of similar size.
        """
        fits: list[_Fit] = []
        arrows: dict[int, tuple[np.ndarray, float]] = {}
        for i, blob in enumerate(blobs):
            canon = _canonical(*_shape(ink, [blob])) if blob.solidity <= _MAX_SOLIDITY else None
            if canon is None:
                continue
            cos = self._bank.similarities(canon[0])
            if cos[0].max() >= _ARROW_SIMILARITY:
                arrows[i] = (_direction(_fit(cos[0], canon, self._bank.templates[0])), float(cos[0].max()))
            fits.extend(self._group_fits(cos, canon))
        for i, j in _pairs(blobs, arrows):
            canon = _canonical(*_shape(ink, [blobs[i], blobs[j]]))
            if canon is not None:
                fits.extend(self._group_fits(self._bank.similarities(canon[0]), canon))
        return fits

    def _group_fits(self, cos: np.ndarray, canon: tuple[np.ndarray, np.ndarray, np.ndarray]) -> list[_Fit]:
        """Fits of the two arrows and of the whole mark, where similar enough to be verified."""
        return [_fit(cos[t], canon, self._bank.templates[t]) for t in (1, 2) if cos[t].max() >= _GROUP_SIMILARITY]

    def _model(self, fit: _Fit, ink: np.ndarray, max_px: float) -> _Model | None:
        """The mark's model mapped through `fit` into the crop; None if its size or shape is
        implausible, or if it leaves so much of its arrows without ink that it cannot be accepted."""
        sv = _singular_values(fit.a)
        size = math.sqrt(sv[0] * sv[1])
        if size < self._min_mark_px or sv[1] > max_px or sv[1] < _MIN_ASPECT * sv[0]:
            return None
        polys = [p @ fit.a.T + fit.b for p in self._parts]
        pts = np.vstack(polys)
        margin = 0.15 * size + 2
        x0, y0 = np.maximum(np.floor(pts.min(axis=0) - margin).astype(int), 0)
        x1, y1 = np.minimum(np.ceil(pts.max(axis=0) + margin).astype(int), ink.shape[::-1])
        if x1 - x0 < 4 or y1 - y0 < 4:
            return None
        shape, shift = (int(y1 - y0), int(x1 - x0)), np.array([x0, y0])
        arrows = _filled(polys[:2], shift, shape)
        if np.count_nonzero(arrows & (ink[y0:y1, x0:x1] > 0)) < self._accept * np.count_nonzero(arrows):
            return None
        bar = _filled(polys[2:], shift, shape)
        placed = [q @ fit.a.T + fit.b for q in (self._square, self._gap, self._gap_line)]
        t = round(0.05 * size) + 1
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * t + 1, 2 * t + 1))
        gap = cv2.erode(_filled(placed[1:2], shift, shape).view(np.uint8), disk)
        mid = np.round((placed[2] - shift) * 16).astype(np.int32)
        cv2.line(gap, tuple(mid[0]), tuple(mid[1]), 1, 1, shift=4)  # even where the tolerance closes the gap
        near = (cv2.dilate((arrows | bar).view(np.uint8), disk) > 0) & (gap == 0)
        wings = _filled([w @ fit.a.T + fit.b for w in self._wings], shift, shape)
        return _Model(fit, (int(x0), int(y0), int(x1), int(y1)), arrows, bar, near, gap > 0, wings,
                      _filled(placed[:1], shift, shape))

    def _refit(self, ink: np.ndarray, model: _Model) -> _Fit | None:
        """A new fit of the whole mark to the ink that lies on the model (all its parts, whatever blobs
        they came from): it corrects a fit made from some of the parts."""
        x0, y0, x1, y1 = model.window
        on_model = (ink[y0:y1, x0:x1] > 0) & model.near
        if np.count_nonzero(on_model) < 0.04 * self._min_mark_px ** 2:
            return None
        canon = _canonical(on_model.view(np.uint8), (float(x0), float(y0)))
        return None if canon is None else _fit(self._bank.similarities(canon[0])[2], canon, self._bank.templates[2])

    def _verify(self, ink: np.ndarray, face: _Face, model: _Model) -> _Found | None:
        """Score the model against the ink around it: the arrows must be covered, little ink may lie
        off the model, and the bar adds to the score. None if the model leaves the face."""
        x0, y0, x1, y1 = model.window
        win = ink[y0:y1, x0:x1] > 0
        shape = model.arrows | model.bar
        if np.count_nonzero((face.region[y0:y1, x0:x1] > 0) & shape) < 0.9 * np.count_nonzero(shape):
            return None
        n_arrows = np.count_nonzero(model.arrows)
        cover = np.count_nonzero(win & model.arrows) / n_arrows
        stray = np.count_nonzero(win & (model.square | _attached(win, shape)) & ~model.near) / n_arrows
        gap = np.count_nonzero(win & model.gap) / max(1, np.count_nonzero(model.gap))
        bar = np.count_nonzero(win & model.bar) / max(1, np.count_nonzero(model.bar))
        wings = np.count_nonzero(win & model.wings) / max(1, np.count_nonzero(model.wings))
        paper_gap = _paper_gap(face.gray[y0:y1, x0:x1], win, model)
        d = _direction(model.fit)
        tip = model.fit.a @ self._tip + model.fit.b
        score = (cover / (1 + 4 * stray) * (1 - gap) * min(1.0, wings / 0.75) * float(np.clip(paper_gap / 0.8, 0, 1))
                 * (0.6 + 0.4 * bar))
        evidence = (cover, stray, gap, bar, wings, paper_gap)
        return _Found(float(score), (float(d[0]), float(d[1])), (float(tip[0]), float(tip[1])), evidence)
