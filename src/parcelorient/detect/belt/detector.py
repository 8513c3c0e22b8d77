"""BeltDetector: the model-free detector's steps, in order, over one frame (see the package docstring)."""

from __future__ import annotations

import cv2
import numpy as np

from parcelorient.detect.belt.detection import parcel_detection, part_of_a_face, pieces_joined
from parcelorient.detect.belt.flaps import drop_open_flaps
from parcelorient.detect.belt.grid import Grid, belt_grid
from parcelorient.detect.belt.segment import (
    BeltColour,
    segmentation_depth,
    colour_foreground,
    components,
    depth_edges,
    depth_foreground,
    extend_down,
    noise_mm,
    seams,
    unmeasured_edges,
)
from parcelorient.detect.belt.settings import PLATEAU_MM, BeltDetectorSettings, plateau_mm
from parcelorient.detect.belt.sides import with_sides
from parcelorient.detect.belt.stacks import on_layers
from parcelorient.detect.belt.touching import split_touching
from parcelorient.camera import CameraModel
from parcelorient.types import Detection, Frame


# a camera whose axis points down by this much (within 30 degrees of straight down) sees the
# tops from above: each surface its depth steps part is then judged by its own noise for seams
LOOKS_DOWN = 0.87


def facing(camera: CameraModel) -> np.ndarray | None:
    """The rotation from the belt frame to the one in which the faces `camera` sees squarely lie
    level, and parcels one behind another as seen from it lie at levels apart (as tops of
    different heights do from above: parcelorient.detect.belt.touching parts touching parcels by
    them): None (the belt frame itself) for a camera that looks down (LOOKS_DOWN); for one beside
    the belt, the frame whose vertical points across the belt towards it."""
    if camera.forward[2] < -LOOKS_DOWN:
        return None
    towards = 1.0 if camera.centre_mm[1] >= 0 else -1.0
    return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -towards], [0.0, towards, 0.0]], np.float32)


