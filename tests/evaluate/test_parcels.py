"""Per-parcel figures from hand-made outcomes: what counts as missed, duplicated, right."""

import pytest

import math

from parcelorient.evaluate.parcels import ParcelOutcome, PassageResult, parcel_figures, up_directions
from parcelorient.types import OrientationType as O
from parcelorient.types import UpDirection as U


def outcome(records=1, expected=O.Z_HORIZONTAL_UP, got=O.Z_HORIZONTAL_UP, angle=1.0, up=U.UP, physical=U.UP,
            switches=0, marked=True, near=frozenset()):
    return ParcelOutcome("b", "s", records, switches, expected, got if records else None, angle,
                         up if expected not in (O.NONE, O.UNKNOWN) else U.UNKNOWN, up if records else None, 2.0,
                         physical, marked, near)


@pytest.mark.parametrize("o, right", [
    (outcome(), True),
    (outcome(angle=6.0), False),  # the angle more than 5 degrees off
    (outcome(records=0), False),  # missed
    (outcome(got=O.Z_HORIZONTAL_DOWN, up=U.DOWN), False),  # upside down read as upright: wrong both ways
    # a real pose the truth rule missed
    (outcome(expected=O.NONE, got=O.Z_HORIZONTAL_UP, up=U.UP, physical=U.UP), True),
    (outcome(expected=O.NONE, got=O.Z_HORIZONTAL_UP, up=U.UP, physical=U.UP, marked=False), False),  # no mark: a guess
    (outcome(expected=O.NONE, got=O.VERTICAL_LEFT, up=U.UP, physical=U.UP), False),  # the type contradicts the up
    (outcome(expected=O.UNKNOWN, got=O.UNKNOWN, up=U.UNKNOWN), True),
    (outcome(expected=O.VERTICAL_LEFT, got=O.UNKNOWN, up=U.UNKNOWN, physical=U.UPSTREAM), False),
    # a parcel on its side turned 44 degrees on the belt: up is both upstream and away, either is right
    (outcome(expected=O.VERTICAL_UP, got=O.VERTICAL_LEFT, up=U.UPSTREAM, physical=U.AWAY_FROM_SIDE_CAMERA,
             near=frozenset({U.UPSTREAM, U.AWAY_FROM_SIDE_CAMERA})), True),
    (outcome(expected=O.VERTICAL_UP, got=O.VERTICAL_LEFT, up=U.UPSTREAM, physical=U.AWAY_FROM_SIDE_CAMERA,
             near=frozenset({U.AWAY_FROM_SIDE_CAMERA})), False),  # its up axis 30 degrees from away: upstream is wrong
])
def test_a_record_is_right_when_its_type_and_angle_are(o, right):
    assert o.right is right


def test_parcel_figures_count_misses_duplicates_switches_and_association():
    results = [PassageResult((outcome(), outcome(records=0), outcome(records=2, switches=3)), 1, 10, 9, "b", "s"),
               PassageResult((outcome(angle=None, got=O.UNKNOWN, up=U.UNKNOWN),), 0, 5, 5, "b", "s")]
    f = parcel_figures(results)
    assert (f["parcels"], f["missed"], f["duplicated"], f["id_switches"], f["spurious"]) == (4, 1, 1, 3, 1)
    assert f["record_accuracy"] == 0.5  # two of four: the missed and the unknown one are wrong
    assert f["association_accuracy"] == round(14 / 15, 4) and f["unknown"] == 0.25


@pytest.mark.parametrize("turn_deg, near", [
    (0.0, {U.UPSTREAM}),
    (30.0, {U.UPSTREAM}),
    (44.0, {U.UPSTREAM, U.AWAY_FROM_SIDE_CAMERA}),  # within 5 degrees of the diagonal
    (51.0, {U.AWAY_FROM_SIDE_CAMERA}),
    (90.0, {U.AWAY_FROM_SIDE_CAMERA}),
])
def test_an_up_axis_near_a_diagonal_points_both_ways(turn_deg, near):
    """An up axis in the belt plane, turned from upstream (-x) toward +y; the side camera stands
    at y < 0, so +y is away from it."""
    t = math.radians(turn_deg)
    assert up_directions((-math.cos(t), math.sin(t), 0.0), side_camera_y_mm=-900.0) == near


def test_an_up_axis_tilted_from_vertical_by_less_than_40_degrees_is_only_up():
    t = math.radians(39.0)
    assert up_directions((math.sin(t), 0.0, math.cos(t)), side_camera_y_mm=-900.0) == {U.UP}
