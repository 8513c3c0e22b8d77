"""The learned mark reader's geometry, with hand-made "networks" whose answers are known: its
pyramid, the turns it reads a face in and how their answers come back, and the face turned
square to the picture. (That a trained network reads marks: tests/test_train.py and docs/MODEL.md.)"""

import math

import cv2
import numpy as np
import pytest

from parcelorient.marks import LEVEL_STEP, MARK_PX, SIZE_SPREAD, SMALLEST_PX, STRIDE_PX, WINDOW_PX
from parcelorient.marks.reader import (LOCAL_SIGMA_PX, SPREAD_FLOOR, Level, candidates, face_of, normalised, read,
                                       scales)
from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.types import ArrowDirection, Detection, Frame, View


def test_the_pyramid_meets_marks_from_the_smallest_to_the_whole_face_at_the_windows_size():
    ks = list(scales(200, 300))
    band = math.sqrt(LEVEL_STEP)  # a level reads marks from MARK_PX / band to MARK_PX * band
    assert SMALLEST_PX * ks[0] == pytest.approx(MARK_PX / band)  # a SMALLEST_PX mark: the first level's smallest
    assert MARK_PX / ks[-1] <= 0.95 * 200 < MARK_PX / (ks[-1] / LEVEL_STEP)  # the largest: nearly the shorter side
    assert all(a / b == pytest.approx(LEVEL_STEP) for a, b in zip(ks, ks[1:], strict=False))
    assert math.log(band) < SIZE_SPREAD  # every level's marks are inside the sizes training drew


def test_a_face_that_holds_no_small_mark_starts_its_pyramid_smaller():
    """Where depth gives the face's scale, the reader looks for no mark under smallest_mark_mm:
    the first level is the one whose smallest mark is that size, the last the same as before."""
    full = list(scales(400, 600))
    ks = list(scales(400, 600, smallest_px=2.5 * SMALLEST_PX))
    assert 2.5 * SMALLEST_PX * ks[0] == pytest.approx(MARK_PX / math.sqrt(LEVEL_STEP))
    assert ks[0] == pytest.approx(full[0] / 2.5) and MARK_PX / ks[-1] <= 0.95 * 400
    assert full[-1] / LEVEL_STEP < ks[-1] < full[-1] * LEVEL_STEP  # the largest mark read is about as large
    assert list(scales(400, 600, smallest_px=SMALLEST_PX / 2)) == full  # never under SMALLEST_PX


def test_the_local_mean_and_spread_are_the_gaussians_they_stand_for():
    rng = np.random.default_rng(2)
    x = cv2.GaussianBlur(rng.uniform(0, 255, (120, 200, 3)).astype(np.float32), (0, 0), 2.0) * 3 - 200
    exact_mean = cv2.GaussianBlur(x, (0, 0), LOCAL_SIGMA_PX)
    d = x - exact_mean
    exact = d / (np.sqrt(cv2.GaussianBlur(d * d, (0, 0), LOCAL_SIGMA_PX)) + SPREAD_FLOOR)
    r = 3 * int(LOCAL_SIGMA_PX)
    inner = np.s_[r:-r, r:-r]  # the borders are extrapolated either way
    assert np.abs(normalised(x) - exact)[inner].mean() < 0.03 * np.abs(exact)[inner].mean()


def test_normalising_takes_away_light_and_colour_and_turns_with_the_picture():
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 255, (64, 80, 3)).astype(np.float32)
    flat = normalised(np.full((40, 40, 3), 90, np.uint8))
    assert np.abs(flat).max() < 1e-4
    assert np.allclose(normalised(0.5 * x + 40), normalised(0.5 * x + 90), atol=1e-3)  # brighter, same print
    assert np.allclose(normalised(np.rot90(x)), np.rot90(normalised(x)), atol=1e-3)


