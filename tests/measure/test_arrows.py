"""MarkArrows against known truth: synthetic faces with the ISO 780 mark drawn at a known direction,
seen obliquely, in any light, blurred, among clutter; and faces with clutter but no mark.

The face images are drawn here (cardboard texture, tape, labels, stickers, stains, seams), warped
into a frame by a perspective homography, and given to the finder with a Detection around them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from parcelorient.iso780 import draw_mark, mark_polygons
from parcelorient.measure.arrows import MarkArrows
from parcelorient.types import ArrowDirection, Detection, Frame, View

# paper colour and ink colour (BGR) of each kind of face
FACES = {"kraft": ((70, 120, 170), (25, 25, 30)), "white": ((235, 235, 235), (25, 25, 30)),
         "black": ((30, 30, 30), (230, 230, 230)), "blue": ((170, 90, 30), (25, 25, 30))}
CLUTTER = ("tape", "label", "sticker", "stain", "edge")
FRAME_WH = (800, 600)
REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata-dev" / "cartons-side"

Rect = tuple[float, float, float, float]


@pytest.fixture(scope="module")
def finder() -> MarkArrows:
    return MarkArrows()


# ---- factories: faces, clutter, views ------------------------------------------------------------

def cardboard(h: int, w: int, bgr: tuple[int, int, int], rng: np.random.Generator) -> np.ndarray:
    """A face of the given colour with cardboard-like texture: soft blotches and fibres along u."""
    blotch = cv2.GaussianBlur(rng.standard_normal((h, w), dtype=np.float32), (0, 0), 10)
    fibre = cv2.blur(rng.standard_normal((h, w), dtype=np.float32), (21, 1))
    texture = 6 * blotch / max(float(blotch.std()), 1e-6) + 3 * fibre / max(float(fibre.std()), 1e-6)
    img = np.array(bgr, np.float32)[None, None, :] * (1 + texture[:, :, None] / 120)
    return np.clip(img, 0, 255).astype(np.uint8)


def _misses(rect: Rect, keep_out: Rect | None) -> bool:
    if keep_out is None:
        return True
    return rect[2] < keep_out[0] or rect[0] > keep_out[2] or rect[3] < keep_out[1] or rect[1] > keep_out[3]


def _place(rng: np.random.Generator, face: np.ndarray, pw: int, ph: int,
           keep_out: Rect | None) -> tuple[int, int] | None:
    """A top-left corner for a pw x ph item on the face that keeps off the mark, or None."""
    h, w = face.shape[:2]
    for _ in range(30):
        x, y = int(rng.uniform(2, max(3, w - pw - 2))), int(rng.uniform(2, max(3, h - ph - 2)))
        if _misses((x, y, x + pw, y + ph), keep_out):
            return x, y
    return None


def add_tape(face: np.ndarray, rng: np.random.Generator, keep_out: Rect | None) -> None:
    """A clear, glossy tape strip across the face (it may cross the mark), and a brown one beside it."""
    h, w = face.shape[:2]
    t = int(rng.uniform(0.15, 0.3) * min(h, w))
    start = int(rng.uniform(0, h - t))
    face[start:start + t] = np.clip(face[start:start + t] * 0.9 + 25, 0, 255).astype(np.uint8)
    spot = _place(rng, face, w - 4, t, keep_out)
    if spot is not None:
        cv2.rectangle(face, (0, spot[1]), (w, spot[1] + t), (60, 95, 140), -1)


def add_label(face: np.ndarray, rng: np.random.Generator, keep_out: Rect | None) -> None:
    """A shipping label: a white rectangle with barcode bars and lines of text in Hershey fonts."""
    h, w = face.shape[:2]
    lw, lh = int(w * rng.uniform(0.3, 0.5)), int(h * rng.uniform(0.3, 0.5))
    spot = _place(rng, face, lw, lh, keep_out)
    if spot is None:
        return
    x, y = spot
    cv2.rectangle(face, (x, y), (x + lw, y + lh), (245, 245, 245), -1)
    bx, bh = x + 6, int(lh * 0.35)
    while bx < x + lw - 10:
        bw = int(rng.integers(1, 4))
        cv2.rectangle(face, (bx, y + 6), (bx + bw - 1, y + 6 + bh), (20, 20, 20), -1)
        bx += bw + int(rng.integers(1, 4))
    fonts = [cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_PLAIN, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_TRIPLEX]
    for line_y in range(y + bh + 20, y + lh - 4, 13):
        text = "".join(rng.choice(list("ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 -/"), 14))
        font, scale = int(rng.choice(fonts)), rng.uniform(0.3, 0.55)
        cv2.putText(face, text, (x + 4, line_y), font, scale, (20, 20, 20), 1, cv2.LINE_AA)


def add_sticker(face: np.ndarray, rng: np.random.Generator, keep_out: Rect | None) -> None:
    """A single arrow-shaped sticker (one arrow of the mark, bigger, in red, black or green)."""
    h, w = face.shape[:2]
    s = rng.uniform(40, 0.6 * min(h, w))
    spot = _place(rng, face, int(s), int(s), keep_out)
    if spot is None:
        return
    a = np.radians(rng.uniform(0, 360))
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    arrow = (mark_polygons(s)[0] + [0, 0.15 * s]) @ rot.T * [1, -1] + np.array(spot) + s / 2
    colour = [(40, 40, 200), (20, 20, 20), (40, 160, 40)][int(rng.integers(3))]
    cv2.fillPoly(face, [np.round(arrow * 16).astype(np.int32)], colour, cv2.LINE_AA, shift=4)


def add_stain(face: np.ndarray, rng: np.random.Generator, keep_out: Rect | None) -> None:
    """One to three soft dark stains."""
    h, w = face.shape[:2]
    alpha = np.zeros((h, w), np.float32)
    for _ in range(int(rng.integers(1, 4))):
        axes = (int(rng.uniform(8, 50)), int(rng.uniform(8, 50)))
        spot = _place(rng, face, 2 * max(axes), 2 * max(axes), keep_out)
        if spot is not None:
            centre = (spot[0] + max(axes), spot[1] + max(axes))
            cv2.ellipse(alpha, centre, axes, rng.uniform(0, 180), 0, 360, float(rng.uniform(0.3, 0.5)), -1)
    face[:] = (face * (1 - cv2.GaussianBlur(alpha, (0, 0), 3)[:, :, None])).astype(np.uint8)


def add_edge(face: np.ndarray, rng: np.random.Generator, keep_out: Rect | None) -> None:
    """A box edge or flap seam: a dark line across the face and a change of shade, off the mark."""
    h, w = face.shape[:2]
    vertical = bool(rng.random() < 0.5)
    for _ in range(30):
        p = int(rng.uniform(0.15, 0.85) * (w if vertical else h))
        if _misses((p - 3, 0, p + 3, h) if vertical else (0, p - 3, w, p + 3), keep_out):
            break
    else:
        return
    part = (slice(None), slice(p, None)) if vertical else (slice(p, None), slice(None))
    face[part] = (face[part] * 0.8).astype(np.uint8)
    ends = ((p, 0), (p, h)) if vertical else ((0, p), (w, p))
    cv2.line(face, ends[0], ends[1], (face[0, 0] * 0.5).astype(int).tolist(), 2)


ADD = {"tape": add_tape, "label": add_label, "sticker": add_sticker, "stain": add_stain, "edge": add_edge}


def view_homography(w: int, h: int, tilt_deg: float, axis_deg: float, roll_deg: float,
                    centre: tuple[float, float]) -> np.ndarray:
    """Face pixels -> frame pixels for a face turned by tilt_deg about an in-plane axis at axis_deg,
    seen by a pinhole from 3 face sizes away (foreshortening by cos(tilt), plus perspective)."""
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], float) - [w / 2, h / 2]
    a, t = math.radians(axis_deg), math.radians(tilt_deg)
    k = np.array([[0, 0, math.sin(a)], [0, 0, -math.cos(a)], [-math.sin(a), math.cos(a), 0]])
    rot = np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * k @ k
    p = np.c_[corners, np.zeros(4)] @ rot.T
    dist = 3.0 * max(w, h)
    uv = p[:, :2] * dist / (dist + p[:, 2:3])
    r = math.radians(roll_deg)
    uv = uv @ np.array([[math.cos(r), math.sin(r)], [-math.sin(r), math.cos(r)]]) + centre
    src = (corners + [w / 2, h / 2]).astype(np.float32)
    return cv2.getPerspectiveTransform(src, uv.astype(np.float32))


@dataclass(frozen=True)
class Case:
    """A frame with one face, the detection around it, and the truth."""

    frame: Frame
    detection: Detection
    expected: ArrowDirection
    up_deg: float | None  # the mark's direction in the image, as ArrowReading.direction_deg
    tip_uv: tuple[float, float] | None  # midpoint of the two arrow tips in the frame
    size_px: float


def make_case(seed: int, *, face: str = "kraft", up_deg: float = 90.0, size_px: float = 70.0, mark: bool = True,
              clutter: tuple[str, ...] = (), tilt_deg: float = 0.0, gain: float = 1.0, noise: float = 3.0,
              blur_px: int = 0, face_wh: tuple[int, int] = (340, 260)) -> Case:
    """One face with (or without) the mark drawn at `up_deg` (on the face), warped into a frame."""
    rng = np.random.default_rng(seed)
    paper, ink = FACES[face]
    fw, fh = face_wh
    img = cardboard(fh, fw, paper, rng)
    r = 0.72 * size_px + 10
    centre = (rng.uniform(r, fw - r), rng.uniform(r, fh - r))
    keep_out = (centre[0] - r, centre[1] - r, centre[0] + r, centre[1] + r) if mark else None
    if mark:
        draw_mark(img, centre, size_px, up_deg, colour=ink)
    for kind in clutter:
        ADD[kind](img, rng, keep_out)
    roll = rng.uniform(-10, 10) if tilt_deg else 0.0
    where = (FRAME_WH[0] / 2 + rng.uniform(-150, 150), FRAME_WH[1] / 2)
    h = view_homography(fw, fh, tilt_deg, rng.uniform(0, 180), roll, where)
    frame = _frame(img, h, gain, noise, blur_px, rng)
    corners = np.array([[[0, 0], [fw, 0], [fw, fh], [0, fh]]], np.float32)
    quad = cv2.perspectiveTransform(corners, h)[0].astype(np.float64)
    detection = _detection(quad, frame.shape[:2])
    if not mark:
        return Case(Frame(View.SIDE, 0, 0.0, frame), detection, ArrowDirection.NONE, None, None, size_px)
    d = np.array([math.cos(math.radians(up_deg)), -math.sin(math.radians(up_deg))])
    tip = np.add(centre, d * 0.44 * size_px)  # the tips are 0.44 s from the centre of the mark's square
    p = cv2.perspectiveTransform(np.array([[centre, np.add(centre, 4 * d), tip]], np.float32), h)[0]
    du, dv = p[1] - p[0]
    return Case(Frame(View.SIDE, 0, 0.0, frame), detection, ArrowDirection.from_image_vector(float(du), float(dv)),
                math.degrees(math.atan2(-dv, du)) % 360.0, (float(p[2][0]), float(p[2][1])), size_px)


def _frame(face: np.ndarray, h: np.ndarray, gain: float, noise: float, blur_px: int,
           rng: np.random.Generator) -> np.ndarray:
    """The face warped onto a grey belt, then the light level, sensor noise and motion blur along u."""
    size = FRAME_WH
    frame = np.full((size[1], size[0], 3), 90, np.uint8)
    inside = cv2.warpPerspective(np.full(face.shape[:2], 255, np.uint8), h, size, flags=cv2.INTER_NEAREST) > 128
    frame[inside] = cv2.warpPerspective(face, h, size, flags=cv2.INTER_LINEAR)[inside]
    lit = frame.astype(np.float32) * gain + noise * rng.standard_normal(frame.shape, dtype=np.float32)
    frame = np.clip(lit, 0, 255).astype(np.uint8)
    return cv2.blur(frame, (blur_px, 1)) if blur_px > 1 else frame


def _detection(quad: np.ndarray, shape: tuple[int, int]) -> Detection:
    """A detection box a few pixels around the face, its mask and its outline."""
    x0, y0 = np.maximum(np.floor(quad.min(axis=0)).astype(int) - 6, 0)
    x1, y1 = np.minimum(np.ceil(quad.max(axis=0)).astype(int) + 6, (shape[1], shape[0]))
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillPoly(mask, [np.round((quad - (x0, y0)) * 16).astype(np.int32)], 1, shift=4)
    return Detection((int(x0), int(y0), int(x1), int(y1)), quad, 0.9, mask > 0)


def near_diagonal(deg: float, margin: float = 10.0) -> bool:
    return abs(deg % 90.0 - 45.0) < margin


def angle_error(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def assert_reads(finder: MarkArrows, case: Case) -> None:
    direction, confidence, deg, tip = finder.find(case.frame, case.detection)
    assert direction is case.expected, (direction, case.up_deg, confidence)
    assert 0.5 <= confidence <= 1.0
    assert deg is not None and angle_error(deg, case.up_deg) < 8.0
    assert tip is not None and math.dist(tip, case.tip_uv) < 0.15 * case.size_px


def assert_none(finder: MarkArrows, case: Case) -> None:
    direction, confidence, deg, tip = finder.find(case.frame, case.detection)
    assert (direction, deg, tip) == (ArrowDirection.NONE, None, None), (direction, confidence, deg)
    assert 0.5 <= confidence <= 1.0


# ---- the mark is read ----------------------------------------------------------------------------

@pytest.mark.parametrize("face", list(FACES))
@pytest.mark.parametrize("up_deg,expected", [(90.0, ArrowDirection.UP), (0.0, ArrowDirection.RIGHT),
                                             (270.0, ArrowDirection.DOWN), (180.0, ArrowDirection.LEFT)])
def test_the_four_directions_on_every_face_colour(finder, face, up_deg, expected):
    case = make_case(11, face=face, up_deg=up_deg)
    assert case.expected is expected
    assert_reads(finder, case)


@pytest.mark.parametrize("gain", [0.45, 1.5])
@pytest.mark.parametrize("face", ["kraft", "white", "black"])
def test_dim_and_bright_light(finder, gain, face):
    for seed, up in enumerate((15.0, 100.0, 200.0, 290.0)):
        assert_reads(finder, make_case(seed, face=face, up_deg=up, gain=gain, noise=4.0))


@pytest.mark.parametrize("blur_px", [5, 7, 9])
@pytest.mark.parametrize("size_px", [35.0, 60.0])
def test_motion_blur_along_u_and_small_marks(finder, blur_px, size_px):
    for seed, up in enumerate((90.0, 0.0, 250.0, 170.0)):
        assert_reads(finder, make_case(seed, up_deg=up, size_px=size_px, blur_px=blur_px))


@pytest.mark.parametrize("size_px", [21.0, 25.0])
def test_small_sharp_marks(finder, size_px):
    """A small box's mark seen by the side camera from 1.3 m is 20 to 35 px across."""
    for seed, up in enumerate((90.0, 0.0, 270.0, 180.0)):
        assert_reads(finder, make_case(seed, up_deg=up, size_px=size_px))


