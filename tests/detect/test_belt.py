"""The model-free detector on rendered scenes: touching parcels apart, a lone parcel whole."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import sim_with

from parcelorient.config import Config
from parcelorient.detect.belt import BeltDetector
from parcelorient.detect.belt.detection import pieces_joined
from parcelorient.detect.belt.faces import vertical_outline
from parcelorient.detect.belt.grid import grid_scale
from parcelorient.evaluate.metrics import iou, match
from parcelorient.sim.scenario import Scenario, load_scenario
from parcelorient.sim.scene import make_cameras, make_parcel
from parcelorient.types import Detection, View

MEDIUM_LENGTH_MM = float(make_parcel(1, "medium").half_extents_belt[0] * 2)  # 400 mm along the belt, lying flat
SMALL_LENGTH_MM = float(make_parcel(1, "small").half_extents_belt[0] * 2)


def detect(specs: list[dict], view: View = View.TOP, min_face_mm: float | None = None):
    """(truth parcels in view, detections, truth-detection pairs at IoU >= 0.5) of frame 0."""
    frame, truth = sim_with(*specs).render(view, 0)
    config = Config()
    settings = replace(config.detect, face=config.cameras[view].face)
    if min_face_mm is not None:
        settings = replace(settings, min_face_mm=min_face_mm)
    found = BeltDetector(settings).detect(frame)
    judged = [t for t in truth.parcels if t.box_xyxy is not None]
    return judged, found, match([t.box_xyxy for t in judged], [d.box_xyxy for d in found]).pairs


def test_touching_parcels_of_one_height_are_told_apart_by_the_shape_of_their_top():
    # two medium cartons end to end, shifted across the belt: no depth step between their tops
    specs = [dict(size_class="medium", x0_mm=0.0, y_mm=-60.0),
             dict(size_class="medium", x0_mm=MEDIUM_LENGTH_MM, y_mm=60.0)]
    truth, found, pairs = detect(specs)
    assert len(truth) == len(found) == len(pairs) == 2
    _, found, _ = detect(specs, min_face_mm=0.0)  # the shape split switched off: one region
    assert len(found) == 1


@pytest.mark.parametrize("min_area_px", [108_000, 110_000, 112_000])
def test_a_cut_that_would_leave_a_face_smaller_than_any_parcel_is_not_made(min_area_px):
    """The same two cartons, told that no parcel shows less than a little more than one of
    their tops does (about 107,000 pixels here): a cut between them would leave two faces each
    too small to be a parcel, and both would be dropped. The region stays whole, one parcel
    over both, rather than none."""
    specs = [dict(size_class="medium", x0_mm=0.0, y_mm=-60.0),
             dict(size_class="medium", x0_mm=MEDIUM_LENGTH_MM, y_mm=60.0)]
    frame, truth = sim_with(*specs).render(View.TOP, 0)
    config = Config()
    found = BeltDetector(replace(config.detect, face=config.cameras[View.TOP].face,
                                 min_area_px=min_area_px)).detect(frame)
    boxes = np.array([t.box_xyxy for t in truth.parcels])
    both = (*boxes[:, :2].min(axis=0), *boxes[:, 2:].max(axis=0))
    assert len(found) == 1
    assert iou(found[0].box_xyxy, both) > 0.95


def test_touching_parcels_whose_step_the_camera_sees_as_a_ramp_are_two():
    # a medium carton beside a small one, off the camera's axis: the top camera sees the taller
    # one's side, so the height step between them is a slope of small depth steps
    x0 = -400.0
    specs = [dict(size_class="medium", x0_mm=x0),
             dict(size_class="small", x0_mm=x0 + (MEDIUM_LENGTH_MM + SMALL_LENGTH_MM) / 2)]
    truth, found, pairs = detect(specs)
    assert len(truth) == len(found) == len(pairs) == 2
    _, found, _ = detect(specs, min_face_mm=0.0)
    assert len(found) == 1


@pytest.mark.parametrize("family, y_mm, apart_mm", [("horizontal", -100.0, 240.0), ("vertical", 150.0, 250.0)])
def test_a_tall_parcels_side_seen_in_perspective_is_in_its_box(family, y_mm, apart_mm):
    """Away from the image's middle, under a real depth camera's noise, the top camera sees the
    side of a tall carton (a medium one on its side or its end) that touches a lower one across
    the belt. Each box is all that is seen of its parcel (the simulator's box of the parcel's
    pixels, within IoU 0.9), the tall one's side included, not its top alone."""
    scenario = load_scenario("realistic/base")
    frame, truth = sim_with(dict(size_class="medium", family=family, x0_mm=-350.0, y_mm=y_mm),
                            dict(size_class="medium", x0_mm=-350.0, y_mm=y_mm - apart_mm),
                            scenario=scenario).render(View.TOP, 0)
    found = BeltDetector(Config().detect).detect(frame)
    assert len(truth.parcels) == len(found) == 2
    for t in truth.parcels:
        assert max(iou(t.box_xyxy, d.box_xyxy) for d in found) >= 0.9


