"""Touching faces told apart by shape: hand-drawn masks and belt-plane points with known faces."""

import cv2
import numpy as np
import pytest

from parcelorient.detect.belt.split import excess, label_top_faces, split_faces

SHAPE = (180, 320)


def rect(centre, size, angle_deg=0.0, shape=SHAPE) -> np.ndarray:
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.round(cv2.boxPoints((centre, size, angle_deg))).astype(np.int32)], 1)
    return mask > 0


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return np.count_nonzero(a & b) / np.count_nonzero(a | b)


def assert_found(truth: list[np.ndarray], faces: list[np.ndarray], at_least: float = 0.9) -> None:
    assert len(faces) == len(truth)
    for t in truth:
        assert max(iou(t, f) for f in faces) >= at_least


def test_a_rectangle_is_one_face_at_any_angle():
    for angle in (0.0, 17.0, 45.0, 73.0):
        r = rect((160, 90), (90, 60), angle)
        (face,) = split_faces(r, 8)
        assert np.array_equal(face, r)


def test_excess_is_what_a_rectangle_holds_beyond_the_mask():
    assert excess(rect((100, 90), (40, 30))) == pytest.approx(0.0, abs=1.0)
    # an L: a 60 x 80 block and a 60 x 40 one beside it, sharing the top edge: the missing 60 x 40 corner
    ell = np.zeros(SHAPE, bool)
    ell[10:90, 10:70] = True
    ell[10:50, 70:130] = True
    assert excess(ell) == pytest.approx(60 * 40, abs=1.0)


def test_two_faces_side_by_side_and_offset_are_two():
    a, b = rect((120, 90), (60, 80)), rect((180, 70), (60, 60))
    assert_found([a, b], split_faces(a | b, 8))


def test_two_turned_faces_touching_are_two():
    a, b = rect((120, 90), (60, 80), 5.0), rect((181, 80), (60, 50), 12.0)
    assert_found([a, b], split_faces(a | b, 8))


def edges(faces: list[np.ndarray]) -> np.ndarray:
    """A seam image: the faces' rims (worn carton edges, as a camera sees them)."""
    seam = np.zeros(SHAPE, np.float32)
    for f in faces:
        seam[f & ~cv2.erode(f.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)] = 100.0
    return seam


def test_four_faces_in_a_block_are_four():
    faces = [rect((100, 60), (60, 50)), rect((95, 111), (50, 52)), rect((161, 70), (62, 70)), rect((224, 90), (64, 90))]
    assert_found(faces, split_faces(np.any(faces, axis=0), 8, edges(faces)))


def test_two_equal_faces_that_make_a_rectangle_cannot_be_told_apart():
    a, b = rect((120, 90), (60, 80)), rect((180, 90), (60, 80))
    assert len(split_faces(a | b, 8)) == 1


def test_where_an_l_cuts_into_rectangles_two_ways_the_seam_decides():
    # an L of a tall face on the left and a wide one on the right, bottoms level: cut at the
    # inner corner downwards (the truth) or across leaves two rectangles either way
    left, right = np.zeros(SHAPE, bool), np.zeros(SHAPE, bool)
    left[20:140, 40:100] = True
    right[60:140, 100:200] = True
    seam = np.zeros(SHAPE, np.float32)
    seam[:, 99:101] = 100.0  # the worn edge between the two faces, in the image
    assert_found([left, right], split_faces(left | right, 8, seam), 0.95)
    across = np.zeros(SHAPE, np.float32)
    across[59:61, :] = 100.0  # a seam the other way: the other cut
    top, bottom = left.copy(), left | right
    top[60:] = False
    bottom[:60] = False
    assert_found([top, bottom], split_faces(left | right, 8, across), 0.95)


def test_with_a_seam_image_a_cut_must_run_along_a_seam():
    """Two faces side by side and offset, on one colour with its grain (random gradients, 20 to
    40): without a seam along their border, the shape alone does not part them; the dark line
    of worn edges between them does."""
    a, b = rect((120, 90), (60, 80)), rect((180, 70), (60, 60))
    grain = np.random.default_rng(3).uniform(20.0, 40.0, SHAPE).astype(np.float32)
    assert len(split_faces(a | b, 8, grain)) == 1
    seam = grain.copy()
    seam[:, 149:152] = 100.0  # the border between the two faces
    assert_found([a, b], split_faces(a | b, 8, seam))


