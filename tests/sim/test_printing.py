"""Real print (parcelorient.sim.printing): marks land where they say, pointing where they say, and
what covers them is counted; arrow-like graphics are no mark; scenarios ask for it by keys."""

import math

import numpy as np
import pytest

from parcelorient.sim.printing import PrintStyle, corrugated, printed_face
from parcelorient.sim.scenario import ScenarioError, scenario_from_dict

BOARD = (120.0, 165.0, 200.0)


def _ink(img: np.ndarray, board: np.ndarray, u: float, v: float, r: int = 2) -> float:
    """How far the patch around (u, v) lies from the plain board, in grey levels (summed over channels)."""
    patch = img[int(v) - r:int(v) + r + 1, int(u) - r:int(u) + r + 1].reshape(-1, 3)
    return float(np.abs(patch - board).sum(axis=1).mean())


@pytest.mark.parametrize("up_deg", [90.0, 0.0, 270.0, 180.0])
def test_a_printed_mark_has_its_arrow_heads_where_it_points_and_paper_between_its_shafts(up_deg):
    rng = np.random.default_rng(3)
    board = np.empty((300, 300, 3), np.float32)
    board[:] = BOARD
    style = PrintStyle(mark_px=(120.0, 120.0), marks=(1, 1), panel=0.0, distractors=(0, 0), cover=0.0,
                       up_deg=up_deg, inks=("black",), contrast=(1.0, 1.0), wear=0.0)
    img, marks = printed_face(rng, 300, 300, style, board=board)
    (mark,) = marks
    assert mark.side == pytest.approx(120.0) and mark.up_deg == pytest.approx(up_deg) and mark.visible == 1.0
    u, v = mark.centre
    a = math.radians(up_deg)
    along, across = np.array([math.cos(a), -math.sin(a)]), np.array([math.sin(a), math.cos(a)])
    plain = np.asarray(BOARD, np.float32)
    # the two heads: a third of the side along the arrows, a fifth of it to either side (gap 0.3 to 0.5)
    for side in (-1, 1):
        head = np.array([u, v]) + 0.3 * mark.side * along + side * 0.2 * mark.side * across
        assert _ink(img, plain, *head) > 150, "no ink on an arrow head"
    between = np.array([u, v]) + 0.1 * mark.side * along
    assert _ink(img, plain, *between) < 40, "ink between the shafts"
    behind = np.array([u, v]) + 0.46 * mark.side * along  # past the tips: paper
    assert _ink(img, plain, *behind) < 40


def test_marks_under_tape_or_a_label_say_how_much_of_them_is_seen():
    seen = []
    for seed in range(30):
        rng = np.random.default_rng(seed)
        _, marks = printed_face(rng, 260, 260, PrintStyle(mark_px=(60.0, 90.0), marks=(1, 1), distractors=(0, 0),
                                                          cover=1.0, panel=0.0))
        seen += [m.visible for m in marks]
    assert len(seen) >= 25 and min(seen) < 0.6 and all(0.0 <= s <= 1.0 for s in seen)
    assert sum(s < 0.999 for s in seen) >= 0.8 * len(seen)


def test_a_face_without_marks_carries_graphics_and_no_mark():
    rng = np.random.default_rng(5)
    board = corrugated(rng, 240, 320, BOARD)
    img, marks = printed_face(rng, 240, 320, PrintStyle(marks=(0, 0), distractors=(4, 4)), board=board)
    assert marks == []
    assert np.abs(img - board).max() > 60  # something was printed


def test_every_mark_of_a_parcel_face_points_the_same_way_and_lies_on_the_face():
    for seed in range(10):
        rng = np.random.default_rng(seed)
        _, marks = printed_face(rng, 400, 300, PrintStyle(marks=(2, 2), up_deg=90.0, mark_px=(20.0, 80.0)))
        for m in marks:
            assert m.up_deg == pytest.approx(90.0)
            assert 0 <= m.centre[0] < 300 and 0 <= m.centre[1] < 400


def test_the_print_section_of_a_scenario_is_checked():
    s = scenario_from_dict({"print": {"style": "real", "mark_mm": [30, 60], "inks": ["red"], "marks": [2, 3]}})
    assert s.print.style == "real" and s.print.mark_mm == (30, 60) and s.print.inks == ("red",)
    for bad, says in (({"style": "fancy"}, "print.style"), ({"inks": ["gold"]}, "print.inks"),
                      ({"mark_mm": [60, 30]}, "print.mark_mm"), ({"cover": 2.0}, "print.cover"),
                      ({"marks": [1.5, 2]}, "print.marks")):
        with pytest.raises(ScenarioError, match=says.replace(".", r"\.")):
            scenario_from_dict({"print": bad})
