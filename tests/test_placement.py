"""Placing detections in the belt frame, and arrows as belt directions (hand-computed geometry)."""

import numpy as np
import pytest

from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.placement import open_sides, place, view_span_x
from parcelorient.types import BeltDirection, Detection, Frame, UpDirection, View

K = Intrinsics.from_hfov(1280, 720, 69.0)
TOP = CameraModel.look_at(K, (0.0, 0.0, 1200.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("vector, expected", [((1, 0.2, 0), BeltDirection.DOWNSTREAM),
                                              ((-1, 0, 0.5), BeltDirection.UPSTREAM),
                                              ((0, 2, 1), BeltDirection.LEFT), ((0.1, -1, 0), BeltDirection.RIGHT),
                                              ((0, 0, 1), BeltDirection.UP), ((0.3, 0.3, -1), BeltDirection.DOWN),
                                              ((0, 0, 0), BeltDirection.NONE)])
def test_belt_directions_are_the_nearest_axis(vector, expected):
    assert BeltDirection.from_vector(vector) is expected


def test_the_top_camera_sees_its_half_angle_of_belt():
    lo, hi = view_span_x(TOP)
    half = 1200.0 * np.tan(np.radians(34.5))
    assert lo == pytest.approx(-half, abs=5.0) and hi == pytest.approx(half, abs=5.0)


def test_without_depth_a_detection_is_placed_on_the_belt_plane():
    corners = np.array([[100.0, 50.0, 0.0], [300.0, 50.0, 0.0], [300.0, 150.0, 0.0], [100.0, 150.0, 0.0]])
    uv, _ = TOP.project(corners)
    frame = Frame(View.TOP, 0, 0.0, np.zeros((720, 1280, 3), np.uint8), camera=TOP)
    x0, y0 = np.floor(uv.min(axis=0)).astype(int)
    x1, y1 = np.ceil(uv.max(axis=0)).astype(int)
    p = place(frame, Detection((int(x0), int(y0), int(x1), int(y1)), uv, 0.9))
    assert np.allclose(p.low_mm[:2], (100.0, 50.0), atol=1.0) and np.allclose(p.high_mm[:2], (300.0, 150.0), atol=1.0)
    assert p.size_mm is None and p.open_low == (False, False, False) and p.open_high == (False, False, False)


def test_a_box_at_the_image_edge_is_open_on_that_side_of_the_belt():
    """The top camera's image +u runs downstream and +v to the belt's right (-y)."""
    d = Detection((0, 300, 200, 719), np.array([[0.0, 300.0], [200.0, 300.0], [200.0, 719.0]]), 0.9, truncated=True)
    low, high = open_sides(TOP, d)
    assert low == (True, True, False) and high == (False, False, False)


def test_up_across_the_belt_is_told_from_where_the_side_camera_stands():
    assert UpDirection.of(BeltDirection.RIGHT, -1300.0) is UpDirection.TOWARD_SIDE_CAMERA
    assert UpDirection.of(BeltDirection.RIGHT, 1300.0) is UpDirection.AWAY_FROM_SIDE_CAMERA
    assert UpDirection.of(BeltDirection.UP, -1300.0) is UpDirection.UP
    assert UpDirection.of(BeltDirection.NONE, -1300.0) is UpDirection.UNKNOWN
