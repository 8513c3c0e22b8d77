"""Model-free parcel detection: whatever stands above the belt, split into parcels.

With depth and a calibrated camera, every pixel becomes a point in the belt frame; a parcel is a
connected region of points standing at least `min_height_mm` above the belt surface, inside the
belt's width. This does not care about the parcel's colour, and ignores flat things on the belt
(paper, stickers, stains). Touching parcels are separated where the depth jumps between them
(different heights, or a gap the camera sees into), then grown back to their full extent by a
watershed on the colour image. Where no depth step parts them, their top faces do: a region
that holds two top faces either shows them at two levels (heights apart by `jump_mm`, which the
camera sees joined by the taller one's side as a ramp of small steps), or at one level in a shape
no single rectangle makes (parcelorient.detect.belt.split); each face found then seeds the region's
watershed. Each parcel's faces are told apart by their surface normals; the outline is the face
asked for (`face`: "horizontal" = the top face, for the top camera; "vertical" = the side face
turned most towards the camera, for the side camera). A vertical face is outlined as the
rectangle it is in the belt frame, down to the belt where the parcel stands in view, and the
detection then carries the parcel's pixels as its mask (the rectangle may reach over a nearer
parcel, which the mask leaves out).

Without depth (a plain video), a belt colour model learned from the first frame stands in:
what differs from the belt's colour is a parcel. That path does care about colour and is the
weaker one; it exists so recordings without depth still run.

Segmentation works on a grid subsampled by `scale` (4: 320 x 180 for a 1280 x 720 frame), which
is what makes it fast; outlines are mapped back to full-resolution pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.detect.belt.split import MIN_CELLS, SQUARE, excess, label_top_faces
from parcelorient.types import Detection, Frame

FACES = ("horizontal", "vertical", "any")
LOW_BAND_MM = 12.0  # above belt noise: parcels are grown down to this height
PLATEAU_MM = 18.0  # a parcel's top face: within this of its highest points (depth noise is a few mm)
FLAT_SLOPE = 0.35  # a surface rising less than this (about 19 degrees) lies level
CONVEX = 0.95  # a region filling this share of its convex hull is convex
SAMPLE = 500  # points enough for a face's plane and the percentiles of a parcel's extent
FOOT_MM = 15.0  # a side face whose points reach this far above the low band stands on the belt in view
LINE_SPREAD = 3.0  # a face's points spread less than this many times as far along it as across make no line
# a seen surface's box spans these percentiles of its points: stray depth pixels do not stretch it,
# and from the side, where a parcel behind shows its rim above the one in front, nor does that rim
SURFACE_PCT = {"horizontal": 2.0, "vertical": 8.0, "any": 8.0}


@dataclass(frozen=True, slots=True)
class BeltDetectorSettings:
    """scale: subsampling of the segmentation grid (1 = full resolution).
    min_height_mm / max_height_mm: what counts as standing on the belt.
    belt_width_mm: parcels lie within |y| <= belt_width_mm / 2.
    jump_mm: depth step between neighbouring grid pixels that separates two surfaces.
    min_area_px: smallest parcel, in full-resolution pixels.
    min_face_mm: the shortest side of a parcel's top face; touching parcels of one height are told
    apart by the shape of their top level into faces at least this wide (0: never).
    face: which face to outline: "horizontal", "vertical" or "any" (the one most facing the camera).
    colour_threshold: without depth, distance from the belt's colour (in robust standard deviations).
    """

    scale: int = 4
    min_height_mm: float = 50.0
    max_height_mm: float = 1000.0
    belt_width_mm: float = 700.0
    jump_mm: float = 30.0
    min_area_px: int = 1500
    min_face_mm: float = 80.0
    face: str = "horizontal"
    colour_threshold: float = 4.0

    def __post_init__(self) -> None:
        if self.scale < 1 or self.scale > 8:
            raise ValueError(f"detect.scale = {self.scale} must be 1 to 8")
        if not 0 < self.min_height_mm < self.max_height_mm:
            raise ValueError("detect.min_height_mm must be > 0 and below detect.max_height_mm")
        if self.belt_width_mm <= 0 or self.jump_mm <= 0 or self.min_area_px <= 0:
            raise ValueError("detect.belt_width_mm, jump_mm and min_area_px must be positive")
        if self.min_face_mm < 0:
            raise ValueError(f"detect.min_face_mm = {self.min_face_mm} must be >= 0 (0: never split by shape)")
        if self.face not in FACES:
            raise ValueError(f"face = {self.face!r} must be one of {', '.join(FACES)}")


@dataclass(frozen=True, slots=True, eq=False)
class _Grid:
    """Per-camera constants of the subsampled grid: pixel centres, ray directions, belt volume."""

    u: np.ndarray  # (w,) full-resolution column of each grid column
    v: np.ndarray  # (h,)
    rays: np.ndarray  # (h, w, 3) belt-frame direction with unit camera-z: P = centre + depth * ray
    inside: np.ndarray  # (h, w) bool: the ray passes through the volume above the belt
    slant: np.ndarray  # (h, w) how squarely the ray meets a level surface: |cos| of its angle to the vertical


def _grid(camera: CameraModel | None, shape: tuple[int, int], s: BeltDetectorSettings) -> _Grid:
    h, w = shape
    u = np.arange(s.scale // 2, w, s.scale, dtype=np.float64)
    v = np.arange(s.scale // 2, h, s.scale, dtype=np.float64)
    if camera is None:
        return _Grid(u, v, np.zeros((len(v), len(u), 3), np.float32), np.ones((len(v), len(u)), bool),
                     np.ones((len(v), len(u)), np.float32))
    k = camera.intrinsics
    uu, vv = np.meshgrid((u - k.cx) / k.fx, (v - k.cy) / k.fy)
    rays = np.stack([uu, vv, np.ones_like(uu)], axis=-1) @ camera.rotation  # camera -> belt frame
    c = camera.centre_mm
    # slab test: does the ray meet |y| <= W/2, low band <= z <= max_h in front of the camera? (the
    # low band, not min_height: a side face's bottom, which parcels are grown down to, lies below)
    lo = np.zeros(uu.shape)
    hi = np.full(uu.shape, np.inf)
    for axis, a, b in ((1, -s.belt_width_mm / 2, s.belt_width_mm / 2), (2, LOW_BAND_MM, s.max_height_mm)):
        d = rays[..., axis]
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (a - c[axis]) / d, (b - c[axis]) / d
        near, far = np.minimum(t0, t1), np.maximum(t0, t1)
        parallel = np.abs(d) < 1e-12
        inside_slab = (c[axis] >= a) & (c[axis] <= b)
        near = np.where(parallel, np.where(inside_slab, -np.inf, np.inf), near)
        far = np.where(parallel, np.where(inside_slab, np.inf, -np.inf), far)
        lo, hi = np.maximum(lo, near), np.minimum(hi, far)
    slant = np.abs(rays[..., 2]) / np.linalg.norm(rays, axis=-1)
    return _Grid(u, v, rays.astype(np.float32), hi > lo, slant.astype(np.float32))


class BeltDetector:
    """The model-free detector (see module docstring). `roi_uv`: optional polygon, full-res pixels."""

    def __init__(self, settings: BeltDetectorSettings | None = None, roi_uv: np.ndarray | None = None) -> None:
        self.settings = settings or BeltDetectorSettings()
        self.roi_uv = None if roi_uv is None else np.asarray(roi_uv, dtype=np.float64).reshape(-1, 2)
        self._grid: _Grid | None = None
        self._grid_key: tuple | None = None
        self._roi_small: np.ndarray | None = None
        self._belt_colour: tuple[np.ndarray, np.ndarray] | None = None
        self._focal_px = 1.0
        self._border: np.ndarray | None = None  # the grid pixels along the region of interest's edge
        self._view_edge: np.ndarray | None = None  # ... and along the image's

    def detect(self, frame: Frame) -> list[Detection]:
        grid = self._grid_for(frame)
        s = self.settings.scale
        small = np.ascontiguousarray(frame.color[s // 2::s, s // 2::s])
        roi = self._roi_small & grid.inside
        if frame.depth_mm is not None and frame.camera is not None:
            depth = frame.depth_mm[s // 2::s, s // 2::s].astype(np.float32)
            points = frame.camera.centre_mm.astype(np.float32) + depth[..., None] * grid.rays
            fg = self._depth_foreground(depth, points) & roi
            seeds = fg & ~self._depth_edges(depth)
            valid = depth > 0  # the closing above fills small holes: pixels without a point of their own
            labels = self._components(small, fg, seeds)
            labels = self._split_touching(labels, small, points, depth, valid, frame.camera.centre_mm.astype(np.float32))
            labels = self._extend_down(labels, depth, points, roi)
        else:
            points = valid = None
            fg = self._colour_foreground(small, roi)
            labels = self._components(small, fg, fg)
        out = []
        for k in range(1, int(labels.max()) + 1):
            comp8 = cv2.compare(labels, k, cv2.CMP_EQ)
            x, y, w, h = cv2.boundingRect(comp8)
            if w == 0:
                continue
            y0, x0 = max(y - 1, 0), max(x - 1, 0)
            roi = (slice(y0, y + h + 1), slice(x0, x + w + 1))
            d = self._detection(frame, comp8[roi] > 0, None if points is None else points[roi], (x0, y0),
                                None if valid is None else valid[roi])
            if d is not None:
                out.append(d)
        return out

    # -- grid and region of interest ------------------------------------------------------------
    def _grid_for(self, frame: Frame) -> _Grid:
        key = (id(frame.camera), frame.color.shape)
        if self._grid is None or key != self._grid_key:
            self._grid = _grid(frame.camera, frame.color.shape[:2], self.settings)
            self._focal_px = frame.camera.intrinsics.fx if frame.camera is not None else 1.0
            self._grid_key = key
            roi = np.ones(self._grid.inside.shape, bool)
            if self.roi_uv is not None:
                mask = np.zeros(frame.color.shape[:2], np.uint8)
                cv2.fillPoly(mask, [np.round(self.roi_uv).astype(np.int32)], 1)
                s = self.settings.scale
                roi = mask[s // 2::s, s // 2::s] > 0
            self._roi_small = roi
            usable = roi.astype(np.uint8)  # the user's ROI (the belt's own edges cut no parcel off)
            self._border = (usable - cv2.erode(usable, np.ones((5, 5), np.uint8), borderValue=1)) > 0
            self._view_edge = (usable - cv2.erode(usable, np.ones((5, 5), np.uint8), borderValue=0)) > 0
        return self._grid

    # -- foreground -------------------------------------------------------------------------------
    def _depth_foreground(self, depth: np.ndarray, points: np.ndarray) -> np.ndarray:
        s = self.settings
        y, z = points[..., 1], points[..., 2]
        fg = (depth > 0) & (z >= s.min_height_mm) & (z <= s.max_height_mm) & (np.abs(y) <= s.belt_width_mm / 2)
        fg8 = fg.astype(np.uint8)
        fg8 = cv2.morphologyEx(fg8, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8))
        fg8 = cv2.morphologyEx(fg8, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        return fg8 > 0

    def _extend_down(self, labels: np.ndarray, depth: np.ndarray, points: np.ndarray, roi: np.ndarray) -> np.ndarray:
        """Grow each parcel into the band just above the belt (below min_height_mm) that touches it,
        so boxes and side faces reach down to the belt; flat things on their own stay out."""
        s = self.settings
        z, y = points[..., 2], points[..., 1]
        low = (depth > 0) & (z >= LOW_BAND_MM) & (z < s.min_height_mm) & (np.abs(y) <= s.belt_width_mm / 2) & roi
        if not low.any() or labels.max() == 0:
            return labels
        cell_mm = float(np.median(depth[depth > 0])) * s.scale / self._focal_px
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

    def _depth_edges(self, depth: np.ndarray) -> np.ndarray:
        """Grid pixels next to a depth step larger than jump_mm (or next to missing depth)."""
        j = self.settings.jump_mm
        d = depth
        edges = np.zeros(d.shape, bool)
        dx = np.abs(d[:, 1:] - d[:, :-1]) > j
        dy = np.abs(d[1:] - d[:-1]) > j
        edges[:, 1:] |= dx
        edges[:, :-1] |= dx
        edges[1:] |= dy
        edges[:-1] |= dy
        return edges | (d <= 0)

    def _colour_foreground(self, small: np.ndarray, roi: np.ndarray) -> np.ndarray:
        lab = cv2.cvtColor(small, cv2.COLOR_BGR2Lab).reshape(-1, 3).astype(np.float32)
        inside = roi.reshape(-1)
        if self._belt_colour is None:
            ref = lab[inside]
            med = np.median(ref, axis=0)
            mad = np.median(np.abs(ref - med), axis=0) * 1.4826 + 2.0
            self._belt_colour = (med, mad)
        med, mad = self._belt_colour
        dist = np.sqrt((((lab - med) / mad) ** 2).sum(axis=1)).reshape(roi.shape)
        fg8 = ((dist > self.settings.colour_threshold) & roi).astype(np.uint8)
        fg8 = cv2.morphologyEx(fg8, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        fg8 = cv2.morphologyEx(fg8, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
        return fg8 > 0

    # -- splitting --------------------------------------------------------------------------------
    def _components(self, small: np.ndarray, fg: np.ndarray, seeds: np.ndarray) -> np.ndarray:
        """Label image (int32, 0 = background): one label per parcel."""
        s = self.settings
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

    def _split_touching(self, labels: np.ndarray, small: np.ndarray, points: np.ndarray, depth: np.ndarray,
                        valid: np.ndarray, centre_mm: np.ndarray) -> np.ndarray:
        """Split regions that hold two or more top faces (`_top_faces`): touching parcels whose
        heights differ too little for a depth step, or differ but meet where the camera sees the
        taller one's side in perspective (a ramp of small steps). Each face seeds a watershed of
        its region on the colour image, which gives it its sides."""
        s = self.settings
        if s.min_face_mm == 0:
            return labels
        out, n = labels, int(labels.max())
        frame_maps = None
        for k in range(1, n + 1):
            comp8 = cv2.compare(labels, k, cv2.CMP_EQ)
            x, y, w, h = cv2.boundingRect(comp8)
            win = (slice(y, y + h), slice(x, x + w))
            comp = (comp8[win] > 0) & valid[win]
            if np.count_nonzero(comp) * s.scale * s.scale < 2 * s.min_area_px:
                continue
            mm_per_px = float(np.median(depth[win][comp][::4])) * s.scale / self._focal_px
            if self._one_face(comp, points[win], win, mm_per_px):
                continue
            if frame_maps is None:  # computed once, over the window that holds every parcel
                bx, by, bw, bh = cv2.boundingRect((labels > 0).astype(np.uint8))
                around = (slice(max(0, by - 2), by + bh + 2), slice(max(0, bx - 2), bx + bw + 2))
                seam, flat = np.zeros(valid.shape, np.float32), np.zeros(valid.shape, bool)
                seam[around] = _seam(np.ascontiguousarray(small[around]), valid[around])
                flat[around] = _flat(np.ascontiguousarray(points[around]))
                frame_maps = seam, flat
            seam, flat = frame_maps
            faces = self._top_faces(comp, flat[win] & comp, points[win], win, (labels[win] > 0) & valid[win],
                                    seam[win], mm_per_px, centre_mm)
            if len(faces) < 2:
                continue
            markers = np.where(comp8[win] > 0, 0, 1).astype(np.int32)
            for j, face in enumerate(faces):
                markers[cv2.erode(face.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0] = j + 2
            cv2.watershed(np.ascontiguousarray(small[win]), markers)
            if out is labels:
                out = labels.copy()
            region, mine = out[win], comp8[win] > 0
            region[mine] = 0  # watershed lines between the faces, and what none of them reached
            for j in range(len(faces)):
                if j:
                    n += 1
                region[mine & (markers == j + 2)] = n if j else k
        return out

    def _face_scale(self, pixels: np.ndarray, win: tuple[slice, slice], mm_per_px: float) -> tuple[float, int, bool]:
        """How this view sees a level surface over `pixels` of the grid's window `win`: the
        spacing of its grid points on the belt (mm), the smallest face in grid pixels, and whether
        the view is too coarse or too slanted to see a face's shape (MIN_CELLS cells across)."""
        s = self.settings
        slant = float(np.median(self._grid.slant[win][pixels][::4])) if pixels.any() else 1.0
        cell = mm_per_px / max(slant, 0.2)
        return cell, max(4, int((s.min_face_mm / mm_per_px) ** 2 * slant)), s.min_face_mm < MIN_CELLS * cell

    def _one_face(self, comp: np.ndarray, p: np.ndarray, win: tuple[slice, slice], mm_per_px: float) -> bool:
        """A quick look that spares most parcels `_top_faces`: the region's heights pile up at
        one level only, and its top is a rectangle in the image, or is cut by the view's edge, or
        is seen too slanted for a face's shape to say anything (there only levels are told apart,
        and only the level pixels count: a side face seen squarely spreads over every height)."""
        s = self.settings
        z = p[..., 2]
        _, min_px, coarse = self._face_scale(comp, win, mm_per_px)
        if coarse:
            return len(_levels(z[comp & _flat(np.ascontiguousarray(p))], min_px, s.jump_mm)) <= 1
        heights = z[comp][::2]  # every other pixel tells the levels as well
        levels = _levels(heights, max(2, min_px // 2), s.jump_mm)
        if len(levels) > 1:
            return False
        top = comp & (z > (levels[0] if levels else float(heights.max())) - PLATEAU_MM)
        if excess(top) < SQUARE * np.count_nonzero(top):
            return True
        # cut by the view's edge, one face is a triangle or a trapezoid: convex, unlike two
        return bool((top & self._view_edge[win]).any() and _solidity(top) > CONVEX)

    def _top_faces(self, comp: np.ndarray, flat: np.ndarray, p: np.ndarray, win: tuple[slice, slice],
                   standing: np.ndarray, seam: np.ndarray, mm_per_px: float, centre_mm: np.ndarray) -> list[np.ndarray]:
        """The top faces in a region (its pixels `comp`, those of them that lie level `flat`, their
        points `p`, all in the grid's window `win`): at each level where a face's worth of it lies
        flat, the flat pieces there, each split by its shape on the belt plane
        (parcelorient.detect.belt.split). Where something taller (`standing`: any parcel's pixels)
        hides part of a level, or where the view ends, the notch it leaves is not a corner
        between two faces."""
        s = self.settings
        z = p[..., 2]
        cell, min_px, coarse = self._face_scale(flat, win, mm_per_px)
        rays = self._grid.rays[win]
        faces = []
        for height in _levels(z[flat], min_px, s.jump_mm):
            level = cv2.morphologyEx((flat & (np.abs(z - height) < PLATEAU_MM)).astype(np.uint8), cv2.MORPH_CLOSE,
                                     np.ones((3, 3), np.uint8))
            level = cv2.morphologyEx(level & comp.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
            if coarse:  # the level's pieces cannot be told apart by shape: one seed for the level
                if np.count_nonzero(level) >= min_px:
                    faces.append(level > 0)
                continue
            taller = standing & (z > height + PLATEAU_MM)
            behind = centre_mm[:2] + (height - centre_mm[2]) / rays[taller][:, 2:3] * rays[taller][:, :2]
            # where the view ends, a face is cut off by the image's edge: no corner between faces there
            behind = np.concatenate([behind, p[(level > 0) & self._view_edge[win]][:, :2]])
            count, pieces, stats, _ = cv2.connectedComponentsWithStats(level, connectivity=4)
            for i in range(1, count):
                if stats[i, cv2.CC_STAT_AREA] < min_px:
                    continue
                piece = pieces == i
                face = label_top_faces(p[piece][:, :2], cell, s.min_face_mm, seam[piece], behind)
                for j in range(int(face.max()) + 1):
                    mask = np.zeros(piece.shape, bool)
                    mask[piece] = face == j
                    faces.append(mask)
        return faces

    # -- one parcel ---------------------------------------------------------------------------------
    def _detection(self, frame: Frame, comp: np.ndarray, points: np.ndarray | None,
                   offset: tuple[int, int], valid: np.ndarray | None = None) -> Detection | None:
        """One parcel from its grid pixels `comp` (a window of the grid starting at `offset`);
        `valid`: the pixels with a depth measurement."""
        s = self.settings
        area = int(np.count_nonzero(comp))
        if area * s.scale * s.scale < s.min_area_px:
            return None
        face, face_height, centre, other, extent = comp, None, None, None, None
        if points is not None:
            measured = comp & valid
            if np.count_nonzero(measured) < 4:
                return None
            pts = points[measured]
            centre, extent = seen_surface(pts[:: max(1, len(pts) // 400)], SURFACE_PCT[s.face])
            face, horizontal, other, facing = self._face(measured, points, frame.camera)
            if face is None:
                return None
            if horizontal:
                face_height = float(np.median(points[face][:, 2]))
        g = self._grid
        ys, xs = np.nonzero(comp)
        ox, oy = offset
        h, w = frame.color.shape[:2]
        half = s.scale / 2
        box = (max(0, int(g.u[ox + xs.min()] - half)), max(0, int(g.v[oy + ys.min()] - half)),
               min(w, int(g.u[ox + xs.max()] + half + 1)), min(h, int(g.v[oy + ys.max()] + half + 1)))
        found = self._outline(face, offset)
        if found is None:
            return None
        outline, face_area_px = found
        others = ()
        if other is not None and other.sum() >= 0.15 * face.sum():
            second = self._outline(other, offset)
            others = () if second is None else (second[0],)
        rect_area = cv2.contourArea(cv2.boxPoints(cv2.minAreaRect(outline.astype(np.float32))))
        rectangularity = min(1.0, face_area_px / max(rect_area, 1.0))
        confidence = float(np.clip(0.35 + 0.65 * rectangularity, 0.0, 1.0))
        mask = None
        if points is not None and face_height is None:  # vertical faces: the rectangles they are
            parcel = _sample(points, measured)
            outline = _vertical_outline(_sample(points, face), facing[0], parcel, frame.camera, outline)
            others = tuple(_vertical_outline(_sample(points, other), facing[1], parcel, frame.camera, o)
                           for o in others)
            mask = self._full_mask(comp, offset, box)  # a rectangle may reach over a nearer parcel
        return Detection(box_xyxy=box, outline_uv=outline, confidence=round(confidence, 4), mask=mask,
                         face_height_mm=face_height, centre_mm=centre, truncated=self._truncated(face, offset),
                         other_faces_uv=others, extent_mm=extent)

    def _full_mask(self, comp: np.ndarray, offset: tuple[int, int], box: tuple[int, int, int, int]) -> np.ndarray:
        """The parcel's pixels at full resolution within its box (box-sized bool), grown by one
        cell: a grid pixel stands for the s x s pixels around it, and its edge cells are half out."""
        s = self.settings.scale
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

    def _truncated(self, face: np.ndarray, offset: tuple[int, int]) -> bool:
        """Does the face reach the edge of the image or of the region of interest?"""
        ys, xs = np.nonzero(face)
        ys, xs = ys + offset[1], xs + offset[0]
        h, w = self._border.shape
        if ys.min() <= 1 or xs.min() <= 1 or ys.max() >= h - 2 or xs.max() >= w - 2:
            return True
        return bool(self._border[ys, xs].any())

    def _face(self, c: np.ndarray, p: np.ndarray, camera: CameraModel
              ) -> tuple[np.ndarray | None, bool, np.ndarray | None, tuple[np.ndarray | None, np.ndarray | None]]:
        """The pixels of the outlined face within the parcel's window, whether it is horizontal, the
        pixels of the other visible vertical face (None if there is none, or for the top face), and
        the two vertical faces' mean normals (belt frame, unnormalised; None for none)."""
        z = p[..., 2]
        zc = z[c]
        top = float(np.partition(zc, int(0.95 * (len(zc) - 1)))[int(0.95 * (len(zc) - 1))])  # 95th percentile
        # the top face is the plateau at the parcel's top (depth noise is a few mm; side faces fall away)
        horizontal = c & (z > top - PLATEAU_MM)
        if self.settings.face == "horizontal":
            return _largest_piece(horizontal), True, None, (None, None)
        normals = np.zeros(p.shape, np.float32)
        if p.shape[0] >= 5 and p.shape[1] >= 5:
            q = cv2.blur(np.ascontiguousarray(p), (3, 3))
            du = q[2:-2, 4:] - q[2:-2, :-4]
            dv = q[4:, 2:-2] - q[:-4, 2:-2]
            normals[2:-2, 2:-2] = np.cross(du, dv)
        # from here on only the parcel's own pixels: normals and directions to the camera, (N, 3)
        n = normals[c]
        n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-9
        to_cam = camera.centre_mm.astype(np.float32) - p[c]
        n[np.einsum("ij,ij->i", n, to_cam) < 0] *= -1
        vertical = np.abs(n[:, 2]) < 0.45
        (best, second), is_h = self._best_vertical(vertical, n, to_cam), False
        if self.settings.face == "any":
            top_sel = horizontal[c]
            f_top, f_best = _facings(n, to_cam, np.stack([top_sel, best]))
            if top_sel.sum() * f_top > best.sum() * f_best:
                best, second, is_h = top_sel, None, True
        facing = tuple(None if is_h or sel is None or not sel.any() else n[sel].sum(axis=0) for sel in (best, second))

        def image_of(sel: np.ndarray | None) -> np.ndarray | None:
            if sel is None or not sel.any():
                return None
            mask = np.zeros(c.shape, bool)
            mask[c] = sel
            return _largest_piece(mask)

        return image_of(best), is_h, image_of(second), facing

    def _best_vertical(self, vertical: np.ndarray, normals: np.ndarray,
                       to_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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

    def _outline(self, face: np.ndarray, offset: tuple[int, int]) -> tuple[np.ndarray, float] | None:
        """Convex outline of the face in full-resolution pixels (N x 2), and the face's area there."""
        contours, _ = cv2.findContours(face.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return None
        c = max(contours, key=cv2.contourArea)
        hull = cv2.convexHull(c.reshape(-1, 2).astype(np.float32)).reshape(-1, 2) + np.asarray(offset, np.float32)
        g = self._grid
        s = self.settings.scale
        # grid pixel centres -> full-res pixels; push out by half a cell to the true edge
        uv = np.column_stack([g.u[0] + hull[:, 0] * s, g.v[0] + hull[:, 1] * s]).astype(np.float64)
        centre = uv.mean(axis=0)
        vec = uv - centre
        norm = np.linalg.norm(vec, axis=1, keepdims=True) + 1e-9
        area = float(np.count_nonzero(face)) * s * s
        return uv + vec / norm * (s / 2.0), area


def seen_surface(points: np.ndarray, pct: float = 2.0) -> tuple[tuple[float, float, float],
                                                            tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """The centre (median) and the box (`pct` to 100 - `pct` percentile per axis) of a parcel's
    seen points (N x 3, belt frame)."""
    low, mid, high = (tuple(float(c) for c in row) for row in np.percentile(points, (pct, 50.0, 100.0 - pct), axis=0))
    return mid, (low, high)


def _flat(p: np.ndarray) -> np.ndarray:
    """Grid pixels where the surface lies level: along both image axes the height changes by less
    than FLAT_SLOPE of the distance on the belt (smoothed derivatives: depth noise averages out)."""
    flat = np.ones(p.shape[:2], bool)
    for dx, dy in ((1, 0), (0, 1)):
        d = cv2.Sobel(p, cv2.CV_32F, dx, dy, ksize=5)
        flat &= np.abs(d[..., 2]) < FLAT_SLOPE * np.hypot(d[..., 0], d[..., 1])
    return flat


def _solidity(mask: np.ndarray) -> float:
    """The share of its convex hull that a mask fills (1 for a convex shape; the hull is drawn
    through the outer pixels' centres, so half its perimeter is added for the pixels' own area)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return 1.0
    hull = cv2.convexHull(np.concatenate(contours))
    return float(np.count_nonzero(mask)) / (cv2.contourArea(hull) + cv2.arcLength(hull, True) / 2 + 1.0)


def _levels(z: np.ndarray, min_px: int, apart_mm: float) -> list[float]:
    """The heights at which at least `min_px` of the level pixels' heights `z` lie within
    PLATEAU_MM, at least `apart_mm` from each other, highest first."""
    if len(z) < min_px:
        return []
    step = PLATEAU_MM / 3
    lo = float(z.min())
    counts = np.bincount(((z - lo) // step).astype(np.intp))
    window = np.convolve(counts, np.ones(3, np.int64), mode="same")  # PLATEAU_MM wide
    found = []
    while window.size and window.max() >= min_px:
        b = int(np.argmax(window))
        near = np.abs(z - (lo + (b + 0.5) * step)) < PLATEAU_MM
        found.append(float(np.median(z[near])))
        reach = int(np.ceil(apart_mm / step))
        window[max(0, b - reach):b + reach + 1] = 0
    return sorted(found, reverse=True)


def _seam(small: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """How much each grid pixel looks like the seam between two touching faces: the brightness
    gradient (carton edges are worn and darker), highest where the depth camera sees no surface."""
    grey = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY).astype(np.float32)
    seam = cv2.magnitude(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))
    seam[~valid] = seam.max()
    return cv2.dilate(seam, np.ones((3, 3), np.uint8))  # a cut a pixel off the seam still finds it


def _facings(normals: np.ndarray, to_cam: np.ndarray, selections: np.ndarray) -> np.ndarray:
    """How squarely each selection of pixels (a row of `selections`, k x N) faces the camera: the
    cosine, at least 0, between the mean normal and the mean direction to the camera (0 for an
    empty selection). Sums by one matrix product: a mean's direction is its sum's."""
    w = selections.astype(np.float32)
    n, t = w @ normals, w @ to_cam
    cos = np.einsum("ij,ij->i", n, t) / (np.linalg.norm(n, axis=1) * np.linalg.norm(t, axis=1) + 1e-9)
    return np.where(selections.any(axis=1), np.maximum(cos, 0.0), 0.0)


def _sample(points: np.ndarray, mask: np.ndarray, n: int = SAMPLE) -> np.ndarray:
    """About `n` of the points (H x W x 3) under the mask, evenly taken, as an (N, 3) array."""
    ys, xs = np.nonzero(mask)
    step = max(1, len(ys) // n)
    return points[ys[::step], xs[::step]]


def _ends(values: np.ndarray) -> tuple[float, float]:
    """The 1st and 99th percentiles (nearest rank) of a few hundred values: their extent, a few
    strays left out."""
    v = np.sort(values)
    return float(v[int(0.01 * (len(v) - 1))]), float(v[int(0.99 * (len(v) - 1))])


def _vertical_outline(face: np.ndarray, normal: np.ndarray | None, parcel: np.ndarray, camera: CameraModel,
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
    if spread[1] < LINE_SPREAD ** 2 * spread[0] and across > 1e-6:  # the points make no clear line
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


def _largest_piece(mask: np.ndarray) -> np.ndarray | None:
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=4)
    if n <= 1:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == k
