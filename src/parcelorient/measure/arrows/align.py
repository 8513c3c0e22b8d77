"""Step 4 of the mark finder: near misses aligned in grey levels (see parcelorient.measure.arrows).

A small or obliquely seen mark is blurred beyond what ink masks hold. The mark's model, drawn
anti-aliased and blurred as the camera blurs, is fitted to the face's grey image by OpenCV's ECC
(enhanced correlation coefficient) affine alignment, starting from a fit that verification
rejected; it is a mark if it correlates well, stays in the face, keeps about the fitted size and
shape, and fits clearly better pointing its way than turned by a quarter or half turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.measure.arrows.hypotheses import UP, Fit, rotation, singular_values
from parcelorient.measure.arrows.ink import Face
from parcelorient.measure.arrows.verify import MIN_ASPECT, Found, MarkGeometry, filled

_ALIGN_ACCEPT = 0.85  # a fit the ink masks reject is a mark if its grey image correlates this well with the mark's
_ALIGN_MARGIN = 0.05  # ... and this much better than aligned from the fit turned by a quarter or half turn
ALIGNED = 2  # the fits aligned per polarity where none verifies: those that came nearest
_ALIGN_MAX_PX = 48.0  # ... if no larger than this (mark side, pixels): larger marks' strokes resolve
_ALIGN_BLUR_PX = 0.8  # the camera's blur, as the standard deviation of a Gaussian, in pixels


def _window(face: Face, corners: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(grey image, region, origin) of the face around the mark's square (`corners`, crop pixels), a
    mark's `size` wider each way (how far the alignment may move it); None where that is too small."""
    h, w = face.gray.shape
    x0, y0 = np.maximum(np.floor(corners.min(axis=0) - size).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(corners.max(axis=0) + size).astype(int) + 1, (w, h))
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    gray = face.gray[y0:y1, x0:x1].astype(np.float32)
    region = np.ascontiguousarray(face.region[y0:y1, x0:x1])
    return gray, region, np.array([x0, y0], np.float64)


def _quarter_turns(template: np.ndarray, scale: float, gray: np.ndarray, region: np.ndarray, origin: np.ndarray,
                   fit: Fit) -> list[tuple[float, np.ndarray]] | None:
    """(correlation, warp) of the template aligned from the fit turned by 0, 90, 180 and 270 degrees;
    None as soon as the fit as it is correlates too little to be accepted."""
    n = template.shape[0]
    c = (n - 1) / 2
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-4)
    aligned = []
    for quarter in range(4):
        a = fit.a @ rotation(quarter * math.pi / 2)
        # template pixel x -> template frame (x - c) / scale -> window a p + b - origin
        warp: np.ndarray = np.hstack([a / scale, (fit.b - origin - a @ (c, c) / scale)[:, None]]).astype(np.float32)
        try:
            rho, warp = cv2.findTransformECC(template, gray, warp, cv2.MOTION_AFFINE, criteria, region, 1)
        except cv2.error:  # the alignment diverged or left the image
            rho = -1.0
        aligned.append((float(rho), warp))
        if quarter == 0 and rho < _ALIGN_ACCEPT:
            return None
    return aligned


@dataclass(frozen=True, slots=True)
class Aligner:
    """Step 4 with the finder's accepted score: an alignment that correlates _ALIGN_ACCEPT scores just
    that, a perfect one scores 1."""

    mark: MarkGeometry
    accept: float

    def align(self, face: Face, fit: Fit, max_px: float, dark: bool) -> Found | None:
        """The mark's model aligned to the face's grey image from `fit` (see the module doc, step 4),
        if it correlates well enough, lies in the face, keeps about the fitted size and shape, and
        fits clearly better pointing its way than aligned from the fit turned by 90, 180 or 270
        degrees (a blur of ink that any of them fits as well tells no direction)."""
        sv = singular_values(fit.a)
        size = math.sqrt(sv[0] * sv[1])
        if size > _ALIGN_MAX_PX:
            return None
        scale = max(size, 24.0)  # template pixels per mark side: at least 24, so that its parts resolve
        template = self._template(scale, size, dark)
        window = _window(face, self.mark.square @ fit.a.T + fit.b, size)
        if window is None:
            return None
        gray, region, origin = window
        aligned = _quarter_turns(template, scale, gray, region, origin, fit)
        if aligned is None:
            return None
        rho, warp = aligned[0]
        if rho - max(r for r, _ in aligned[1:]) < _ALIGN_MARGIN:
            return None
        return self._accepted(face, rho, warp, (template.shape[0] - 1) / 2, scale, origin, size, max_px)

    def _template(self, scale: float, size: float, dark: bool) -> np.ndarray:
        """The mark's model drawn `scale` pixels a side, anti-aliased and blurred as the camera blurs
        a mark of `size` pixels: 0 on the ink, 1 on the paper (the other way round for light ink).
        It is n x n pixels, n odd, the mark's centre at pixel (n - 1) / 2 each way."""
        n = int(round(1.5 * scale)) | 1  # the mark (0.44 of its side from the centre) with paper around it
        c = (n - 1) / 2
        template: np.ndarray = np.ones((n, n), np.float32)
        cv2.fillPoly(template, [np.round((p * scale + c) * 16).astype(np.int32) for p in self.mark.parts], 0.0,
                     lineType=cv2.LINE_AA, shift=4)
        template = cv2.GaussianBlur(template, (0, 0), _ALIGN_BLUR_PX * scale / size)
        if not dark:
            template = 1.0 - template
        return template

    def _accepted(self, face: Face, rho: float, warp: np.ndarray, c: float, scale: float, origin: np.ndarray,
                  size: float, max_px: float) -> Found | None:
        """The mark that the warp aligned (template centre `c`, `scale` pixels a side) puts in the crop,
        if it keeps about the fitted `size` and shape and lies in the face; scored by its correlation."""
        a = warp[:, :2].astype(np.float64) * scale
        b = warp[:, :2].astype(np.float64) @ (c, c) + warp[:, 2] + origin
        sv2 = singular_values(a)
        size2 = math.sqrt(sv2[0] * sv2[1])
        if not (0.7 * size <= size2 <= 1.5 * size and sv2[1] >= MIN_ASPECT * sv2[0] and sv2[1] <= max_px):
            return None
        shape = filled([p @ a.T + b for p in self.mark.parts], np.zeros(2), face.region.shape)
        if not shape.any() or np.count_nonzero(shape & (face.region > 0)) < 0.9 * np.count_nonzero(shape):
            return None
        d = a @ UP
        d = d / max(float(np.linalg.norm(d)), 1e-9)
        tip = a @ self.mark.tip + b
        score = self.accept + (1.0 - self.accept) * (rho - _ALIGN_ACCEPT) / (1.0 - _ALIGN_ACCEPT)
        return Found(float(score), (float(d[0]), float(d[1])), (float(tip[0]), float(tip[1])), (rho,))
