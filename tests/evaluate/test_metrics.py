"""The evaluation's metrics against hand-computed cases."""

import pytest

from parcelorient.evaluate.metrics import Confusion, Grade, angle_error_deg, covered, grade, iou, match
from parcelorient.evaluate.samples import (DIRECTIONS, POSITIONS, ArrowSample, DetectionSample, ParcelSample,
                                           figures, summarise)
from parcelorient.types import ArrowDirection as D
from parcelorient.types import ArrowPosition as P
from parcelorient.types import View


@pytest.mark.parametrize("a,b,expected", [
    ((0, 0, 10, 10), (0, 0, 10, 10), 1.0),
    ((0, 0, 10, 10), (5, 0, 15, 10), 50 / 150),
    ((0, 0, 10, 10), (10, 0, 20, 10), 0.0),  # touching edges share no area
    ((0, 0, 10, 10), (2, 2, 4, 4), 4 / 100),
    ((0, 0, 0, 10), (0, 0, 10, 10), 0.0),  # an empty box
])
def test_iou(a, b, expected):
    assert iou(a, b) == pytest.approx(expected)
    assert iou(b, a) == pytest.approx(expected)


def test_covered_is_the_share_of_the_inner_box():
    assert covered((0, 0, 10, 10), (5, 0, 100, 100)) == pytest.approx(0.5)
    assert covered((0, 0, 10, 10), (20, 20, 30, 30)) == 0.0


def test_matching_pairs_best_first_and_counts_duplicates_and_misses():
    truth = [(0, 0, 100, 100), (200, 0, 300, 100), (400, 0, 500, 100)]
    detected = [(5, 0, 105, 100),      # truth 0, IoU 0.905
                (0, 0, 100, 100),      # truth 0 exactly: wins, the other becomes a duplicate
                (210, 0, 310, 100),    # truth 1, IoU 0.818
                (440, 0, 540, 100),    # truth 2 at IoU 0.43: below 0.5, so a miss and an extra
                (700, 0, 800, 100)]    # nothing there
    m = match(truth, detected)
    assert m.pairs == ((0, 1), (1, 2))
    assert m.missed == (2,)
    assert m.extra == (0, 3, 4)


def test_a_parcel_hardly_in_view_takes_only_a_detection_no_parcel_in_view_takes():
    """A carton stacked on a larger one that is mostly hidden under it (COCO's ignored ground
    truth): one detection overlaps both, the hidden one more (IoU 108/110 = 0.98 against the
    one in view's 100/108 = 0.93); it is the hit of the one in view. A second detection, left
    over once the one in view has its hit, may go to the hidden one (and so be ignored, not
    false)."""
    truth = [(0, 0, 100, 100), (0, 0, 110, 100)]
    detected = [(0, 0, 108, 100)]
    assert match(truth, detected).pairs == ((1, 0),)  # unmarked: by IoU alone
    m = match(truth, detected, ignored={1})
    assert m.pairs == ((0, 0),) and m.missed == (1,) and m.extra == ()
    m = match(truth, [(0, 0, 108, 100), (1, 0, 111, 100)], ignored={1})
    assert m.pairs == ((0, 0), (1, 1)) and m.extra == ()


def test_matching_with_nothing_on_one_side():
    assert match([], [(0, 0, 1, 1)]).extra == (0,)
    assert match([(0, 0, 1, 1)], []).missed == (0,)


@pytest.mark.parametrize("detected,actual,symmetry,expected", [
    (10.0, 5.0, 180.0, 5.0),
    (179.0, 1.0, 180.0, -2.0),   # across the wrap: 2 degrees, not 178
    (1.0, 179.0, 180.0, 2.0),
    (89.0, 1.0, 90.0, -2.0),     # a square face looks the same turned by 90
    (89.0, 1.0, 180.0, 88.0),    # ... an oblong one does not
    (90.0, 0.0, 180.0, -90.0),   # the worst error there is, reported as -symmetry/2
    (45.0, 0.0, 90.0, -45.0),
])
def test_angle_error_is_taken_modulo_the_face_symmetry(detected, actual, symmetry, expected):
    assert angle_error_deg(detected, actual, symmetry) == pytest.approx(expected)


