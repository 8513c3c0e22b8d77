"""A camera lens's distortion, and the undistortion every source applies before a frame is measured.

Convention:
    Every stage after a source works on pinhole images (parcelorient.camera): a source whose
    camera has a distorting lens remaps each frame onto the pinhole image of the same intrinsics
    (`Undistortion`), so the pixel of a point is (fx X / Z + cx, fy Y / Z + cy) there.
    The coefficients are OpenCV's, in its order (k1, k2, p1, p2[, k3[, k4, k5, k6]]), on
    normalised coordinates (X / Z, Y / Z). `inverse = False` (OpenCV's and librealsense's
    Brown-Conrady): they take an undistorted point to where the lens images it. `inverse = True`
    (librealsense's "inverse Brown-Conrady"): the same polynomial takes an imaged point to its
    undistorted place.
    Colour is interpolated (bilinear); depth takes its nearest pixel, so no depth is made up
    between a parcel and the belt. Pixels the lens does not see come out black, depth 0.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from parcelorient.camera import Intrinsics
from parcelorient.types import Frame


class LensError(ValueError):
    """A frame does not fit the lens's calibration; the message says what to calibrate."""


@dataclass(frozen=True, slots=True)
class Lens:
    """A lens's distortion coefficients (module docstring); all zero is a pinhole lens."""

    coefficients: tuple[float, ...]
    inverse: bool = False

    def __post_init__(self) -> None:
        c = self.coefficients
        if len(c) not in (4, 5, 8) or not all(np.isfinite(x) for x in c):
            raise ValueError(f"lens distortion {list(c)} must be 4, 5 or 8 finite numbers (k1, k2, p1, p2[, k3[, "
                             "k4, k5, k6]], OpenCV's order)")

    @property
    def is_pinhole(self) -> bool:
        return not any(self.coefficients)

    def imaged(self, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
        """For every pixel of the pinhole image, where the lens images it: (map_u, map_v), float32."""
        k, d = intrinsics.matrix, np.asarray(self.coefficients, np.float64)
        size = (intrinsics.width, intrinsics.height)
        if not self.inverse:
            return cv2.initUndistortRectifyMap(k, d, None, k, size, cv2.CV_32FC1)
        return _inverted(k, d, size)

    def pinhole_of(self, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
        """For every pixel of the imaged (distorted) picture, its place in the pinhole image."""
        k, d = intrinsics.matrix, np.asarray(self.coefficients, np.float64)
        size = (intrinsics.width, intrinsics.height)
        if self.inverse:
            return cv2.initUndistortRectifyMap(k, d, None, k, size, cv2.CV_32FC1)
        return _inverted(k, d, size)


def _inverted(k: np.ndarray, d: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, the point the polynomial `d` takes to it (OpenCV's iterative inverse)."""
    w, h = size
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-6)
    out = cv2.undistortPoints(pts, k, d, None, None, k, criteria).reshape(h, w, 2)
    return out[..., 0].astype(np.float32), out[..., 1].astype(np.float32)


class Undistortion:
    """Remaps one camera's frames onto its pinhole image (the maps are worked out once)."""

    def __init__(self, lens: Lens, intrinsics: Intrinsics) -> None:
        self.lens, self.intrinsics = lens, intrinsics
        map_u, map_v = lens.imaged(intrinsics)
        self._linear = cv2.convertMaps(map_u, map_v, cv2.CV_16SC2)
        self._nearest = (np.rint(map_u).astype(np.float32), np.rint(map_v).astype(np.float32))

    def color(self, image: np.ndarray) -> np.ndarray:
        self._check(image)
        return cv2.remap(image, *self._linear, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def depth(self, depth_mm: np.ndarray) -> np.ndarray:
        self._check(depth_mm)
        return cv2.remap(depth_mm, *self._nearest, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)

    def frame(self, frame: Frame) -> Frame:
        depth = None if frame.depth_mm is None else self.depth(frame.depth_mm)
        return replace(frame, color=self.color(frame.color), depth_mm=depth)

    def _check(self, image: np.ndarray) -> None:
        k = self.intrinsics
        if image.shape[:2] != (k.height, k.width):
            raise LensError(f"a {image.shape[1]}x{image.shape[0]} image, but the lens is calibrated for "
                             f"{k.width}x{k.height}")


def undistortion(lens: Lens | None, intrinsics: Intrinsics) -> Undistortion | None:
    """The camera's undistortion, or None for a pinhole lens (its frames pass as they are)."""
    return None if lens is None or lens.is_pinhole else Undistortion(lens, intrinsics)
