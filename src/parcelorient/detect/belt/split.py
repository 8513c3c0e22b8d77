"""Touching parcels' faces told apart by their shape: cut a face region at its concave corners.

Two parcels of the same height that touch show one flat top level to a camera, with no depth
step between them. A parcel's top face is a rectangle on the belt, so a top level that is far
from a rectangle is two or more faces: where one face's edge meets the other's side, the region's
outline turns inwards (a concave corner), and the seam between the faces runs on from that
corner along one of the two edges that meet there. `label_top_faces` draws a top level's points
on the belt plane (where its shape is a true one, whatever the camera's angle) and splits it
there with `split_faces`.

`split_faces` tries, at every concave corner deeper than `depth_px`, a straight cut along each
of the two edges, and keeps the cut along the strongest seam among those that leave the pieces
near enough rectangles (the area their minimal rotated rectangles hold beyond them, summed, at
most GAIN of the region's, and none beyond SHAPELESS of its own: a triangle is no face), each
piece at least `min_side_px` thick; where a seam image is given, the cut must run along a seam
(SEAM_CONTRAST times the region's median at least: a shape made ragged by noise, or by a part
hidden behind something, has none); then the same for each piece. Only a region that holds
SQUARE of its area or more beyond its rectangle is cut: one rectangle, or a rectangle with a
small bite out of it (a corner hidden, missing depth), is left whole. Two faces that together
make a rectangle (same size, side by side, square to each other) cannot be told apart by shape:
they stay one region.

Convention: masks are 2-D bool arrays (row, column); for `label_top_faces` a row is a step of
`cell_mm` along the belt's y, a column one along x. Pieces are 4-connected, and a cut is an
8-connected line, which no 4-connected piece crosses.
"""

from __future__ import annotations

import cv2
import numpy as np

MAX_PIECES = 8
EDGE_FIT = (2, 9)  # the contour points, counted from a corner, that give the directions of its edges
SQUARE = 0.08  # a region whose excess over a rectangle is less than this share of its area is one face
GAIN = 0.85  # a cut must leave at most this share of the region's excess
SHAPELESS = 0.5  # a piece holding more than this share of its area beyond its rectangle is no face (a triangle: all)
KERNEL = np.ones((3, 3), np.uint8)  # the morphology of the drawings: one cell each way
MIN_CELLS = 8  # a face's shortest side must span this many cells of the drawing to be told apart by shape
HIDDEN = 0.3  # a notch this much filled by something nearer the camera is a hidden part of one face
SEAM_CONTRAST = 2.0  # a cut runs along a seam: its median seam at least this many times the region's
TURNS_DEG = (-6.0, -4.0, -2.0, 2.0, 4.0, 6.0)


