"""Per-parcel records: the fusion rules on hand-made sightings, and a whole passage on the simulator."""

from __future__ import annotations

import numpy as np
import pytest

from parcelorient.config import Config
from parcelorient.evaluate.parcels import lying_size_mm
from parcelorient.line.fuse import fuse, fuse_angle
from parcelorient.line.angle_type import AngleTypes
from parcelorient.observe import CameraStage
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import load_scenario
from parcelorient.sim.scene import make_parcel
from parcelorient.sim.truth import true_orientation
from parcelorient.line.sightings import FinishedTrack, Sighting
from parcelorient.line.track import Tracker
from parcelorient.types import (NO_ARROW, ArrowDirection, ArrowPosition, ArrowReading, BeltDirection,
                                BeltPlacement, OrientationType, ParcelObservation, UpDirection, View)

PLACE = BeltPlacement((0.0, 0.0, 250.0), (-200.0, -150.0, 245.0), (200.0, 150.0, 255.0), (400.0, 300.0, 250.0))


def sighting(view: View, i: int, *, angle=30.0, arrow=NO_ARROW, usable=True, coverage=None) -> Sighting:
    o = ParcelObservation(1, (0, 0, 10, 10), 0.9, angle if view is View.TOP else None, arrow,
                          belt=PLACE, truncated=not usable)
    return Sighting(view, i, i / 30.0, o, usable, coverage)


def arrow(view: View, direction: ArrowDirection, up: BeltDirection) -> ArrowReading:
    return ArrowReading(ArrowPosition.TOP if view is View.TOP else ArrowPosition.SIDE, direction, 0.8, 90.0, (5.0, 5.0),
                        up)


def track(sightings, side_y=-1300.0) -> FinishedTrack:
    return FinishedTrack(7, tuple(sightings), {View.SIDE: (0.0, side_y, 450.0)}, "left the views")


def test_angles_fuse_on_the_face_symmetry_and_outliers_are_left_out():
    readings = [179.0, 1.0, 0.5, 179.5, 60.0]  # around 0 = 180; one stray reading
    angle, spread, reason = fuse_angle([sighting(View.TOP, i, angle=a) for i, a in enumerate(readings)], square=False)
    assert reason == "" and min(angle, 180.0 - angle) < 0.5 and spread < 1.0


@pytest.mark.parametrize("readings, expected", [([120.0, 121.0, 119.5, 120.5, 120.0, 30.0], [120.0]),
                                                ([30.0, 120.0, 30.5, 120.5, 29.5, 119.5], [30.0, 120.0])])
def test_a_near_square_top_keeps_its_long_edge_where_the_camera_tells_it(readings, expected):
    """A top face square to within 8% (410 x 390 mm) whose readings agree on one long edge (5 in
    6 at 120 degrees) gets that edge's angle, not the same modulo 90 (30); readings that keep
    swapping its two edges tell it modulo 90 only."""
    angle, _, reason = fuse_angle([sighting(View.TOP, i, angle=a) for i, a in enumerate(readings)], square=True)
    assert reason == "" and min(abs((angle - e + 90.0) % 180.0 - 90.0) for e in expected) < 1.0


def test_a_mark_on_top_makes_a_vertical_record_whose_up_side_points_along_the_belt():
    s = [sighting(View.TOP, i, arrow=arrow(View.TOP, ArrowDirection.LEFT, BeltDirection.UPSTREAM)) for i in range(6)]
    s += [sighting(View.SIDE, i) for i in range(6)]
    r = fuse(track(s), AngleTypes())
    assert r.orientation_type is OrientationType.VERTICAL_LEFT and r.arrow_position is ArrowPosition.TOP
    assert r.up is UpDirection.UPSTREAM and r.upright is False
    assert r.size_mm == (400.0, 300.0, 250.0) and r.unknown_reason == ""


@pytest.mark.parametrize("side_y, belt, expected", [(-1300.0, BeltDirection.RIGHT, UpDirection.TOWARD_SIDE_CAMERA),
                                                     (1300.0, BeltDirection.RIGHT, UpDirection.AWAY_FROM_SIDE_CAMERA),
                                                     (-1300.0, BeltDirection.LEFT, UpDirection.AWAY_FROM_SIDE_CAMERA)])
def test_across_the_belt_is_told_relative_to_the_side_camera(side_y, belt, expected):
    s = [sighting(View.TOP, i, arrow=arrow(View.TOP, ArrowDirection.DOWN, belt)) for i in range(4)]
    assert fuse(track(s, side_y), AngleTypes()).up is expected


