"""The belt detector on depth as real cameras give it (issue 15): a grid set in millimetres,
seams between touching cartons of one height, cables over them, holes and noise.

Each scene is the simulator's, with its real-carton and real-depth keys (docs/SIMULATOR.md), and
the truth is its exact geometry."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from conftest import quiet_scenario
from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.config import Config
from parcelorient.detect.belt import BeltDetector
from parcelorient.detect.belt.detection import part_of_a_face
from parcelorient.detect.belt.faces import outline
from parcelorient.detect.belt.grid import belt_grid, grid_scale
from parcelorient.detect.belt.segment import depth_foreground, noise_mm, seams, segmentation_depth, unmeasured_edges
from parcelorient.evaluate.metrics import match
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import SIZE_CLASSES_MM, CartonSpec, DepthSpec, RigSpec, Scenario, load_scenario
from parcelorient.evaluate.parcels import lying_size_mm
from parcelorient.placement import footprint
from parcelorient.sim.scene import Parcel, make_parcel, tilt
from parcelorient.types import Face, View

MEDIUM_WIDTH_MM = 300.0


def top_camera(width: int, height: int, fx: float, height_mm: float) -> CameraModel:
    k = Intrinsics(width, height, fx, fx, width / 2, height / 2)
    return CameraModel.look_at(k, (0.0, 0.0, height_mm), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("camera,scale", [
    (top_camera(1280, 720, 931.0, 1200.0), 4),  # the simulator's D435-like rig: 5.2 mm a cell on the belt
    (top_camera(640, 480, 525.0, 1700.0), 2),  # a VGA camera higher up, as in the real frames: 6.5 mm
    (top_camera(640, 480, 380.0, 3000.0), 1),  # so far away that every pixel is needed
    (top_camera(1920, 1080, 1400.0, 700.0), 8),  # close and fine: at most every 8th pixel
])
def test_the_grid_is_set_in_millimetres_on_the_belt(camera, scale):
    """cell_mm = 5.5 seen from the camera's distance: scale = round(5.5 * fx / distance), 1 to 8."""
    assert grid_scale(camera, Config().detect) == scale


def test_a_fixed_scale_overrides_the_millimetres():
    settings = replace(Config().detect, scale=3)
    assert grid_scale(top_camera(640, 480, 525.0, 1700.0), settings) == 3
    assert grid_scale(None, Config().detect) == 4  # no camera: nothing to turn mm into pixels


def found_in(scenario: Scenario, parcels: list[Parcel], view: View = View.TOP):
    """(truth parcels in frame 0, detections, pairs at IoU >= 0.5) with the default settings."""
    frame, truth = ConveyorSim(scenario, parcels=parcels).render(view, 0)
    config = Config()
    found = BeltDetector(replace(config.detect, face=config.cameras[view].face)).detect(frame)
    judged = [t for t in truth.parcels if t.box_xyxy is not None]
    return judged, found, match([t.box_xyxy for t in judged], [d.box_xyxy for d in found]).pairs


def realistic(**cartons) -> Scenario:
    return replace(quiet_scenario(), cartons=CartonSpec(**cartons))


@pytest.mark.parametrize("across_mm", [-100.0, 0.0, 100.0])
def test_touching_cartons_of_one_height_are_parted_at_the_groove_of_their_rounded_edges(across_mm):
    """Two medium cartons side by side, no gap, square to each other: together one rectangle, so
    their shape cannot tell them apart, and no depth step either; the groove their rounded edges
    (8 mm) make between them does."""
    parcels = [make_parcel(1, "medium", y_mm=across_mm + MEDIUM_WIDTH_MM / 2),
               make_parcel(2, "medium", y_mm=across_mm - MEDIUM_WIDTH_MM / 2)]
    truth, found, pairs = found_in(realistic(edge_mm=8.0), parcels)
    assert len(truth) == 2 and len(found) == 2 and len(pairs) == 2