def label_top_faces(xy_mm: np.ndarray, cell_mm: float, min_side_mm: float, seam: np.ndarray | None = None,
                    hidden_xy_mm: np.ndarray | None = None) -> np.ndarray:
    """Which top face each point of a top level (N x 2, belt x and y) lies on: 0 for the largest
    face, 1 for the next, ..., -1 for a point in none (on a cut, or in a sliver). All 0 when the
    level is one face, or when `cell_mm`, the spacing of the points, is too coarse to draw a face
    `min_side_mm` wide (the shortest side of a parcel's top face) MIN_CELLS cells across: a view
    that sees the level steeply slanted. `seam`: (N,) how much each point looks like a seam (see
    split_faces); `hidden_xy_mm` (M x 2): where the camera's view of the level's plane is blocked by something
    taller (the rays of the pixels that see it, met with that plane)."""
    labels = np.zeros(len(xy_mm), np.int32)
    if len(xy_mm) == 0 or min_side_mm < MIN_CELLS * cell_mm:
        return labels
    xy_mm = np.ascontiguousarray(xy_mm, dtype=np.float32)
    origin = xy_mm.min(axis=0) - 2 * cell_mm
    cells = ((xy_mm - origin) / cell_mm).astype(np.intp)  # >= 0: truncation is the floor
    w, h = cells.max(axis=0) + 3
    rows, cols = cells[:, 1], cells[:, 0]
    level = np.zeros((h, w), np.uint8)
    level[rows, cols] = 1
    level = cv2.morphologyEx(level, cv2.MORPH_CLOSE, KERNEL)  # cells no point fell in (an oblique view's gaps)
    outlines, _ = cv2.findContours(level, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(level, outlines, -1, 1, cv2.FILLED)  # holes (missing depth, a noisy slope) are no shape
    if excess(level) < SQUARE * np.count_nonzero(level):  # one rectangle: the common case, and quick
        return labels
    seam_map = None
    if seam is not None:
        seam_map = np.zeros((h, w), np.float32)
        seam_map[rows, cols] = seam  # a cell holds one of its points' values; the dilation takes the largest near
        seam_map = cv2.dilate(seam_map, KERNEL)
    hidden = None
    if hidden_xy_mm is not None and len(hidden_xy_mm):
        hc = np.floor((hidden_xy_mm - origin) / cell_mm).astype(np.intp)
        keep = (hc[:, 0] >= 0) & (hc[:, 0] < w) & (hc[:, 1] >= 0) & (hc[:, 1] < h)
        hidden = np.zeros((h, w), np.uint8)
        hidden[hc[keep, 1], hc[keep, 0]] = 1
        # a level's edge lies a cell or two short of what hides it (its slopes are smoothed over two)
        hidden = cv2.dilate(hidden, np.ones((5, 5), np.uint8)) > 0
    faces = split_faces(level > 0, min_side_mm / cell_mm, seam_map, hidden)
    if len(faces) < 2:
        return labels
    face_of = np.full((h, w), -1, np.int32)
    for j, f in enumerate(faces):
        face_of[f] = j
    return face_of[rows, cols]


def split_faces(mask: np.ndarray, min_side_px: float, seam: np.ndarray | None = None,
                nearer: np.ndarray | None = None, depth_px: float = 3.0) -> list[np.ndarray]:
    """The faces of `mask` (module docstring), largest first; [mask] when it is one face.
    `seam`: optional image of the same shape, how much each pixel looks like the seam between two
    faces (an image gradient); a cut along less than SEAM_CONTRAST times the region's median is
    not made, and where an L-shaped region can be cut into two rectangles two ways, the cut along
    the stronger seam is taken. A piece is at least `min_side_px` thick (its minimal
    rotated rectangle's shorter side) and holds at least that squared. `nearer`: optional mask of
    what lies nearer the camera than the region: a notch it fills is a part of one face hidden
    behind something, not a corner between two faces, and is not cut at."""
    todo: list[np.ndarray] = [mask.astype(bool)]
    done: list[np.ndarray] = []
    while todo:
        region = todo.pop()
        if len(todo) + len(done) + 1 >= MAX_PIECES:
            done.append(region)
            continue
        pieces = _best_cut(region, min_side_px, seam, nearer, depth_px)
        if pieces is None:
            done.append(region)
        else:
            todo.extend(pieces)
    return sorted(done, key=lambda m: -int(np.count_nonzero(m)))


def excess(mask: np.ndarray) -> float:
    """The area of the minimal rotated rectangle around the mask beyond the mask itself, in pixels
    (0 for a rectangle square to the image; a rotated one has a little from its stepped edge)."""
    if not mask.any():
        return 0.0
    w, h = _rect_sides(mask)
    # pixel centres span one pixel less than the pixels do
    return max(0.0, (w + 1.0) * (h + 1.0) - float(np.count_nonzero(mask)))


def _thickness(mask: np.ndarray) -> float:
    """The shorter side of the minimal rotated rectangle around the mask, in pixels."""
    return min(_rect_sides(mask)) + 1.0


def _rect_sides(mask: np.ndarray) -> tuple[float, float]:
    """The sides of the minimal rotated rectangle around the mask's pixel centres (from its outer
    outlines: the same rectangle as from every pixel, found faster)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return 0.0, 0.0
    (_, _), (w, h), _ = cv2.minAreaRect(np.concatenate(contours))
    return float(w), float(h)


def _best_cut(region: np.ndarray, min_side_px: float, seam: np.ndarray | None, nearer: np.ndarray | None,
              depth_px: float) -> list[np.ndarray] | None:
    area = int(np.count_nonzero(region))
    if area < 2 * min_side_px ** 2:
        return None
    before = excess(region)
    if before < SQUARE * area:
        return None
    contours, _ = cv2.findContours(region.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=cv2.contourArea)
    if len(contour) < 4 * EDGE_FIT[1]:
        return None
    hull = cv2.convexHull(contour, returnPoints=False)
    try:
        defects = cv2.convexityDefects(contour, hull)
    except cv2.error:  # a self-touching contour (a one-pixel neck): leave it to the watershed
        return None
    if defects is None or defects.size == 0:
        return None
    pts = contour.reshape(-1, 2).astype(np.float64)
    floor = 0.0 if seam is None else SEAM_CONTRAST * float(np.median(seam[region]))
    best, best_key = None, None
    for first, last, far, depth in defects.reshape(-1, 4):
        if depth / 256.0 < depth_px or (nearer is not None and _hidden(pts, first, last, far, nearer)):
            continue
        for edge in _edge_directions(pts, int(far)):
            for direction in _turned(edge, () if seam is None else TURNS_DEG):
                found = _cut(region, pts[far], direction, min_side_px)
                if found is None:
                    continue
                pieces, line = found
                extra = [excess(p) for p in pieces]
                left = sum(extra)
                if left > GAIN * before or any(e > SHAPELESS * np.count_nonzero(p)
                                               for e, p in zip(extra, pieces, strict=True)):
                    continue
                strength = 0.0 if seam is None else float(np.median(seam[line]))
                if seam is not None and strength < floor:
                    continue
                key = (strength, -left)
                if best_key is None or key > best_key:
                    best, best_key = pieces, key
    return best


def _hidden(pts: np.ndarray, first: int, last: int, far: int, nearer: np.ndarray) -> bool:
    """Is the notch between contour points `first` and `last` (the region's outline and its hull's
    edge) mostly filled by something nearer the camera, or its deepest point `far` next to it?"""
    c, r = int(pts[far][0]), int(pts[far][1])
    if nearer[max(0, r - 2):r + 3, max(0, c - 2):c + 3].any():
        return True
    idx = np.arange(first, last + 1) if last >= first else np.r_[first:len(pts), 0:last + 1]
    notch = np.zeros(nearer.shape, np.uint8)
    cv2.fillPoly(notch, [pts[idx].astype(np.int32)], 1)
    inside = notch > 0
    return bool(np.count_nonzero(inside & nearer) > HIDDEN * max(1, int(np.count_nonzero(inside))))


def _turned(direction: np.ndarray, turns_deg: tuple[float, ...]) -> list[np.ndarray]:
    """The direction, and turned by each of `turns_deg` (an edge's direction, fitted to a few
    pixels next to a corner, is a few degrees off: the seam image finds the true one)."""
    out = [direction]
    for a in np.radians(turns_deg):
        c, s = np.cos(a), np.sin(a)
        out.append(np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1]]))
    return out


def _edge_directions(pts: np.ndarray, far: int) -> list[np.ndarray]:
    """The directions, pointing on past the corner, of the two edges that meet at contour point `far`."""
    n = len(pts)
    out = []
    for sign in (-1, 1):
        idx = [(far + sign * k) % n for k in range(EDGE_FIT[0], EDGE_FIT[1] + 1)]
        vx, vy, _, _ = cv2.fitLine(pts[idx].astype(np.float32), cv2.DIST_L2, 0, 0.01, 0.01).ravel()
        d = np.array([vx, vy], dtype=np.float64)
        if np.dot(d, pts[far] - pts[idx[-1]]) < 0:  # from the edge towards the corner, and on
            d = -d
        out.append(d / (np.linalg.norm(d) + 1e-12))
    return out


def _cut(region: np.ndarray, corner: np.ndarray, direction: np.ndarray,
         min_side_px: float) -> tuple[list[np.ndarray], tuple[np.ndarray, np.ndarray]] | None:
    """The region cut by a straight line from the corner along `direction` until it leaves the
    region (one pixel's gap is crossed): its pieces of at least `min_side_px` squared and the
    line's pixels (rows, columns), or None unless there are two or more such pieces, each at
    least `min_side_px` thick."""
    h, w = region.shape

    def inside(q: np.ndarray) -> bool | None:  # None: off the mask
        c, r = round(q[0]), round(q[1])
        return bool(region[r, c]) if 0 <= r < h and 0 <= c < w else None

    p = corner.copy()
    end = None
    for _ in range(2 * (h + w)):
        p = p + direction
        here = inside(p)
        if here is None:
            break
        if here:
            end = (round(p[0]), round(p[1]))
        elif end is not None and not inside(p + direction):  # two steps out: past the region's edge
            break
    if end is None:
        return None
    line = np.zeros((h, w), np.uint8)
    cv2.line(line, (round(corner[0]), round(corner[1])), end, 1, 1, lineType=cv2.LINE_8)
    cut: np.ndarray = region.astype(np.uint8) & (1 - line)
    cut = cv2.morphologyEx(cut, cv2.MORPH_OPEN, KERNEL)  # no one-pixel slivers along the cut
    n, labels, stats, _ = cv2.connectedComponentsWithStats(cut, connectivity=4)
    if n < 3:
        return None
    big = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= min_side_px ** 2]
    pieces = [labels == k for k in big]
    if len(pieces) < 2 or min(_thickness(q) for q in pieces) < min_side_px:
        return None
    rows, cols = np.nonzero(line)
    return pieces, (rows, cols)
