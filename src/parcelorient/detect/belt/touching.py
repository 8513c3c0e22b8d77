"""Touching parcels split apart by their top faces, where no depth step parts them.

A region that holds two top faces either shows them at two levels (heights apart by `jump_mm`,
which the camera sees joined by the taller one's side as a ramp of small steps), or at one level
in a shape no single rectangle makes (parcelorient.detect.belt.split). Each face found then
seeds a watershed of the region on the colour image, which gives it its sides.

"Top" and "height" are those of the frame the points are given in: the belt frame for the top
camera, and for the side camera one whose vertical points across the belt towards it
(parcelorient.detect.belt.detector.facing), where its parcels' near faces are the tops. There a
parcel may show no face squarely at all (its end and its top seen at a slant, its near face out
of view): what of a region lies well in front of its nearest face is such a parcel (`_in_front`).
"""

from __future__ import annotations

import cv2
import numpy as np

from parcelorient.detect.belt.faces import level_pixels, top_face
from parcelorient.detect.belt.grid import Grid
from parcelorient.detect.belt.settings import PLATEAU_MM, BeltDetectorSettings
from parcelorient.detect.belt.split import MIN_CELLS, SQUARE, excess, label_top_faces

CONVEX = 0.95  # a region filling this share of its convex hull is convex
GAP = 0.25  # two levels are apart where this share of their own level pixels to the mm, or less, lies between

Window = tuple[slice, slice]


def split_touching(labels: np.ndarray, small: np.ndarray, points: np.ndarray, depth: np.ndarray, valid: np.ndarray,
                   centre_mm: np.ndarray, grid: Grid, s: BeltDetectorSettings,
                   plateau: float = PLATEAU_MM, shapes: bool = True) -> np.ndarray:
    """Split regions that hold two or more top faces (`_top_faces`): touching parcels whose
    heights differ too little for a depth step, or differ but meet where the camera sees the
    taller one's side in perspective (a ramp of small steps). Each face seeds a watershed of
    its region on the colour image, which gives it its sides. `plateau`: how far below a level
    its face reaches (settings.plateau_mm: more where the depth is noisier). `shapes`: whether
    faces at one level are parted by their shape too, or by level alone and only at levels with a
    gap between them (`_parted`; the side camera's near faces: seen in perspective, a lone yawed
    parcel's face and the edge of its end face beside it make no rectangle, and its face spreads
    over a range of distances; faces in one line along the belt are parted at their seams before;
    there, too, a piece in front of the nearest face is a face of its own: `_in_front`, and what
    of a region no face reached goes to the face it lies behind: `_reseed`)."""
    if s.min_face_mm == 0:
        return labels
    out, n = labels, int(labels.max())
    frame_maps = None
    for k in range(1, n + 1):
        comp8 = cv2.compare(labels, k, cv2.CMP_EQ)  # type: ignore[call-overload]  # cv2 stubs: no scalar src2
        x, y, w, h = cv2.boundingRect(comp8)
        win = (slice(y, y + h), slice(x, x + w))
        comp = (comp8[win] > 0) & valid[win]
        if np.count_nonzero(comp) * grid.scale * grid.scale < 2 * s.min_area_px:
            continue
        mm_per_px = grid.cell_mm(float(np.median(depth[win][comp][::4])))
        p = _levelled(points[win], comp, plateau)
        if _one_face(comp, p, win, mm_per_px, grid, s, plateau, shapes):
            continue
        if frame_maps is None:  # computed once, over the window that holds every parcel
            frame_maps = _frame_maps(labels, small, points, valid)
        seam, flat = frame_maps
        faces = _top_faces(comp, flat[win] & comp, p, win, (labels[win] > 0) & valid[win],
                           seam[win], mm_per_px, centre_mm, grid, s, plateau, shapes)
        if len(faces) < 2:
            continue
        if out is labels:
            out = labels.copy()
        n = _reseed(out, win, comp8[win] > 0, faces, small, k, n, None if shapes else points[win], s.jump_mm,
                    plateau / 2)
    return out


def _levelled(p: np.ndarray, comp: np.ndarray, plateau: float) -> np.ndarray:
    """The points `p` of a region (its pixels `comp`) with the tilt of its top taken out of their
    heights (faces.top_face: the plane of the plateau at its top), so that a top that tilts is
    one level, not a ramp of them; a taller or a lower parcel beside it stays apart by its height."""
    _, (a, b) = top_face(comp, p, plateau)
    if not (a or b):
        return p
    mid = p[comp].mean(axis=0)
    out = p.copy()
    out[..., 2] -= a * (p[..., 0] - mid[0]) + b * (p[..., 1] - mid[1])
    return out