def test_a_lower_cartons_box_holds_nothing_of_the_tall_ones_side_beside_it():
    """From 1.7 m at 640 x 480 (`realistic/far_vga`), a carton 400 mm tall stands 15 mm from one
    250 mm tall, nearer the camera's axis: the camera sees the tall one's side in perspective, a
    strip a few pixels wide along its edge, beside the lower one's top and flooded from it by the
    segmentation. What of it lies over the tall one's footprint, or above the lower one's top, is
    no part of the lower one: its box is its own (IoU at least 0.65 with the truth's; 0.53 with
    that strip in it)."""
    tall, low = (make_parcel(1, c, family="horizontal").half_extents_belt for c in ("medium", "small"))
    y_tall = 250.0
    frame, truth = sim_with(dict(size_class="medium", family="horizontal", x0_mm=-300.0, y_mm=y_tall),
                            dict(size_class="small", family="horizontal", x0_mm=-300.0,
                                 y_mm=y_tall - float(tall[1] + low[1]) - 15.0),
                            scenario=load_scenario("realistic/far_vga")).render(View.TOP, 0)
    found = BeltDetector(Config().detect).detect(frame)
    assert len(truth.parcels) == len(found) == 2
    lower = next(t for t in truth.parcels if t.parcel_id == 2)
    assert max(iou(lower.box_xyxy, d.box_xyxy) for d in found) >= 0.65


@pytest.mark.parametrize("family, y_mm, apart_mm, x0_mm", [("horizontal", -100.0, 240.0, -600.0),
                                                         ("vertical", 150.0, 250.0, 600.0),
                                                         ("horizontal", 100.0, 240.0, -550.0)])
def test_touching_parcels_cut_by_the_images_edge_have_their_sides_in_their_boxes(family, y_mm, apart_mm, x0_mm):
    """The pair above, at the image's edge: both tops are cut by it, and each box is still all
    that is seen of its parcel (within IoU 0.9), the sides of what is seen of its top included."""
    frame, truth = sim_with(dict(size_class="medium", family=family, x0_mm=x0_mm, y_mm=y_mm),
                            dict(size_class="medium", x0_mm=x0_mm, y_mm=y_mm - apart_mm),
                            scenario=load_scenario("realistic/base")).render(View.TOP, 0)
    found = BeltDetector(Config().detect).detect(frame)
    assert len(truth.parcels) == len(found) == 2 and all(d.truncated for d in found)
    for t in truth.parcels:
        assert max(iou(t.box_xyxy, d.box_xyxy) for d in found) >= 0.9


@pytest.mark.parametrize("near, behind", [("small", "medium"), ("medium", "large")])
def test_a_carton_before_a_taller_one_is_whole_in_the_side_view(near, behind):
    """Seen from the side, 500 mm upstream of its axis, under a real depth camera's noise, a
    carton touches a taller one behind it across the belt: the two near faces are parted by
    their distance, and what else that camera sees of the parcels (the near one's top from
    above, their ends at a slant) is theirs. Each box is all that is seen of its parcel (the
    simulator's box of the parcel's pixels, within IoU 0.8)."""
    half_near, half_behind = (float(make_parcel(1, c).half_extents_belt[1]) for c in (near, behind))
    frame, truth = sim_with(dict(size_class=near, x0_mm=-500.0, y_mm=150.0 - half_behind - half_near),
                            dict(size_class=behind, x0_mm=-440.0, y_mm=150.0),
                            scenario=load_scenario("realistic/base")).render(View.SIDE, 0)
    _assert_side_boxes(frame, truth, 0.8)


