"""Segmentation on the grid: foreground from depth or colour, its connected parcels, grown down to the belt.

With depth, the foreground is what stands between `min_height_mm` and `max_height_mm` above the
belt, inside its width; without (a plain video), what differs from the belt's colour. Each
connected piece of it is one parcel, parted by a watershed on the colour image where depth steps
run between touching parcels; each parcel then takes in the low band just above the belt that
touches it, so that its box and its side faces reach down to the belt.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.detect.belt.settings import LOW_BAND_MM, BeltDetectorSettings


def depth_foreground(depth: np.ndarray, points: np.ndarray, s: BeltDetectorSettings) -> np.ndarray:
    """Grid pixels whose point (belt frame) stands on the belt: between the height limits, within
    its width (a small opening drops lone pixels, a closing fills small holes)."""
    y, z = points[..., 1], points[..., 2]
    fg = (depth > 0) & (z >= s.min_height_mm) & (z <= s.max_height_mm) & (np.abs(y) <= s.belt_width_mm / 2)
    fg8 = fg.astype(np.uint8)
    fg8 = cv2.morphologyEx(fg8, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))
    fg8 = cv2.morphologyEx(fg8, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    return fg8 > 0


def depth_edges(depth: np.ndarray, jump_mm: float) -> np.ndarray:
    """Grid pixels next to a depth step larger than `jump_mm` (or next to missing depth)."""
    d = depth
    edges = np.zeros(d.shape, bool)
    dx = np.abs(d[:, 1:] - d[:, :-1]) > jump_mm
    dy = np.abs(d[1:] - d[:-1]) > jump_mm
    edges[:, 1:] |= dx
    edges[:, :-1] |= dx
    edges[1:] |= dy
    edges[:-1] |= dy
    return edges | (d <= 0)


@dataclass(frozen=True, slots=True, eq=False)
class BeltColour:
    """The belt's colour without depth: the median Lab colour of the region of interest in the
    first frame and its robust spread (scaled median absolute deviation, at least 2 per channel)."""

    median: np.ndarray  # (3,) Lab
    spread: np.ndarray  # (3,)

    @classmethod
    def learn(cls, small: np.ndarray, roi: np.ndarray) -> BeltColour:
        """The colour of the grid image `small` (BGR) within `roi`, taken for the belt's."""
        ref = _lab(small)[roi.reshape(-1)]
        med = np.median(ref, axis=0)
        return cls(med, np.median(np.abs(ref - med), axis=0) * 1.4826 + 2.0)


def colour_foreground(small: np.ndarray, roi: np.ndarray, belt: BeltColour, threshold: float) -> np.ndarray:
    """Grid pixels within `roi` further than `threshold` robust standard deviations from the
    belt's colour (an opening drops specks, a closing fills a parcel's print)."""
    dist = np.sqrt((((_lab(small) - belt.median) / belt.spread) ** 2).sum(axis=1)).reshape(roi.shape)
    fg8 = ((dist > threshold) & roi).astype(np.uint8)
    fg8 = cv2.morphologyEx(fg8, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    fg8 = cv2.morphologyEx(fg8, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    return fg8 > 0


def _lab(small: np.ndarray) -> np.ndarray:
    """The grid image's pixels in Lab, (N, 3) float32."""
    return cv2.cvtColor(small, cv2.COLOR_BGR2Lab).reshape(-1, 3).astype(np.float32)


def components(small: np.ndarray, fg: np.ndarray, seeds: np.ndarray, s: BeltDetectorSettings) -> np.ndarray:
    """Label image (int32, 0 = background): one label per parcel. Each connected piece of
    `seeds` big enough for a parcel seeds a watershed of the foreground `fg` on the colour image."""
    min_seed = max(4, s.min_area_px // (s.scale * s.scale) // 4)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(seeds.astype(np.uint8), connectivity=4)
    markers = np.zeros(fg.shape, np.int32)
    k = 0
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] >= min_seed:
            k += 1
            markers[labels == i] = k + 1
    if k == 0:
        return np.zeros(fg.shape, np.int32)
    markers[~fg] = 1
    cv2.watershed(small, markers)
    out = markers - 1
    out[(out < 1) | ~fg] = 0
    return out


def extend_down(labels: np.ndarray, depth: np.ndarray, points: np.ndarray, roi: np.ndarray,
                s: BeltDetectorSettings, focal_px: float) -> np.ndarray:
    """Grow each parcel into the band just above the belt (below min_height_mm) that touches it,
    so boxes and side faces reach down to the belt; flat things on their own stay out."""
    z, y_mm = points[..., 2], points[..., 1]
    low = (depth > 0) & (z >= LOW_BAND_MM) & (z < s.min_height_mm) & (np.abs(y_mm) <= s.belt_width_mm / 2) & roi
    if not low.any() or labels.max() == 0:
        return labels
    cell_mm = float(np.median(depth[depth > 0])) * s.scale / focal_px
    steps = int(np.ceil(s.min_height_mm / max(cell_mm, 1.0))) + 1
    # only the window around the parcels can change: `steps` cells of growth at most
    x, y, w, h = cv2.boundingRect((labels > 0).astype(np.uint8))
    win = (slice(max(0, y - steps), y + h + steps), slice(max(0, x - steps), x + w + steps))
    grown = labels[win].astype(np.uint16)
    low = low[win]
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(steps):
        wider = cv2.dilate(grown, kernel)
        add = low & (grown == 0) & (wider > 0)
        if not add.any():
            break
        grown[add] = wider[add]
    out = labels.copy()
    out[win] = grown
    return out
