"""The thesis's own algorithms (parcelorient.measure.thesis) on synthetic frames with known truth.

Image convention (camera=None): angles counter-clockwise from the image's +u axis, image-up positive.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.iso780 import draw_mark
from parcelorient.measure.thesis import ThesisAngle, ThesisArrows, thesis_raw_angle_deg
from parcelorient.types import ArrowDirection, Detection, Frame, View

KRAFT = (70, 120, 170)  # BGR kraft-brown cardboard
BELT = (150, 150, 150)
LIGHT_FACE = (215, 225, 230)
INK = (20, 20, 20)
H, W = 480, 640


# --- factories -------------------------------------------------------------------------------------

def _belt(seed: int = 0, noise: float = 4.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(np.full((H, W, 3), BELT, np.float64) + rng.normal(0.0, noise, (H, W, 3)), 0, 255).astype(np.uint8)


def _frame(img: np.ndarray, camera: CameraModel | None = None) -> Frame:
    return Frame(View.TOP, 0, 0.0, img, camera=camera)


def _detection(pts_uv: np.ndarray, pad: int = 10, face_height_mm: float | None = None) -> Detection:
    """An axis-aligned box around the points, padded (like a detector's box, belt included)."""
    x0, y0 = np.floor(pts_uv.min(axis=0)).astype(int) - pad
    x1, y1 = np.ceil(pts_uv.max(axis=0)).astype(int) + pad
    return Detection((int(x0), int(y0), int(x1), int(y1)), pts_uv, 0.9, face_height_mm=face_height_mm)


def _rect_corners(centre: tuple[float, float], long_px: float, short_px: float, angle_deg: float) -> np.ndarray:
    """Corners of a rectangle whose long edge lies at `angle_deg` (image convention, ccw, image-up positive).

    cv2.boxPoints turns the first side clockwise on screen (y points down), hence the minus sign.
    """
    return cv2.boxPoints((centre, (long_px, short_px), -angle_deg))


def _fill(img: np.ndarray, pts_uv: np.ndarray, colour: tuple[int, int, int]) -> None:
    cv2.fillPoly(img, [np.round(pts_uv * 16).astype(np.int32)], colour, lineType=cv2.LINE_AA, shift=4)


def _parcel_frame(angle_deg: float, long_px: float, short_px: float, colour=KRAFT, seed: int = 0,
                  centre=(W / 2, H / 2)) -> tuple[Frame, Detection]:
    img = _belt(seed)
    corners = _rect_corners(centre, long_px, short_px, angle_deg)
    _fill(img, corners, colour)
    return _frame(img), _detection(corners)


def _axial_diff(a: float, b: float, period: float = 180.0) -> float:
    return abs((a - b + period / 2) % period - period / 2)


def _arrow_polygon(tip_centre: tuple[float, float], length: float, up_deg: float) -> np.ndarray:
    """A 7-vertex arrow (shaft 0.2 L wide, head 0.5 L wide and 0.4 L long) centred on `tip_centre`,
    pointing `up_deg` (image convention); vertex 4 is the tip."""
    hw, hh, y_tail, y_neck, y_tip = 0.1 * length, 0.25 * length, -0.5 * length, 0.1 * length, 0.5 * length
    local = np.array([[-hw, y_tail], [hw, y_tail], [hw, y_neck], [hh, y_neck], [0, y_tip], [-hh, y_neck],
                      [-hw, y_neck]])
    a = math.radians(up_deg - 90.0)
    p = local @ np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]).T
    return np.stack([tip_centre[0] + p[:, 0], tip_centre[1] - p[:, 1]], axis=1)


def _face_frame(size=(300, 400), colour=LIGHT_FACE) -> tuple[np.ndarray, Detection]:
    """A light parcel face filling the frame, and a detection of the whole of it."""
    img = np.full((*size, 3), colour, np.uint8)
    return img, Detection((0, 0, size[1], size[0]), np.zeros((0, 2)), 0.9)


