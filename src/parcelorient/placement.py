"""A detection placed in the belt frame, and an arrow seen in the image turned into a belt direction.

With depth, a detection carries its seen surface in the belt frame (the detector measured it);
without depth, a calibrated camera still places it by intersecting the rays through its outline
with the belt plane (z = 0), which is exact for what touches the belt and off by parallax for
what stands above it: good enough to tell parcels apart, not to measure them. An uncalibrated
camera places nothing (None).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.types import BeltDirection, BeltPlacement, Detection, Frame

BACK_PX = 14.0  # how far behind an arrow's tip its shaft is sampled
EDGE_PX = 6  # a box this close to the image's edge touches it (detectors work on a coarser grid)


def _point3(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def place(frame: Frame, d: Detection) -> BeltPlacement | None:
    """Where the camera saw the detection, in the belt frame (see module docstring)."""
    camera = frame.camera
    if camera is None:
        return None
    if d.centre_mm is not None and d.extent_mm is not None:
        centre, (low, high) = d.centre_mm, d.extent_mm
    else:
        points = camera.to_plane(np.asarray(d.outline_uv, dtype=np.float64).reshape(-1, 2), 0.0)
        points = points[np.all(np.isfinite(points), axis=1)]
        if len(points) == 0:
            return None
        low, high = points.min(axis=0), points.max(axis=0)
        centre = (low + high) / 2.0
    open_low, open_high = open_sides(camera, d)
    size, face = footprint(camera, d)
    if face is not None:  # the whole top face: the parcel's own centre and extent across the belt plane
        assert d.face_height_mm is not None, "footprint() finds a whole top face only at its height"
        (fx0, fy0), (fx1, fy1) = face.min(axis=0), face.max(axis=0)
        centre = ((fx0 + fx1) / 2.0, (fy0 + fy1) / 2.0, centre[2])
        # a stacked parcel's box starts on the one below it
        low = (fx0, fy0, max(min(low[2], d.face_height_mm), d.rests_on_mm))
        high = (fx1, fy1, max(high[2], d.face_height_mm))
    return BeltPlacement(_point3(centre), _point3(low), _point3(high), size, open_low, open_high,
                         d.rests_on_mm if face is not None else 0.0)


def open_sides(camera: CameraModel, d: Detection) -> tuple[tuple[bool, bool, bool], tuple[bool, bool, bool]]:
    """Per belt axis, (low side open, high side open): the sides on which the detection's box
    touches the image's edge, found from where the image's axes point in the belt frame."""
    k = camera.intrinsics
    x0, y0, x1, y1 = d.box_xyxy
    m = EDGE_PX
    low, high = [False, False, False], [False, False, False]
    right, down = camera.rotation[0], camera.rotation[1]
    for touches, towards in ((x0 <= m, -right), (x1 >= k.width - 1 - m, right), (y0 <= m, -down),
                             (y1 >= k.height - 1 - m, down)):
        if touches:
            axis = int(np.argmax(np.abs(towards)))
            (high if towards[axis] > 0 else low)[axis] = True
    return (low[0], low[1], low[2]), (high[0], high[1], high[2])


def footprint(camera: CameraModel, d: Detection,
              cut: bool = False) -> tuple[tuple[float, float, float] | None, np.ndarray | None]:
    """((length, width, height) mm, the face's four corners (4 x 2, x and y)) of a parcel whose
    whole top face the camera outlined with depth; (None, None) otherwise. `cut`: of a top face
    cut by the view's edge too, as far as it is seen (the size is then of that part, not of the
    parcel). The seen surface is not the parcel's footprint: a camera above sees the side facing
    it too, the downstream side of a parcel upstream of the camera and the upstream side
    downstream. A top that tilts (`face_slope`) is measured in its own plane, and the parcel's
    height is that of a box whose lowest corner rests on the belt: its top's lowest corner, over
    the cosine of the tilt; or, on a parcel below (`rests_on_mm`), its top's height above that
    one's."""
    if d.face_height_mm is None or (d.truncated and not cut) or d.face_height_mm <= 0:
        return None, None
    uv = np.asarray(d.outline_uv, dtype=np.float64).reshape(-1, 2)
    corners = camera.to_plane(uv, d.face_height_mm)
    corners = corners[np.all(np.isfinite(corners), axis=1)]
    if len(corners) < 3:
        return None, None
    a, b = d.face_slope or (0.0, 0.0)
    pivot_xy = np.asarray(cv2.minAreaRect(corners[:, :2].astype(np.float32))[0], dtype=np.float64)
    if a or b:  # the rays through the outline meet the face's own plane, through its middle at its height
        normal = np.array([-a, -b, 1.0])
        pivot = np.array([*pivot_xy, d.face_height_mm])
        rays = camera.rays(uv)
        with np.errstate(divide="ignore", invalid="ignore"):
            along = ((pivot - camera.centre_mm) @ normal) / (rays @ normal)
        corners = camera.centre_mm + rays * np.where(along > 0, along, np.nan)[:, None]
        corners = corners[np.all(np.isfinite(corners), axis=1)]
        if len(corners) < 3:
            return None, None
    rect = cv2.minAreaRect(corners[:, :2].astype(np.float32))
    flat = cv2.boxPoints(rect).astype(np.float64)
    z = d.face_height_mm + (flat - pivot_xy) @ np.array([a, b])
    box = np.column_stack([flat, z])
    sides = (float(np.linalg.norm(box[1] - box[0])), float(np.linalg.norm(box[2] - box[1])))
    height = (float(z.min()) - d.rests_on_mm) * math.sqrt(1.0 + a * a + b * b)  # over the cosine of the tilt
    size = (round(max(sides), 1), round(min(sides), 1), round(height, 1))
    return size, flat