class BeltDetector:
    """The model-free detector (see the package docstring). `roi_uv`: optional polygon, full-res pixels."""

    def __init__(self, settings: BeltDetectorSettings | None = None, roi_uv: np.ndarray | None = None) -> None:
        self.settings = settings or BeltDetectorSettings()
        self.roi_uv = None if roi_uv is None else np.asarray(roi_uv, dtype=np.float64).reshape(-1, 2)
        self._grid: Grid | None = None
        self._grid_key: tuple | None = None
        self._faced: tuple[np.ndarray, Grid] | None = None  # facing(camera) and the grid turned by it; None: not turned
        self._belt_colour: BeltColour | None = None  # learned from the first frame without depth

    def detect(self, frame: Frame) -> list[Detection]:
        grid = self._grid_for(frame)
        small = np.ascontiguousarray(grid.sample(frame.color))
        roi = grid.roi & grid.inside
        points: np.ndarray | None
        valid: np.ndarray | None
        plateau = PLATEAU_MM
        if frame.depth_mm is not None and frame.camera is not None:
            labels, points, valid, plateau = self._depth_labels(frame, grid, small, roi)
            labels = drop_open_flaps(labels, points, valid, plateau, None if self._faced is None else self._faced[0])
        else:
            points = valid = None
            labels = self._colour_labels(small, roi, grid.scale)
        out, ks = [], []
        for k in range(1, int(labels.max()) + 1):
            comp8 = cv2.compare(labels, k, cv2.CMP_EQ)  # type: ignore[call-overload]  # cv2 stubs: no scalar src2
            x, y, w, h = cv2.boundingRect(comp8)
            if w == 0:
                continue
            y0, x0 = max(y - 1, 0), max(x - 1, 0)
            win = (slice(y0, y + h + 1), slice(x0, x + w + 1))
            d = parcel_detection(frame, grid, self.settings, comp8[win] > 0, None if points is None else points[win],
                                 (x0, y0), None if valid is None else valid[win], plateau)
            if d is not None:
                out.append(d)
                ks.append(k)
        if points is not None and valid is not None and frame.camera is not None:
            out = [part_of_a_face(d, frame.camera, self.settings.min_face_mm) for d in out]
            if len(out) > 1:
                out = on_layers(out, frame.camera, self.settings.min_height_mm)
            out = with_sides(out, ks, labels, points, valid, grid, frame.camera, plateau, frame.color.shape[:2])
            if self._faced is not None:  # from above, a box grown over a tall parcel's sides holds others'
                out = pieces_joined(out, self.settings.jump_mm)
        return out

    def _depth_labels(self, frame: Frame, grid: Grid, small: np.ndarray,
                      roi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The parcels' label image from depth, the grid's belt-frame points (as measured) and
        the grid pixels with a depth measurement, and how far a top face reaches below its
        highest points at this depth's noise (settings.plateau_mm). The segmentation reads the
        depth cleaned of holes and ridges (segmentation_depth), seams from the farthest depth in
        each cell (a gap or a groove a pixel wide is all a cell shows of it), on whichever faces
        meet there: tops seen from above, side faces seen from the side. Each surface the depth's
        steps part is judged by its own noise too, so that a noisy carton is not cut by it: from
        the side, a carton farther across the belt is the noisier (the noise grows with the
        square of the distance), and noise alone passed the threshold the nearer ones set, in
        tangles that cut its face into pieces (docs/EVALUATION.md, "Session 32"; in session 22,
        before the side camera's faces were parted as they are now, it found fewer parcels)."""
        s = self.settings
        assert frame.depth_mm is not None and frame.camera is not None, "only frames with depth and a camera"
        raw = grid.sample(frame.depth_mm).astype(np.float32)
        valid = raw > 0
        depth = segmentation_depth(raw)
        centre_mm = frame.camera.centre_mm.astype(np.float32)
        points = centre_mm + depth[..., None] * grid.rays
        fg = depth_foreground(depth, points, s) & roi
        plateau = plateau_mm(noise_mm(raw, fg))
        seeds = fg & ~depth_edges(depth, s.jump_mm) & ~unmeasured_edges(raw, s.jump_mm)
        cell = np.ones((grid.scale, grid.scale), np.uint8)
        cell_mm = grid.cell_mm(float(np.median(raw[fg]))) if fg.any() else s.cell_mm
        tops = np.asarray(cv2.connectedComponents(seeds.astype(np.uint8), connectivity=4)[1], dtype=np.intp)
        seeds &= ~seams(grid.sample(cv2.dilate(frame.depth_mm, cell)).astype(np.float32), fg, cell_mm, tops)
        labels = components(small, fg, seeds, s, grid.scale)
        if self._faced is None:  # touching parcels parted by the faces this camera sees squarely (facing)
            labels = split_touching(labels, small, points, depth, depth > 0, centre_mm, grid, s, plateau)
        else:
            turn, faced = self._faced
            labels = split_touching(labels, small, points @ turn.T, depth, depth > 0, turn @ centre_mm, faced, s,
                                    plateau, shapes=False)
        measured = centre_mm + raw[..., None] * grid.rays
        return extend_down(labels, depth, points, roi, s, grid), measured, valid, plateau

    def _colour_labels(self, small: np.ndarray, roi: np.ndarray, scale: int) -> np.ndarray:
        """The parcels' label image without depth: what differs from the belt's colour."""
        if self._belt_colour is None:
            self._belt_colour = BeltColour.learn(small, roi)
        fg = colour_foreground(small, roi, self._belt_colour, self.settings.colour_threshold)
        return components(small, fg, fg, self.settings, scale)

    def _grid_for(self, frame: Frame) -> Grid:
        """The grid for this frame's camera and size, worked out again only when they change."""
        key = (id(frame.camera), frame.color.shape)
        if self._grid is None or key != self._grid_key:
            self._grid = belt_grid(frame.camera, frame.color.shape[:2], self.settings, self.roi_uv)
            self._grid_key = key
            turn = None if frame.camera is None else facing(frame.camera)
            self._faced = None if turn is None else (turn, self._grid.turned(turn))
        return self._grid