def test_a_cable_over_a_carton_does_not_cut_it():
    parcels = [replace(make_parcel(1, "medium", yaw_deg=20.0), cable=(10.0, -20.0, 80.0)),
               replace(make_parcel(2, "medium", x0_mm=450.0, yaw_deg=-10.0), cable=(0.0, 0.0, 10.0))]
    truth, found, pairs = found_in(realistic(edge_mm=8.0), parcels)
    assert len(truth) == 2 and len(found) == 2 and len(pairs) == 2


@pytest.mark.parametrize("offset_mm, angle", [(150.0, 30.0), (150.0, 45.0), (-150.0, 45.0), (150.0, 60.0)])
def test_an_open_flap_reaching_over_a_taller_neighbour_is_no_part_of_its_top(offset_mm, angle):
    """A medium carton (400 x 300 x 250) with its flaps open, beside a taller one (400 x 250) and
    150 mm along from it: the flap on its long edge rises over the neighbour's top and passes
    through its height along the whole 400 mm hinge. What the flap shows at that height lies level
    with the neighbour's top but is a slope: the neighbour's top is its own 400 mm long face, not
    one stretched to the flap's end (550 mm), and so is the carton's."""
    rise_mm = 150.0 * np.sin(np.radians(angle))
    parcels = [replace(make_parcel(1, "medium", x0_mm=offset_mm, y_mm=-160.0), flaps_deg=(angle, angle)),
               replace(make_parcel(2, "medium", y_mm=130.0), size_mm=(400.0, 250.0, 250.0 + rise_mm / 2))]
    frame, _ = ConveyorSim(realistic(edge_mm=8.0), parcels=parcels).render(View.TOP, 0)
    config = Config()
    found = BeltDetector(replace(config.detect, face=config.cameras[View.TOP].face)).detect(frame)
    sizes = sorted((size for d in found if (size := footprint(frame.camera, d)[0]) is not None), key=lambda s: s[2])
    assert len(sizes) == 2
    for (length, _, height), want in zip(sizes, (250.0, 250.0 + rise_mm / 2), strict=True):
        assert height == pytest.approx(want, abs=5.0)
        assert length == pytest.approx(400.0, abs=40.0)


@pytest.mark.parametrize("angle", [30.0, 60.0, 90.0])
@pytest.mark.parametrize("yaw", [0.0, 20.0, 90.0])
def test_an_open_flap_parted_from_its_carton_is_no_parcel(angle, yaw):
    """A medium carton (400 x 300 x 250) alone, its two outer flaps open (30 degrees from flat
    out, to standing up). Where a flap is parted from the top at its hinge, it is a region of its
    own that lies on a slope of 30 degrees or more with nothing level: no top face, so no parcel.
    The one detection is the carton's top, 400 x 300 mm."""
    parcels = [replace(make_parcel(1, "medium", yaw_deg=yaw), flaps_deg=(angle, angle))]
    frame, truth = ConveyorSim(realistic(edge_mm=8.0), parcels=parcels).render(View.TOP, 0)
    config = Config()
    found = BeltDetector(replace(config.detect, face=config.cameras[View.TOP].face)).detect(frame)
    assert len(found) == 1
    assert len(match([t.box_xyxy for t in truth.parcels], [d.box_xyxy for d in found]).pairs) == 1
    size = footprint(frame.camera, found[0])[0]
    assert size is not None
    assert size[0] == pytest.approx(400.0, abs=20.0) and size[1] == pytest.approx(300.0, abs=20.0)


@pytest.mark.parametrize("size, angle, yaw, y_mm", [
    ("medium", 30.0, 90.0, -150.0), ("medium", 45.0, 90.0, 0.0), ("medium", 75.0, 90.0, 150.0),
    ("medium", 60.0, 0.0, 150.0), ("small", 20.0, 0.0, 150.0), ("small", 45.0, 90.0, -150.0),
])
def test_the_side_camera_takes_an_open_flap_above_its_carton_for_no_parcel(size, angle, yaw, y_mm):
    """A carton alone, its two outer flaps open, seen by the side camera: a flap parted from the
    carton's face at its hinge is a region above the carton's highest points that leans towards
    or away from the camera (hinged along the belt, opened less than 76 degrees) or, hinged
    across it, is seen end on; a parcel's faces stand upright. One detection: the carton."""
    parcels = [replace(make_parcel(1, size, yaw_deg=yaw, y_mm=y_mm), flaps_deg=(angle, angle))]
    truth, found, pairs = found_in(realistic(edge_mm=8.0), parcels, View.SIDE)
    assert len(truth) == 1 and len(found) == 1 and len(pairs) == 1


