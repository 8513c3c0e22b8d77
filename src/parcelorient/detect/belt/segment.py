"""Segmentation on the grid: foreground from depth or colour, its connected parcels, grown down to the belt.

With depth, the foreground is what stands between `min_height_mm` and `max_height_mm` above the
belt, inside its width; without (a plain video), what differs from the belt's colour. Each
connected piece of it is one parcel, parted by a watershed on the colour image where depth steps
run between touching parcels; each parcel then takes in the low band just above the belt that
touches it, so that its box and its side faces reach down to the belt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.detect.belt.grid import Grid
from parcelorient.detect.belt.settings import LOW_BAND_MM, BeltDetectorSettings


FILL_STEPS = 8  # holes up to this many grid cells from their edge are filled
GROOVE_MM = 4.0  # a seam: at least this much farther than the surfaces on both sides of it ...
GROOVE_SPREAD = 2.5  # ... and this many times what noise alone gives there (the top-hat's median)
SEAM_MM = 40.0  # ... along a line at least this long
SEAM_RUN_MM = 20.0  # ... made of straight runs at least this long
NOISE_CLIP = 2.5  # the depth noise's core: within this many robust standard deviations
_CLIPPED_VARIANCE = 1.0 - 2.0 * NOISE_CLIP * math.exp(-NOISE_CLIP ** 2 / 2) / math.sqrt(2 * math.pi) / math.erf(
    NOISE_CLIP / math.sqrt(2))  # the share of a normal distribution's variance within +-NOISE_CLIP sigma


def segmentation_depth(depth: np.ndarray) -> np.ndarray:
    """The grid's depth as the segmentation reads it: holes (no data, 0) filled from the
    farthest surface around them, FILL_STEPS cells deep at most (farthest, because a hole
    along a parcel's edge must not grow the parcel; a hole inside a top is all top around),
    then narrow ridges taken off (a closing, 5 x 5: a cable or a strap over a parcel is no
    step, no slope and no second level of it). What is measured reads the depth as it came
    (`valid`: where it has data)."""
    out = depth.copy()
    for _ in range(FILL_STEPS):
        holes = out <= 0
        if not holes.any():
            break
        farthest = cv2.dilate(out, np.ones((3, 3), np.uint8))
        out[holes] = farthest[holes]
    return cv2.morphologyEx(out, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))


def unmeasured_edges(raw: np.ndarray, jump_mm: float) -> np.ndarray:
    """The grid pixels without depth (0 in `raw`) that part two surfaces: each hole whose rim
    (the measured pixels around it) spans more than `jump_mm` in depth, such as the band a stereo
    camera leaves beside a near surface. A hole within one surface (its rim all one level) is
    none: it is filled and seeds as its surface."""
    holes = (raw <= 0).astype(np.uint8)
    if not holes.any():
        return holes > 0
    grown = cv2.dilate(holes, np.ones((3, 3), np.uint8))
    n, found = cv2.connectedComponents(grown, connectivity=8)
    labels = np.asarray(found, dtype=np.intp)
    rim = (grown > 0) & (raw > 0)
    lo = np.full(n, np.inf, np.float32)
    hi = np.zeros(n, np.float32)
    np.minimum.at(lo, labels[rim], raw[rim])
    np.maximum.at(hi, labels[rim], raw[rim])
    parts = (hi - lo > jump_mm) | (hi == 0)  # no rim at all: nothing to fill it from
    parts[0] = False
    return (holes > 0) & parts[labels]


def seams(farthest: np.ndarray, fg: np.ndarray, cell_mm: float, tops: np.ndarray | None = None) -> np.ndarray:
    """Grid pixels on a seam between touching parcels: a gap or the groove their rounded edges
    make, a valley at most six cells wide that lies farther than the surfaces on both its sides
    (the depth's morphological top-hat: what an opening, 7 x 7, takes away) and runs as a line at
    least SEAM_MM long, made of straight runs at least SEAM_RUN_MM long. A valley is one by
    GROOVE_MM, or by GROOVE_SPREAD times the top-hat's median over the parcels `fg` (what noise
    alone gives at this distance, this grid and this camera's noise, whether fine-grained or
    smooth), whichever is more; noise gives specks and clusters, which the straight runs and the
    length leave out (clusters joined into 'lines' across noisy tops and cut them). A ridge (a
    cable over a parcel) and a step (a taller parcel beside) are no valley. Where noise breaks a
    seam's line, or it fades, the pixels that lie half as deep beside it, and those ahead of it
    along its line that lie on a run that way, join it.
    `farthest`: the farthest depth within each grid pixel's cell (a seam a pixel wide is all a
    cell shows of it); a cell without depth, 0, counts as far away, and is no seam itself.
    `cell_mm`: the grid's spacing at the parcels' distance. The seams are given on and around
    `fg` (within what the joining can reach of it); farther off, where nothing is segmented, they
    are not worked out. `tops` (labels, 0 for none), where given, are the surfaces the depth's
    steps part: each is judged by its own noise as well, a valley on it needing the larger of the
    threshold above and GROOVE_SPREAD times its own median (`_own_grooves`)."""
    measured = farthest > 0
    far = np.where(measured, farthest, np.float32(1e6)).astype(np.float32)
    valley = far - cv2.morphologyEx(far, cv2.MORPH_OPEN, np.ones((7, 7), np.uint8))
    on = fg & measured
    spread = float(np.median(valley[on])) if np.count_nonzero(on) >= 50 else 0.0
    groove: float | np.ndarray = max(GROOVE_MM, GROOVE_SPREAD * spread)
    if tops is not None:
        groove = _own_grooves(valley, on, tops, float(groove))
    deep = _straight_runs(measured & (valley > groove), max(3, int(np.ceil(SEAM_RUN_MM / max(cell_mm, 1e-3)))))
    _, pieces, stats, _ = cv2.connectedComponentsWithStats(deep.astype(np.uint8), connectivity=8)
    lines = np.hypot(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]) * cell_mm >= SEAM_MM
    lines[0] = False
    strong = lines[np.asarray(pieces, dtype=np.intp)]
    # noise breaks a seam's line, and it fades where a tilt lifts one side: the pixels beside it
    # that lie half as deep join it (hysteresis), and so do those ahead of it along its line
    weak = measured & (valley > groove / 2)
    reach = int(np.ceil(SEAM_MM / max(cell_mm, 1e-3)))
    # the joining reaches `reach` pixels from a line, and looks two pixels beyond (the runs of
    # five); so within the box of fg grown by that much, it gives on fg what it gives on the whole grid
    out = np.zeros(fg.shape, bool)
    x, y, w, h = cv2.boundingRect(fg.view(np.uint8))
    if w == 0:
        return out
    margin = reach + 6
    win = (slice(max(0, y - margin), y + h + margin), slice(max(0, x - margin), x + w + margin))
    strong, weak = strong[win], weak[win]
    near_strong = cv2.dilate(strong.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    out[win] = strong | (near_strong & weak) | _continued(strong, weak, reach)
    return out


def _own_grooves(valley: np.ndarray, on: np.ndarray, tops: np.ndarray, groove: float) -> np.ndarray:
    """Per grid pixel, the depth a valley needs to be a seam, where `tops` says which surface each
    pixel is on: GROOVE_SPREAD times the median valley over that surface's measured parcel pixels
    (`on`; 50 of them at least), where that is more than `groove`: a carton noisier than the
    others in view, whose noise passes the threshold they all set, in tangles that cut it."""
    labels = np.where(on, tops, 0).ravel()
    counts = np.bincount(labels, minlength=int(tops.max()) + 1)
    values = valley.ravel()[np.argsort(labels, kind="stable")]  # grouped by surface, in label order
    ends = np.cumsum(counts)
    per_top = np.full(len(counts), groove, np.float32)
    for r in np.flatnonzero(counts[1:] >= 50) + 1:  # label 0, off every top, keeps `groove`
        per_top[r] = max(groove, GROOVE_SPREAD * float(np.median(values[ends[r] - counts[r]:ends[r]])))
    return per_top[tops]


def _straight_runs(mask: np.ndarray, length: int) -> np.ndarray:
    """The pixels of `mask` on a straight run of at least `length` pixels of it, in one of 16
    directions (an opening by a line that long): a groove is straight for a while, and noise
    above the threshold makes specks and clusters, seldom a run."""
    m = mask.astype(np.uint8)
    out = np.zeros(mask.shape, bool)
    half = (length - 1) / 2.0
    size = 2 * int(np.ceil(half)) + 1
    mid = size // 2
    for k in range(16):
        c, s = float(np.cos(np.pi * k / 16)), float(np.sin(np.pi * k / 16))
        line = np.zeros((size, size), np.uint8)
        du, dv = round(half * c), round(half * s)
        cv2.line(line, (mid - du, mid - dv), (mid + du, mid + dv), 1)
        out |= cv2.morphologyEx(m, cv2.MORPH_OPEN, line) > 0
    return out


def _continued(strong: np.ndarray, weak: np.ndarray, reach: int) -> np.ndarray:
    """The seam lines `strong` carried on along their own direction through the `weak` pixels,
    `reach` pixels at most. In each of eight directions, the straight runs of the lines that way
    (an opening by a line seven pixels long) grow through the neighbours within 30 degrees of
    it, ahead and behind, that are weak, on no line, and on a run of weak pixels five long that
    way: only where a faint groove goes on in line does a seam follow it. Noise makes up to
    two thirds of a flat top's pixels weak, through which growth by neighbours alone spread
    over whole tops; it seldom makes five in a row."""
    lines = strong.astype(np.uint8)
    free = (weak & ~strong).astype(np.uint8)
    out = np.zeros(strong.shape, bool)
    for k in range(8):
        c, s = float(np.cos(np.pi * k / 8)), float(np.sin(np.pi * k / 8))
        run = np.zeros((7, 7), np.uint8)
        cv2.line(run, (3 - round(3 * c), 3 - round(3 * s)), (3 + round(3 * c), 3 + round(3 * s)), 1)
        straight = cv2.morphologyEx(lines, cv2.MORPH_OPEN, run)
        if not straight.any():
            continue
        short = np.zeros((5, 5), np.uint8)
        cv2.line(short, (2 - round(2 * c), 2 - round(2 * s)), (2 + round(2 * c), 2 + round(2 * s)), 1)
        in_line = cv2.morphologyEx(free, cv2.MORPH_OPEN, short)  # weak pixels on a run that way
        ahead, allowed, grown = _ahead(c, s), cv2.bitwise_or(in_line, straight), straight
        for _ in range(reach):
            wider = cv2.bitwise_and(cv2.dilate(grown, ahead), allowed)
            if np.count_nonzero(wider) == np.count_nonzero(grown):
                break
            grown = wider
        out |= grown > 0
    return out


def _ahead(vx: float, vy: float) -> np.ndarray:
    """The 3 x 3 structuring element of the neighbours ahead of and behind a line of direction
    (vx, vy): those within 30 degrees of it either way, and the centre."""
    kernel = np.zeros((3, 3), np.uint8)
    kernel[1, 1] = 1
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if (dx or dy) and abs(dx * vx + dy * vy) / np.hypot(dx, dy) >= np.cos(np.radians(30.0)):
                kernel[dy + 1, dx + 1] = 1
    return kernel


def noise_mm(depth: np.ndarray, where: np.ndarray) -> float:
    """The depth's noise (an RMS, mm) over the grid pixels `where`, from the second difference
    along every other row (d[i-1] - 2 d[i] + d[i+1]: a surface's slope cancels out, and white
    noise of RMS s gives an RMS of s * sqrt 6) away from the edges of `where` (two pixels in:
    flying pixels lie along them): the RMS of those within NOISE_CLIP robust standard deviations
    (the noise's core, as a top face's band needs it; edges and outliers fall outside), made up
    for what the clip takes off a normal distribution. Not their median, which depth in whole
    millimetres rounds to a step (0 or 1.48 mm where the noise is 2). 0 where there are too few
    pixels."""
    inner = cv2.erode(where.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0  # not the edges' flying pixels
    d, m = depth[::2], inner[::2] & (depth[::2] > 0)
    ok = m[:, :-2] & m[:, 1:-1] & m[:, 2:]
    second = (d[:, :-2] - 2.0 * d[:, 1:-1] + d[:, 2:])[ok]
    if second.size < 50:
        return 0.0
    spread = max(1.4826 * float(np.median(np.abs(second))), 1.0)
    core = second[np.abs(second) <= NOISE_CLIP * spread]
    return float(np.sqrt(np.mean(np.square(core, dtype=np.float64)) / (6.0 * _CLIPPED_VARIANCE)))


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


def components(small: np.ndarray, fg: np.ndarray, seeds: np.ndarray, s: BeltDetectorSettings,
               scale: int) -> np.ndarray:
    """Label image (int32, 0 = background): one label per parcel. Each connected piece of
    `seeds` big enough for a parcel seeds a watershed of the foreground `fg` on the colour image
    (a grid of every `scale`-th pixel)."""
    min_seed = max(4, s.min_area_px // (scale * scale) // 4)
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
                s: BeltDetectorSettings, grid: Grid) -> np.ndarray:
    """Grow each parcel into the band just above the belt (below min_height_mm) that touches it,
    so boxes and side faces reach down to the belt; flat things on their own stay out."""
    z, y_mm = points[..., 2], points[..., 1]
    low = (depth > 0) & (z >= LOW_BAND_MM) & (z < s.min_height_mm) & (np.abs(y_mm) <= s.belt_width_mm / 2) & roi
    if not low.any() or labels.max() == 0:
        return labels
    cell_mm = grid.cell_mm(float(np.median(depth[depth > 0])))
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