@pytest.mark.parametrize("near, behind, end_mm", [("medium", "large", -450.0), ("small", "large", -450.0),
                                                 ("small", "medium", -600.0), ("medium", "large", 450.0)])
def test_the_lined_up_ends_of_cartons_side_by_side_are_each_their_own(near, behind, end_mm):
    """Seen from the side, off its axis (`end_mm` along the belt), under a real depth camera's
    noise, a carton touches a taller one behind it across the belt (5 mm apart), their ends
    facing the camera lined up at `end_mm`: the camera sees both ends at a slant as one surface,
    the farther carton's end beside the nearer one's face in the image. Each end goes with its
    own carton: each box is all that is seen of its parcel (within IoU 0.85; given by nearness
    in the image, the farther carton's end went to the nearer one: 0.66 to 0.82)."""
    half_near, half_behind = (make_parcel(1, c).half_extents_belt for c in (near, behind))
    away = 1.0 if end_mm > 0 else -1.0  # the ends the camera sees face it
    frame, truth = sim_with(dict(size_class=near, x0_mm=end_mm + away * float(half_near[0]),
                                 y_mm=145.0 - float(half_behind[1] + half_near[1])),
                            dict(size_class=behind, x0_mm=end_mm + away * float(half_behind[0]), y_mm=150.0),
                            scenario=load_scenario("realistic/base")).render(View.SIDE, 0)
    _assert_side_boxes(frame, truth, 0.85)


def _assert_side_boxes(frame, truth, at_least: float) -> None:
    """The side camera's detector finds the frame's two parcels, each box within IoU `at_least`
    of the truth's box of its pixels."""
    config = Config()
    found = BeltDetector(replace(config.detect, face=config.cameras[View.SIDE].face)).detect(frame)
    assert len(truth.parcels) == len(found) == 2
    for t in truth.parcels:
        assert max(iou(t.box_xyxy, d.box_xyxy) for d in found) >= at_least


@pytest.mark.parametrize("view", list(View))
@pytest.mark.parametrize("family", ["vertical", "horizontal", "z-horizontal"])
@pytest.mark.parametrize("size", ["small", "medium", "large"])
@pytest.mark.parametrize("yaw_deg", [15.0, 60.0])
def test_a_lone_parcel_stays_one_detection(view, family, size, yaw_deg):
    truth, found, pairs = detect([dict(size_class=size, family=family, yaw_deg=yaw_deg, y_mm=50.0)], view)
    assert len(truth) == len(found) == len(pairs) == 1


@pytest.mark.parametrize("y_mm", [-150.0, 0.0, 150.0])
def test_a_side_face_reaches_down_to_the_belt(y_mm):
    """The side camera looks down at the belt: the bottom of a parcel's near face lies below
    min_height_mm, where the parcel is grown down to the belt, and the box reaches it (a mark on
    an upside-down parcel sits there). The box's lower edge is the truth's within two grid cells."""
    truth, found, pairs = detect([dict(size_class="medium", x0_mm=0.0, y_mm=y_mm, yaw_deg=0.0)], View.SIDE)
    assert len(pairs) == 1
    (ti, di), = pairs
    cell_px = grid_scale(make_cameras(Scenario())[View.SIDE], Config().detect)
    assert abs(found[di].box_xyxy[3] - truth[ti].box_xyxy[3]) <= 2 * cell_px


def _off_face(outline: np.ndarray, camera, x0: float, x1: float, y: float, z1: float) -> float:
    """How far (pixels) the outline's corners are from those of the vertical rectangle x0..x1 at
    y, from the belt up to z1, in the image: the largest distance of a corner to its nearest."""
    uv, _ = camera.project(np.array([(x0, y, 0.0), (x1, y, 0.0), (x1, y, z1), (x0, y, z1)]))
    return float(np.linalg.norm(outline[:, None, :] - uv[None, :, :], axis=-1).min(axis=1).max())