def test_a_side_mark_read_in_part_of_the_passage_is_seen():
    """Marks on side faces come into legible view for part of the passage: 3 of 8 is enough."""
    s = [sighting(View.TOP, i) for i in range(8)]
    s += [sighting(View.SIDE, i, arrow=arrow(View.SIDE, ArrowDirection.UP, BeltDirection.UP) if i < 3 else NO_ARROW)
          for i in range(8)]
    r = fuse(track(s), AngleTypes())
    assert r.orientation_type is OrientationType.Z_HORIZONTAL_UP and r.upright is True
    assert (r.arrow_views, r.arrow_agreed) == (8, 3)  # the side camera's 8 views decided, 3 of them read it


def test_the_record_says_how_many_views_read_its_mark():
    s = [sighting(View.TOP, i, arrow=arrow(View.TOP, ArrowDirection.RIGHT if i else ArrowDirection.LEFT,
                                           BeltDirection.DOWNSTREAM)) for i in range(9)]
    s += [sighting(View.TOP, 9)]  # one view read no mark
    r = fuse(track(s), AngleTypes())
    assert r.arrow_direction is ArrowDirection.RIGHT and (r.arrow_views, r.arrow_agreed) == (10, 8)


def test_no_mark_seen_by_cameras_that_saw_the_parcel_well_is_none_not_unknown():
    s = [sighting(v, i) for v in View for i in range(8)]
    r = fuse(track(s), AngleTypes())
    assert r.orientation_type is OrientationType.NONE and r.up is UpDirection.UNKNOWN and r.upright is None
    assert r.unknown_reason == "up: no mark seen" and (r.arrow_views, r.arrow_agreed) == (16, 16)


def test_no_mark_seen_on_a_parcel_mostly_hidden_from_the_side_says_nothing():
    """Side views of a tenth of the parcel (behind a nearer one) that find no mark do not make it
    None: the side camera cannot tell. Views of 40% of it (most of its near face: Sighting.coverage
    reads about 0.6 for a parcel seen whole) do; and a mark found in a hidden view counts."""
    top = [sighting(View.TOP, i) for i in range(8)]
    hidden = fuse(track(top + [sighting(View.SIDE, i, coverage=0.1) for i in range(8)]), AngleTypes())
    assert hidden.orientation_type is OrientationType.UNKNOWN
    assert "the side camera saw the parcel whole 0 times" in hidden.unknown_reason
    seen = fuse(track(top + [sighting(View.SIDE, i, coverage=0.4) for i in range(8)]), AngleTypes())
    assert seen.orientation_type is OrientationType.NONE
    marked = [sighting(View.SIDE, i, coverage=0.1, arrow=arrow(View.SIDE, ArrowDirection.LEFT, BeltDirection.UPSTREAM))
              for i in range(3)]
    assert fuse(track(top + marked), AngleTypes()).orientation_type is OrientationType.HORIZONTAL_LEFT


@pytest.mark.parametrize("sightings, reason", [
    ([sighting(View.TOP, i, usable=False) for i in range(8)], "the top camera saw the parcel whole 0 times"),
    ([sighting(View.TOP, i, arrow=arrow(View.TOP, d, up))
      for i, (d, up) in enumerate([(ArrowDirection.LEFT, BeltDirection.UPSTREAM),
                                   (ArrowDirection.RIGHT, BeltDirection.DOWNSTREAM)] * 3)], "arrow readings disagree"),
    ([sighting(View.TOP, i) for i in range(8)] + [sighting(View.SIDE, 0)],
     "the side camera saw the parcel whole 1 time"),
])
def test_not_enough_evidence_gives_unknown_with_the_reason(sightings, reason):
    r = fuse(track(sightings), AngleTypes())
    assert r.orientation_type is OrientationType.UNKNOWN and r.up is UpDirection.UNKNOWN
    assert reason in r.unknown_reason


def test_an_angle_never_measured_on_the_whole_face_is_unknown():
    r = fuse(track([sighting(View.TOP, i, usable=False) for i in range(5)]), AngleTypes())
    assert r.rotate_angle_deg is None and "angle: the top camera never saw the whole top face" in r.unknown_reason


@pytest.mark.parametrize("family, flip, yaw", [("vertical", False, 25.0), ("z-horizontal", True, 160.0),
                                               ("horizontal", False, 10.0)])
