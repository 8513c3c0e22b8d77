"""One parcel's Detection from its grid pixels: its box, the outline of the face asked for, its mask and extent.
From the side, a detection that is a piece of another's face joins it (`pieces_joined`).

The box bounds the parcel's grid pixels in full-resolution pixels; the confidence is how well
its face's outline fills its minimal rotated rectangle. With depth the detection also carries
where the parcel stands in the belt frame (`seen_surface`), and for a vertical face the parcel's
pixels as its mask: the face's rectangle may reach over a nearer parcel, which the mask leaves out.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.detect.base import covered
from parcelorient.detect.belt.faces import as_rectangles, outline, seen_face
from parcelorient.detect.belt.grid import Grid
from parcelorient.detect.belt.settings import PLATEAU_MM, BeltDetectorSettings
from parcelorient.placement import footprint
from parcelorient.types import Detection, Face, Frame, Point3

WITHIN = 0.9  # a box with this share of its area inside another's lies within it
# a seen surface's box spans these percentiles of its points: stray depth pixels do not stretch it,
# and from the side, where a parcel behind shows its rim above the one in front, nor does that rim
SURFACE_PCT = {Face.HORIZONTAL: 2.0, Face.VERTICAL: 8.0, Face.ANY: 8.0}
EDGE_CELLS = 3  # a face this close to the image's edge (grid pixels) is cut by it


def seen_surface(points: np.ndarray, pct: float = 2.0) -> tuple[Point3, tuple[Point3, Point3]]:
    """The centre (median) and the box (`pct` to 100 - `pct` percentile per axis) of a parcel's
    seen points (N x 3, belt frame)."""
    low, mid, high = ((float(x), float(y), float(z))
                      for x, y, z in np.percentile(points, (pct, 50.0, 100.0 - pct), axis=0))
    return mid, (low, high)


def parcel_detection(frame: Frame, grid: Grid, s: BeltDetectorSettings, comp: np.ndarray, points: np.ndarray | None,
                     offset: tuple[int, int], valid: np.ndarray | None = None,
                     plateau: float = PLATEAU_MM) -> Detection | None:
    """One parcel from its grid pixels `comp` (a window of the grid starting at `offset`), with
    the window's belt-frame `points` and `valid`, the pixels with a depth measurement (None
    without depth); None for a parcel too small, or without the face asked for."""
    area = int(np.count_nonzero(comp))
    if area * grid.scale * grid.scale < s.min_area_px:
        return None
    face, face_height, slope, centre, extent, seen = comp, None, None, None, None, None
    if points is not None:
        assert frame.camera is not None, "belt-frame points come with the camera that placed them"
        measured = comp & valid
        if np.count_nonzero(measured) < 4:
            return None
        pts = points[measured]
        centre, extent = seen_surface(pts[:: max(1, len(pts) // 400)], SURFACE_PCT[s.face])
        seen = seen_face(measured, points, frame.camera, s.face, plateau)
        if seen is None:
            return None
        face = seen.pixels
        if seen.horizontal:
            face_height, slope = float(np.median(points[face][:, 2])), seen.slope
    box = cells_box(comp, offset, grid, grid.scale, frame.color.shape[:2])
    found = outline(face, offset, grid, grid.scale)
    if found is None:
        return None
    hull, face_area_px = found
    others: tuple[np.ndarray, ...] = ()
    if seen is not None and seen.other is not None and seen.other.sum() >= 0.15 * face.sum():
        second = outline(seen.other, offset, grid, grid.scale)
        others = () if second is None else (second[0],)
    rect_area = cv2.contourArea(cv2.boxPoints(cv2.minAreaRect(hull.astype(np.float32))))
    rectangularity = min(1.0, face_area_px / max(rect_area, 1.0))
    confidence = float(np.clip(0.35 + 0.65 * rectangularity, 0.0, 1.0))
    mask = None
    if points is not None and face_height is None:  # vertical faces: the rectangles they are
        assert seen is not None and frame.camera is not None, "with points, the face was seen above"
        hull, others = as_rectangles(seen, points, measured, frame.camera, hull, others)
        mask = _full_mask(comp, offset, box, grid.scale)  # a rectangle may reach over a nearer parcel
    return Detection(box_xyxy=box, outline_uv=hull, confidence=round(confidence, 4), mask=mask,
                     face_height_mm=face_height, centre_mm=centre, truncated=_truncated(face, offset, grid.border),
                     other_faces_uv=others, extent_mm=extent, face_slope=slope)


def cells_box(comp: np.ndarray, offset: tuple[int, int], grid: Grid, scale: int,
              shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """The box (x0, y0, x1, y1, full-resolution pixels, within an image of `shape`) around the
    grid pixels `comp` of a window starting at `offset`, each standing for the cell around it."""
    ys, xs = np.nonzero(comp)
    ox, oy = offset
    h, w = shape
    half = scale / 2
    return (max(0, int(grid.u[ox + xs.min()] - half)), max(0, int(grid.v[oy + ys.min()] - half)),
            min(w, int(grid.u[ox + xs.max()] + half + 1)), min(h, int(grid.v[oy + ys.max()] + half + 1)))


def _full_mask(comp: np.ndarray, offset: tuple[int, int], box: tuple[int, int, int, int], scale: int) -> np.ndarray:
    """The parcel's pixels at full resolution within its box (box-sized bool), grown by one
    cell: a grid pixel stands for the s x s pixels around it, and its edge cells are half out."""
    s = scale
    grown = cv2.dilate(comp.view(np.uint8), np.ones((3, 3), np.uint8))
    up = cv2.resize(grown, None, fx=s, fy=s, interpolation=cv2.INTER_NEAREST)
    x0, y0, x1, y1 = box
    ox, oy = offset[0] * s, offset[1] * s  # the window's first cell starts there
    out = np.zeros((y1 - y0, x1 - x0), bool)
    sy0, sx0 = max(y0, oy), max(x0, ox)
    sy1, sx1 = min(y1, oy + up.shape[0]), min(x1, ox + up.shape[1])
    if sy1 > sy0 and sx1 > sx0:
        out[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = up[sy0 - oy:sy1 - oy, sx0 - ox:sx1 - ox] > 0
    return out


def _truncated(face: np.ndarray, offset: tuple[int, int], border: np.ndarray) -> bool:
    """Does the face (grid pixels of a window starting at `offset`) reach the edge of the image
    or of the region of interest (`border`, the grid pixels along its edge)? Within EDGE_CELLS of
    the image's edge counts: the depth there is cut short by its edge (the stereo matcher's
    band, the segmentation's erosion), so a face cut by the image ends a cell or two before it."""
    ys, xs = np.nonzero(face)
    ys, xs = ys + offset[1], xs + offset[0]
    h, w = border.shape
    m = EDGE_CELLS
    if ys.min() < m or xs.min() < m or ys.max() >= h - m or xs.max() >= w - m:
        return True
    return bool(border[ys, xs].any())


