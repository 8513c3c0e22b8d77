"""The belt grid: the subsampled pixels the detector segments, each with its ray into the belt frame.

Every `scale`-th pixel of a frame (4: 320 x 180 for 1280 x 720) is a grid pixel; with a
calibrated camera its depth makes it a point in the belt frame, P = centre + depth * ray. What
the grid holds depends only on the camera and the frame size, so it is worked out once per camera.

The subsampling follows from `detect.cell_mm`, the grid's spacing on the belt: a camera of focal
length f pixels at a distance D from the belt's centreline sees cell_mm in cell_mm * f / D pixels
(1280 x 720 at 69 degrees, f = 931, 1.2 m above: 4; a 640 x 480 camera, f = 525, at 1.7 m: 2),
rounded and kept to 1 to 8. `detect.scale` fixes it instead; a camera without calibration gets
DEFAULT_SCALE.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.detect.belt.settings import LOW_BAND_MM, BeltDetectorSettings


DEFAULT_SCALE = 4  # without a calibrated camera (nothing to turn millimetres into pixels)


def grid_scale(camera: CameraModel | None, s: BeltDetectorSettings) -> int:
    """The subsampling for `camera`: detect.scale where set, else cell_mm seen from the camera's
    distance to the belt's centreline (the x axis), 1 to 8."""
    if s.scale:
        return s.scale
    if camera is None:
        return DEFAULT_SCALE
    distance = float(np.hypot(camera.centre_mm[1], camera.centre_mm[2]))
    return int(np.clip(round(s.cell_mm * camera.intrinsics.fx / max(distance, 1.0)), 1, 8))


@dataclass(frozen=True, slots=True, eq=False)
class Grid:
    """Per-camera constants of the subsampled grid: pixel centres, ray directions, belt volume,
    and the region of interest on the grid."""

    u: np.ndarray  # (w,) full-resolution column of each grid column
    v: np.ndarray  # (h,)
    rays: np.ndarray  # (h, w, 3) belt-frame direction with unit camera-z: P = centre + depth * ray
    inside: np.ndarray  # (h, w) bool: the ray passes through the volume above the belt
    slant: np.ndarray  # (h, w) how squarely the ray meets a level surface: |cos| of its angle to the vertical
    roi: np.ndarray  # (h, w) bool: inside the user's region of interest (everywhere without one)
    border: np.ndarray  # (h, w) bool: the grid pixels along the region of interest's edge
    view_edge: np.ndarray  # (h, w) bool: ... and along the image's
    focal_px: float  # the camera's focal length (1 without a camera): grid pixels to mm at a depth
    scale: int  # every scale-th pixel is a grid pixel (grid_scale)

    def cell_mm(self, depth_mm: float) -> float:
        """The spacing of grid pixels, mm, on a surface square to the camera at `depth_mm`."""
        return depth_mm * self.scale / self.focal_px

    def turned(self, rotation: np.ndarray) -> Grid:
        """The grid in a frame turned by `rotation` (3 x 3, belt frame to it): its rays turned, and
        its slant measured against that frame's vertical (its third axis)."""
        rays = (self.rays @ rotation.T).astype(np.float32)
        slant = (np.abs(rays[..., 2]) / np.linalg.norm(rays, axis=-1)).astype(np.float32)
        return replace(self, rays=rays, slant=slant)

    def sample(self, image: np.ndarray) -> np.ndarray:
        """The grid pixels of a full-resolution image (its every scale-th pixel, from the middle of the first cell)."""
        return image[self.scale // 2::self.scale, self.scale // 2::self.scale]


def belt_grid(camera: CameraModel | None, shape: tuple[int, int], s: BeltDetectorSettings,
              roi_uv: np.ndarray | None = None) -> Grid:
    """The grid for frames of `shape` (rows, columns) from `camera` (None: uncalibrated, no
    rays), with the region of interest `roi_uv` (a polygon in full-resolution pixels, or None)."""
    h, w = shape
    scale = grid_scale(camera, s)
    u = np.arange(scale // 2, w, scale, dtype=np.float64)
    v = np.arange(scale // 2, h, scale, dtype=np.float64)
    roi, border, view_edge = _region(shape, (len(v), len(u)), roi_uv, scale)
    if camera is None:
        return Grid(u, v, np.zeros((len(v), len(u), 3), np.float32), np.ones((len(v), len(u)), bool),
                    np.ones((len(v), len(u)), np.float32), roi, border, view_edge, 1.0, scale)
    k = camera.intrinsics
    uu, vv = np.meshgrid((u - k.cx) / k.fx, (v - k.cy) / k.fy)
    rays = np.stack([uu, vv, np.ones_like(uu)], axis=-1) @ camera.rotation  # camera -> belt frame
    slant = np.abs(rays[..., 2]) / np.linalg.norm(rays, axis=-1)
    return Grid(u, v, rays.astype(np.float32), _inside(rays, camera.centre_mm, s), slant.astype(np.float32),
                roi, border, view_edge, k.fx, scale)


def _inside(rays: np.ndarray, c: np.ndarray, s: BeltDetectorSettings) -> np.ndarray:
    """Which rays from the camera centre `c` pass through the volume above the belt: the slab
    test, do they meet |y| <= W/2, low band <= z <= max_h in front of the camera? (the low band,
    not min_height: a side face's bottom, which parcels are grown down to, lies below)"""
    lo = np.zeros(rays.shape[:2])
    hi = np.full(rays.shape[:2], np.inf)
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
    return hi > lo


def _region(shape: tuple[int, int], grid_shape: tuple[int, int], roi_uv: np.ndarray | None,
            scale: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The region of interest on the grid, and its grid pixels along its own edge and along the
    image's (the user's ROI: the belt's own edges cut no parcel off)."""
    roi = np.ones(grid_shape, bool)
    if roi_uv is not None:
        mask = np.zeros(shape, np.uint8)
        cv2.fillPoly(mask, [np.round(roi_uv).astype(np.int32)], 1)
        roi = mask[scale // 2::scale, scale // 2::scale] > 0
    usable = roi.astype(np.uint8)
    border = (usable - cv2.erode(usable, np.ones((5, 5), np.uint8), borderValue=1)) > 0
    view_edge = (usable - cv2.erode(usable, np.ones((5, 5), np.uint8), borderValue=0)) > 0
    return roi, border, view_edge
