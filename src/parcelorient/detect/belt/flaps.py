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
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from parcelorient.detect.belt.faces import level_pixels, plane_rise

FLAP_TILT = 0.25
EVEN = 2.0  # a plane's median height lies no more than this times further from its lowest than its highest
HINGE_CELLS = 2  # grid pixels between a flap and its carton's region: the crease's width
MIN_CELLS = 10


def drop_open_flaps(labels: np.ndarray, points: np.ndarray, valid: np.ndarray, plateau: float) -> np.ndarray:
    """The label image (0: no parcel) without the regions that are open flaps of a neighbour
    (module docstring); `points`: the grid's belt-frame points, `valid`: where depth was measured."""
    n = int(labels.max())
    if n < 2:
        return labels
    level = level_pixels(np.ascontiguousarray(points))
    z = points[..., 2]
    regions = {}
    for k in range(1, n + 1):
        mask = (labels == k) & valid
        if np.count_nonzero(mask) >= MIN_CELLS:
            pts = points[mask]
            low, mid, high = (float(h) for h in np.percentile(pts[:, 2], (5, 50, 95)))
            inner = pts[(pts[:, 2] >= low) & (pts[:, 2] <= high)]
            flat = mask & level
            top = float(np.median(z[flat if flat.any() else mask]))
            regions[k] = (mask, pts[:, :2].mean(axis=0), plane_rise(inner), (low, mid, high), top)
    out = labels
    grow = np.ones((2 * HINGE_CELLS + 1, 2 * HINGE_CELLS + 1), np.uint8)
    for k, (mask, centre, rise, (low, mid, high), _) in regions.items():
        if math.hypot(*rise) < FLAP_TILT or mid - low > EVEN * (high - mid):
            continue
        ring = (cv2.dilate(mask.view(np.uint8), grow) > 0) & ~mask
        for q in np.unique(labels[ring]):
            if q == k or q not in regions:
                continue
            _, q_centre, _, _, q_top = regions[q]
            hinged = abs(low - q_top) <= plateau and mid > q_top
            if hinged and float((centre - q_centre) @ np.asarray(rise)) > 0:
                out = np.where(labels == k, 0, out)
                break
    return out
