"""The two measurement stages, as interfaces with one implementation each for ours and the thesis's.

An AngleMeasure gives the rotation angle of one detected parcel (convention in
parcelorient.types.ParcelObservation); an ArrowFinder finds the "this way up" mark on it.
Both are pure: they read the frame and the detection and return new values.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.types import ArrowDirection, Detection, Frame


class AngleMeasure(Protocol):
    def measure(self, frame: Frame, detection: Detection) -> float | None:
        """The parcel's rotation angle in degrees, in [0, 180), or None if it cannot be measured."""
        ...


class ArrowFinder(Protocol):
    def find(self, frame: Frame, detection: Detection) -> tuple[ArrowDirection, float, float | None, tuple[float, float] | None]:
        """(direction, confidence in [0, 1], direction_deg, tip_uv) of the mark on the parcel.

        direction_deg follows parcelorient.types.ArrowReading; (ArrowDirection.NONE, c, None, None)
        when there is no mark, c being the confidence that there is none.
        """
        ...


def belt_angle_deg(p0_uv, p1_uv, camera: CameraModel | None, plane_z_mm: float, belt_axis_deg: float = 0.0) -> float:
    """The angle of the image segment p0 -> p1, as a direction on the belt, in [0, 180).

    With a calibrated camera both points are cast onto the horizontal plane z = plane_z_mm (the
    parcel's top face) and the angle is measured there, counter-clockwise from +x, so perspective
    and the camera's mounting drop out. Without one, the image angle (counter-clockwise, image-up
    positive) is taken relative to `belt_axis_deg`, the belt's running direction in the image.
    """
    if camera is not None:
        pts = camera.to_plane(np.array([p0_uv, p1_uv], dtype=np.float64), plane_z_mm)
        if np.all(np.isfinite(pts)):
            dx, dy = pts[1, 0] - pts[0, 0], pts[1, 1] - pts[0, 1]
            return math.degrees(math.atan2(dy, dx)) % 180.0 % 180.0
    du, dv = p1_uv[0] - p0_uv[0], p1_uv[1] - p0_uv[1]
    return (math.degrees(math.atan2(-dv, du)) - belt_axis_deg) % 180.0 % 180.0


def image_direction_deg(du: float, dv: float) -> float:
    """The image vector (du right, dv down) as an angle counter-clockwise from +u with image-up positive, in [0, 360)."""
    return math.degrees(math.atan2(-dv, du)) % 360.0
