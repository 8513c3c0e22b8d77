"""The face each camera reads: a parcel's faces told apart by their surface normals, and outlined.

The face asked for (types.Face) is the top face (HORIZONTAL, for the top camera), the side face turned
most towards the camera (VERTICAL, for the side camera), or whichever of the two faces the camera
more squarely ("any"). Outlines are in full-resolution pixels: the convex hull of the face's grid
pixels, and for a vertical face the rectangle it is in the belt frame, down to the belt where the
parcel stands in view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.types import Face
from parcelorient.detect.belt.grid import Grid
from parcelorient.detect.belt.settings import LOW_BAND_MM, PLATEAU_MM

SAMPLE = 500  # points enough for a face's plane and the percentiles of a parcel's extent
FOOT_MM = 15.0  # a side face whose points reach this far above the low band stands on the belt in view
LINE_SPREAD = 3.0  # a face's points spread less than this many times as far along it as across make no line
MAX_TILT = 0.45  # a top face's plane rises at most this much per mm (about 24 degrees): steeper is no top
FLAT_SLOPE = 0.35  # a surface rising less than this (about 19 degrees) lies level
LEVEL_SHARE = 0.2  # a level surface this share of a parcel's pixels, or more, can be its top
LEVEL_REACH = 3  # grid pixels: a top face's pixels lie this near a level one (level_pixels smooths over 2)
EDGE_SPREAD = 3.0  # a top's edge cells that do not lie level stand within this many times its own noise of its middle
SLOPE_ONLY = 0.1  # a parcel's pixels of which less than this share lies level show only slopes


@dataclass(frozen=True, slots=True, eq=False)
class SeenFace:
    """The face to outline among a parcel's pixels, as masks of the parcel's window of the grid."""

    pixels: np.ndarray  # the outlined face's pixels
    horizontal: bool  # whether it is the top face
    other: np.ndarray | None  # the other visible vertical face (None if there is none, or for the top face)
    # the mean normals of the face and of the other, for vertical faces (belt frame, unnormalised; None for none)
    normals: tuple[np.ndarray | None, np.ndarray | None]
    slope: tuple[float, float] = (0.0, 0.0)  # the top face's plane: its rise (mm per mm) along x and along y


def top_face(c: np.ndarray, p: np.ndarray, plateau: float = PLATEAU_MM) -> tuple[np.ndarray, tuple[float, float]]:
    """The top face among a parcel's pixels `c` (their points `p`, belt frame), and the rise of
    its plane along x and y (mm per mm): the plateau at the parcel's top, the pixels within
    `plateau` of its highest (depth noise is a few mm; side faces fall away), measured from
    the plane fitted to that plateau, so that a top that tilts is one face all over, not only its
    highest part (a plane steeper than MAX_TILT is none: then from the level). The top's height
    is that of the highest level surface of the parcel (`level_pixels`; LEVEL_SHARE of its pixels
    at least): what stands above it and does not lie level, such as open flaps or a standing
    label, is no part of its top face (where no surface of that size lies level, all of it counts),
    nor is a slope that passes through the top's height (an open flap reaching over a neighbour)
    further than LEVEL_REACH from any level pixel. Those near-level cells that do not lie level
    themselves count only where they stand less than EDGE_SPREAD times the top's own noise (the
    spread of its level cells' heights about their median, robustly) below that median: a
    camera looking down at a slant sees, below the top's near edges, the parcel's sides, whose
    cells next to the edge share the top's smoothed slope but not its height. Pixels of which
    almost none lies level (SLOPE_ONLY) and whose plane is steeper than MAX_TILT (an open flap
    parted from its carton) show no top face: then none is returned."""
    z = p[..., 2]
    ref, near_level, sloping = _level_top(c, p)
    if sloping and _steep(_sample(p, c)):
        return np.zeros(c.shape, bool), (0.0, 0.0)
    top = _pct95(z[ref])
    band = ref & (z > top - plateau) & (z < top + plateau)
    pts = _sample(p, band)
    above, high, slope = z, top, (0.0, 0.0)  # level, unless a plane fits the plateau
    if len(pts) >= 10:
        mid, (a, b) = pts.mean(axis=0), _plane(pts)
        if math.hypot(a, b) <= MAX_TILT:
            above = z - (a * (p[..., 0] - mid[0]) + b * (p[..., 1] - mid[1]))  # the height above the plane's slope
            high, slope = _pct95(above[ref]), (float(a), float(b))
    top = c & near_level & (above > high - plateau) & (above < high + plateau)
    level = above[ref]
    middle = float(np.median(level))
    noise = 1.4826 * float(np.median(np.abs(level - middle)))  # the MAD as a standard deviation
    return top & (ref | (above > middle - EDGE_SPREAD * noise)), slope


def _plane(pts: np.ndarray) -> tuple[float, float]:
    """The rise along x and along y (mm per mm) of the plane fitted to points (N, 3), least squares."""
    mid = pts.mean(axis=0)
    design = np.column_stack([pts[:, 0] - mid[0], pts[:, 1] - mid[1], np.ones(len(pts))])
    (a, b, _), *_ = np.linalg.lstsq(design, pts[:, 2].astype(np.float64), rcond=None)
    return float(a), float(b)


def plane_rise(pts: np.ndarray) -> tuple[float, float]:
    """The rise along x and along y (mm per mm) of the plane fitted to SAMPLE of points (N, 3);
    (0, 0) for fewer than 10."""
    pts = pts[:: max(1, len(pts) // SAMPLE)]
    return _plane(pts) if len(pts) >= 10 else (0.0, 0.0)


def _steep(pts: np.ndarray) -> bool:
    """Whether the plane fitted to points (N, 3) is steeper than MAX_TILT (too few points: not)."""
    return math.hypot(*plane_rise(pts)) > MAX_TILT


def level_pixels(p: np.ndarray) -> np.ndarray:
    """Grid pixels where the surface lies level: along both image axes the height changes by less
    than FLAT_SLOPE of the distance on the belt (smoothed derivatives: depth noise averages out)."""
    flat = np.ones(p.shape[:2], bool)
    for dx, dy in ((1, 0), (0, 1)):
        d = cv2.Sobel(p, cv2.CV_32F, dx, dy, ksize=5)
        flat &= np.abs(d[..., 2]) < FLAT_SLOPE * np.hypot(d[..., 0], d[..., 1])
    return flat


def _level_top(c: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """The highest level surface among the parcel's pixels `c` of at least LEVEL_SHARE of them
    (a 4-connected piece of `level_pixels`), or all of `c` where there is none; the pixels
    within LEVEL_REACH of a level one (everywhere where none is level): a face's edge cells, whose
    smoothed slopes mix in the side, are its own, the middle of a slope (an open flap) is not;
    and whether less than SLOPE_ONLY of `c` lies level."""
    everywhere = np.ones(c.shape, bool)
    if p.shape[0] < 5 or p.shape[1] < 5:
        return c, everywhere, False
    level = (c & level_pixels(np.ascontiguousarray(p))).astype(np.uint8)
    area = np.count_nonzero(c)
    sloping = bool(np.count_nonzero(level) < SLOPE_ONLY * area)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(level, connectivity=4)
    big = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= LEVEL_SHARE * area]
    if not big:
        return c, everywhere, sloping
    z = p[..., 2]
    near = cv2.dilate(level, np.ones((2 * LEVEL_REACH + 1, 2 * LEVEL_REACH + 1), np.uint8)) > 0
    return labels == max(big, key=lambda k: float(np.median(z[labels == k]))), near, sloping


def _pct95(values: np.ndarray) -> float:
    k = int(0.95 * (len(values) - 1))
    return float(np.partition(values, k)[k])


def seen_face(c: np.ndarray, p: np.ndarray, camera: CameraModel, face: Face,
              plateau: float = PLATEAU_MM) -> SeenFace | None:
    """The face asked for (horizontal, vertical or any) among the parcel's pixels
    `c` with their points `p` (the window's, belt frame); None where it shows no such face."""
    horizontal, slope = top_face(c, p, plateau)
    if face is Face.HORIZONTAL:
        pixels = _largest_piece(horizontal)
        return None if pixels is None else SeenFace(pixels, True, None, (None, None), slope)
    n, to_cam = _normals(c, p, camera)
    vertical = np.abs(n[:, 2]) < 0.45
    second: np.ndarray | None
    (best, second), is_h = _best_vertical(vertical, n, to_cam), False
    if face is Face.ANY:
        top_sel = horizontal[c]
        f_top, f_best = _facings(n, to_cam, np.stack([top_sel, best]))
        if top_sel.sum() * f_top > best.sum() * f_best:
            best, second, is_h = top_sel, None, True
    best_normal, second_normal = (None if is_h or sel is None or not sel.any() else n[sel].sum(axis=0)
                                  for sel in (best, second))

    def image_of(sel: np.ndarray | None) -> np.ndarray | None:
        if sel is None or not sel.any():
            return None
        mask = np.zeros(c.shape, bool)
        mask[c] = sel
        return _largest_piece(mask)

    pixels = image_of(best)
    return None if pixels is None else SeenFace(pixels, is_h, image_of(second), (best_normal, second_normal),
                                                slope if is_h else (0.0, 0.0))


def _normals(c: np.ndarray, p: np.ndarray, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """The surface normals of the parcel's pixels `c` (unit, turned towards the camera) and their
    directions to the camera, both (N, 3) in the belt frame, from the window's points `p`."""
    normals = np.zeros(p.shape, np.float32)
    if p.shape[0] >= 5 and p.shape[1] >= 5:
        q = cv2.blur(np.ascontiguousarray(p), (3, 3))
        du = q[2:-2, 4:] - q[2:-2, :-4]
        dv = q[4:, 2:-2] - q[:-4, 2:-2]
        normals[2:-2, 2:-2] = np.cross(du, dv)
    n = normals[c]
    n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-9
    to_cam = camera.centre_mm.astype(np.float32) - p[c]
    n[np.einsum("ij,ij->i", n, to_cam) < 0] *= -1
    return n, to_cam


def _best_vertical(vertical: np.ndarray, normals: np.ndarray, to_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Of up to two visible vertical faces (normals 90 degrees apart), the one facing the camera
    most and the other, as selections of the rows of `normals` (N, 3) and `to_cam` (N, 3)."""
    if not vertical.any():
        return vertical, vertical
    idx = np.flatnonzero(vertical)
    az = np.degrees(np.arctan2(normals[idx, 1], normals[idx, 0]))
    hist = np.bincount(np.clip(((az + 180.0) // 10.0).astype(np.intp), 0, 35), minlength=36)  # 10-degree bins
    peak = -180.0 + 10.0 * int(np.argmax(hist)) + 5.0
    near_peak = np.abs((az - peak + 180.0) % 360.0 - 180.0) <= 45.0
    a = np.zeros(vertical.shape, bool)
    b = np.zeros(vertical.shape, bool)
    a[idx[near_peak]] = True
    b[idx[~near_peak]] = True
    (fa, fb) = _facings(normals, to_cam, np.stack([a, b]))
    return (a, b) if a.sum() * fa >= b.sum() * fb else (b, a)


def _facings(normals: np.ndarray, to_cam: np.ndarray, selections: np.ndarray) -> np.ndarray:
    """How squarely each selection of pixels (a row of `selections`, k x N) faces the camera: the
    cosine, at least 0, between the mean normal and the mean direction to the camera (0 for an
    empty selection). Sums by one matrix product: a mean's direction is its sum's."""
    w = selections.astype(np.float32)
    n, t = w @ normals, w @ to_cam
    cos = np.einsum("ij,ij->i", n, t) / (np.linalg.norm(n, axis=1) * np.linalg.norm(t, axis=1) + 1e-9)
    return np.where(selections.any(axis=1), np.maximum(cos, 0.0), 0.0)


def _largest_piece(mask: np.ndarray) -> np.ndarray | None:
    """The mask's largest 4-connected piece (None for an empty mask)."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=4)
    if n <= 1:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == k


_CELL_CORNERS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def outline(face: np.ndarray, offset: tuple[int, int], grid: Grid, scale: int) -> tuple[np.ndarray, float] | None:
    """Convex outline of the face (grid pixels of a window starting at `offset`) in
    full-resolution pixels (N x 2), and the face's area there."""
    contours, _ = cv2.findContours(face.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    c = max(contours, key=cv2.contourArea)
    hull = cv2.convexHull(c.reshape(-1, 2).astype(np.float32)).reshape(-1, 2) + np.asarray(offset, np.float32)
    s = scale
    # grid pixel centres -> full-res pixels; each stands for the s x s cell around it, so the
    # outline is the hull of the cells' corners (the hull grown by half a cell square to every
    # side, whatever the face's shape: a push along the rays from the middle would grow a long
    # face's short sides less)
    uv = np.column_stack([grid.u[0] + hull[:, 0] * s, grid.v[0] + hull[:, 1] * s]).astype(np.float64)
    corners = (uv[:, None, :] + _CELL_CORNERS[None, :, :] * (s / 2.0)).reshape(-1, 2)
    grown = cv2.convexHull(corners.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    area = float(np.count_nonzero(face)) * s * s
    return grown, area


def as_rectangles(seen: SeenFace, points: np.ndarray, measured: np.ndarray, camera: CameraModel, hull: np.ndarray,
                  other_hulls: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """A parcel's vertical face and its other one outlined as the rectangles they are
    (`vertical_outline`), from the window's points and the parcel's pixels with a depth
    measurement `measured`; `hull` and `other_hulls` are their convex outlines."""
    parcel = _sample(points, measured)
    rect = vertical_outline(_sample(points, seen.pixels), seen.normals[0], parcel, camera, hull)
    others: tuple[np.ndarray, ...] = ()
    if other_hulls:
        assert seen.other is not None, "the other face's hull is outlined from its pixels"
        others = tuple(vertical_outline(_sample(points, seen.other), seen.normals[1], parcel, camera, o)
                       for o in other_hulls)
    return rect, others


def vertical_outline(face: np.ndarray, normal: np.ndarray | None, parcel: np.ndarray, camera: CameraModel,
                     hull: np.ndarray) -> np.ndarray:
    """A vertical face's outline in the image (4 x 2) as the rectangle it is in the belt frame,
    from its points `face`, its mean `normal` and the parcel's points `parcel` (N x 3, belt frame).
    Its plane is the line its points make on the belt; where they make no clear line (a narrow
    strip seen between nearer parcels, whose width the depth noise blurs), the line through them
    across its normal (only there: the normals along its edges, which mix two surfaces, pull
    their mean off by 10 to 30 degrees). Along the plane it spans what the parcel's points span
    (a box's points all lie between the ends of each of its side faces), up to the parcel's top,
    and down to the belt where the parcel's points reach the band above it (else to the face's
    lowest point: a nearer parcel hides its foot). The convex hull of its pixels, `hull`, falls
    short of the face's edges by the cells whose normals mix two surfaces; it is kept where the
    face is too small to fit."""
    if len(face) < 8:
        return hull
    on = face[:, :2].astype(np.float64)
    x0, y0 = on.mean(axis=0)
    spread, evecs = np.linalg.eigh(np.cov(on.T))
    vx, vy = evecs[:, 1]  # the direction of the largest spread: the face's horizontal edge
    across = 0.0 if normal is None else math.hypot(float(normal[0]), float(normal[1]))
    if spread[1] < LINE_SPREAD ** 2 * spread[0] and normal is not None and across > 1e-6:
        # the points make no clear line: the line through them across their normal
        vx, vy = -float(normal[1]) / across, float(normal[0]) / across
    along = (parcel[:, 0] - x0) * vx + (parcel[:, 1] - y0) * vy
    s0, s1 = _ends(along)
    foot, z1 = _ends(parcel[:, 2])
    z0 = 0.0 if foot <= LOW_BAND_MM + FOOT_MM else _ends(face[:, 2])[0]
    corners = np.array([(x0 + a * vx, y0 + a * vy, z) for a, z in ((s0, z0), (s1, z0), (s1, z1), (s0, z1))])
    uv, depth = camera.project(corners)
    if not np.all(depth > 0) or not np.all(np.isfinite(uv)):
        return hull
    return uv


def _sample(points: np.ndarray, mask: np.ndarray, n: int = SAMPLE) -> np.ndarray:
    """About `n` of the points (H x W x 3) under the mask, evenly taken (every k-th in row
    order), as an (N, 3) array; for n or more, at least n."""
    at = np.flatnonzero(mask)  # flat: numpy finds a 2-d array's nonzero pixels several times slower
    ys, xs = np.divmod(at[::max(1, len(at) // n)], mask.shape[1])
    return points[ys, xs]


def _ends(values: np.ndarray) -> tuple[float, float]:
    """The 1st and 99th percentiles (nearest rank) of a few hundred values: their extent, a few
    strays left out."""
    v = np.sort(values)
    return float(v[int(0.01 * (len(v) - 1))]), float(v[int(0.99 * (len(v) - 1))])
