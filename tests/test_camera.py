import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from parcelorient.camera import CameraModel, Intrinsics

K = Intrinsics.from_hfov(1280, 720, 69.0)


def test_top_camera_axes_follow_the_belt():
    cam = CameraModel.look_at(K, (0, 0, 1000), (0, 0, 0))
    uv, z = cam.project(np.array([[0, 0, 0], [100, 0, 0], [0, 100, 0]]))
    assert z[0] == pytest.approx(1000)
    assert uv[0] == pytest.approx([K.cx, K.cy])
    assert uv[1][0] > uv[0][0] and uv[1][1] == pytest.approx(uv[0][1])  # downstream -> image right
    assert uv[2][1] < uv[0][1]  # +y (left of the running direction) -> image up


def test_side_camera_sees_up_as_image_up():
    cam = CameraModel.look_at(K, (0, -1300, 450), (0, 0, 120))
    uv, _ = cam.project(np.array([[0, 0, 0], [0, 0, 300], [300, 0, 0]]))
    assert uv[1][1] < uv[0][1]
    assert uv[2][0] > uv[0][0]


@settings(max_examples=60, deadline=None)
@given(st.floats(-400, 400), st.floats(-300, 300), st.floats(0, 500), st.floats(-20, 20))
def test_project_then_back_to_plane_round_trips(x, y, z, tilt):
    cam = CameraModel.look_at(K, (0, -200, 1200), (0, np.tan(np.radians(tilt)) * 1200, 0))
    uv, depth = cam.project(np.array([[x, y, z]]))
    assert cam.to_plane(uv, z)[0] == pytest.approx([x, y, z], abs=1e-6)
    assert cam.from_depth(uv, depth)[0] == pytest.approx([x, y, z], abs=1e-6)


def test_belt_plane_depth_matches_projection():
    cam = CameraModel.look_at(K, (0, -1300, 450), (0, 0, 120))
    depth = cam.belt_plane_depth()
    p = np.array([[120.0, 50.0, 0.0]])
    uv, z = cam.project(p)
    u, v = np.round(uv[0]).astype(int)
    assert depth[v, u] == pytest.approx(z[0], rel=0.01)


@pytest.mark.parametrize("kwargs", [dict(width=0, height=720, fx=1, fy=1, cx=0, cy=0),
                                    dict(width=10, height=10, fx=-1, fy=1, cx=0, cy=0)])
def test_bad_intrinsics_are_refused(kwargs):
    with pytest.raises(ValueError):
        Intrinsics(**kwargs)


def test_a_reflection_is_not_a_rotation():
    with pytest.raises(ValueError):
        CameraModel(K, np.diag([1.0, 1.0, -1.0]), np.zeros(3))