@pytest.mark.parametrize("tilt_deg", [30.0, 45.0, 60.0])
def test_oblique_views(finder, tilt_deg):
    for seed, up in enumerate((80.0, 10.0, 190.0, 280.0, 120.0)):
        assert_reads(finder, make_case(seed, up_deg=up, size_px=90.0, tilt_deg=tilt_deg))


def test_the_mark_among_clutter(finder):
    for seed in range(8):
        assert_reads(finder, make_case(seed, up_deg=30.0 * seed + 5, size_px=60.0, clutter=CLUTTER, face_wh=(400, 320)))


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(up_deg=st.floats(0, 360, exclude_max=True), size_px=st.floats(35, 100), face=st.sampled_from(list(FACES)),
       gain=st.floats(0.5, 1.5), noise=st.floats(2, 6), blur_px=st.sampled_from([0, 5, 7]), tilt_deg=st.floats(0, 50),
       seed=st.integers(0, 2 ** 16))
def test_random_directions_and_views(finder, up_deg, size_px, face, gain, noise, blur_px, tilt_deg, seed):
    """The expected direction is the nearest of the four to the mark's direction in the image."""
    case = make_case(seed, face=face, up_deg=up_deg, size_px=size_px, gain=gain, noise=noise, blur_px=blur_px,
                     tilt_deg=tilt_deg)
    assume(not near_diagonal(case.up_deg))
    assert_reads(finder, case)


