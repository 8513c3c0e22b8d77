"""A parcel's sides in its box: what the camera sees of it below its top face.

A camera above sees a tall parcel away from the image's middle with the side that faces the
camera in perspective, and `Detection.box_xyxy` is the box of everything seen of the parcel. The
segmentation may leave that side out of the parcel's region: where touching parcels are parted
(parcelorient.detect.belt.touching), the belt around them seeds the watershed too and can take
it. A grid point that lies over the parcel's footprint on the belt (within `margin` of its top
face's rectangle, of the part in view where the image's edge cuts the face), below that face and
above what the parcel stands on, and that no other parcel's region holds, can only be on the
parcel's own side: the box is grown over such points. The other way round, a point of the
parcel's region that could not be on it (measured outside that footprint, by more than
`margin`, or above its top) but could be on another parcel's (over that one's footprint, not
above its top) is the other parcel's: all a camera sees of a box lies over its footprint and
below its top. It is the side a taller carton beside it shows in perspective, a strip a few
pixels wide along that one's edge, which the segmentation flooded from the lower carton's top;
the box is the region's without such points.
Only the box changes: the parcel's region, its belt-frame extent and its placement stay those of
its pixels and its top face (the tracker places a parcel by its top face).
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.detect.belt.detection import cells_box
from parcelorient.detect.belt.grid import Grid
from parcelorient.detect.belt.settings import LOW_BAND_MM
from parcelorient.placement import footprint
from parcelorient.types import Detection


def with_sides(found: list[Detection], own: list[int], labels: np.ndarray, points: np.ndarray, valid: np.ndarray,
               grid: Grid, camera: CameraModel, margin: float, shape: tuple[int, int]) -> list[Detection]:
    """The detections `found` (the regions labelled `own` in `labels`), each with a top face
    with its box that of its own points and grown over its sides (module docstring). `points`
    and `valid`: the grid's belt-frame points and where they were measured; `margin`: how far
    outside a face's rectangle its side may be seen (depth noise, rounded edges); `shape`: the
    image's (rows, columns). A point within `margin` of two parcels' faces, and at a height
    either could have there (from what it stands on to its top, and `margin` above), is the
    nearer one's."""
    nearest = np.full(labels.shape, np.inf, np.float32)
    owner = np.full(labels.shape, -1, np.int32)
    # a point can be taken from a parcel's box only by another one with a top face
    others = sum(d.face_height_mm is not None for d in found) > 1
    body = np.zeros(labels.shape if others else (0, 0), bool)  # points over some parcel's footprint, not above its top
    held = np.zeros_like(body)  # ... of those, the ones in that parcel's own region
    sides: list[tuple[tuple[slice, slice], np.ndarray] | None] = []
    for i, (d, k) in enumerate(zip(found, own, strict=True)):
        near = _near_face(d, points, grid, camera, margin)
        if near is None:
            sides.append(None)
            continue
        win, distance, low = near
        z = points[win][..., 2]
        assert d.face_height_mm is not None, "a top face has its height"
        mine = labels[win]
        could = valid[win] & ((mine == 0) | (mine == k)) & (z >= low) & (z <= d.face_height_mm + margin)
        closer = could & (distance < nearest[win])
        nearest[win][closer] = distance[closer]
        owner[win][closer] = i
        if others:
            in_body = valid[win] & np.isfinite(distance) & (z <= d.face_height_mm + margin)
            body[win] |= in_body
            held[win] |= in_body & (mine == k)
        sides.append((win, could & (z <= d.face_height_mm)))
    stray = body & ~held & (labels > 0) if others else body  # in a region, over another's footprint, not its own
    strayed = set(np.unique(labels[stray]).tolist()) if stray.any() else set()
    out = []
    for i, (d, k, side) in enumerate(zip(found, own, sides, strict=True)):
        if side is None:
            out.append(d)
            continue
        if k in strayed:
            d = _without(d, (labels == k) & ~stray, grid, shape)
        win, below = side
        out.append(_grown(d, below & (owner[win] == i), win, grid, shape))
    return out


