"""Parcels standing on parcels: a top face whose footprint lies on a lower parcel's top face.

A camera above sees a stack as two (or three) top faces at different heights, the lower one's
showing around the upper one's. The upper parcel rests on the lower one where its footprint lies
within the lower one's (STANDS_ON of its area) and the lower top is at least `min_height_mm`
(what stands on a surface at all) below its own; it rests at the lower top's height under its
centre (Detection.rests_on_mm), and its own height is its top's less that. Where the lower top
does not show around it (hidden, or a parcel of the same size exactly on it), nothing tells a
stack from one tall parcel, and the height stays the top's above the belt.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.placement import footprint
from parcelorient.types import Detection

STANDS_ON = 0.9  # share of a footprint that must lie on the lower top


def on_layers(detections: list[Detection], camera: CameraModel, min_step_mm: float) -> list[Detection]:
    """The detections, each that stands on another's top with the height it rests on."""
    feet = [footprint(camera, d)[1] if d.face_height_mm is not None else None for d in detections]
    tops = [_top_seen(camera, d) for d in detections]
    out = []
    for i, d in enumerate(detections):
        foot = feet[i]
        rest = 0.0
        if foot is not None and d.face_height_mm is not None:
            area = cv2.contourArea(foot.astype(np.float32))
            centre = foot.mean(axis=0)
            for j, lower in enumerate(detections):
                under = tops[j]
                if j == i or under is None or lower.face_height_mm is None:
                    continue
                if lower.face_height_mm > d.face_height_mm - min_step_mm:
                    continue
                shared, _ = cv2.intersectConvexConvex(foot.astype(np.float32), under.astype(np.float32))
                if area > 0 and shared >= STANDS_ON * area:
                    slope = np.asarray(lower.face_slope or (0.0, 0.0))
                    rest = max(rest, lower.face_height_mm + float((centre - under.mean(axis=0)) @ slope))
        out.append(d if rest <= 0 else replace(d, rests_on_mm=round(rest, 1)))
    return out


def _top_seen(camera: CameraModel, d: Detection) -> np.ndarray | None:
    """The convex outline (N x 2, x and y) of as much of a top face as the camera saw, on the
    belt at the face's height: a lower parcel's top may be cut by the image's edge, or show only
    as a rim around the parcel on it, and still carry it."""
    if d.face_height_mm is None or d.face_height_mm <= 0:
        return None
    flat = camera.to_plane(np.asarray(d.outline_uv, dtype=np.float64).reshape(-1, 2), d.face_height_mm)[:, :2]
    flat = flat[np.all(np.isfinite(flat), axis=1)]
    return None if len(flat) < 3 else cv2.convexHull(flat.astype(np.float32)).reshape(-1, 2).astype(np.float64)