def test_a_parcel_crossing_both_views_gives_one_record_that_matches_the_truth(family, flip, yaw):
    scenario = load_scenario("default")
    parcel = make_parcel(1, "small", family, flip, yaw, x0_mm=-1200.0, y_mm=40.0)
    sim = ConveyorSim(scenario, [parcel])
    config = Config()
    stages = {v: CameraStage.from_config(config, config.cameras[v]) for v in View}
    tracker = Tracker(config.tracking)
    finished, truths = [], {v: [] for v in View}
    for i in range(0, 75):
        for v in View:
            frame, truth = sim.render(v, i)
            truths[v] += [t for t in truth.parcels if t.visible_fraction > 0.9]
            finished += tracker.update(stages[v].process(frame)[0])[1]
    finished += tracker.finish()
    assert len(finished) == 1
    record = fuse(finished[0], config.angle_types)
    top = next((t for t in truths[View.TOP] if t.arrow_position is not ArrowPosition.NONE), truths[View.TOP][0])
    side = next((t for t in truths[View.SIDE] if t.arrow_position is not ArrowPosition.NONE), truths[View.SIDE][0])
    assert record.orientation_type is true_orientation(top, side)
    error = abs((record.rotate_angle_deg - top.rotate_angle_deg + 90.0) % 180.0 - 90.0)
    assert error <= 2.0
    up = BeltDirection.from_vector(parcel.up_axis_belt)
    assert record.up is UpDirection.of(up, float(sim.cameras[View.SIDE].centre_mm[1]))
    assert np.allclose(record.size_mm, lying_size_mm(top), atol=12.0)


def test_a_mark_seen_from_both_ends_of_the_view_is_told_by_where_it_points_on_the_belt():
    """A parcel lying on its side, up towards the side camera: the side camera sees the marks on its
    end faces, the front one as the parcel comes in and the back one as it leaves. Arrows pointing
    at the camera point left in the image on the one and right on the other, but towards the camera
    on the belt in both: the mark is seen, and says where up is. Readings that disagree on the belt
    too still tell nothing."""
    top = [sighting(View.TOP, i) for i in range(8)]
    ends = [sighting(View.SIDE, i, arrow=arrow(View.SIDE, d, BeltDirection.RIGHT))
            for i, d in enumerate([ArrowDirection.LEFT] * 4 + [ArrowDirection.RIGHT] * 3)]
    r = fuse(track(top + ends, side_y=-1300.0), AngleTypes())
    assert r.orientation_type is OrientationType.HORIZONTAL_LEFT and r.arrow_position is ArrowPosition.SIDE
    assert r.up is UpDirection.TOWARD_SIDE_CAMERA and (r.arrow_views, r.arrow_agreed) == (7, 7)
    readings = [(ArrowDirection.LEFT, BeltDirection.RIGHT)] * 4 + [(ArrowDirection.RIGHT, BeltDirection.LEFT)] * 3
    apart = [sighting(View.SIDE, i, arrow=arrow(View.SIDE, d, up)) for i, (d, up) in enumerate(readings)]
    r = fuse(track(top + apart), AngleTypes())
    assert r.orientation_type is OrientationType.UNKNOWN and "arrow readings disagree" in r.unknown_reason


@pytest.mark.parametrize("directions, belt, expected, up", [
    ([ArrowDirection.DOWN] * 3 + [ArrowDirection.LEFT] * 2 + [ArrowDirection.RIGHT], BeltDirection.RIGHT,
     OrientationType.HORIZONTAL_LEFT, UpDirection.TOWARD_SIDE_CAMERA),
    ([ArrowDirection.RIGHT] * 3 + [ArrowDirection.UP] * 2 + [ArrowDirection.LEFT], BeltDirection.UP,
     OrientationType.Z_HORIZONTAL_UP, UpDirection.UP),
])
def test_a_mark_told_by_the_belt_names_an_image_direction_that_agrees_with_it(directions, belt, expected, up):
    """The side camera's readings disagree in the image but point one way on the belt: the type
    takes the image direction that says the same as that way (Horizontal for up across the belt,
    Z-Horizontal for up or down), not merely the most common one, which would contradict the
    record's own up."""
    top = [sighting(View.TOP, i) for i in range(8)]
    side = [sighting(View.SIDE, i, arrow=arrow(View.SIDE, d, belt)) for i, d in enumerate(directions)]
    r = fuse(track(top + side, side_y=-1300.0), AngleTypes())
    assert r.orientation_type is expected and r.up is up
    assert (r.arrow_views, r.arrow_agreed) == (6, 6)