DIRECTIONS = [(0.0, ArrowDirection.RIGHT), (90.0, ArrowDirection.UP),
              (180.0, ArrowDirection.LEFT), (270.0, ArrowDirection.DOWN)]


# --- the colour range --------------------------------------------------------------------------------

@pytest.mark.parametrize("bgr, selected", [
    (KRAFT, True), ((40, 90, 140), True), ((120, 160, 200), True), ((110, 135, 160), True),  # kraft shades, AA edge
    (BELT, False), ((245, 245, 245), False), ((30, 30, 30), False), ((200, 100, 30), False),  # grey, white, black, blue
])
def test_default_hsv_range_selects_kraft_not_belt(bgr, selected):
    m = ThesisAngle()
    hsv = cv2.cvtColor(np.uint8([[bgr]]), cv2.COLOR_BGR2HSV)
    assert bool(cv2.inRange(hsv, m.hsv_lower, m.hsv_upper)[0, 0]) is selected


@pytest.mark.parametrize("kwargs", [
    {"hsv_lower": (40, 0, 0), "hsv_upper": (30, 255, 255)},
    {"min_area_px": -1.0},
])
def test_thesis_angle_rejects_bad_settings(kwargs):
    with pytest.raises(ValueError):
        ThesisAngle(**kwargs)


@pytest.mark.parametrize("kwargs", [{"found_confidence": 1.5}, {"none_confidence": -0.1}, {"approx_frac": 0.0}])
def test_thesis_arrows_rejects_bad_settings(kwargs):
    with pytest.raises(ValueError):
        ThesisArrows(**kwargs)


# --- ThesisAngle -------------------------------------------------------------------------------------

def _off_axis(d: float) -> float:
    """Distance in degrees from the nearest multiple of 90 (of a diagonal, for d - 45)."""
    return min(d % 90.0, 90.0 - d % 90.0)


@settings(max_examples=60, deadline=None)
@given(angle=st.floats(10.0, 170.0).filter(lambda a: _off_axis(a) >= 10.0),
       long_px=st.floats(120.0, 320.0), ratio=st.floats(0.35, 0.75), seed=st.integers(0, 2**16))
def test_angle_is_the_long_edge_away_from_the_axes(angle, long_px, ratio, seed):
    frame, det = _parcel_frame(angle, long_px, long_px * ratio, seed=seed)
    got = ThesisAngle().measure(frame, det)
    assert got is not None and 0.0 <= got < 180.0
    assert _axial_diff(got, angle) < 2.5


@settings(max_examples=60, deadline=None)
@given(axis=st.sampled_from([0.0, 90.0, 180.0]), offset=st.floats(3.0, 10.0), sign=st.sampled_from([-1.0, 1.0]),
       long_px=st.floats(160.0, 320.0), ratio=st.floats(0.35, 0.7), seed=st.integers(0, 2**16))
def test_angle_near_the_axes_degrades_as_the_extreme_points_grow_ambiguous(axis, offset, sign, long_px, ratio, seed):
    # Within a few degrees of 0/90 a near-horizontal edge has a run of pixels on the top row (about
    # cot(offset) long), and the thesis's argmin takes the first of them, not the corner; that shifts
    # the long edge's end by up to the run. At exactly 0/90 the extreme points are a whole edge's
    # ends and the answer can be anything; those angles (within 3 degrees) are left out.
    angle = (axis + sign * offset) % 180.0
    frame, det = _parcel_frame(angle, long_px, long_px * ratio, seed=seed)
    got = ThesisAngle().measure(frame, det)
    run_px = 1.0 / math.tan(math.radians(offset)) + 2.0
    assert got is not None
    assert _axial_diff(got, angle) < 1.5 + math.degrees(math.atan2(run_px, long_px))


def test_angle_known_values():
    for angle in (30.0, 60.0, 120.0, 150.0):
        frame, det = _parcel_frame(angle, 240, 140)
        assert _axial_diff(ThesisAngle().measure(frame, det), angle) < 1.5