def _frame_maps(labels: np.ndarray, small: np.ndarray, points: np.ndarray,
                valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The seam image (`_seam`) and the level pixels (`faces.level_pixels`) of the grid, worked out over the
    window that holds every parcel (zero and False outside it)."""
    bx, by, bw, bh = cv2.boundingRect((labels > 0).astype(np.uint8))
    around = (slice(max(0, by - 2), by + bh + 2), slice(max(0, bx - 2), bx + bw + 2))
    seam, flat = np.zeros(valid.shape, np.float32), np.zeros(valid.shape, bool)
    seam[around] = _seam(np.ascontiguousarray(small[around]), valid[around])
    flat[around] = level_pixels(np.ascontiguousarray(points[around]))
    return seam, flat


def _reseed(out: np.ndarray, win: Window, mine: np.ndarray, faces: list[np.ndarray], small: np.ndarray, k: int,
            n: int, facing: np.ndarray | None = None, tolerance_mm: float = 0.0, noise_mm: float = 0.0) -> int:
    """Relabel region `k` (its pixels `mine` in the window `win` of the label image `out`, in
    place) by a watershed on the colour image seeded by its `faces`: the first keeps `k`, the
    others take new labels after `n`. Returns the highest label now in use.
    What no face reaches (the watershed floods it from around the region) is, seen from above,
    the sides the tops show in perspective: it stays out, so that the region's extent is its top's
    (parcelorient.detect.belt.sides gives the box its sides). Seen from the side (`facing`: the
    window's points, in the frame whose vertical points towards that camera), the faces are the
    parcels' near faces and the rest is what that camera sees of them besides (a top from above,
    an end at a slant): each such pixel goes to the face it lies behind (`_behind`; `noise_mm`:
    how far a face's points scatter about its level), else to the face it lies nearest to in the
    image."""
    markers = np.where(mine, 0, 1).astype(np.int32)
    for j, face in enumerate(faces):
        markers[cv2.erode(face.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0] = j + 2
    cv2.watershed(np.ascontiguousarray(small[win]), markers)
    region = out[win]
    region[mine] = 0  # watershed lines between the faces, and what none of them reached
    for j in range(len(faces)):
        if j:
            n += 1
        region[mine & (markers == j + 2)] = n if j else k
    if facing is None:
        return n
    placed = mine & (markers >= 2)
    if not placed.any():
        return n
    _behind(region, placed, mine & ~placed, facing, tolerance_mm, noise_mm)
    left = mine & (region == 0)
    if left.any():
        placed = mine & (region > 0)
        _, nearest = cv2.distanceTransformWithLabels((~placed).astype(np.uint8), cv2.DIST_L2, 3,
                                                     labelType=cv2.DIST_LABEL_PIXEL)
        label_of = np.zeros(int(nearest.max()) + 1, region.dtype)
        label_of[nearest[placed]] = region[placed]  # each placed pixel is its own nearest
        region[left] = label_of[nearest[left]]
    return n


def _behind(region: np.ndarray, placed: np.ndarray, left: np.ndarray, p: np.ndarray, tolerance_mm: float,
            noise_mm: float) -> None:
    """Give each pixel `left` (its point in `p`, in the frame whose vertical points towards the
    camera, so that its second axis is the height above the belt, up or down) the label of the
    face it lies behind, in place: of the faces (`region`'s labels on its `placed` pixels) no
    farther from the camera than it (within `noise_mm`), spanning its place along the belt and
    reaching as high as it (within `tolerance_mm`), the farthest; 0 where there is none. Parcels
    side by side across the belt whose ends line up show those ends as one surface at a slant,
    each end joined to its own parcel's face, the nearer parcel's in front of the farther's."""
    labels = np.unique(region[placed])
    level, start, end, top = np.empty((4, len(labels)))
    for i, lab in enumerate(labels):
        f = p[placed & (region == lab)]
        level[i] = np.median(f[:, 2])
        start[i], end[i] = np.percentile(f[:, 0], (2, 98))
        top[i] = np.percentile(np.abs(f[:, 1]), 98)
    q = p[left]
    x, height, near = q[:, 0:1], np.abs(q[:, 1:2]), q[:, 2:3]
    t = tolerance_mm
    front = (level >= near - noise_mm) & (x >= start - t) & (x <= end + t) & (height <= top + t)  # (pixels, faces)
    farthest = np.where(front, level, np.inf).argmin(axis=1)
    region[left] = np.where(front.any(axis=1), labels[farthest], 0)


def _face_scale(pixels: np.ndarray, win: Window, mm_per_px: float, grid: Grid,
                s: BeltDetectorSettings) -> tuple[float, int, bool]:
    """How this view sees a level surface over `pixels` of the grid's window `win`: the
    spacing of its grid points on the belt (mm), the smallest face in grid pixels, and whether
    the view is too coarse or too slanted to see a face's shape (MIN_CELLS cells across)."""
    slant = float(np.median(grid.slant[win][pixels][::4])) if pixels.any() else 1.0
    cell = mm_per_px / max(slant, 0.2)
    return cell, max(4, int((s.min_face_mm / mm_per_px) ** 2 * slant)), s.min_face_mm < MIN_CELLS * cell


def _one_face(comp: np.ndarray, p: np.ndarray, win: Window, mm_per_px: float, grid: Grid,
              s: BeltDetectorSettings, plateau: float, shapes: bool = True) -> bool:
    """A quick look that spares most parcels `_top_faces`: the region's heights pile up at
    one level only, and its top is a rectangle in the image, or is cut by the view's edge, or
    is seen too slanted for a face's shape to say anything (there only levels are told apart,
    and only the level pixels count: a side face seen squarely spreads over every height)."""
    z = p[..., 2]
    _, min_px, coarse = _face_scale(comp, win, mm_per_px, grid, s)
    if coarse or not shapes:
        flat = z[comp & level_pixels(np.ascontiguousarray(p))]
        levels = _levels(flat, min_px, s.jump_mm, plateau)
        if shapes:
            return len(levels) <= 1
        levels = _parted(levels, flat, plateau)
        return len(levels) <= 1 and not (levels and _in_front(comp, z, levels[0], min_px, plateau))
    heights = z[comp][::2]  # every other pixel tells the levels as well
    levels = _levels(heights, max(2, min_px // 2), s.jump_mm, plateau)
    if len(levels) > 1:
        return False
    top = comp & (z > (levels[0] if levels else float(heights.max())) - plateau)
    if excess(top) < SQUARE * np.count_nonzero(top):
        return True
    # cut by the view's edge, one face is a triangle or a trapezoid: convex, unlike two
    return bool((top & grid.view_edge[win]).any() and _solidity(top) > CONVEX)


def _top_faces(comp: np.ndarray, flat: np.ndarray, p: np.ndarray, win: Window, standing: np.ndarray,
               seam: np.ndarray, mm_per_px: float, centre_mm: np.ndarray, grid: Grid,
               s: BeltDetectorSettings, plateau: float, shapes: bool = True) -> list[np.ndarray]:
    """The top faces in a region (its pixels `comp`, those of them that lie level `flat`, their
    points `p`, all in the grid's window `win`): at each level where a face's worth of it lies
    flat, the flat pieces there, each split by its shape on the belt plane
    (parcelorient.detect.belt.split). Where something taller (`standing`: any parcel's pixels)
    hides part of a level, or where the view ends, the notch it leaves is not a corner
    between two faces. A piece is left whole where a cut would leave a face of fewer pixels
    than the smallest parcel (`min_area_px`): such a face would be dropped as none, and the
    parcel with it (a small carton's top 117 mm wide, with a label's edge across it and a
    corner hidden by a taller neighbour, seen by a 640 x 480 camera 1.7 m up)."""
    z = p[..., 2]
    cell, min_px, coarse = _face_scale(flat, win, mm_per_px, grid, s)
    coarse = coarse or not shapes
    rays = grid.rays[win]
    faces = []
    levels = _levels(z[flat], min_px, s.jump_mm, plateau)
    if not shapes:
        levels = _parted(levels, z[flat], plateau)
        if levels:  # another parcel, in front of the nearest face seen squarely
            faces.extend(_in_front(comp, z, levels[0], min_px, plateau))
    for height in levels:
        level = cv2.morphologyEx((flat & (np.abs(z - height) < plateau)).astype(np.uint8), cv2.MORPH_CLOSE,
                                 np.ones((3, 3), np.uint8))
        level = cv2.morphologyEx(level & comp.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        if coarse:  # the level's pieces cannot be told apart by shape: one seed for the level
            if np.count_nonzero(level) >= min_px:
                faces.append(level > 0)
            continue
        taller = standing & (z > height + plateau)
        behind = centre_mm[:2] + (height - centre_mm[2]) / rays[taller][:, 2:3] * rays[taller][:, :2]
        # where the view ends, a face is cut off by the image's edge: no corner between faces there
        behind = np.concatenate([behind, p[(level > 0) & grid.view_edge[win]][:, :2]])
        count, pieces, stats, _ = cv2.connectedComponentsWithStats(level, connectivity=4)
        for i in range(1, count):
            if stats[i, cv2.CC_STAT_AREA] < min_px:
                continue
            piece = pieces == i
            face = label_top_faces(p[piece][:, :2], cell, s.min_face_mm, seam[piece], behind)
            if face.max() > 0 and _smallest(face) * grid.scale * grid.scale < s.min_area_px:
                face = np.zeros_like(face)  # no two parcels: one would be no parcel (detection.parcel_detection)
            for j in range(int(face.max()) + 1):
                mask = np.zeros(piece.shape, bool)
                mask[piece] = face == j
                faces.append(mask)
    return faces


def _in_front(comp: np.ndarray, z: np.ndarray, level: float, min_px: int, plateau: float) -> list[np.ndarray]:
    """The pieces of a region (its pixels `comp`, their heights `z` in the frame whose vertical
    points towards a camera beside the belt) that lie in front of its nearest level face (at
    `level`) by more than twice that face's reach (`plateau`), each of at least `min_px`: nothing
    of a parcel lies nearer that camera than the face it shows squarely (its end and its top lie
    behind it), so such a piece is another parcel's, nearer across the belt, whose own near face
    shows no level of its own: out of view, hidden, or turned too far from the camera (what the
    camera sees of it is its end and its top at a slant, which reach back to the face behind)."""
    front = (comp & (z > level + 2 * plateau)).astype(np.uint8)
    front = cv2.morphologyEx(front, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    count, pieces, stats, _ = cv2.connectedComponentsWithStats(front, connectivity=4)
    return [pieces == i for i in range(1, count) if stats[i, cv2.CC_STAT_AREA] >= min_px]


def _smallest(face: np.ndarray) -> int:
    """The points of the smallest face of a level piece labelled by `split.label_top_faces`."""
    return int(np.bincount(face[face >= 0]).min())


def _levels(z: np.ndarray, min_px: int, apart_mm: float, plateau: float = PLATEAU_MM) -> list[float]:
    """The heights at which at least `min_px` of the level pixels' heights `z` lie within
    `plateau`, at least `apart_mm` from each other, highest first."""
    if len(z) < min_px:
        return []
    step = plateau / 3
    lo = float(z.min())
    counts = np.bincount(((z - lo) // step).astype(np.intp))
    window = np.convolve(counts, np.ones(3, np.int64), mode="same")  # `plateau` wide
    found = []
    while window.size and window.max() >= min_px:
        b = int(np.argmax(window))
        near = np.abs(z - (lo + (b + 0.5) * step)) < plateau
        found.append(float(np.median(z[near])))
        reach = int(np.ceil(apart_mm / step))
        window[max(0, b - reach):b + reach + 1] = 0
    return sorted(found, reverse=True)


def _parted(levels: list[float], z: np.ndarray, plateau: float) -> list[float]:
    """Of `levels` (highest first), those parted from the level kept above them by a gap: between
    the two, fewer level pixels' heights `z` to the mm than a quarter of either level's. Two faces
    one behind another leave the gap the nearer one's top makes, seen at a slant (no level pixel
    of it); a face turned from the camera by its parcel's yaw spreads its level pixels over every
    height between its ends, and peaks of that spread are no two faces."""
    def per_mm(lo: float, hi: float) -> float:
        return np.count_nonzero((z > lo) & (z < hi)) / max(hi - lo, 1e-6)

    kept = levels[:1]
    for height in levels[1:]:
        above = kept[-1]
        ends = min(per_mm(above - plateau / 2, above + plateau / 2), per_mm(height - plateau / 2, height + plateau / 2))
        if per_mm(height + plateau / 2, above - plateau / 2) < GAP * ends:
            kept.append(height)
    return kept


def _seam(small: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """How much each grid pixel looks like the seam between two touching faces: the brightness
    gradient (carton edges are worn and darker), highest where the depth camera sees no surface."""
    grey = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY).astype(np.float32)
    seam = cv2.magnitude(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))
    seam[~valid] = seam.max()
    return cv2.dilate(seam, np.ones((3, 3), np.uint8))  # a cut a pixel off the seam still finds it


def _solidity(mask: np.ndarray) -> float:
    """The share of its convex hull that a mask fills (1 for a convex shape; the hull is drawn
    through the outer pixels' centres, so half its perimeter is added for the pixels' own area)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return 1.0
    hull = cv2.convexHull(np.concatenate(contours))
    return float(np.count_nonzero(mask)) / (cv2.contourArea(hull) + cv2.arcLength(hull, True) / 2 + 1.0)