@pytest.mark.parametrize("normal_deg", [0.0, 20.0])
def test_a_side_face_is_outlined_along_the_line_its_points_make(normal_deg):
    """A wide face (x -200..200 at y = 100): its points make a clear line on the belt, which
    fixes the plane even where the mean of its normals is pulled 20 degrees off."""
    camera = sim_with().cameras[View.SIDE]
    rng = np.random.default_rng(1)
    face = np.column_stack([rng.uniform(-200, 200, 400), 100 + rng.normal(0, 4, 400), rng.uniform(0, 250, 400)])
    top = np.column_stack([rng.uniform(-200, 200, 300), rng.uniform(100, 400, 300), np.full(300, 250.0)])
    t = np.radians(normal_deg)
    outline = vertical_outline(face, np.array([np.sin(t), -np.cos(t), 0.0]), np.vstack([face, top]), camera, None)
    assert _off_face(outline, camera, -196.0, 196.0, 100.0, 250.0) < 6.0


def test_a_side_face_seen_as_a_narrow_strip_is_turned_by_its_normal():
    """Only a strip 30 mm wide of the face (y = 100) shows between two nearer parcels, and depth
    noise (15 mm) spreads its points further across the face than along it: the line they make
    says nothing, the face's normal (toward the camera, -y) does. The parcel's top (x -200..200)
    gives its extent along the face."""
    camera = sim_with().cameras[View.SIDE]
    rng = np.random.default_rng(2)
    face = np.column_stack([rng.uniform(-15, 15, 300), 100 + rng.normal(0, 15, 300), rng.uniform(0, 250, 300)])
    top = np.column_stack([rng.uniform(-200, 200, 300), rng.uniform(100, 400, 300), np.full(300, 250.0)])
    parcel = np.vstack([face, top])
    outline = vertical_outline(face, np.array([0.0, -1.0, 0.0]), parcel, camera, None)
    assert _off_face(outline, camera, -196.0, 196.0, 100.0, 250.0) < 6.0
    wrong = vertical_outline(face, None, parcel, camera, None)  # no normal: the points' own line
    assert _off_face(wrong, camera, -196.0, 196.0, 100.0, 250.0) > 50.0


def side_detection(box: tuple[int, int, int, int], across_mm: tuple[float, float], with_mask: bool = True) -> Detection:
    """A side camera's detection: its box, and its seen surface from across_mm[0] to [1] across the belt."""
    x0, y0, x1, y1 = box
    return Detection(box_xyxy=box, outline_uv=np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float),
                     confidence=0.9, mask=np.zeros((y1 - y0, x1 - x0), bool) if with_mask else None,
                     extent_mm=((-200.0, across_mm[0], 0.0), (200.0, across_mm[1], 250.0)))


@pytest.mark.parametrize("piece_box, across_mm, joined", [
    ((150, 300, 220, 380), (-160.0, -140.0), True),  # within the face's box, at its distance: a piece of it
    ((150, 300, 220, 380), (-125.0, -115.0), True),  # ... within the 30 mm that parts two surfaces
    ((150, 300, 220, 380), (-320.0, -280.0), False),  # nearer the camera: a parcel in front
    ((150, 300, 220, 380), (-60.0, -40.0), False),  # farther: one seen behind
    ((350, 300, 460, 380), (-160.0, -140.0), False),  # half out of the box: beside it
])
def test_a_piece_of_a_side_face_joins_the_face_it_lies_within(piece_box, across_mm, joined):
    """The side camera sees a carton's face 150 mm across the belt from its centreline (the
    camera at -1300 mm): a detection whose box lies within the face's and whose surface lies at
    the face's distance is a part the segmentation cut off, and its pixels join the face's mask;
    one nearer or farther is a parcel of its own, as is one beside it."""
    whole = side_detection((100, 100, 400, 400), (-170.0, -130.0))
    piece = side_detection(piece_box, across_mm)
    piece.mask[...] = True
    out = pieces_joined([piece, whole], apart_mm=Config().detect.jump_mm)
    assert len(out) == (1 if joined else 2)
    kept = next(d for d in out if d.box_xyxy == whole.box_xyxy)
    assert kept.mask is not None
    assert kept.mask[200:280, 50:120].all() == joined  # the piece's pixels, in the face's box
    assert not kept.mask[:200].any()  # nothing else