def _stand_in(equivariant: bool = True):
    """A hand-made "network" over a picture whose blue channel has a dot at a mark's centre and
    whose green channel has one at its tip: it reports that mark in the window nearest the blue
    dot, pointing the quarter of blue -> green (or, not `equivariant`, always "up", as a network
    that has learnt a picture's turn rather than the mark's would)."""
    def run(x):
        _, _, hh, ww = x.shape
        gh, gw = (hh - WINDOW_PX) // STRIDE_PX + 1, (ww - WINDOW_PX) // STRIDE_PX + 1
        logits = np.zeros((1, 5, gh, gw))
        logits[0, 0] = 9.0
        (r, c), (tr, tc) = (np.unravel_index(int(np.argmax(x[0, ch])), (hh, ww)) for ch in (0, 1))
        if math.hypot(tr - r, tc - c) >= 2.0:
            i = min(gh - 1, max(0, round((r - WINDOW_PX / 2) / STRIDE_PX)))
            j = min(gw - 1, max(0, round((c - WINDOW_PX / 2) / STRIDE_PX)))
            quarter = round(math.degrees(math.atan2(-(tr - r), tc - c)) / 90) % 4  # 0 right, 1 up ...
            logits[0, 0, i, j], logits[0, 1 + quarter if equivariant else 2, i, j] = -9.0, 9.0
        return logits
    return run


def _face(centre, tip):
    face = np.zeros((150, 200, 3), np.uint8)
    for ch, (u, v) in ((0, centre), (1, tip)):
        face[v - 1:v + 2, u - 1:u + 2, ch] = 255
    return face


@pytest.mark.parametrize("centre, tip, cls", [((90, 45), (110, 42), 1), ((90, 45), (90, 30), 2),
                                             ((90, 45), (70, 45), 3), ((90, 45), (92, 64), 4),
                                             ((194, 144), (194, 132), 2), ((186, 138), (174, 138), 3)])  # corners
def test_a_face_read_in_four_turns_gives_its_marks_place_and_direction_back_in_the_face(centre, tip, cls):
    """Read in four quarter turns, a mark comes back to its own place and way in the face."""
    face = _face(centre, tip)
    score, got, u, v, side = read(face, np.ones(face.shape[:2], bool), _stand_in())
    assert score > 0.99 and got == cls
    cell = STRIDE_PX * side / MARK_PX  # a window step, in face pixels, at the level it was read at
    assert abs(u - centre[0]) <= cell and abs(v - centre[1]) <= cell
    # read only where it can still reach a threshold, it reports the same mark
    assert read(face, np.ones(face.shape[:2], bool), _stand_in(), floor=0.95) == (score, got, u, v, side)


def test_what_the_turns_do_not_all_read_the_same_way_is_no_mark():
    face = _face((90, 45), (90, 30))  # pointing up: the not equivariant stand-in is right only unturned
    inside = np.ones(face.shape[:2], bool)
    assert read(face, inside, _stand_in(equivariant=False), turns=1)[:2] == (pytest.approx(1.0, abs=1e-3), 2)
    assert read(face, inside, _stand_in(equivariant=False))[0] == 0.0
    assert read(face, inside, _stand_in(equivariant=False), floor=0.95)[0] < 0.95
    assert read(face, np.zeros_like(inside), _stand_in())[0] == 0.0  # nor a mark outside the face


def test_candidates_are_the_strongest_windows_inside_the_face():
    score = np.zeros((10, 12))
    score[4, 4], score[4, 5], score[8, 1], score[3, 3] = 0.9, 0.8, 0.5, 0.2
    score[1, 11] = 0.95  # outside the face
    lv = Level(1.0, np.zeros((1, 1, 3), np.float32), score, np.ones_like(score, int))
    inside = np.ones((STRIDE_PX * 10, STRIDE_PX * 12), bool)
    inside[:STRIDE_PX * 2, STRIDE_PX * 10:] = False
    assert [(s, i, j) for s, _, i, j, _ in candidates([lv], inside)] == [(0.9, 4, 4), (0.8, 4, 5), (0.5, 8, 1)]
    assert [(i, j) for _, _, i, j, _ in candidates([lv], inside, floor=0.6)] == [(4, 4), (4, 5)]
    assert [(i, j) for _, _, i, j, _ in candidates([lv], inside, per_level=1)] == [(4, 4)]


def test_a_turned_face_is_squared_to_the_picture_and_maps_back_to_the_frame():
    frame = np.full((240, 320, 3), 60, np.uint8)
    a = math.radians(25.0)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    corners = np.array([[-60, -40], [60, -40], [60, 40], [-60, 40]], float) @ rot.T + (160, 120)
    cv2.fillPoly(frame, [np.round(corners).astype(np.int32)], (200, 200, 200))
    x0, y0 = np.floor(corners.min(axis=0)).astype(int)
    x1, y1 = np.ceil(corners.max(axis=0)).astype(int)
    squared = face_of(Frame(View.TOP, 0, 0.0, frame), Detection((x0, y0, x1, y1), corners, 1.0))
    assert squared is not None and squared.px_per_mm is None  # no depth: no scale
    ys, xs = np.nonzero(squared.inside)
    # squared: the face's pixels fill an upright rectangle of its sides (120 x 80)
    assert xs.max() - xs.min() == pytest.approx(120, abs=3) and ys.max() - ys.min() == pytest.approx(80, abs=3)
    # and its centre maps back onto the face's centre in the frame
    centre = squared.to_frame @ np.array([(xs.max() + xs.min()) / 2, (ys.max() + ys.min()) / 2, 1.0])
    assert np.allclose(centre[:2] / centre[2], (160, 120), atol=2.0)