def test_a_face_without_outline_or_mask_is_searched_in_its_box(finder):
    case = make_case(3, up_deg=90.0)
    bare = Detection(case.detection.box_xyxy, np.empty((0, 2)), 0.9)
    assert finder.find(case.frame, bare)[0] is ArrowDirection.UP


# ---- no mark, no arrow ---------------------------------------------------------------------------

@pytest.mark.parametrize("kind", CLUTTER)
@pytest.mark.parametrize("face", ["kraft", "white", "black"])
def test_clutter_without_a_mark_is_no_arrow(finder, kind, face):
    for seed in range(6):
        assert_none(finder, make_case(seed, face=face, mark=False, clutter=(kind,)))


@pytest.mark.parametrize("blur_px", [0, 7])
def test_all_clutter_at_once_is_no_arrow(finder, blur_px):
    for seed in range(8):
        assert_none(finder, make_case(100 + seed, mark=False, clutter=CLUTTER, blur_px=blur_px, face_wh=(400, 320),
                                      tilt_deg=20.0 * (seed % 3)))


def test_a_plain_face_is_no_arrow_with_high_confidence(finder):
    case = make_case(5, mark=False)
    direction, confidence, _, _ = finder.find(case.frame, case.detection)
    assert direction is ArrowDirection.NONE and confidence > 0.9