def test_angle_is_relative_to_the_belt_axis_without_a_camera():
    frame, det = _parcel_frame(50.0, 240, 140)
    assert _axial_diff(ThesisAngle(belt_axis_deg=20.0).measure(frame, det), 30.0) < 1.5


def _top_camera() -> CameraModel:
    """A camera 1.8 m up, set back 0.6 m upstream and looking down at the origin; image +u ~ belt +x."""
    return CameraModel.look_at(Intrinsics.from_hfov(W, H, 70.0), (-600.0, 0.0, 1800.0), (0.0, 0.0, 0.0))


@settings(max_examples=25, deadline=None)
@given(angle=st.floats(10.0, 170.0).filter(lambda a: _off_axis(a) >= 12.0), x_mm=st.floats(-250, 250),
       y_mm=st.floats(-150, 150), height_mm=st.floats(50.0, 400.0))
def test_angle_with_a_camera_is_measured_on_the_top_face(angle, x_mm, y_mm, height_mm):
    # Only the top face is drawn in kraft (the sides are in shadow, outside the colour range).
    cam = _top_camera()
    a = math.radians(angle)
    e_long, e_short = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    corners_xy = [np.array([x_mm, y_mm]) + sl * 300.0 * e_long + ss * 175.0 * e_short
                  for sl, ss in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    uv, _ = cam.project(np.array([[p[0], p[1], height_mm] for p in corners_xy]))
    img = _belt()
    _fill(img, uv, KRAFT)
    got = ThesisAngle().measure(_frame(img, cam), _detection(uv, face_height_mm=height_mm))
    assert got is not None
    assert _axial_diff(got, angle) < 2.5


@pytest.mark.parametrize("colour", [(245, 245, 245), (200, 100, 30), (150, 150, 150)], ids=["white", "blue", "grey"])
def test_angle_does_not_see_parcels_that_are_not_kraft(colour):
    # The thesis's own weakness (its conclusion): the colour range is tuned for brown boxes.
    frame, det = _parcel_frame(35.0, 240, 140, colour=colour)
    assert ThesisAngle().measure(frame, det) is None


def test_angle_below_min_area_is_none():
    frame, det = _parcel_frame(35.0, 14, 8)
    assert ThesisAngle(min_area_px=500.0).measure(frame, det) is None
    assert ThesisAngle(min_area_px=10.0).measure(frame, det) is not None


def test_features_are_frame_coordinates_of_the_corners():
    corners = _rect_corners((300.0, 200.0), 240, 140, 30.0)
    frame, det = _parcel_frame(30.0, 240, 140, centre=(300.0, 200.0))
    f = ThesisAngle().features(frame, det)
    for got, want in ((f.top, corners[corners[:, 1].argmin()]), (f.left, corners[corners[:, 0].argmin()]),
                      (f.right, corners[corners[:, 0].argmax()]), (f.bottom, corners[corners[:, 1].argmax()])):
        assert math.dist(got, want) < 3.0
    assert math.dist(f.centre, (300.0, 200.0)) < 2.0


# --- the thesis's literal angle ------------------------------------------------------------------------

@pytest.mark.parametrize("top, expected", [
    ((100, 50), 0.0),    # straight above the centre
    ((50, 50), 45.0),    # up-left
    ((150, 50), 135.0),  # up-right: atan gives -45, folded by 180
    ((50, 100), 90.0),   # level with the centre
    ((100 - 50 * math.tan(math.radians(20)), 50), 20.0),
])
def test_thesis_raw_angle_table(top, expected):
    assert thesis_raw_angle_deg((100, 100), top) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("angle", [15.0, 40.0, 55.0, 80.0])
def test_thesis_raw_angle_of_a_square_is_the_edge_angle_less_45(angle):
    # For a square the centre -> topmost corner is a half-diagonal, 45 degrees from an edge; for any
    # other rectangle it depends on the aspect ratio, which is why the project does not report it.
    frame, det = _parcel_frame(angle, 200, 200)
    f = ThesisAngle().features(frame, det)
    assert _axial_diff(f.raw_angle_deg, angle - 45.0) < 2.0


# --- ThesisArrows: a single arrow --------------------------------------------------------------------

@pytest.mark.parametrize("length", [60.0, 100.0, 200.0])
@pytest.mark.parametrize("up_deg, direction", DIRECTIONS, ids=[d.name for _, d in DIRECTIONS])
def test_single_arrow_in_four_directions(up_deg, direction, length):
    img, det = _face_frame()
    poly = _arrow_polygon((200.0, 150.0), length, up_deg)
    _fill(img, poly, INK)
    got_dir, conf, deg, tip = ThesisArrows().find(_frame(img), det)
    assert got_dir is direction
    assert conf == 1.0
    assert _axial_diff(deg, up_deg, 360.0) < 5.0
    assert math.dist(tip, poly[4]) < 4.0


_PARCEL_FACE = np.array([[40.0, 30.0], [600.0, 30.0], [600.0, 450.0], [40.0, 450.0]])


def _arrow_on_parcel(up_deg: float, length: float, u: float, v: float, seed: int = 0):
    """A kraft parcel on the belt with one arrow on it, the detector's box (belt included), the arrow."""
    img = _belt(seed)
    _fill(img, _PARCEL_FACE, KRAFT)
    poly = _arrow_polygon((u, v), length, up_deg)
    _fill(img, poly, INK)
    return _frame(img), _detection(_PARCEL_FACE, pad=15), poly


def _nearest_direction(up_deg: float) -> ArrowDirection:
    return ArrowDirection.from_image_vector(math.cos(math.radians(up_deg)), -math.sin(math.radians(up_deg)))


_ARROW_POSE = dict(up_deg=st.floats(0.0, 360.0).filter(lambda a: _off_axis(a - 45.0) >= 10.0),
                   length=st.floats(60.0, 180.0), u=st.floats(150.0, 490.0), v=st.floats(140.0, 340.0),
                   seed=st.integers(0, 2**16))


@settings(max_examples=40, deadline=None)
@given(**_ARROW_POSE)
@example(up_deg=353.5, length=60.0, u=150.0, v=140.0, seed=0)  # 5.1 degrees off: the worst found
def test_an_arrow_found_at_its_tip_points_the_right_way(up_deg, length, u, v, seed):
    # Whenever the thesis method settles on the drawn arrow (its tip at the drawn tip), direction,
    # direction_deg and tip_uv (frame coordinates) are right. It may also settle on something else
    # first or find nothing (see the measured rate below): it is not asserted here. Its direction
    # runs from the contour's centre to its tip vertex, a whole pixel of the approximated polygon
    # (on the Canny edge, after dilation): on 475 random poses it was at most 3.7 degrees off, and
    # a 60 px arrow at the corner of the range gave 5.1 (hypothesis found it in CI).
    frame, det, poly = _arrow_on_parcel(up_deg, length, u, v, seed)
    got_dir, _, deg, tip = ThesisArrows().find(frame, det)
    if tip is not None and math.dist(tip, poly[4]) < 4.0:
        assert got_dir is _nearest_direction(up_deg)
        assert _axial_diff(deg, up_deg, 360.0) < 6.0


def test_rate_of_single_arrows_on_a_parcel_on_the_belt():
    # Measured, not tuned: 394 of the 402 poses below right (lengths 60-180 px, any direction at
    # least 10 degrees off a diagonal). The misses: the thesis's 7-gon test fails when rasterising
    # splits a vertex (approxPolyDP gives 8 vertices, 6 on the hull), and twice belt noise along the
    # parcel's edge passed as an arrow before the real one (the first contour that passes wins).
    rng = np.random.default_rng(5)
    right = total = 0
    for length in (60.0, 80.0, 100.0, 140.0, 180.0):
        for i in range(100):
            up, u, v = rng.uniform(0, 360), rng.uniform(150, 490), rng.uniform(140, 340)
            if _off_axis(up - 45.0) < 10.0:
                continue
            frame, det, _ = _arrow_on_parcel(up, length, u, v, seed=i)
            right += ThesisArrows().find(frame, det)[0] is _nearest_direction(up)
            total += 1
    assert right >= 0.96 * total


def test_belt_noise_on_a_plain_parcel_can_pass_as_an_arrow():
    # The thesis's known weakness (its conclusion: arrows "detected even though there is no arrow"),
    # kept on purpose: with this belt noise the parcel's edge holds an arrow-shaped 7-gon. Measured:
    # 2 of 300 noise seeds on a plain parcel give an arrow, 298 none.
    img = _belt(seed=33)
    _fill(img, _PARCEL_FACE, KRAFT)
    got_dir, conf, _, tip = ThesisArrows().find(_frame(img), _detection(_PARCEL_FACE, pad=15))
    assert got_dir is not ArrowDirection.NONE and conf == 1.0
    assert tip[1] == pytest.approx(450.0, abs=3.0)  # on the parcel's bottom edge


def test_empty_face_gives_none():
    img, det = _face_frame()
    assert ThesisArrows().find(_frame(img), det) == (ArrowDirection.NONE, 0.5, None, None)


def test_empty_parcel_on_the_belt_gives_none():
    img = _belt()
    _fill(img, _PARCEL_FACE, KRAFT)
    assert ThesisArrows().find(_frame(img), _detection(_PARCEL_FACE, pad=15))[0] is ArrowDirection.NONE


# --- ThesisArrows: the ISO 780 mark (measured, not tuned) -------------------------------------------
# A kraft parcel on the belt, the mark in its middle, a detector box with belt around it. The thesis
# method finds one of the mark's two arrows when each arrow's outline stays separate after the edge
# dilation; at small sizes the two heads (0.06 s apart) merge and no 7-gon is left. Measured with the
# defaults on OpenCV 4.x: 29 of the 40 cases below right, 11 NONE, none in a wrong direction; all of
# 40 px (0/8), 6/8 of 60 px, 23/24 of 100 px and up. The misses are strict xfails: a change shows.

ISO_SIZES = [40, 60, 100, 150, 250]
ISO_TILTS = [0.0, 10.0]
ISO_MISSES = {  # (size_px, tilt_deg, up_deg): what the thesis method reports instead
    **{(40, tilt, up): "NONE" for tilt in ISO_TILTS for up, _ in DIRECTIONS},
    (60, 0.0, 0.0): "NONE", (60, 0.0, 180.0): "NONE",
    (100, 10.0, 180.0): "NONE",
}


def _iso_frame(size_px: float, up_deg: float) -> tuple[Frame, Detection]:
    img = _belt(seed=int(size_px * 1000 + up_deg))
    face = np.array([[120.0, 60.0], [520.0, 60.0], [520.0, 420.0], [120.0, 420.0]])
    _fill(img, face, KRAFT)
    draw_mark(img, (320.0, 240.0), size_px, up_deg)
    return _frame(img), _detection(face)


def _iso_cases():
    for size in ISO_SIZES:
        for tilt in ISO_TILTS:
            for up, direction in DIRECTIONS:
                key = (size, tilt, up)
                marks = [pytest.mark.xfail(strict=True, reason=f"measured: thesis gives {ISO_MISSES[key]}")] \
                    if key in ISO_MISSES else []
                yield pytest.param(size, up + tilt, direction, marks=marks, id=f"s{size}-t{tilt:g}-{direction.name}")


@pytest.mark.parametrize("size_px, up_deg, direction", list(_iso_cases()))
def test_iso_780_mark(size_px, up_deg, direction):
    frame, det = _iso_frame(size_px, up_deg)
    assert ThesisArrows().find(frame, det)[0] is direction