@pytest.mark.parametrize("angle", [20.0, 24.0])
@pytest.mark.parametrize("yaw", [0.0, 20.0, 90.0])
@pytest.mark.parametrize("depth", [DepthSpec(), DepthSpec(noise=1.5, flying_pixels=0.3)])
def test_a_flap_open_a_little_way_parted_from_its_carton_is_no_parcel(angle, yaw, depth):
    """The same carton, its flaps open only 20 to 24 degrees from flat out: a flap parted from the
    top at its hinge now rises too gently to be all slope (faces.MAX_TILT is 24 degrees), and
    half of it may lie level to the noise. It rises from the carton's top edge, away from it
    (flaps.drop_open_flaps): no parcel, and no part of the carton's box either."""
    parcels = [replace(make_parcel(1, "medium", yaw_deg=yaw), flaps_deg=(angle, angle))]
    scenario = replace(realistic(edge_mm=8.0), depth=depth)
    frame, truth = ConveyorSim(scenario, parcels=parcels).render(View.TOP, 0)
    config = Config()
    found = BeltDetector(replace(config.detect, face=config.cameras[View.TOP].face)).detect(frame)
    assert len(found) == 1
    assert len(match([t.box_xyxy for t in truth.parcels], [d.box_xyxy for d in found], min_iou=0.7).pairs) == 1
    size = footprint(frame.camera, found[0])[0]
    assert size is not None
    assert size[0] == pytest.approx(400.0, abs=20.0) and size[1] == pytest.approx(300.0, abs=20.0)


@pytest.mark.parametrize("depth", [DepthSpec(holes=0.1), DepthSpec(flying_pixels=0.4),
                                   DepthSpec(noise=3.0, speckle=1.0)])
def test_holes_flying_pixels_and_noise_do_not_split_a_carton(depth):
    """Noise three times a D435's gives no seam where there is none: noise gives specks, and
    a seam is a line."""
    parcels = [make_parcel(1, "medium", yaw_deg=30.0), make_parcel(2, "small", x0_mm=-450.0, yaw_deg=60.0)]
    truth, found, pairs = found_in(replace(realistic(edge_mm=8.0), depth=depth), parcels)
    assert len(truth) == 2 and len(found) == 2 and len(pairs) == 2


def test_a_hole_between_two_surfaces_parts_them_and_a_hole_within_one_does_not():
    """The band a stereo camera leaves beside a near surface (its rim: 1000 and 1200 mm) keeps
    the two apart; a hole inside one surface (its rim all 1000 mm) is filled and seeds with it."""
    raw = np.full((20, 30), 1000.0, np.float32)
    raw[:, 20:] = 1200.0
    raw[:, 17:20] = 0.0  # the band, beside the step
    raw[8:11, 5:8] = 0.0  # a hole within the near surface
    parts = unmeasured_edges(raw, jump_mm=30.0)
    assert parts[:, 17:20].all()
    assert not parts[8:11, 5:8].any()
    assert np.count_nonzero(parts) == 20 * 3