def test_the_shipped_model_reads_printed_faces_it_was_not_trained_on():
    """Whole faces drawn by the simulator's printing with a seed training never used: the marks'
    places and ways are the truth (docs/MODEL.md has the figures on 300 such faces)."""
    from parcelorient.marks.reader import MarkNet
    from parcelorient.marks.train import read_faces  # needs no PyTorch to judge an ONNX model

    reader = MarkNet()
    figures = read_faces(reader.run, np.random.default_rng([2026, 12, 18]), 60, reader.threshold)
    assert figures["faces_marked"] >= 15 and figures["faces_unmarked"] >= 15
    assert figures["faces_read_right"] >= 0.7 and figures["faces_false"] <= 0.1


def _turned_face(turn_deg: float):
    """A camera (640 x 480, f 600 px) looking at a 300 x 200 mm face 1 m away, turned by
    `turn_deg` about the vertical, with an 80 mm black square at its centre: colour and depth
    rendered ray by ray, the face's outline its projected corners."""
    k = Intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    a = math.radians(turn_deg)
    p0, e1, e2 = np.array([0.0, 0.0, 1000.0]), np.array([math.cos(a), 0.0, math.sin(a)]), np.array([0.0, 1.0, 0.0])
    n = np.cross(e1, e2)
    vv, uu = np.mgrid[0:480, 0:640].astype(np.float64)
    rays = np.stack([(uu - k.cx) / k.fx, (vv - k.cy) / k.fy, np.ones_like(uu)], axis=-1)
    x = rays * ((p0 @ n) / (rays @ n))[..., None]
    s, q = (x - p0) @ e1, (x - p0) @ e2
    on = (np.abs(s) < 150) & (np.abs(q) < 100)
    color = np.full((480, 640, 3), 90, np.uint8)
    color[on] = 200
    color[on & (np.abs(s) < 40) & (np.abs(q) < 40)] = 20
    depth = np.where(on, x[..., 2], 2500.0).astype(np.uint16)
    corners = np.array([p0 + i * 150 * e1 + j * 100 * e2 for i, j in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    outline = np.stack([k.fx * corners[:, 0] / corners[:, 2] + k.cx, k.fy * corners[:, 1] / corners[:, 2] + k.cy], 1)
    x0, y0 = np.floor(outline.min(axis=0)).astype(int)
    x1, y1 = np.ceil(outline.max(axis=0)).astype(int)
    camera = CameraModel(k, np.eye(3), np.zeros(3))
    return Frame(View.SIDE, 0, 0.0, color, depth, camera), Detection((x0, y0, x1, y1), outline, 1.0), k


@pytest.mark.parametrize("turn_deg", [0.0, 35.0, 55.0])
def test_a_face_turned_from_the_camera_is_read_as_seen_square_on(turn_deg):
    frame, d, k = _turned_face(turn_deg)
    squared = face_of(frame, d)
    assert squared is not None
    face, inside = squared.picture, squared.inside
    ys, xs = np.nonzero(inside)
    # the face seen square on: its sides in their true proportion, 300 to 200 mm
    assert (xs.max() - xs.min()) / (ys.max() - ys.min()) == pytest.approx(1.5, rel=0.05)
    sy, sx = np.nonzero(inside & (face[..., 0] < 60))  # and the square printed on it is square
    assert (sx.max() - sx.min()) / (sy.max() - sy.min()) == pytest.approx(1.0, rel=0.06)
    # its scale is known: the 80 mm square spans 80 mm times the picture's pixels per mm
    assert squared.px_per_mm is not None
    row = (sy.max() + sy.min()) // 2  # its width along its middle row, its edges half way from ink to board
    width = np.count_nonzero(face[row, sx.min() - 3:sx.max() + 4, 0] < 110)
    assert width / 80.0 == pytest.approx(squared.px_per_mm, rel=0.03)
    # the square's centre maps back onto the face's centre in the frame (1 m straight ahead)
    c = squared.to_frame @ np.array([(sx.max() + sx.min()) / 2, (sy.max() + sy.min()) / 2, 1.0])
    assert np.allclose(c[:2] / c[2], (k.cx, k.cy), atol=2.0)


def test_without_depth_a_turned_face_is_read_as_the_camera_saw_it():
    frame, d, _ = _turned_face(55.0)
    squared = face_of(Frame(frame.view, 0, 0.0, frame.color), d)
    assert squared is not None and squared.px_per_mm is None
    ys, xs = np.nonzero(squared.inside)
    assert (xs.max() - xs.min()) / (ys.max() - ys.min()) < 1.1  # foreshortened, as in the frame


def test_a_mark_model_carries_its_own_threshold_and_a_bad_one_is_refused(tmp_path):
    """train-marks writes the score from which its model reports a mark into the ONNX file
    (marks.train.stamp); MarkNet takes it from there unless told another, falls back to
    THRESHOLD for a file without one, and refuses one that is no score."""
    import shutil

    import onnx

    from parcelorient.detect.yolo import ModelError
    from parcelorient.marks.reader import SHIPPED, THRESHOLD, THRESHOLD_KEY, MarkNet
    from parcelorient.marks.train import stamp

    path = tmp_path / "marks.onnx"
    shutil.copy(SHIPPED, path)
    stamp(path, 0.6)
    stamp(path, 0.65)  # stamped again: the key is replaced, not doubled
    assert [p.value for p in onnx.load(str(path)).metadata_props if p.key == THRESHOLD_KEY] == ["0.65"]
    assert MarkNet(path).threshold == 0.65
    assert MarkNet(path, threshold=0.9).threshold == 0.9
    model = onnx.load(str(path))
    del model.metadata_props[:]
    onnx.save(model, str(path))
    assert MarkNet(path).threshold == THRESHOLD
    for bad, says in (("high", "not a number"), ("1.5", "must be in")):
        model.metadata_props.add(key=THRESHOLD_KEY, value=bad)
        onnx.save(model, str(path))
        with pytest.raises(ModelError, match=says):
            MarkNet(path)
        del model.metadata_props[:]


def test_a_mark_is_reported_from_the_threshold_and_not_below_it():
    """The same drawn face read by the same network at two thresholds: the score the reader
    finds decides, and under the threshold no mark is reported."""
    from parcelorient.marks.data import face, legible
    from parcelorient.marks.reader import MarkNet

    rng = np.random.default_rng([2026, 12, 22])
    while True:
        picture, marks = face(rng, 224)
        if marks and legible(marks):
            break
    h, w = picture.shape[:2]
    detection = Detection((0, 0, w, h), np.array([[0, 0], [w, 0], [w, h], [0, h]], float), 0.9)
    frame = Frame(View.SIDE, 0, 0.0, picture)
    score = read(picture, np.ones((h, w), bool), MarkNet().run, floor=0.05)[0]
    assert 0.1 < score < 0.999
    below, above = (MarkNet(threshold=t).find(frame, detection) for t in (score - 0.05, min(score + 0.05, 0.999)))
    assert below[0] is not ArrowDirection.NONE and above[0] is ArrowDirection.NONE


def test_the_threshold_is_the_lowest_that_keeps_false_marks_on_unmarked_faces_rare():
    """marks.train.choose_threshold on hand-made scores: 40 faces without a mark, 20 with one.
    Two of the unmarked score 0.65 and one 0.85 (false marks from those scores on: 3, then 1 of
    40, 7.5% and 2.5%), so 0.7 is the lowest of THRESHOLDS that keeps them within 5%; where
    every threshold lets too many through, the highest."""
    from parcelorient.marks.train import MAX_FALSE_FACES, THRESHOLDS, choose_threshold, judged_at

    assert MAX_FALSE_FACES == 0.05 and THRESHOLDS == (0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
    scores = [(0.65, None)] * 2 + [(0.85, None)] + [(0.1, None)] * 37 + [(0.92, True)] * 15 + [(0.75, False)] * 5
    assert choose_threshold(scores) == 0.7
    assert judged_at(scores, 0.7) == {"faces_marked": 20, "faces_read_right": 0.75, "faces_unmarked": 40,
                                      "faces_false": 0.025}
    assert choose_threshold([(0.99, None)] * 5 + [(0.99, True)]) == 0.95
