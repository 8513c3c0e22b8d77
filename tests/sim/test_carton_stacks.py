"""Stacked-carton scenes: labels against hand-computed projections, occlusion, and the random scenes."""

import cv2
import numpy as np
import pytest

from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.sim.stacks import MIN_PX, SIZES, Carton, close_up, render, stack_scene

K = Intrinsics.from_hfov(640, 480, 60.0)
EYE_Y = -2000.0  # the camera 2 m in front of the cartons' fronts (y = 0), level with their middles


def camera() -> CameraModel:
    return CameraModel.look_at(K, (0.0, EYE_Y, 200.0), (0.0, 0.0, 200.0), right_hint=(1.0, 0.0, 0.0))


def carton(x: float, y_front: float, width: float = 400.0) -> Carton:
    size = np.array([width, 400.0, 400.0])
    return Carton(np.array([x, y_front + 200.0, 200.0]), size, np.eye(3), 0)


def shown_px(box: np.ndarray, w: int, h: int) -> int:
    """Pixels of the picture inside a label's rectangle (counted, not intersected: OpenCV's polygon
    intersection misjudges polygons that share an edge with the picture's border)."""
    mask = np.zeros((h, w), np.uint8)
    cv2.fillConvexPoly(mask, np.round(box).astype(np.int32), 1)
    return int(mask.sum())


def corners_of(box: np.ndarray) -> np.ndarray:
    return np.array(sorted(map(tuple, np.round(box, 1))))


def test_a_carton_seen_square_on_is_labelled_by_its_whole_front_face():
    scene = render([carton(0.0, 0.0)], camera(), np.random.default_rng(1))
    (box,) = scene.faces
    half = K.fx * 200.0 / -EYE_Y  # the front face: 400 mm square at 2 m
    expected = np.array([[K.cx + su * half, K.cy + sv * half] for su in (-1, 1) for sv in (-1, 1)])
    np.testing.assert_allclose(corners_of(box), corners_of(expected), atol=1.5)


def test_a_carton_hidden_behind_another_is_not_labelled():
    scene = render([carton(0.0, 0.0), carton(0.0, 600.0)], camera(), np.random.default_rng(2))
    assert len(scene.faces) == 1


def test_a_carton_partly_hidden_is_labelled_by_the_part_that_shows():
    # a carton 100 mm wide, its front 1 m from the camera, x in [-200, -100] mm, 400 mm deep: its
    # front and its +x side (seen from x = 0) cover u from fx * -0.2 to fx * -100 / 1400 about the
    # centre; the back carton's front spans fx * [-0.1, 0.1] and so shows from fx * -100 / 1400 on
    scene = render([carton(0.0, 0.0), carton(-150.0, -1000.0, width=100.0)], camera(), np.random.default_rng(3))
    assert len(scene.faces) == 2
    back = min(scene.faces, key=lambda b: float(np.ptp(b[:, 1])))
    assert float(np.ptp(back[:, 1])) == pytest.approx(2 * K.fx * 0.1, abs=2.0)
    assert float(back[:, 0].min()) == pytest.approx(K.cx - K.fx * 100.0 / 1400.0, abs=2.0)
    assert float(back[:, 0].max()) == pytest.approx(K.cx + K.fx * 0.1, abs=2.0)


@pytest.mark.parametrize("seed", range(6))
def test_random_scenes_are_labelled_inside_the_picture_and_repeat_from_their_seed(seed):
    scene = stack_scene(np.random.default_rng([seed, 11, 0]))
    h, w = scene.color.shape[:2]
    assert (w, h) in SIZES and scene.color.dtype == np.uint8
    for box in scene.faces:  # a rectangle around what shows of a face: mostly inside the picture
        assert box.shape == (4, 2)
        assert shown_px(box, w, h) >= 0.6 * cv2.contourArea(box.astype(np.float32)) >= 0.6 * MIN_PX
    again = stack_scene(np.random.default_rng([seed, 11, 0]))
    assert np.array_equal(again.color, scene.color) and len(again.faces) == len(scene.faces)


@pytest.mark.parametrize("seed", range(4))
def test_a_close_up_has_one_carton_large_in_the_picture(seed):
    scene = close_up(np.random.default_rng([seed, 12, 0]))
    h, w = scene.color.shape[:2]
    assert max(shown_px(f, w, h) for f in scene.faces) >= 0.12 * w * h
