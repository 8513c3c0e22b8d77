"""MarkArrows: the default ArrowFinder, which runs the steps of parcelorient.measure.arrows.

The face's ink (step 1) is searched dark first and light only where dark ink holds no sure mark;
in each polarity the most similar fits (step 2) are verified (step 3) until one is sure, and where
none is accepted, the nearest misses are aligned in grey levels (step 4). A strongly coloured face
with no accepted mark is searched again in its brightest colour channel.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from parcelorient.measure.arrows.align import ALIGNED, Aligner
from parcelorient.measure.arrows.hypotheses import Bank, Fit, blobs, hypotheses
from parcelorient.measure.arrows.ink import Face, Vec, face_of, ink_masks
from parcelorient.measure.arrows.verify import SURE_SCORE, Found, MarkGeometry, Verifier, better
from parcelorient.measure.base import image_direction_deg
from parcelorient.types import ArrowDirection, Detection, Frame

logger = logging.getLogger(__name__)

_MAX_CHECKED = 5  # the most similar fits verified per polarity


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
        mark = MarkGeometry.iso780()
        self._bank = Bank.of_mark(mark.parts)
        self._verifier = Verifier(mark, self._bank, self._min_mark_px, self._accept)
        self._aligner = Aligner(mark, self._accept)

    def find(self, frame: Frame, detection: Detection) -> tuple[ArrowDirection, float, float | None, Vec | None]:
        """(direction, confidence, direction_deg, tip_uv) of the mark; see ArrowFinder."""
        face = face_of(frame, detection, self._erosion)
        if face is None:
            return ArrowDirection.NONE, 0.5, None, None
        best = self._best(face)
        if (best is None or best.score < self._accept) and face.channel is not None:
            best = better(best, self._best(replace(face, gray=face.channel)))
        if best is None or best.score < self._accept:
            score = 0.0 if best is None else best.score
            return ArrowDirection.NONE, 1.0 - 0.5 * score / self._accept, None, None
        du, dv = best.direction
        logger.debug("mark at %s, score %.2f, evidence %s", best.tip, best.score, [round(e, 2) for e in best.evidence])
        confidence = 0.5 + 0.5 * (best.score - self._accept) / (1.0 - self._accept)
        tip = (best.tip[0] + face.origin[0], best.tip[1] + face.origin[1])
        return ArrowDirection.from_image_vector(du, dv), float(confidence), image_direction_deg(du, dv), tip

    def _best(self, face: Face) -> Found | None:
        """The best verified mark in the face's grey image, dark or light ink, or None."""
        stroke_px = 0.3 * self._max_mark_frac * face.short_side  # the widest stroke of the largest mark
        dark, light = ink_masks(face, stroke_px, self._k_sigma, self._min_contrast)
        found = self._search(dark, face, True)
        if found is not None and found.score >= SURE_SCORE:
            return found  # dark ink is the common case: a sure mark there needs no look at light ink
        return better(found, self._search(light, face, False))

    def _search(self, ink: np.ndarray, face: Face, dark: bool) -> Found | None:
        """The best verified mark in one polarity's ink, or None."""
        max_px = self._max_mark_frac * face.short_side
        if max_px < self._min_mark_px:
            return None
        min_area = 0.04 * self._min_mark_px ** 2
        found = blobs(ink, min_area, 0.6 * max_px ** 2, 2.5 * max_px)
        fits = sorted(hypotheses(self._bank, ink, found), key=lambda f: f.similarity, reverse=True)
        best = None
        rejected: list[tuple[float, Fit]] = []
        for fit in fits[:_MAX_CHECKED]:
            checked = self._verifier.check(ink, face, fit, max_px)
            best = better(best, checked)
            if best is not None and best.score >= SURE_SCORE:
                return best  # fits come most similar first: the rest would not do better than sure
            if checked is not None:
                rejected.append((checked.score, fit))
        if best is not None and best.score >= self._accept:
            return best
        for _, fit in sorted(rejected, key=lambda r: r[0], reverse=True)[:ALIGNED]:  # the nearest misses
            best = better(best, self._aligner.align(face, fit, max_px, dark))
            if best is not None and best.score >= self._accept:
                break
        return best