def pieces_joined(detections: list[Detection], apart_mm: float) -> list[Detection]:
    """The side camera's detections less the pieces of another's face: a detection whose box
    lies within a larger one's (WITHIN of its area) and whose seen surface lies at that one's
    distance across the belt (its extent within the other's, give or take `apart_mm`, the depth
    step that parts two surfaces) is a part of that parcel's face the segmentation cut off (at a
    hole in the depth, a mark's or a label's edge, a watershed line), not a parcel: a parcel in
    front of another lies nearer the camera, one seen behind it farther. Its pixels join the
    larger one's mask, where a mark on them is looked for. Smallest pieces first; each joins
    the smallest detection it lies within."""
    out = list(detections)
    dropped: set[int] = set()
    for i in sorted(range(len(out)), key=lambda k: _area(out[k].box_xyxy)):
        into = [j for j in range(len(out)) if j != i and j not in dropped and _piece_of(out[i], out[j], apart_mm)]
        if into:
            j = min(into, key=lambda k: _area(out[k].box_xyxy))
            out[j] = _with_pixels_of(out[j], out[i])
            dropped.add(i)
    return [d for k, d in enumerate(out) if k not in dropped]


def _area(box: tuple[int, int, int, int]) -> int:
    return max(0, box[2] - box[0]) * max(0, box[3] - box[1])


def _piece_of(piece: Detection, whole: Detection, apart_mm: float) -> bool:
    """Is `piece` a part of `whole`'s face (see pieces_joined)?"""
    a, b = piece.box_xyxy, whole.box_xyxy
    if piece.extent_mm is None or whole.extent_mm is None or _area(a) >= _area(b) or covered(a, b) < WITHIN:
        return False
    (_, low, _), (_, high, _) = piece.extent_mm  # across the belt: the distance from a camera beside it
    (_, whole_low, _), (_, whole_high, _) = whole.extent_mm
    return low >= whole_low - apart_mm and high <= whole_high + apart_mm


def _with_pixels_of(whole: Detection, piece: Detection) -> Detection:
    """`whole` with `piece`'s pixels (its mask, or its box without one) in its mask."""
    if whole.mask is None:
        return whole
    x0, y0, x1, y1 = whole.box_xyxy
    px0, py0, px1, py1 = (max(x0, piece.box_xyxy[0]), max(y0, piece.box_xyxy[1]),
                          min(x1, piece.box_xyxy[2]), min(y1, piece.box_xyxy[3]))
    if px1 <= px0 or py1 <= py0:
        return whole
    theirs = np.ones((py1 - py0, px1 - px0), bool)
    if piece.mask is not None:
        qx, qy = piece.box_xyxy[0], piece.box_xyxy[1]
        theirs = piece.mask[py0 - qy:py1 - qy, px0 - qx:px1 - qx]
    mask = whole.mask.copy()
    mask[py0 - y0:py1 - y0, px0 - x0:px1 - x0] |= theirs
    return replace(whole, mask=mask)


def part_of_a_face(d: Detection, camera: CameraModel, min_face_mm: float) -> Detection:
    """The detection, marked `truncated` where its top face is narrower on the belt than any
    parcel's (`min_face_mm`): a sliver of a side seen at a slant, or a top mostly hidden, is a
    part of a parcel, not its whole top face."""
    if d.truncated or d.face_height_mm is None or min_face_mm <= 0:
        return d
    size, _ = footprint(camera, d)
    return replace(d, truncated=True) if size is not None and size[1] < min_face_mm else d