def test_angle_error_rejects_a_bad_symmetry():
    with pytest.raises(ValueError):
        angle_error_deg(1.0, 2.0, 0.0)


def test_confusion_matrix_from_known_pairs():
    c = Confusion(POSITIONS)
    pairs = [(P.TOP, P.TOP)] * 5 + [(P.TOP, P.SIDE)] * 1 + [(P.SIDE, P.SIDE)] * 3 + [(P.NONE, P.SIDE)] * 2 + \
        [(P.NONE, P.NONE)] * 4
    for t, p in pairs:
        c.add(t, p)
    assert c.counts[P.TOP] == {P.TOP: 5, P.SIDE: 1, P.NONE: 0}
    assert c.total == 15
    assert c.accuracy() == pytest.approx(12 / 15)
    assert c.precision(P.SIDE) == pytest.approx(3 / 6)  # 1 top and 2 none called side
    assert c.recall(P.SIDE) == 1.0
    assert c.recall(P.TOP) == pytest.approx(5 / 6)
    assert c.precision(P.TOP) == 1.0
    assert c.recall(P.NONE) == pytest.approx(4 / 6)
    empty = Confusion(DIRECTIONS)
    assert empty.precision(D.UP) is None and empty.recall(D.UP) is None and empty.accuracy() is None
    with pytest.raises(ValueError):
        c.add(P.TOP, D.UP)


@pytest.mark.parametrize("detected,error,pos_ok,dir_ok,expected", [
    (True, 3.0, True, True, Grade.GOOD),
    (True, -5.0, True, True, Grade.GOOD),      # "less equal 5"
    (True, 5.01, True, True, Grade.MEDIUM),
    (True, None, True, True, Grade.MEDIUM),    # no angle measured: not within 5
    (True, 1.0, True, False, Grade.BAD),       # the case Table 6.1 leaves open
    (True, 1.0, False, True, Grade.BAD),
    (True, 30.0, False, False, Grade.BAD),
    (False, 0.0, True, True, Grade.BAD),       # a missed parcel
])
def test_good_medium_bad_rules(detected, error, pos_ok, dir_ok, expected):
    assert grade(detected, error, pos_ok, dir_ok) is expected


def close(x):
    return pytest.approx(x, abs=1e-4)  # figures are rounded to 4 places


def _parcel(detected=True, angle=30.0, actual=30.0, truth=(P.TOP, D.UP), predicted=(P.TOP, D.UP), sym=180.0):
    return ParcelSample("m", "b", detected, actual, sym, angle, truth, predicted)


def test_figures_from_hand_made_samples():
    samples = [
        DetectionSample("m", "b", View.TOP, tp=3, fp=1, fn=0, confidences=(0.9, 0.8, 1.0)),
        DetectionSample("m", "b", View.TOP, tp=1, fp=0, fn=1, confidences=(0.7,)),
        DetectionSample("m", "b", View.SIDE, tp=2, fp=0, fn=2, confidences=(0.5, 0.5)),
        _parcel(angle=32.0),                                            # good
        _parcel(angle=179.0, actual=1.0, truth=(P.SIDE, D.LEFT), predicted=(P.SIDE, D.LEFT)),  # good across the wrap
        _parcel(angle=50.0),                                            # medium (20 off)
        _parcel(angle=30.0, predicted=(P.NONE, D.NONE)),                # bad: arrow missed
        _parcel(detected=False, angle=None, predicted=(P.NONE, D.NONE)),  # bad: not detected
        ArrowSample("m", "b", View.SIDE, (P.SIDE, D.UP), (P.SIDE, D.UP)),
        ArrowSample("m", "b", View.SIDE, (P.NONE, D.NONE), (P.SIDE, D.DOWN)),
    ]
    f = figures(samples)
    assert f["detection"]["precision"] == close(4 / 5)  # the top camera's
    assert f["detection"]["recall"] == close(4 / 5)
    assert f["detection"]["accuracy"] == close(4 / 6)
    assert f["detection"]["mape"] == close((0.1 + 0.2 + 0.0 + 0.3) / 4)
    assert f["detection_per_camera"]["side"]["recall"] == close(0.5)
    assert f["good"] == close(2 / 5) and f["medium"] == close(1 / 5) and f["bad"] == close(2 / 5)
    a = f["angle"]
    assert a["n"] == 4 and a["within_5deg"] == close(3 / 4)
    assert a["mae_deg"] == close((2 + 2 + 20 + 0) / 4)
    assert a["mape"] == close((2 / 30 + 2 / 5 + 20 / 30 + 0) / 4)  # actual below 5 degrees counts as 5
    assert a["mean_deg"] == close((32 - 1 + 50 + 30) / 4)  # 179 unwrapped next to 1 is -1
    r = f["arrow"]
    assert r["n"] == 4 and r["accuracy"] == close(3 / 4)
    assert r["position_confusion"]["counts"][0] == [2, 0, 1]  # truth top: 2 top, 1 none
    assert f["arrow_per_camera"]["side"]["accuracy"] == close(0.5)
    assert f["stages"] == {"detection": close(4 / 6), "angle": close(3 / 4), "arrow": close(3 / 4)}
    assert f["overall"] == close((4 / 6 + 3 / 4 + 3 / 4) / 3)
    assert f["end_to_end"] == f["good"]


