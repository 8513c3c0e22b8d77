import pytest

from parcelorient.line.decide import decide_frame, orientation_type
from parcelorient.line.angle_type import AngleTypes
from parcelorient.types import (NO_ARROW, AngleType, ArrowDirection, ArrowPosition, ArrowReading, FrameObservations,
                                OrientationType, ParcelObservation, View)

T, S, N = ArrowPosition.TOP, ArrowPosition.SIDE, ArrowPosition.NONE
L, R, U, D, X = ArrowDirection.LEFT, ArrowDirection.RIGHT, ArrowDirection.UP, ArrowDirection.DOWN, ArrowDirection.NONE
OT = OrientationType

# thesis 4.3.12.2: top preferred; side left/right -> Horizontal, up/down -> Z-Horizontal; nothing -> None
TABLE = [
    ((T, L), (N, X), OT.VERTICAL_LEFT, T, L),
    ((T, R), (N, X), OT.VERTICAL_RIGHT, T, R),
    ((T, U), (N, X), OT.VERTICAL_UP, T, U),
    ((T, D), (N, X), OT.VERTICAL_DOWN, T, D),
    ((T, L), (S, U), OT.VERTICAL_LEFT, T, L),   # the top camera wins
    ((T, D), (S, R), OT.VERTICAL_DOWN, T, D),
    ((N, X), (S, L), OT.HORIZONTAL_LEFT, S, L),
    ((N, X), (S, R), OT.HORIZONTAL_RIGHT, S, R),
    ((N, X), (S, U), OT.Z_HORIZONTAL_UP, S, U),
    ((N, X), (S, D), OT.Z_HORIZONTAL_DOWN, S, D),
    ((N, X), (N, X), OT.NONE, N, X),
]


@pytest.mark.parametrize("top,side,kind,pos,direction", TABLE)
def test_decision_table(top, side, kind, pos, direction):
    assert orientation_type(top, side) == (kind, pos, direction)


def _obs(view, number, arrow=NO_ARROW, angle=None, conf=0.9):
    return ParcelObservation(number, (0, 0, 10, 10), conf, angle, arrow)


def test_frames_merge_by_box_number_with_the_thesis_columns():
    top = FrameObservations(View.TOP, 5, 0.5, (_obs(View.TOP, 1, ArrowReading(T, R, 0.9), 81.0, 0.93),
                                               _obs(View.TOP, 2, angle=10.0)))
    side = FrameObservations(View.SIDE, 5, 0.5, (_obs(View.SIDE, 1, ArrowReading(S, U, 0.8), conf=0.98),
                                                 _obs(View.SIDE, 2, ArrowReading(S, L, 0.8)),
                                                 _obs(View.SIDE, 3, ArrowReading(S, D, 0.8))))
    d = decide_frame(top, side, AngleTypes())
    assert [x.box_number for x in d] == [1, 2, 3]
    assert d[0].orientation_type is OT.VERTICAL_RIGHT and d[0].angle_type is AngleType.ACUTE
    assert (d[0].confidence_top, d[0].confidence_side) == (0.93, 0.98)
    assert d[1].orientation_type is OT.HORIZONTAL_LEFT and d[1].rotate_angle_deg == 10.0
    assert d[2].orientation_type is OT.Z_HORIZONTAL_DOWN
    assert d[2].confidence_top is None and d[2].rotate_angle_deg is None
    assert all(x.total_boxes == 3 for x in d)


def test_a_frame_from_one_camera_alone_is_still_decided():
    side = FrameObservations(View.SIDE, 1, 0.0, (_obs(View.SIDE, 1, ArrowReading(S, U, 0.8)),))
    (d,) = decide_frame(None, side, AngleTypes())
    assert d.orientation_type is OT.Z_HORIZONTAL_UP and d.confidence_top is None


@pytest.mark.parametrize("angle,kind", [(81.0, AngleType.ACUTE), (50.0, AngleType.ACUTE), (85.0, AngleType.RIGHT),
                                        (99.9, AngleType.RIGHT), (100.0, AngleType.OBTUSE), (45.0, AngleType.STRAIGHT),
                                        (140.0, AngleType.STRAIGHT), (10.0, AngleType.NONE), (170.0, AngleType.NONE),
                                        (None, AngleType.NONE)])
def test_angle_types_follow_thesis_table_4_4(angle, kind):
    assert AngleTypes().classify(angle) is kind


def test_arrow_reading_refuses_half_an_arrow():
    with pytest.raises(ValueError):
        ArrowReading(T, X)