@pytest.mark.parametrize("noise_mm,groove_mm", [(2.0, 10.0), (4.0, 20.0)])
def test_a_seam_is_a_long_valley_and_noise_is_none(noise_mm, groove_mm):
    """A flat top at 1000 mm with white noise (2 mm RMS: a D435 at 1.2 m; 4 mm: a VGA camera
    at 1.7 m), every pixel a grid cell of 4 mm, depth in whole mm: a groove a pixel wide and five
    times the noise deep, 60 cells (240 mm) long, is a seam along its whole length; a dent as
    deep but 5 cells (20 mm) long is none, and the noise marks no pixel at all."""
    rng = np.random.default_rng(7)
    depth = np.round(1000.0 + rng.normal(0.0, noise_mm, (80, 120))).astype(np.float32)
    depth[10:70, 40] += groove_mm  # the groove
    depth[30:35, 90] += groove_mm  # the dent
    found = seams(depth, np.ones(depth.shape, bool), cell_mm=4.0)
    assert found[10:70, 40].all()
    assert not found[:, 80:].any()
    assert not found[:, :36].any()


@pytest.mark.parametrize("tilt_deg,axis_deg", [(0.0, 0.0), (5.0, 30.0), (10.0, 0.0), (10.0, 90.0)])
def test_a_tilted_top_is_one_face_and_the_carton_is_measured_in_its_plane(tilt_deg, axis_deg):
    """A medium carton (400 x 300 x 250 mm) turned by up to 10 degrees about a horizontal axis,
    resting on its lowest corner: its top is one face (not a ramp of levels), and its size comes
    out as the carton's own within 6 mm, not its top's height above the belt (at 10 degrees
    about x, the top's middle stands 0.98 * 250 + 150 * sin 10 = 272 mm high)."""
    carton = make_parcel(1, "medium", yaw_deg=20.0)
    carton = replace(carton, rotation=tilt(axis_deg, tilt_deg) @ carton.rotation)
    frame, truth = ConveyorSim(quiet_scenario(), parcels=[carton]).render(View.TOP, 0)
    found = BeltDetector(Config().detect).detect(frame)
    assert len(found) == 1
    size, _ = footprint(frame.camera, found[0])
    assert size is not None
    assert np.allclose(size, lying_size_mm(truth.parcels[0]), atol=6.0)


@pytest.mark.parametrize("size", ["small", "medium"])
@pytest.mark.parametrize("yaw_deg", [0.0, 90.0])
@pytest.mark.parametrize("x_mm", [0.0, 200.0])
def test_a_camera_looking_down_at_a_slant_measures_the_top_not_the_sides_below_its_edges(size, yaw_deg, x_mm):
    """A camera 0.9 m beside the belt and 1 m above it, aimed at the belt's middle, looks down
    at 48 degrees (the real frames of rgbd-pcl at 46): it sees a carton's top and, below the
    top's near edges, its sides, whose cells next to the edge share the top's smoothed slope.
    Their heights do not: they fall away below the top by more than its own noise, so its top
    face, and the size measured from it, end at the top's edges (within 6 mm; the sides reach
    7 to 11 mm further)."""
    rig = RigSpec(side_distance_mm=900.0, side_height_mm=1000.0, side_target_height_mm=0.0)
    carton = make_parcel(1, size, "horizontal", yaw_deg=yaw_deg, x0_mm=x_mm)
    frame, truth = ConveyorSim(replace(quiet_scenario(), cameras=rig), parcels=[carton]).render(View.SIDE, 0)
    found = BeltDetector(replace(Config().detect, face=Face.HORIZONTAL)).detect(frame)
    assert len(found) == 1 and not found[0].truncated
    measured, _ = footprint(frame.camera, found[0])
    assert measured is not None
    assert np.allclose(measured[:2], lying_size_mm(truth.parcels[0])[:2], atol=6.0)