def _without(d: Detection, kept: np.ndarray, grid: Grid, shape: tuple[int, int]) -> Detection:
    """`d` with its box that of the grid pixels `kept` of its region (whole grid), where any are."""
    if not kept.any():
        return d
    x0, y0, x1, y1 = cells_box(kept, (0, 0), grid, grid.scale, shape)
    bx0, by0, bx1, by1 = d.box_xyxy  # no wider than it was: it is the box of the region's cells too
    return replace(d, box_xyxy=(max(x0, bx0), max(y0, by0), min(x1, bx1), min(y1, by1)))


def _near_face(d: Detection, points: np.ndarray, grid: Grid, camera: CameraModel,
               margin: float) -> tuple[tuple[slice, slice], np.ndarray, float] | None:
    """For a detection with a top face, whole or cut by the view's edge (then as far as it is
    seen: the sides seen below it are those of that part): the grid window where the parcel
    below that face (grown by `margin`) can be seen, how far outside the face's rectangle on the
    belt each of its points lies (mm, the rectangle leaning with a tilted top as the box under
    it does; infinite beyond `margin`), and the lowest height a side is looked for at (what the
    parcel stands on, and `margin` above: the belt's own points stay out). None otherwise."""
    _, foot = footprint(camera, d, cut=True)
    if foot is None or d.face_height_mm is None:
        return None
    (cx, cy), (w, h), angle = cv2.minAreaRect(foot.astype(np.float32))
    low = d.rests_on_mm + max(LOW_BAND_MM, margin)
    if d.face_height_mm <= low:
        return None
    corners = cv2.boxPoints(((cx, cy), (w + 2 * margin, h + 2 * margin), angle)).astype(np.float64)
    # a box whose top tilts leans with it: a point of it at height z lies under its top face's
    # rectangle shifted by the slope times the depth below that face
    lean = np.asarray(d.face_slope or (0.0, 0.0), np.float64)
    solid = np.vstack([np.column_stack([corners + lean * (d.face_height_mm - z), np.full(4, z)])
                       for z in (low, d.face_height_mm + margin)])
    uv, depth = camera.project(solid)
    if np.any(depth <= 0) or not np.all(np.isfinite(uv)):
        return None
    c0, c1 = np.searchsorted(grid.u, uv[:, 0].min()), np.searchsorted(grid.u, uv[:, 0].max(), side="right")
    r0, r1 = np.searchsorted(grid.v, uv[:, 1].min()), np.searchsorted(grid.v, uv[:, 1].max(), side="right")
    if c1 <= c0 or r1 <= r0:
        return None
    win = (slice(int(r0), int(r1)), slice(int(c0), int(c1)))
    p = points[win]
    t = np.radians(angle)
    below = d.face_height_mm - p[..., 2]
    dx, dy = p[..., 0] - lean[0] * below - cx, p[..., 1] - lean[1] * below - cy
    along = np.abs(dx * np.cos(t) + dy * np.sin(t)) - w / 2
    across = np.abs(-dx * np.sin(t) + dy * np.cos(t)) - h / 2
    distance = np.maximum(np.maximum(along, across), 0.0).astype(np.float32)
    distance[~(distance <= margin)] = np.inf
    return win, distance, low


def _grown(d: Detection, side: np.ndarray, win: tuple[slice, slice], grid: Grid, shape: tuple[int, int]) -> Detection:
    """`d` with its box grown over the grid pixels `side` of the window `win`."""
    if not side.any():
        return d
    x0, y0, x1, y1 = cells_box(side, (win[1].start, win[0].start), grid, grid.scale, shape)
    bx0, by0, bx1, by1 = d.box_xyxy
    box = (min(x0, bx0), min(y0, by0), max(x1, bx1), max(y1, by1))
    return d if box == d.box_xyxy else replace(d, box_xyxy=box)