def test_a_mark_outside_the_face_outline_is_ignored(finder):
    """The side camera sees the top face too: a mark there must not be read as the side face's."""
    top = make_case(7, up_deg=90.0, face_wh=(340, 200))  # the upper part of the frame holds the marked face
    x0, y0, x1, y1 = top.detection.box_xyxy
    frame = top.frame.color.copy()
    side = np.array([[x0 + 6, y1 - 6], [x1 - 6, y1 - 6], [x1 - 6, y1 + 150], [x0 + 6, y1 + 150]], np.float64)
    frame[y1 - 6:y1 + 150, x0 + 6:x1 - 6] = cardboard(156, x1 - x0 - 12, FACES["kraft"][0], np.random.default_rng(1))
    both = Detection((x0, y0, x1, y1 + 150), side, 0.9, np.ones((y1 + 150 - y0, x1 - x0), bool))
    assert_none(finder, Case(Frame(View.SIDE, 0, 0.0, frame), both, ArrowDirection.NONE, None, None, 70.0))
    marked = Detection((x0, y0, x1, y1 + 150), top.detection.outline_uv, 0.9, both.mask)
    assert finder.find(Frame(View.SIDE, 0, 0.0, frame), marked)[0] is ArrowDirection.UP


def test_a_box_too_small_to_hold_a_mark_is_no_arrow(finder):
    case = make_case(2)
    x0, y0 = case.detection.box_xyxy[:2]
    assert finder.find(case.frame, Detection((x0, y0, x0 + 5, y0 + 5), np.empty((0, 2)), 0.9))[0] is ArrowDirection.NONE