def test_summary_splits_by_method_and_bucket():
    samples = [ParcelSample("a", "x=1", True, 10.0, 180.0, 10.0, (P.TOP, D.UP), (P.TOP, D.UP)),
               ParcelSample("a", "x=2", True, 10.0, 180.0, 40.0, (P.TOP, D.UP), (P.TOP, D.UP)),
               ParcelSample("b", "x=1", False, 10.0, 180.0, None, (P.TOP, D.UP), (P.NONE, D.NONE))]
    s = summarise(samples)["per_method"]
    assert set(s) == {"a", "b"}
    assert s["a"]["good"] == 0.5
    assert s["a"]["per_bucket"]["x=1"]["good"] == 1.0 and s["a"]["per_bucket"]["x=2"]["medium"] == 1.0
    assert s["b"]["bad"] == 1.0 and s["b"]["detection"]["precision"] is None  # no detection samples at all


def test_a_mark_the_truth_excuses_may_be_read_rightly_or_not_but_not_the_wrong_way():
    """A marked face turned 70 degrees from the side camera: no mark is asked for, but its
    arrows show pointing left (tests/sim/test_render.py). Read left, the view is right; not
    read, right; read right (the wrong way), a false mark."""
    from conftest import sim_with
    from parcelorient.evaluate.frames import judge_frame
    from parcelorient.types import NO_ARROW, ArrowReading, FrameObservations, ParcelObservation

    sim = sim_with({"family": "horizontal", "yaw_deg": 70.0})
    truths = {v: sim.render(v, 0)[1] for v in View}
    (side,) = truths[View.SIDE].parcels
    assert (side.arrow_direction, side.excused_direction) == (D.NONE, D.LEFT)

    def judged(direction: D) -> ArrowSample:
        arrow = NO_ARROW if direction is D.NONE else ArrowReading(P.SIDE, direction, 0.9)
        seen = (ParcelObservation(1, side.box_xyxy, 0.9, None, arrow),)
        obs = {View.TOP: FrameObservations(View.TOP, 0, 0.0, ()), View.SIDE: FrameObservations(View.SIDE, 0, 0.0, seen)}
        samples = judge_frame("default", "b", "s", obs, (), truths, sim.cameras[View.TOP].intrinsics)
        (a,) = [s for s in samples if isinstance(s, ArrowSample)]
        return a

    left, right, none = judged(D.LEFT), judged(D.RIGHT), judged(D.NONE)
    assert left.truth == left.predicted == (P.SIDE, D.LEFT)
    assert none.truth == none.predicted == (P.NONE, D.NONE)
    assert right.truth == (P.NONE, D.NONE) and right.predicted == (P.SIDE, D.RIGHT)
    side_figures = figures([left, right, none])["arrow_per_camera"]["side"]
    assert side_figures["accuracy"] == pytest.approx(2 / 3, abs=1e-4)  # rounded to 4 places
    assert (side_figures["unmarked"], side_figures["false_marks"]) == (2, 0.5)