@pytest.mark.parametrize("near, far", [("small", "large"), ("small", "medium"), ("medium", "large")])
@pytest.mark.parametrize("gap_mm", [0.0, 5.0])
@pytest.mark.parametrize("x_mm", [0.0, 300.0])
@pytest.mark.parametrize("depth", [DepthSpec(), DepthSpec(noise=1.5, flying_pixels=0.3)])
def test_the_side_camera_parts_a_carton_from_a_taller_one_behind_it(near, far, gap_mm, x_mm, depth):
    """Two cartons one behind the other across the belt, touching or 5 mm apart, the farther one
    taller: the side camera sees the farther one's face above the nearer one's top, joined to the
    nearer one's face by that top, seen at a slant, with no step in depth. Their faces lie at two
    distances across the belt (detector.facing), as tops of two heights do from above: each is
    found, with its own box."""
    y_near = -150.0
    y_far = y_near + SIZE_CLASSES_MM[near][1] / 2 + gap_mm + SIZE_CLASSES_MM[far][1] / 2
    parcels = [make_parcel(1, near, y_mm=y_near, x0_mm=x_mm), make_parcel(2, far, y_mm=y_far, x0_mm=x_mm)]
    scenario = replace(realistic(edge_mm=8.0), depth=depth)
    frame, truth = ConveyorSim(scenario, parcels=parcels).render(View.SIDE, 0)
    config = Config()
    found = BeltDetector(replace(config.detect, face=config.cameras[View.SIDE].face)).detect(frame)
    assert len(truth.parcels) == 2 and len(found) == 2
    assert len(match([t.box_xyxy for t in truth.parcels], [d.box_xyxy for d in found], min_iou=0.7).pairs) == 2


@pytest.mark.parametrize("x_mm", [-1000.0, -950.0, -900.0, -850.0])
@pytest.mark.parametrize("gap_mm", [0.0, 5.0, 20.0])
def test_the_side_camera_parts_a_carton_whose_end_it_sees_from_one_behind_it(x_mm, gap_mm):
    """Two small cartons side by side across the belt, square to it, touching or up to 20 mm
    apart, the nearer one lying flat (120 mm high), the farther one standing on its end (250 mm),
    0.85 to 1 m upstream of the side camera, at the image's left edge: the nearer one's end and
    top, seen at a slant, run from its near face back to the farther one's face, with no step in
    depth, and of its near face, the one the camera would see squarely, the image's edge leaves
    little or nothing. Nothing of a parcel lies nearer the camera than the face it shows squarely:
    what does is another's. Under the realistic suite's depth error each is found, with its box."""
    near = make_parcel(2, "small", "z-horizontal", yaw_deg=90.0, y_mm=50.0, x0_mm=x_mm)
    far = make_parcel(1, "small", "horizontal", yaw_deg=90.0, x0_mm=x_mm)
    far = replace(far, y_mm=50.0 + SIZE_CLASSES_MM["small"][0] / 2 + gap_mm + SIZE_CLASSES_MM["small"][2] / 2)
    scenario = replace(realistic(edge_mm=8.0), depth=load_scenario("realistic/base").depth)
    frame, truth = ConveyorSim(scenario, parcels=[far, near]).render(View.SIDE, 0)
    config = Config()
    found = BeltDetector(replace(config.detect, face=config.cameras[View.SIDE].face)).detect(frame)
    assert len(truth.parcels) == 2 and len(found) == 2
    assert len(match([t.box_xyxy for t in truth.parcels], [d.box_xyxy for d in found], min_iou=0.7).pairs) == 2


@pytest.mark.parametrize("noise", [2.5, 3.0, 3.5])
@pytest.mark.parametrize("tilt_deg", [0.0, 5.0, 10.0])
def test_the_side_camera_judges_a_farther_cartons_face_by_its_own_noise(noise, tilt_deg):
    """Two medium cartons apart along the belt, one 200 mm towards the side camera, one 250 mm
    beyond the centreline (1.1 and 1.55 m from the camera), under the realistic suite's depth
    error with its noise raised: the farther face's noise is twice the nearer one's (it grows
    with the square of the distance), and judged by the nearer one's, its noise made tangles of
    'seams' that cut the face into pieces. Each face is judged by its own noise: two
    detections, each on its carton."""
    depth = replace(load_scenario("realistic/base").depth, noise=noise)
    far = make_parcel(2, "medium", y_mm=250.0, x0_mm=350.0)
    parcels = [make_parcel(1, "medium", y_mm=-200.0, x0_mm=-300.0),
               replace(far, rotation=tilt(0.0, tilt_deg) @ far.rotation)]
    frame, truth = ConveyorSim(replace(realistic(edge_mm=8.0), depth=depth), parcels=parcels).render(View.SIDE, 0)
    config = Config()
    found = BeltDetector(replace(config.detect, face=config.cameras[View.SIDE].face)).detect(frame)
    assert len(truth.parcels) == 2 and len(found) == 2
    assert len(match([t.box_xyxy for t in truth.parcels], [d.box_xyxy for d in found], min_iou=0.7).pairs) == 2