# ---- errors --------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs", [dict(min_mark_px=4), dict(max_mark_frac=0.0), dict(accept_score=1.0),
                                    dict(k_sigma=0.0), dict(face_erosion_frac=0.6)])
def test_invalid_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        MarkArrows(**kwargs)


def test_a_mask_that_does_not_fit_its_box_is_refused(finder):
    case = make_case(1)
    bad = Detection(case.detection.box_xyxy, case.detection.outline_uv, 0.9, np.ones((3, 3), bool))
    with pytest.raises(ValueError, match="mask"):
        finder.find(case.frame, bad)


# ---- real photographs (optional) -----------------------------------------------------------------

@pytest.mark.skipif(not REALDATA.is_dir(), reason="realdata-dev is not here")
@pytest.mark.parametrize("name", ["back_640", "back_484"])
def test_real_cartons_never_give_a_wrong_direction(finder, name):
    """Every mark on these photos points up: whatever the finder reports on a labelled face is UP or NONE."""
    import json

    image = cv2.imread(str(REALDATA / "images" / f"{name}.jpg"))
    image = cv2.resize(image, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    frame = Frame(View.SIDE, 0, 0.0, image)
    for shape in json.loads((REALDATA / "labels_labelme" / f"{name}.json").read_text())["shapes"]:
        poly = cv2.convexHull(np.array(shape["points"], np.float32) * 0.5).reshape(-1, 2).astype(np.float64)
        x0, y0 = np.maximum(np.floor(poly.min(axis=0)).astype(int), 0)
        x1, y1 = np.minimum(np.ceil(poly.max(axis=0)).astype(int), (image.shape[1], image.shape[0]))
        direction = finder.find(frame, Detection((int(x0), int(y0), int(x1), int(y1)), poly, 0.9))[0]
        assert direction in (ArrowDirection.UP, ArrowDirection.NONE)
