"""Open flaps parted from their carton: a sloping region hinged on a neighbour's top is no parcel.

An open carton's outer flaps are hinged along its top's long edges. Opened part way (the
simulator's open cartons: 20 to 90 degrees from flat out), a flap is a plane that rises from its
carton's top edge away from the carton. Where the crease of its hinge parts it from the top, it
is a region of its own, and where it rises too gently to be all slope (`faces.top_face`: steeper
than MAX_TILT, about 24 degrees, with almost nothing level) it would be taken for a parcel. A
region seen from above is such a flap when
  - the plane fitted to its points (their 5th to 95th percentile of height: no flying pixel
    tilts it) rises by FLAP_TILT (about 14 degrees) or more: a parcel's top tilts less on a belt
    (up to about 10 degrees);
  - its heights spread evenly between its lowest and highest points, as a plane's do (EVEN):
    a parcel seen at a slant, with its side below its top, has most of its points at the top;
  - its lowest points (the 5th percentile) lie within a top face's reach (`plateau`) of the top
    of a region it touches, the hinge, and its middle above that top;
  - and it rises away from that region.
A parcel beside another stands on the belt: its side falls to the belt, so its lowest points lie
far below its neighbour's top, and it is kept. The flap's pixels are no parcel's: they are taken
out of the label image (its carton keeps its own region, a flap being no part of its footprint).

A camera beside the belt sees the same flap above its carton's near face, in the frame in which
the faces it sees squarely lie level (`detector.facing`, given as `turn`): there a parcel's faces
stand upright whichever way it is turned on the belt (turned, a face's distance from the camera
changes along the belt, not with height), and a flap leans: it comes towards or goes away from
the camera as it rises, by FLAP_TILT or more (one hinged along the belt, opened less than about
76 degrees), or, hinged across the belt and seen end on, fits no plane facing the camera at all.
The hinge is the carton's highest points (its 95th percentile of height: from the side its top
shows at a slant, if at all), and which way a face seen from the side rises says nothing of where
its carton is, so that last test is the top camera's only. A parcel standing on another, seen
from the side, shows its upright face above the lower one's top: it does not lean, and is kept;
a flap standing straight up does not lean either, and stays a region of its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.detect.belt.faces import level_pixels, plane_rise

FLAP_TILT = 0.25
EVEN = 2.0  # a plane's median height lies no more than this times further from its lowest than its highest
HINGE_CELLS = 2  # grid pixels between a flap and its carton's region: the crease's width
MIN_CELLS = 10


@dataclass(frozen=True, slots=True, eq=False)
class _Region:
    """One region of the label image as a flap is judged: its pixels with depth, the middle of
    its points on the belt, its plane's rise along x and y (in the frame its camera sees faces
    squarely in: the belt frame from above), its heights (5th, 50th and 95th percentiles) and
    its top (the median height of its level pixels, or of all of them)."""

    mask: np.ndarray
    centre: np.ndarray
    rise: tuple[float, float]
    heights: tuple[float, float, float]
    top: float


def drop_open_flaps(labels: np.ndarray, points: np.ndarray, valid: np.ndarray, plateau: float,
                    turn: np.ndarray | None = None) -> np.ndarray:
    """The label image (0: no parcel) without the regions that are open flaps of a neighbour
    (module docstring); `points`: the grid's belt-frame points, `valid`: where depth was measured,
    `turn`: for a camera beside the belt, the rotation into the frame it sees faces squarely in
    (`detector.facing`; None for one above)."""
    n = int(labels.max())
    if n < 2:
        return labels
    level = _level_around(labels, points)
    regions = {k: r for k in range(1, n + 1)
               if (r := _region((labels == k) & valid, points, level, turn)) is not None}
    out = labels
    grow = np.ones((2 * HINGE_CELLS + 1, 2 * HINGE_CELLS + 1), np.uint8)
    for k, r in regions.items():
        low, mid, high = r.heights
        lean = math.hypot(*r.rise) if turn is None else abs(r.rise[1])  # from the side: up, not along the belt
        if lean < FLAP_TILT or mid - low > EVEN * (high - mid):
            continue
        ring = (cv2.dilate(r.mask.view(np.uint8), grow) > 0) & ~r.mask
        for q in np.unique(labels[ring]):
            carton = regions.get(int(q)) if q != k else None
            if carton is None:
                continue
            top = carton.top if turn is None else carton.heights[2]
            hinged = abs(low - top) <= plateau and mid > top
            if hinged and (turn is not None or float((r.centre - carton.centre) @ np.asarray(r.rise)) > 0):
                out = np.where(labels == k, 0, out)
                break
    return out


def _level_around(labels: np.ndarray, points: np.ndarray) -> np.ndarray:
    """`faces.level_pixels` over the window that holds every parcel and the 2 cells its 5 x 5
    derivatives reach beyond it (False outside): the rest of the grid is the belt's."""
    x, y, w, h = cv2.boundingRect((labels > 0).astype(np.uint8))
    around = (slice(max(0, y - 2), y + h + 2), slice(max(0, x - 2), x + w + 2))
    level = np.zeros(labels.shape, bool)
    level[around] = level_pixels(np.ascontiguousarray(points[around]))
    return level


def _region(mask: np.ndarray, points: np.ndarray, level: np.ndarray, turn: np.ndarray | None) -> _Region | None:
    """The region of pixels `mask` (None for fewer than MIN_CELLS), its plane fitted to the
    points between its 5th and 95th percentile of height (no flying pixel tilts it), turned by
    `turn` where it is given."""
    if np.count_nonzero(mask) < MIN_CELLS:
        return None
    bx, by, bw, bh = cv2.boundingRect(mask.view(np.uint8))
    win = (slice(by, by + bh), slice(bx, bx + bw))  # its box: its pixels in the same order, far fewer to look at
    pts = points[win][mask[win]]
    low, mid, high = (float(h) for h in np.percentile(pts[:, 2], (5, 50, 95)))
    inner = pts[(pts[:, 2] >= low) & (pts[:, 2] <= high)]
    flat = mask[win] & level[win]
    top = float(np.median(points[win][..., 2][flat if flat.any() else mask[win]]))
    rise = plane_rise(inner if turn is None else inner @ turn.T)
    return _Region(mask, pts[:, :2].mean(axis=0), rise, (low, mid, high), top)