def arrow_in_belt(frame: Frame, d: Detection, tip_uv: tuple[float, float], direction_deg: float) -> BeltDirection:
    """Where an arrow seen in the image points in the belt frame: the belt-frame step from a point
    on its shaft to its tip. Both points come from depth where it has them, otherwise from the
    plane of the face: horizontal at the face's height for a top face, else upright and square to
    the camera. NONE for an uncalibrated camera."""
    camera = frame.camera
    if camera is None:
        return BeltDirection.NONE
    a = np.radians(direction_deg)
    tip = np.asarray(tip_uv, dtype=np.float64)
    back = tip - BACK_PX * np.array([np.cos(a), -np.sin(a)])
    uv = np.stack([back, tip])
    points = _from_depth(frame, camera, uv)
    if points is None:
        if d.face_height_mm is not None:
            points = camera.to_plane(uv, d.face_height_mm)
        else:
            normal = -camera.forward * np.array([1.0, 1.0, 0.0])
            points = _to_plane(camera, uv, normal / (np.linalg.norm(normal) + 1e-12))
    return BeltDirection.from_vector(points[1] - points[0])


def _from_depth(frame: Frame, camera: CameraModel, uv: np.ndarray) -> np.ndarray | None:
    """Belt-frame points of the pixels from the median depth around each, or None where any lacks depth."""
    if frame.depth_mm is None:
        return None
    h, w = frame.depth_mm.shape
    depths = []
    for u, v in np.round(uv).astype(int):
        window = frame.depth_mm[max(0, v - 2):min(h, v + 3), max(0, u - 2):min(w, u + 3)]
        seen = window[window > 0]
        if seen.size == 0:
            return None
        depths.append(float(np.median(seen)))
    return camera.from_depth(uv, np.array(depths))


def _to_plane(camera: CameraModel, uv: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Where the rays through the pixels meet the plane with `normal`, one metre in front of the camera."""
    rays = camera.rays(uv)
    origin = camera.centre_mm + 1000.0 * camera.forward
    with np.errstate(divide="ignore", invalid="ignore"):
        s = ((origin - camera.centre_mm) @ normal) / (rays @ normal)
    return camera.centre_mm + rays * s[:, None]


def view_span_x(camera: CameraModel, reach_mm: float = 10000.0, step_mm: float = 5.0) -> tuple[float, float] | None:
    """The stretch (x from, to) of the belt's centreline (y = 0, z = 0) that the camera sees; None if none."""
    x = np.arange(-reach_mm, reach_mm + step_mm, step_mm)
    uv, z = camera.project(np.column_stack([x, np.zeros_like(x), np.zeros_like(x)]))
    k = camera.intrinsics
    with np.errstate(invalid="ignore"):
        seen = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] <= k.width - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= k.height - 1)
    if not seen.any():
        return None
    return float(x[seen].min()), float(x[seen].max())
