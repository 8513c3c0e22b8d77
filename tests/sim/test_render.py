"""The renderer and its ground truth, checked against hand-computed geometry."""

import numpy as np
import pytest

from conftest import quiet_scenario, sim_with
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import SIZE_CLASSES_MM
from parcelorient.sim.snapshot import write_snapshot
from parcelorient.types import ArrowDirection, ArrowPosition, View

NO_MARK = (ArrowPosition.NONE, ArrowDirection.NONE)


def test_same_seed_same_frames_and_truth():
    a, b = ConveyorSim(quiet_scenario(count_in_view=2)), ConveyorSim(quiet_scenario(count_in_view=2))
    for view in View:
        fa, ta = a.render(view, 40)
        fb, tb = b.render(view, 40)
        assert np.array_equal(fa.color, fb.color) and np.array_equal(fa.depth_mm, fb.depth_mm)
        assert ta.to_dict() == tb.to_dict()


def test_frames_are_timestamped_on_simulated_time():
    sim = sim_with({})
    f, t = sim.render(View.TOP, 45)
    assert f.timestamp_s == t.timestamp_s == pytest.approx(45 / 30)
    assert f.color.shape == (720, 1280, 3) and f.depth_mm.shape == (720, 1280) and f.depth_mm.dtype == np.uint16


def test_depth_of_a_top_face_is_camera_height_minus_parcel_height():
    sim = sim_with({"size_class": "medium"})
    frame, truth = sim.render(View.TOP, 0)
    (p,) = truth.parcels
    u, v = np.mean(p.top_face_uv, axis=0).round().astype(int)
    patch = frame.depth_mm[v - 5:v + 5, u - 5:u + 5].astype(float)
    expected = 1200.0 - SIZE_CLASSES_MM["medium"][2]
    assert np.median(patch) == pytest.approx(expected, abs=6)  # RealSense-like noise at ~1 m: a few mm
    assert 0.5 < patch.std() < 8


def test_parcels_move_downstream_at_belt_speed():
    sim = sim_with({"x0_mm": -300.0})
    _, t0 = sim.render(View.TOP, 0)
    _, t1 = sim.render(View.TOP, 15)
    dx = t1.parcels[0].centre_mm[0] - t0.parcels[0].centre_mm[0]
    assert dx == pytest.approx(1000.0 * 0.5)
    assert t1.parcels[0].box_xyxy[0] > t0.parcels[0].box_xyxy[0]  # moving to the image right


def test_truth_box_holds_the_parcel_pixels():
    sim = sim_with({"colour": "blue"})
    frame, truth = sim.render(View.TOP, 0)
    x0, y0, x1, y1 = truth.parcels[0].box_xyxy
    b, g, r = (frame.color[..., i].astype(int) for i in range(3))
    blue = (b - r > 40)
    ys, xs = np.nonzero(blue)
    assert abs(xs.min() - x0) <= 3 and abs(xs.max() - x1) <= 3 and abs(ys.min() - y0) <= 3 and abs(ys.max() - y1) <= 3


@pytest.mark.parametrize("kwargs,top,side", [
    # upright: marks on the sides, the side camera sees arrows pointing up
    ({"family": "z-horizontal", "yaw_deg": 0.0}, NO_MARK, (ArrowPosition.SIDE, ArrowDirection.UP)),
    ({"family": "z-horizontal", "flip": True}, NO_MARK, (ArrowPosition.SIDE, ArrowDirection.DOWN)),
    # a marked face on top: arrows along the belt plane, seen by the top camera
    ({"family": "vertical", "yaw_deg": 0.0}, (ArrowPosition.TOP, ArrowDirection.DOWN), NO_MARK),
    ({"family": "vertical", "yaw_deg": 180.0}, (ArrowPosition.TOP, ArrowDirection.UP), NO_MARK),
    ({"family": "vertical", "yaw_deg": 90.0}, (ArrowPosition.TOP, ArrowDirection.RIGHT), NO_MARK),
    ({"family": "vertical", "yaw_deg": 270.0}, (ArrowPosition.TOP, ArrowDirection.LEFT), NO_MARK),
    # standing on its end: marked faces to the sides, arrows along the belt
    ({"family": "horizontal", "yaw_deg": 0.0}, NO_MARK, (ArrowPosition.SIDE, ArrowDirection.LEFT)),
    ({"family": "horizontal", "flip": True}, NO_MARK, (ArrowPosition.SIDE, ArrowDirection.RIGHT)),
    ({"family": "z-horizontal", "marks": "none"}, NO_MARK, NO_MARK),
])
def test_arrow_truth_by_pose(kwargs, top, side):
    sim = sim_with(kwargs)
    _, tt = sim.render(View.TOP, 0)
    _, ts = sim.render(View.SIDE, 0)
    assert (tt.parcels[0].arrow_position, tt.parcels[0].arrow_direction) == top
    assert (ts.parcels[0].arrow_position, ts.parcels[0].arrow_direction) == side


def test_rotation_angle_truth_follows_the_convention():
    for yaw, expected in ((0.0, 0.0), (30.0, 30.0), (90.0, 90.0), (135.0, 135.0), (200.0, 20.0), (-10.0, 170.0)):
        _, t = sim_with({"yaw_deg": yaw}).render(View.TOP, 0)
        assert t.parcels[0].rotate_angle_deg == pytest.approx(expected, abs=1e-6)


def test_an_occluded_parcel_has_a_small_visible_fraction():
    sim = sim_with({"x0_mm": 0.0, "y_mm": -200.0, "size_class": "large"},
                   {"x0_mm": 0.0, "y_mm": 200.0, "size_class": "small"})
    _, t = sim.render(View.SIDE, 0)
    frac = {p.parcel_id: p.visible_fraction for p in t.parcels}
    assert frac[1] > 0.95 and frac.get(2, 0.0) < 0.5


