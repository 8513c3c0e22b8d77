"""The ISO 780 "this way up" handling mark (symbol: two parallel arrows standing on a bar).

One geometry for every stage that draws or reads the mark: the simulator draws it into face
textures (parcelorient.sim.textures), the tests into their images, and the default arrow finder
(parcelorient.measure.arrows) fits its model to the ink it finds; so a runtime stage needs nothing
from the simulator package. Geometry, in units of the mark's
side s (the mark fills an s x s square): two arrows side by side, each a shaft 0.12 s wide ending in
a triangular head 0.34 s wide and 0.30 s long; arrows 0.70 s long in all, their axes 0.40 s apart;
under their tails, a bar 0.84 s wide and 0.10 s high, 0.08 s below the tails.
"""

from __future__ import annotations

import cv2
import numpy as np

_SHAFT_W = 0.12
_HEAD_W = 0.34
_HEAD_L = 0.30
_ARROW_L = 0.70
_AXIS_GAP = 0.40
_BAR_W = 0.84
_BAR_H = 0.10
_BAR_GAP = 0.08


def mark_polygons(size: float) -> list[np.ndarray]:
    """The mark's three filled polygons (two arrows, one bar), in a frame centred on the mark,
    x to the right and y up (arrows point to +y), in the same unit as `size`."""
    s = float(size)
    total_h = _ARROW_L + _BAR_GAP + _BAR_H
    y_bar0 = -total_h / 2 * s
    y_tail = y_bar0 + (_BAR_H + _BAR_GAP) * s
    y_neck = y_tail + (_ARROW_L - _HEAD_L) * s
    y_tip = y_tail + _ARROW_L * s
    polys = []
    for cx in (-_AXIS_GAP / 2 * s, _AXIS_GAP / 2 * s):
        hw, hh = _SHAFT_W / 2 * s, _HEAD_W / 2 * s
        polys.append(np.array([
            [cx - hw, y_tail], [cx + hw, y_tail], [cx + hw, y_neck], [cx + hh, y_neck],
            [cx, y_tip], [cx - hh, y_neck], [cx - hw, y_neck],
        ]))
    bw = _BAR_W / 2 * s
    polys.append(np.array([[-bw, y_bar0], [bw, y_bar0], [bw, y_bar0 + _BAR_H * s], [-bw, y_bar0 + _BAR_H * s]]))
    return polys


def draw_mark(image: np.ndarray, centre_uv: tuple[float, float], size_px: float, up_deg: float,
              colour: tuple[int, int, int] = (20, 20, 20)) -> None:
    """Draw the mark into `image` in place, its arrows pointing `up_deg` (counter-clockwise from
    the image's +u axis, image-up positive: 90 points to the top of the image)."""
    a = np.radians(up_deg - 90.0)
    # mark frame (x right, y up) -> image (u right, v down), rotated by a
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    pts = []
    for poly in mark_polygons(size_px):
        p = poly @ rot.T
        uv = np.stack([centre_uv[0] + p[:, 0], centre_uv[1] - p[:, 1]], axis=1)
        pts.append(np.round(uv * (1 << 4)).astype(np.int32))
    cv2.fillPoly(image, pts, colour, lineType=cv2.LINE_AA, shift=4)