def test_a_notch_filled_by_something_nearer_is_a_hidden_corner_not_two_faces():
    face = rect((150, 90), (120, 90))
    corner = np.zeros(SHAPE, bool)
    corner[45:90, 90:150] = True  # a taller parcel in front hides this corner of the face
    seen = face & ~corner
    assert len(split_faces(seen, 8)) == 2  # by shape alone it is an L
    assert len(split_faces(seen, 8, nearer=corner)) == 1


def test_a_rim_thinner_than_a_face_is_not_cut_off():
    face = rect((150, 90), (100, 80))
    rim = np.zeros(SHAPE, bool)
    rim[50:56, 200:260] = True  # 6 px: narrower than the 8 px smallest face
    assert len(split_faces(face | rim, 8)) == 1


def belt_points(rects_mm, step_mm=4.0):
    """Points every step_mm over axis-aligned rectangles (x0, y0, x1, y1) in mm, and their face."""
    pts, face = [], []
    for k, (x0, y0, x1, y1) in enumerate(rects_mm):
        xs, ys = np.meshgrid(np.arange(x0, x1, step_mm), np.arange(y0, y1, step_mm))
        pts.append(np.column_stack([xs.ravel(), ys.ravel()]))
        face.append(np.full(xs.size, k))
    return np.concatenate(pts), np.concatenate(face)


def test_points_on_the_belt_are_labelled_by_their_face():
    # two top faces, 400 x 300 and 250 x 180 mm, touching along x, their far sides level
    xy, truth = belt_points([(0, 0, 400, 300), (400, 120, 650, 300)])
    got = label_top_faces(xy, 4.0, 80.0)
    for k in (0, 1):
        mine = got[truth == k]
        assert (mine == np.bincount(mine[mine >= 0]).argmax()).mean() > 0.95
    assert set(got[truth == 0]) != set(got[truth == 1])
    assert (got >= 0).mean() > 0.95


def test_a_view_too_coarse_for_the_smallest_face_leaves_the_level_whole():
    xy, _ = belt_points([(0, 0, 400, 300), (400, 120, 650, 300)], step_mm=15.0)
    assert (label_top_faces(xy, 15.0, 80.0) == 0).all()  # 80 mm is under 8 cells of 15 mm


def test_the_hidden_part_of_a_level_is_given_on_the_belt():
    xy, _ = belt_points([(0, 0, 400, 300)])
    seen = ~((xy[:, 0] >= 250) & (xy[:, 1] >= 180))  # the far corner is hidden behind a taller parcel
    hidden, _ = belt_points([(250, 180, 400, 300)])
    assert label_top_faces(xy[seen], 4.0, 80.0).max() == 1  # without knowing it: an L, two faces
    assert (label_top_faces(xy[seen], 4.0, 80.0, hidden_xy_mm=hidden) == 0).all()



def test_a_notch_hidden_by_something_a_few_cells_short_of_the_level_is_still_hidden():
    """A 400 x 300 mm level, turned 10 degrees, with a strip 50 mm wide and 200 mm long along one
    end hidden by something taller; the hidden part is given 16 mm (four cells) short of the
    level's notch, as a level's edge that is smoothed over two cells leaves it: still one face."""
    turn = np.radians(10.0)
    r = np.array([[np.cos(turn), np.sin(turn)], [-np.sin(turn), np.cos(turn)]])
    xy, _ = belt_points([(0, 0, 400, 300)])
    seen = ~((xy[:, 0] < 50) & (xy[:, 1] >= 100))
    hidden, _ = belt_points([(0, 116, 34, 300)])
    assert label_top_faces(xy[seen] @ r, 4.0, 80.0).max() == 1  # without knowing it: two faces
    assert (label_top_faces(xy[seen] @ r, 4.0, 80.0, hidden_xy_mm=hidden @ r) == 0).all()