def test_snapshot_writes_pictures_and_truth(tmp_path):
    written = write_snapshot(quiet_scenario(), tmp_path, 30)
    names = {p.name for p in written}
    assert {"top.png", "side.png", "top_depth.png", "side_depth.png", "truth.json"} <= names


def test_a_mark_seen_too_far_off_square_on_is_excused_not_asked_for():
    """A marked face turned from the side camera: read by the truth's rule up to about 70 degrees
    off square on (MIN_MARK_COS: at 62 degrees the mark is asked for, at 66 not, the camera being
    above the belt), then no mark is asked for but the mark is still there: its arrows, along the
    belt, point left in the image; turned further, they point mostly towards the camera, which
    looks down on them from 450 mm: down in the image (the excused direction, which a reader may
    read or not)."""
    from parcelorient.sim.truth import MIN_MARK_COS

    assert 0.3 < MIN_MARK_COS < 0.4
    seen = {}
    for yaw in (0.0, 55.0, 62.0, 66.0, 70.0, 76.0):
        _, t = sim_with({"family": "horizontal", "yaw_deg": yaw}).render(View.SIDE, 0)
        seen[yaw] = (t.parcels[0].arrow_position, t.parcels[0].arrow_direction, t.parcels[0].excused_direction)
    for yaw in (0.0, 55.0, 62.0):
        assert seen[yaw] == (ArrowPosition.SIDE, ArrowDirection.LEFT, ArrowDirection.NONE)
    for yaw, excused in ((66.0, ArrowDirection.LEFT), (70.0, ArrowDirection.LEFT), (76.0, ArrowDirection.DOWN)):
        assert seen[yaw] == (*NO_MARK, excused)


def test_a_mark_too_worn_to_be_asked_for_is_excused_where_it_shows():
    """The same mark, square on to the side camera, declared worn (less than printing.LEGIBLE of
    its ink left): no mark is asked for, and its arrows' way is the excused direction."""
    from parcelorient.sim.truth import arrow_truth

    sim = sim_with({"family": "horizontal", "yaw_deg": 0.0})
    ((parcel, centre, look),) = sim.parcels_at(0.0)
    codes = sim.renderer(View.SIDE).render(0, 0.0, [(parcel, centre, look)])[2]
    camera = sim.cameras[View.SIDE]
    asked = arrow_truth(parcel, centre, View.SIDE, camera, codes, 0, look.mark_places)
    worn = arrow_truth(parcel, centre, View.SIDE, camera, codes, 0, {}, look.mark_places)
    assert asked == (ArrowPosition.SIDE, ArrowDirection.LEFT, ArrowDirection.NONE)
    assert worn == (*NO_MARK, ArrowDirection.LEFT)


def test_a_mark_smeared_by_more_than_half_its_side_is_excused_not_asked_for():
    """The mark square on to the side camera, its side in the image worked out by hand (its
    printed side in mm, at its distance from the camera, squared on): asked for while the
    exposure's motion blur is under half of it, excused (its arrows still pointing left) over."""
    from parcelorient.sim.truth import MAX_BLUR_SHARE, arrow_truth, mark_centre

    assert MAX_BLUR_SHARE == 0.5
    sim = sim_with({"family": "horizontal", "yaw_deg": 0.0})
    ((parcel, centre, look),) = sim.parcels_at(0.0)
    codes = sim.renderer(View.SIDE).render(0, 0.0, [(parcel, centre, look)])[2]
    camera = sim.cameras[View.SIDE]
    face = max(look.mark_places, key=lambda f: parcel.face_in_belt(f)[0] @ (camera.centre_mm - centre))
    ((fu, fv, side_frac),) = look.mark_places[face]
    n, _, _, hw, hh = parcel.face_in_belt(face)
    to_camera = camera.centre_mm - mark_centre(parcel, face, centre, (fu, fv))
    distance = float(np.linalg.norm(to_camera))
    side_px = side_frac * 2 * min(hw, hh) * camera.intrinsics.fx / distance * np.sqrt(n @ to_camera / distance)
    assert side_px > 30  # a mark well over the 14 px the truth asks for
    for blur, asked in ((0.0, True), (0.45 * side_px, True), (0.55 * side_px, False), (2 * side_px, False)):
        got = arrow_truth(parcel, centre, View.SIDE, camera, codes, 0, look.mark_places, blur_px=blur)
        assert got == ((ArrowPosition.SIDE, ArrowDirection.LEFT, ArrowDirection.NONE) if asked
                       else (*NO_MARK, ArrowDirection.LEFT)), blur


def test_the_simulators_truth_knows_its_own_motion_blur():
    """A belt at 2.5 m/s filmed at 60 ms smears everything by 150 mm: the truth of the rendered
    frame asks for no mark, and excuses the one it shows."""
    from dataclasses import replace

    quiet = quiet_scenario()
    fast = replace(quiet, belt=replace(quiet.belt, speed_mm_s=2500.0), cameras=replace(quiet.cameras, exposure_ms=60.0))
    for scenario, asked in ((quiet, True), (fast, False)):
        sim = sim_with({"family": "horizontal", "yaw_deg": 0.0}, scenario=scenario)
        (t,) = sim.render(View.SIDE, 0)[1].parcels
        seen = (t.arrow_position, t.arrow_direction, t.excused_direction)
        assert seen == ((ArrowPosition.SIDE, ArrowDirection.LEFT, ArrowDirection.NONE) if asked
                        else (*NO_MARK, ArrowDirection.LEFT))