@pytest.mark.parametrize("size", ["medium", "large"])
@pytest.mark.parametrize("family", ["z-horizontal", "vertical", "horizontal"])
@pytest.mark.parametrize("yaw_deg", [20.0, 160.0])
@pytest.mark.parametrize("y_mm", [0.0, 200.0])
def test_a_face_the_side_camera_sees_turned_is_one_face(size, family, yaw_deg, y_mm):
    """A lone carton turned 20 degrees on the belt: its face spreads over 70 to 200 mm of distance
    from the side camera, and noise gives that spread peaks a jump apart. They are no two faces
    one behind another (touching._parted: nothing but the nearer one's top, seen at a slant, lies
    between those): one detection, on the carton."""
    frame, truth = ConveyorSim(realistic(edge_mm=8.0), parcels=[
        make_parcel(1, size, family, yaw_deg=yaw_deg, y_mm=y_mm)]).render(View.SIDE, 0)
    config = Config()
    found = BeltDetector(replace(config.detect, face=config.cameras[View.SIDE].face)).detect(frame)
    assert len(found) == 1
    assert len(match([t.box_xyxy for t in truth.parcels], [d.box_xyxy for d in found]).pairs) == 1


@pytest.mark.parametrize("tilt_deg", [-12.0, -10.0, 10.0])
@pytest.mark.parametrize("gap_mm", [0.0, 5.0])
def test_a_tilted_carton_beside_one_of_its_height_is_no_flap(tilt_deg, gap_mm):
    """Two medium cartons side by side across the belt, one of them tilted by 10 to 12 degrees
    about the belt's axis (rising away from the other, or towards it): a plane rising from beside
    a top of about its own height, but gentler than a flap (flaps.FLAP_TILT, 14 degrees) and
    standing on the belt. Both are found, each with its own box."""
    upright = make_parcel(1, "medium", y_mm=MEDIUM_WIDTH_MM / 2 + gap_mm / 2)
    tilted = make_parcel(2, "medium", y_mm=-MEDIUM_WIDTH_MM / 2 - gap_mm / 2 - 10.0)
    tilted = replace(tilted, rotation=tilt(0.0, tilt_deg) @ tilted.rotation)
    truth, found, pairs = found_in(realistic(edge_mm=8.0), [upright, tilted])
    assert len(truth) == 2 and len(found) == 2 and len(pairs) == 2


@pytest.mark.parametrize("seed", range(5))
def test_a_seam_that_fades_is_carried_on_along_its_line(seed):
    """A seam 10 mm deep for 30 cells (120 mm) that fades to 6 mm (3 times the noise: too
    shallow to stand out as a line of its own) for 30 more, as where a tilted top lifts one side:
    it is carried on along its line for 40 mm (SEAM_MM, 10 cells) into the faint part, and
    nothing is marked away from it."""
    rng = np.random.default_rng(seed)
    depth = np.round(1000.0 + rng.normal(0.0, 2.0, (60, 120))).astype(np.float32)
    depth[30, 10:40] += 10.0
    depth[30, 40:70] += 6.0
    found = seams(depth, np.ones(depth.shape, bool), cell_mm=4.0)
    assert found[30, 10:50].all()
    assert not found[:, 75:].any()
    assert not found[:25].any() and not found[36:].any()


