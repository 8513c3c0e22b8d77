"""Our rotation angle against the simulator's truth and hand-computed rectangles."""

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from conftest import sim_with
from parcelorient.detect.belt import BeltDetector
from parcelorient.measure.angle import OutlineAngle, long_edge_angle_deg
from parcelorient.measure.base import belt_angle_deg
from parcelorient.types import View


def angle_error(a: float, b: float, symmetry: float = 180.0) -> float:
    d = abs(a - b) % symmetry
    return min(d, symmetry - d)


@given(st.floats(0, 180, exclude_max=True), st.floats(50, 400), st.floats(0.2, 0.9))
def test_long_edge_angle_of_a_rectangle(angle, length, aspect):
    pts = cv2.boxPoints(((300.0, 200.0), (length, length * aspect), angle))
    # boxPoints' angle is clockwise in image terms; in an (x, y) frame it is counter-clockwise
    assert angle_error(long_edge_angle_deg(pts), angle) < 0.01


@pytest.mark.parametrize("du,dv,expected", [(1, 0, 0.0), (0, -1, 90.0), (-1, -1, 135.0), (1, 1, 135.0), (1, -1, 45.0)])
def test_uncalibrated_image_angles_are_counter_clockwise_with_image_up(du, dv, expected):
    assert belt_angle_deg((10, 10), (10 + du, 10 + dv), None, 0.0) == pytest.approx(expected)
    assert (belt_angle_deg((10, 10), (10 + du, 10 + dv), None, 0.0, belt_axis_deg=30.0)
            == pytest.approx((expected - 30) % 180))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(yaw=st.floats(0, 360), x=st.floats(-300, 300), y=st.floats(-120, 120),
       family=st.sampled_from(["z-horizontal", "vertical", "horizontal"]),
       size=st.sampled_from(["small", "medium", "large"]), colour=st.sampled_from(["kraft", "white", "black", "blue"]))
@example(yaw=24.0, x=0.0, y=0.0, family="z-horizontal", size="large", colour="kraft")  # top face 9 px from the edges
def test_angle_matches_truth_over_random_poses(yaw, x, y, family, size, colour):
    """The angle convention, end to end: render a parcel at a random yaw and place, detect, measure."""
    sim = sim_with({"yaw_deg": yaw, "x0_mm": x, "y_mm": y, "family": family, "size_class": size, "colour": colour})
    frame, truth = sim.render(View.TOP, 0)
    (t,) = truth.parcels
    face = np.array(t.top_face_uv)
    assume(face.min() >= 8 and face[:, 0].max() <= 1271 and face[:, 1].max() <= 711)  # wholly in the image
    detections = BeltDetector().detect(frame)
    assert len(detections) == 1
    angle = OutlineAngle().measure(frame, detections[0])
    assert angle is not None and 0.0 <= angle < 180.0
    assert angle_error(angle, t.rotate_angle_deg, t.angle_symmetry_deg) < 2.0


def test_a_parcel_cut_off_by_the_image_edge_gets_no_angle():
    sim = sim_with({"yaw_deg": 10.0, "x0_mm": -700.0})
    frame, truth = sim.render(View.TOP, 0)
    assert truth.parcels[0].box_xyxy[0] == 0
    (d,) = BeltDetector().detect(frame)
    assert d.truncated and OutlineAngle().measure(frame, d) is None


def test_angle_does_not_depend_on_where_the_camera_points():
    """A parcel square to the belt reads 0 wherever it lies in the image, tilt and perspective included."""
    readings = []
    for x in (-400.0, 0.0, 400.0):
        sim = sim_with({"yaw_deg": 0.0, "x0_mm": x, "y_mm": 100.0})
        frame, _ = sim.render(View.TOP, 0)
        (d,) = BeltDetector().detect(frame)
        readings.append(OutlineAngle().measure(frame, d))
    assert all(angle_error(a, 0.0) < 1.0 for a in readings)
