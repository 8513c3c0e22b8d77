"""A camera's pose without a printed board: the belt plane fitted in one depth frame.

The search region's depth points are explained by a few planes, found one after the other by
RANSAC (planes through three random points, the one with most points within a tolerance that
grows with the square of the distance, as depth noise does; its points are then taken out) and
refitted by least squares on their points. The tops of parcels standing on the belt are planes
parallel to it and nearer the camera, so the belt is the farthest of the planes parallel to the
largest one: parcels on the belt do not pull it, as long as it shows beside them (take the frame
when the belt is not covered from edge to edge). The search region is the belt's area in the image:
the camera's region of interest where one is set, else a band a third of the image wide along
the belt's running direction through the image's centre (a camera looking down at the belt).

Convention (parcelorient.types, parcelorient.camera): the plane gives the belt frame's z axis
(the plane's normal, towards the camera) and the camera's height; the running direction in the
image (`belt_axis_deg`, counter-clockwise from the image's +u axis, image-up positive) laid on the
plane gives x; y = z x x. The belt frame's origin is the foot of the camera on the plane, moved by
`camera_xy_mm`, which says where the camera stands over the belt frame (0, 0 for the top camera
over the belt's centreline; a side camera's place, e.g. (0, -1300), must be measured).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.camera import CameraModel, Intrinsics

ITERATIONS = 400
SAMPLE_POINTS = 6000  # depth points the fit works on (a grid over the region)
TOL_AT_1M_MM = 8.0  # inlier distance at 1 m; RealSense depth noise grows with the square of the distance
MIN_INLIER_SHARE = 0.2  # the region's largest plane holds at least this share of its points
MIN_PLANE_SHARE = 0.1  # a further plane (the belt beside parcels, a parcel's top) at least this
MAX_PLANES = 4
PARALLEL_DEG = 10.0  # a parcel's top this close to the belt's tilt is parallel to it


class PlaneError(ValueError):
    """No belt plane can be fitted; the message says what to do."""


@dataclass(frozen=True, slots=True)
class BeltPlane:
    """The belt plane in the camera frame: unit `normal` towards the camera, the camera's
    `distance_mm` from it, and the fit (`inliers` of `points`, their `rms_mm` off the plane)."""

    normal: np.ndarray
    distance_mm: float
    inliers: int
    points: int
    rms_mm: float
    centroid: np.ndarray  # of the inliers, camera frame, mm


def band_region(intrinsics: Intrinsics, belt_axis_deg: float) -> np.ndarray:
    """The default search region: a band a third of the image wide, along the running direction
    through the image's centre (polygon, pixels)."""
    k = intrinsics
    a = math.radians(belt_axis_deg)
    along = np.array([math.cos(a), -math.sin(a)])
    across = np.array([along[1], -along[0]])
    centre = np.array([(k.width - 1) / 2.0, (k.height - 1) / 2.0])
    reach, half = float(k.width + k.height), min(k.width, k.height) / 6.0
    return np.array([centre + s * reach * along + t * half * across for s, t in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def region_points(depth_mm: np.ndarray, intrinsics: Intrinsics, region_uv: np.ndarray) -> np.ndarray:
    """The camera-frame points (N x 3, mm) of the depth pixels inside the region, on a grid."""
    k = intrinsics
    mask = np.zeros(depth_mm.shape, np.uint8)
    cv2.fillPoly(mask, [np.round(region_uv).astype(np.int32)], 1)
    mask &= (depth_mm > 0).astype(np.uint8)
    v, u = np.nonzero(mask)
    if len(u) > SAMPLE_POINTS:
        keep = np.linspace(0, len(u) - 1, SAMPLE_POINTS).astype(np.int64)
        u, v = u[keep], v[keep]
    z = depth_mm[v, u].astype(np.float64)
    return np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=1)


def fit_belt_plane(points: np.ndarray, seed: int = 0) -> BeltPlane:
    """The belt plane among camera-frame points (module docstring); PlaneError when the largest
    plane holds less than MIN_INLIER_SHARE of them."""
    n = len(points)
    if n < 50:
        raise PlaneError(f"only {n} depth points in the belt's area: is the camera's depth on and the belt in view?")
    tol = TOL_AT_1M_MM * (np.linalg.norm(points, axis=1) / 1000.0) ** 2 + 2.0
    rng = np.random.default_rng(seed)
    left = np.ones(n, bool)
    planes: list[BeltPlane] = []
    while len(planes) < MAX_PLANES:
        inside = _ransac(points, tol, left, rng)
        if inside is None or inside.sum() < (MIN_PLANE_SHARE if planes else MIN_INLIER_SHARE) * n:
            break
        plane = _refit(points, inside, n)
        planes.append(plane)
        left &= ~inside
    if not planes:
        raise PlaneError(f"no plane holds {MIN_INLIER_SHARE:.0%} of the {n} depth points in the belt's area; "
                         "set the camera's region of interest to the belt (cameras.<view>.roi)")
    cos = math.cos(math.radians(PARALLEL_DEG))
    return max((p for p in planes if abs(p.normal @ planes[0].normal) >= cos), key=lambda p: p.distance_mm)


def _ransac(points: np.ndarray, tol: np.ndarray, left: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
    """The points (of those `left`) within `tol` of the plane through three of them that holds most."""
    candidates = np.flatnonzero(left)
    if len(candidates) < 3:
        return None
    best, best_count = None, 0
    for _ in range(ITERATIONS):
        a, b, c = points[rng.choice(candidates, 3, replace=False)]
        normal = np.cross(b - a, c - a)
        length = np.linalg.norm(normal)
        if length < 1e-6:
            continue
        inside = left & (np.abs((points - a) @ (normal / length)) <= tol)
        count = int(inside.sum())
        if count > best_count:
            best, best_count = inside, count
    return best


def _refit(points: np.ndarray, inside: np.ndarray, total: int) -> BeltPlane:
    """The least-squares plane of the inliers, its normal turned towards the camera (the origin)."""
    p = points[inside]
    centroid = p.mean(axis=0)
    normal = np.linalg.svd(p - centroid, full_matrices=False)[2][2]
    if normal @ centroid > 0:  # the camera, at the origin, lies on the side the normal points to
        normal = -normal
    distance = float(-(normal @ centroid))
    residual = (p - centroid) @ normal
    return BeltPlane(normal, distance, int(inside.sum()), total, float(np.sqrt(np.mean(residual ** 2))), centroid)


def pose_from_plane(plane: BeltPlane, intrinsics: Intrinsics, belt_axis_deg: float,
                    camera_xy_mm: tuple[float, float] = (0.0, 0.0)) -> CameraModel:
    """The camera in the belt frame the plane and the running direction make (module docstring)."""
    k = intrinsics
    z = plane.normal
    u0 = k.fx * plane.centroid[0] / plane.centroid[2] + k.cx
    v0 = k.fy * plane.centroid[1] / plane.centroid[2] + k.cy
    a = math.radians(belt_axis_deg)
    ray = np.array([(u0 + 50.0 * math.cos(a) - k.cx) / k.fx, (v0 - 50.0 * math.sin(a) - k.cy) / k.fy, 1.0])
    hit = ray * (-plane.distance_mm / (z @ ray))  # where that pixel's ray meets the plane
    x = hit - plane.centroid
    x -= z * (x @ z)
    if np.linalg.norm(x) < 1e-9:
        raise PlaneError("the running direction is perpendicular to the belt plane in this view")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rotation = np.stack([x, y, z], axis=1)  # rows: the camera's axes in belt coordinates
    return CameraModel(k, rotation, np.array([camera_xy_mm[0], camera_xy_mm[1], plane.distance_mm]))
