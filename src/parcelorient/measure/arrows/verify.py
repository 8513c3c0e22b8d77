"""Step 3 of the mark finder: a fit verified against the ink (see parcelorient.measure.arrows).

A fit maps the mark's geometry (parcelorient.iso780, in the template frame) into the crop. The
mark's model drawn there must have ink on its arrows (cover) and on the wings by which the heads are
wider than the shafts, paper between the shafts (no ink, and grey like the paper around), and little
other ink in the mark's square or merged with it (stray); the bar adds to the score. A fit made from
some of the mark's parts is refitted to all the ink on its model, and the better of the two is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.measure.arrows.hypotheses import (
    WHOLE_MARK,
    Bank,
    Fit,
    best_fit,
    canonical,
    direction,
    singular_values,
    template_parts,
)
from parcelorient.measure.arrows.ink import Face, Vec

MIN_ASPECT = 0.42  # a fit may squash the mark this much (a face seen 65 degrees off, or sheared)
SURE_SCORE = 0.9  # a verified mark this good ends the search (no refit, no further fits, no light ink)


def _wings(arrow: np.ndarray) -> list[np.ndarray]:
    """The two triangles by which an arrow's head is wider than its shaft (vertex order as in
    parcelorient.iso780.mark_polygons: tail, tail, neck, wing tip, tip, wing tip, neck)."""
    tip = arrow[4]
    wings = []
    for neck, wing in ((arrow[2], arrow[3]), (arrow[6], arrow[5])):
        t = (neck[0] - wing[0]) / (tip[0] - wing[0])  # where the head's edge passes the shaft's edge
        wings.append(np.array([wing, neck, wing + t * (tip - wing)]))
    return wings


@dataclass(frozen=True, slots=True)
class MarkGeometry:
    """The mark's parts and the places that verification looks at, in the template frame."""

    parts: tuple[np.ndarray, ...]  # arrow, arrow, bar
    tip: np.ndarray  # (2,) the midpoint of the two arrows' tips
    gap: np.ndarray  # the quadrilateral between the shafts: inner shaft edges, tail to neck
    gap_line: np.ndarray  # the gap's middle line, tail to neck
    wings: tuple[np.ndarray, ...]  # the triangles by which the heads are wider than the shafts
    square: np.ndarray  # the square the mark fills, a little larger than the mark

    @classmethod
    def iso780(cls) -> MarkGeometry:
        parts = template_parts()
        left, right = parts[:2]
        return cls(
            parts=tuple(parts),
            tip=np.mean([p[4] for p in parts[:2]], axis=0),
            gap=np.array([left[1], right[0], right[6], left[2]]),
            gap_line=np.array([(left[1] + right[0]) / 2, (left[2] + right[6]) / 2]),
            wings=tuple(w for arrow in (left, right) for w in _wings(arrow)),
            square=0.46 * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]),  # the mark reaches 0.44
        )


@dataclass(frozen=True, slots=True)
class Model:
    """The mark's model drawn in a window (x0, y0, x1, y1) of the crop: its arrows, its bar, and
    the pixels near either (within a tolerance for blur and threshold)."""

    fit: Fit
    window: tuple[int, int, int, int]
    arrows: np.ndarray
    bar: np.ndarray
    near: np.ndarray
    gap: np.ndarray  # between the shafts, shrunk by the tolerance: must be paper
    wings: np.ndarray  # where the heads are wider than the shafts: must be ink
    square: np.ndarray  # the square the mark fills: other ink in it counts against the mark, ink
    # around it (an icon frame, text) only where it is merged with the mark


@dataclass(frozen=True, slots=True)
class Found:
    """A verified mark: its score in [0, 1], pointing vector and tip in crop pixels."""

    score: float
    direction: Vec
    tip: Vec
    evidence: tuple[float, ...] = ()  # cover, stray, gap ink, bar, wings, paper-like gap: see the module doc


def better(a: Found | None, b: Found | None) -> Found | None:
    """The one with the higher score; None only if both are None."""
    if a is None or (b is not None and b.score > a.score):
        return b
    return a