@pytest.mark.parametrize("noise", [1.0, 2.0, 4.0, 8.0])
def test_the_noise_is_measured_through_whole_millimetres_slopes_and_edges(noise):
    """White noise of a known RMS on a sloping surface with a 200 mm step in it, in whole mm as
    a depth camera gives it: the noise comes out within 10% (the median absolute deviation it
    replaced rounded 2 mm to 1.48 and 1 mm to 0 or 1.48)."""
    rng = np.random.default_rng(3)
    rows, cols = np.mgrid[0:120, 0:160]
    depth = np.round(1000.0 + 0.8 * cols + 0.3 * rows + rng.normal(0.0, noise, rows.shape)).astype(np.float32)
    depth[:, 80:] += 200.0
    assert noise_mm(depth, np.ones(depth.shape, bool)) == pytest.approx(noise, rel=0.1)


@pytest.mark.parametrize("rows, cols", [(10, 40), (40, 10), (25, 25)])
def test_an_outline_covers_the_cells_of_its_face_whatever_its_shape(rows, cols):
    """A face of rows x cols grid pixels, each standing for a 4 x 4 pixel cell: its outline is
    the rectangle of those cells (4 rows and 4 cols per grid pixel), its long and its short
    side alike (pushing the hull out along the rays from its middle grew a long face's short
    sides by less than half a cell)."""
    grid = belt_grid(None, (720, 1280), replace(Config().detect, scale=4))
    face = np.zeros((60, 80), bool)
    face[5:5 + rows, 7:7 + cols] = True
    found = outline(face, (3, 2), grid, grid.scale)
    assert found is not None
    (_, (w, h), _) = cv2.minAreaRect(found[0].astype(np.float32))
    assert sorted((w, h)) == pytest.approx(sorted((4.0 * cols, 4.0 * rows)), abs=1e-3)
    x0, y0 = found[0].min(axis=0)
    assert (x0, y0) == pytest.approx((grid.u[3 + 7] - 2.0, grid.v[2 + 5] - 2.0))


@pytest.mark.parametrize("x0_mm", [400.0, 450.0])
def test_a_carton_cut_by_the_image_edge_is_never_whole_and_a_sliver_is_no_face(x0_mm):
    """A small carton on a medium one, its top 370 mm up running out of the image by 5 to 55 mm:
    truncated, though its depth stops two cells short of the image's edge (the face once counted
    as cut only within one); a top face narrower than any parcel's (min_face_mm) is a part of one."""
    stack = [make_parcel(1, "medium", yaw_deg=10.0, x0_mm=x0_mm, y_mm=-30.0),
             replace(make_parcel(2, "small", yaw_deg=18.0, x0_mm=x0_mm + 50.0, y_mm=-10.0), base_mm=250.0)]
    frame, _ = ConveyorSim(quiet_scenario(), parcels=stack).render(View.TOP, 0)
    found = BeltDetector(Config().detect).detect(frame)
    assert [d.truncated for d in found if (d.face_height_mm or 0) > 300] == [True]
    frame, _ = ConveyorSim(quiet_scenario(), parcels=[make_parcel(1, "small")]).render(View.TOP, 0)
    (whole,) = BeltDetector(Config().detect).detect(frame)
    assert not part_of_a_face(whole, frame.camera, 80.0).truncated
    assert part_of_a_face(whole, frame.camera, 200.0).truncated  # its 180 mm side is narrower than that


@pytest.mark.parametrize("seed", range(3))
def test_noise_read_as_the_farthest_depth_of_each_cell_makes_no_seam(seed):
    """A flat top 1.1 m away with 3 mm RMS noise, read as the detector reads it for seams (the
    farthest depth of each 4 x 4 pixel cell, whose noise has a long tail): no seam on it (under
    1% of its pixels; clusters of deep pixels once joined into 'lines' across a fifth of the
    top and cut it into pieces), while a 10 mm groove across it still is one along its length."""
    rng = np.random.default_rng(seed)
    depth = np.round(1100.0 + rng.normal(0.0, 3.0, (480, 640))).astype(np.uint16)
    depth[:, 300:304] += 10
    farthest = cv2.dilate(depth, np.ones((4, 4), np.uint8))[2::4, 2::4].astype(np.float32)
    found = seams(farthest, np.ones(farthest.shape, bool), cell_mm=4.7)
    assert found[5:-5, 75].mean() > 0.95
    assert found[:, :70].mean() < 0.01 and found[:, 82:].mean() < 0.01


