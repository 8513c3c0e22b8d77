"""Pinhole cameras placed in the belt frame: projection, rays and back-projection.

Convention:
    Belt frame as in parcelorient.types (x downstream, y to the left looking downstream, z up, mm).
    Camera frame as OpenCV's: x to the image's right, y to the image's bottom, z along the view.
    A point p in the belt frame sits at  R @ (p - centre)  in the camera frame.
    Pixel (u, v) of a camera-frame point (X, Y, Z) is (fx X / Z + cx, fy Y / Z + cy); pixel centres
    are at integer coordinates, like OpenCV's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Intrinsics:
    """Pinhole intrinsics of an undistorted image, in pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size {self.width}x{self.height} must be positive")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths fx={self.fx}, fy={self.fy} must be positive")

    @classmethod
    def from_values(cls, values: Sequence[float]) -> Intrinsics:
        """From (width, height, fx, fy, cx, cy), as the config and the command line give them."""
        w, h, fx, fy, cx, cy = values
        return cls(int(w), int(h), float(fx), float(fy), float(cx), float(cy))

    @property
    def values(self) -> tuple[float, ...]:
        """(width, height, fx, fy, cx, cy), as the config stores them."""
        return (self.width, self.height, self.fx, self.fy, self.cx, self.cy)

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> Intrinsics:
        """Square pixels, principal point in the centre, the given horizontal field of view."""
        f = (width / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
        return cls(width, height, float(f), float(f), (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)


@dataclass(frozen=True, slots=True, eq=False)
class CameraModel:
    """A calibrated camera: intrinsics and its pose in the belt frame."""

    intrinsics: Intrinsics
    rotation: np.ndarray  # 3x3, rows are the camera's x, y, z axes in belt coordinates
    centre_mm: np.ndarray  # camera centre in the belt frame

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation, dtype=np.float64)
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise ValueError("rotation must be a proper 3x3 rotation matrix")
        if np.asarray(self.centre_mm).shape != (3,):
            raise ValueError("centre_mm must be a 3-vector")
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "centre_mm", np.asarray(self.centre_mm, dtype=np.float64))

    @classmethod
    def look_at(cls, intrinsics: Intrinsics, eye_mm, target_mm, right_hint=(1.0, 0.0, 0.0)) -> CameraModel:
        """A camera at `eye_mm` looking at `target_mm`, its image's +u axis as close to `right_hint` as it can be."""
        eye = np.asarray(eye_mm, dtype=np.float64)
        forward = np.asarray(target_mm, dtype=np.float64) - eye
        forward /= np.linalg.norm(forward)
        down = np.cross(forward, np.asarray(right_hint, dtype=np.float64))
        if np.linalg.norm(down) < 1e-9:
            raise ValueError("right_hint must not be parallel to the viewing direction")
        down /= np.linalg.norm(down)
        right = np.cross(down, forward)
        return cls(intrinsics, np.stack([right, down, forward]), eye)

    @property
    def forward(self) -> np.ndarray:
        return self.rotation[2]

    def to_camera(self, points_mm: np.ndarray) -> np.ndarray:
        """Belt-frame points (N x 3) in the camera frame (N x 3)."""
        return (np.asarray(points_mm, dtype=np.float64) - self.centre_mm) @ self.rotation.T

    def project(self, points_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N x 2) and depth along the optical axis (N, mm) of belt-frame points (N x 3)."""
        pc = self.to_camera(points_mm)
        z = pc[:, 2]
        k = self.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([k.fx * pc[:, 0] / z + k.cx, k.fy * pc[:, 1] / z + k.cy], axis=1)
        return uv, z

    def rays(self, uv: np.ndarray) -> np.ndarray:
        """Unit directions in the belt frame (N x 3) of the rays through pixels (N x 2)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        k = self.intrinsics
        d = np.stack([(uv[:, 0] - k.cx) / k.fx, (uv[:, 1] - k.cy) / k.fy, np.ones(len(uv))], axis=1)
        d = d @ self.rotation
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def to_plane(self, uv: np.ndarray, z_mm: float) -> np.ndarray:
        """Belt-frame points (N x 3) where the rays through pixels meet the horizontal plane z = z_mm.

        Rays parallel to the plane or meeting it behind the camera give NaN.
        """
        d = self.rays(uv)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z_mm - self.centre_mm[2]) / d[:, 2]
        s = np.where(s > 0, s, np.nan)
        return self.centre_mm + d * s[:, None]

    def from_depth(self, uv: np.ndarray, depth_mm: np.ndarray) -> np.ndarray:
        """Belt-frame points (N x 3) of pixels (N x 2) with their depth along the optical axis (N,)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        k = self.intrinsics
        z = np.asarray(depth_mm, dtype=np.float64).reshape(-1)
        pc = np.stack([(uv[:, 0] - k.cx) / k.fx * z, (uv[:, 1] - k.cy) / k.fy * z, z], axis=1)
        return pc @ self.rotation + self.centre_mm

    def belt_plane_depth(self, z_mm: float = 0.0) -> np.ndarray:
        """Depth image (H x W, float32 mm) the camera would read of an endless plane z = z_mm; 0 where
        it does not see it."""
        k = self.intrinsics
        u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
        d = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)  # camera frame, z = 1
        dz_belt = d @ self.rotation[:, 2]  # belt-z component of each ray with camera-z = 1
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = (z_mm - self.centre_mm[2]) / dz_belt
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0)
        return depth.astype(np.float32)