def filled(polygons: list[np.ndarray], shift: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """A bool image of `shape` with the polygons (crop pixels, less `shift`) filled."""
    canvas = np.zeros(shape, np.uint8)
    cv2.fillPoly(canvas, [np.round((p - shift) * 16).astype(np.int32) for p in polygons], 1, shift=4)
    return canvas > 0


def _attached(ink: np.ndarray, shape: np.ndarray) -> np.ndarray:
    """The ink connected to `shape`: what is merged with the mark counts against it wherever it is."""
    _, labels = cv2.connectedComponents(ink.view(np.uint8), connectivity=8)
    touching = np.unique(labels[ink & shape])
    return np.isin(labels, touching[touching > 0])


def _paper_gap(gray: np.ndarray, ink: np.ndarray, model: Model) -> float:
    """How much the gap between the shafts looks like the paper around the mark rather than like
    its ink: 1 for paper, 0 for ink (as inside the rim of a dark patch, which the ink mask misses)."""
    arrows = gray[ink & model.arrows]
    paper = gray[~ink & ~model.near]
    gap = gray[model.gap]
    if min(arrows.size, paper.size, gap.size) < 3:
        return 1.0
    a, p = float(np.median(arrows)), float(np.median(paper))
    return 0.0 if abs(p - a) < 1.0 else (float(np.median(gap)) - a) / (p - a)


@dataclass(frozen=True, slots=True)
class Verifier:
    """Step 3 with the finder's settings: the smallest mark side (pixels) and the accepted score."""

    mark: MarkGeometry
    bank: Bank
    min_mark_px: float
    accept: float

    def check(self, ink: np.ndarray, face: Face, fit: Fit, max_px: float) -> Found | None:
        """The better of the fit and of its refit to all the ink on its model, verified."""
        model = self.model(fit, ink, max_px)
        if model is None:
            return None
        first = self.verify(ink, face, model)
        if first is not None and first.score >= SURE_SCORE:
            return first
        refit = self.refit(ink, model)
        second = self.model(refit, ink, max_px) if refit is not None else None
        return better(first, self.verify(ink, face, second) if second is not None else None)

    def model(self, fit: Fit, ink: np.ndarray, max_px: float) -> Model | None:
        """The mark's model mapped through `fit` into the crop; None if its size or shape is
        implausible, or if it leaves so much of its arrows without ink that it cannot be accepted."""
        sv = singular_values(fit.a)
        size = math.sqrt(sv[0] * sv[1])
        if size < self.min_mark_px or sv[1] > max_px or sv[1] < MIN_ASPECT * sv[0]:
            return None
        polys = [p @ fit.a.T + fit.b for p in self.mark.parts]
        pts = np.vstack(polys)
        margin = 0.15 * size + 2
        x0, y0 = np.maximum(np.floor(pts.min(axis=0) - margin).astype(int), 0)
        x1, y1 = np.minimum(np.ceil(pts.max(axis=0) + margin).astype(int), ink.shape[::-1])
        if x1 - x0 < 4 or y1 - y0 < 4:
            return None
        shape, shift = (int(y1 - y0), int(x1 - x0)), np.array([x0, y0])
        arrows = filled(polys[:2], shift, shape)
        if np.count_nonzero(arrows & (ink[y0:y1, x0:x1] > 0)) < self.accept * np.count_nonzero(arrows):
            return None
        bar = filled(polys[2:], shift, shape)
        placed = [q @ fit.a.T + fit.b for q in (self.mark.square, self.mark.gap, self.mark.gap_line)]
        t = round(0.05 * size) + 1
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * t + 1, 2 * t + 1))
        gap = cv2.erode(filled(placed[1:2], shift, shape).view(np.uint8), disk)
        mid = np.round((placed[2] - shift) * 16).astype(np.int32)
        cv2.line(gap, tuple(mid[0]), tuple(mid[1]), 1, 1, shift=4)  # even where the tolerance closes the gap
        near = (cv2.dilate((arrows | bar).view(np.uint8), disk) > 0) & (gap == 0)
        wings = filled([w @ fit.a.T + fit.b for w in self.mark.wings], shift, shape)
        return Model(fit, (int(x0), int(y0), int(x1), int(y1)), arrows, bar, near, gap > 0, wings,
                     filled(placed[:1], shift, shape))

    def refit(self, ink: np.ndarray, model: Model) -> Fit | None:
        """A new fit of the whole mark to the ink that lies on the model (all its parts, whatever blobs
        they came from): it corrects a fit made from some of the parts."""
        x0, y0, x1, y1 = model.window
        on_model = (ink[y0:y1, x0:x1] > 0) & model.near
        if np.count_nonzero(on_model) < 0.04 * self.min_mark_px ** 2:
            return None
        canon = canonical(on_model.view(np.uint8), (float(x0), float(y0)))
        if canon is None:
            return None
        return best_fit(self.bank.similarities(canon[0])[WHOLE_MARK], canon, self.bank.templates[WHOLE_MARK])

    def verify(self, ink: np.ndarray, face: Face, model: Model) -> Found | None:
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
        gap = np.count_nonzero(win & model.gap) / max(1, int(np.count_nonzero(model.gap)))
        bar = np.count_nonzero(win & model.bar) / max(1, int(np.count_nonzero(model.bar)))
        wings = np.count_nonzero(win & model.wings) / max(1, int(np.count_nonzero(model.wings)))
        paper_gap = _paper_gap(face.gray[y0:y1, x0:x1], win, model)
        d = direction(model.fit)
        tip = model.fit.a @ self.mark.tip + model.fit.b
        score = (cover / (1 + 4 * stray) * (1 - gap) * min(1.0, wings / 0.75) * float(np.clip(paper_gap / 0.8, 0, 1))
                 * (0.6 + 0.4 * bar))
        evidence = (cover, stray, gap, bar, wings, paper_gap)
        return Found(float(score), (float(d[0]), float(d[1])), (float(tip[0]), float(tip[1])), evidence)