@pytest.mark.parametrize("seed", range(3))
def test_a_top_noisier_than_the_others_is_judged_by_its_own_noise(seed):
    """Two tops 1.1 m away, read as the detector reads them for seams: one with 1 mm RMS noise,
    one beside it with 4 mm (a white carton's speckle), so that the threshold both set lets the
    noisy one's noise through: without the tops told apart it marks over a tenth of that top,
    in tangles that cut it. Told apart (`tops`), each is judged by its own noise as well: under
    2% of the noisy top is seam, and a 10 mm groove on the quiet top and a 25 mm one on the noisy
    top (six times its noise) are seams along their lengths."""
    rng = np.random.default_rng(seed)
    depth = np.round(1100.0 + rng.normal(0.0, 1.0, (480, 640)))
    depth[:, 320:] = np.round(1100.0 + rng.normal(0.0, 4.0, (480, 320)))
    depth[:, 140:144] += 10
    depth[:, 480:484] += 25
    farthest = cv2.dilate(depth.astype(np.uint16), np.ones((4, 4), np.uint8))[2::4, 2::4].astype(np.float32)
    tops = np.ones(farthest.shape, np.intp)
    tops[:, 80:] = 2
    noisy = np.s_[:, 82:115], np.s_[:, 126:]
    everywhere = seams(farthest, np.ones(farthest.shape, bool), cell_mm=4.7)
    assert np.r_[everywhere[noisy[0]].ravel(), everywhere[noisy[1]].ravel()].mean() > 0.1
    found = seams(farthest, np.ones(farthest.shape, bool), cell_mm=4.7, tops=tops)
    assert found[5:-5, 35].mean() > 0.95 and found[5:-5, 120].mean() > 0.95
    assert found[:, :30].mean() < 0.01
    assert np.r_[found[noisy[0]].ravel(), found[noisy[1]].ravel()].mean() < 0.02


def test_no_seam_spreads_over_the_tops_of_the_realistic_base():
    """Well inside the whole tops of `realistic/base` (a RealSense-like depth: noise, speckle,
    holes) there is no seam. Faint continuations once grew through every pixel noise made
    'half as deep' (up to two thirds of a top's) and marked 5% of the tops, 41% of one; now
    under 3% on average and under 30% anywhere."""
    scenario = load_scenario("realistic/base")
    sim, settings = ConveyorSim(scenario), Config().detect
    shares = []
    for i in range(0, 200, 10):
        frame, truth = sim.render(View.TOP, i)
        grid = belt_grid(frame.camera, frame.color.shape[:2], settings)
        raw = grid.sample(frame.depth_mm).astype(np.float32)
        depth = segmentation_depth(raw)
        fg = depth_foreground(depth, frame.camera.centre_mm.astype(np.float32) + depth[..., None] * grid.rays,
                              settings) & grid.inside
        if not fg.any():
            continue
        farthest = grid.sample(cv2.dilate(frame.depth_mm, np.ones((grid.scale, grid.scale), np.uint8)))
        found = seams(farthest.astype(np.float32), fg, grid.cell_mm(float(np.median(raw[fg]))))
        for t in truth.parcels:
            if t.visible_fraction < 0.9:
                continue
            top = np.zeros(frame.color.shape[:2], np.uint8)
            cv2.fillPoly(top, [np.int32(t.top_face_uv)], 1)
            inside = grid.sample(cv2.erode(top, np.ones((25, 25), np.uint8))) > 0
            if inside.sum() > 50:
                shares.append(found[inside].mean())
    assert len(shares) >= 20
    assert np.mean(shares) < 0.03 and np.max(shares) < 0.3
