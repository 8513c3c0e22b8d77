"""The finder's grey-level alignment (MarkArrows step 4): small, obliquely seen marks whose shafts
blur together are read, and a blur that tells no direction is no arrow, never a wrong one."""

import pytest
from conftest import scenario_view
from test_arrows import make_case, near_diagonal

import parcelorient.measure.arrows.align as align
from parcelorient.measure.arrows import MarkArrows
from parcelorient.measure.base import EveryFace, Rescaled
from parcelorient.types import ArrowDirection, View


@pytest.mark.parametrize("scenario,index,parcel", [("tracking/parcels_10", 52, 8), ("tracking/speed_2_5", 3, 1),
                                                    ("field/size_small", 147, 3)])
def test_a_blurred_side_mark_that_the_ink_masks_reject_is_read_by_alignment(monkeypatch, scenario, index, parcel):
    """Side views in which the gap between the mark's shafts is grey, not paper: the ink masks
    reject every fit; aligned in grey levels, the mark reads the way it points."""
    frame, truth, detection = scenario_view(scenario, View.SIDE, index, parcel)
    finder = EveryFace(Rescaled(MarkArrows()))
    assert truth.arrow_direction is not ArrowDirection.NONE
    assert finder.find(frame, detection)[0] is truth.arrow_direction
    monkeypatch.setattr(align, "_ALIGN_ACCEPT", 2.0)  # no alignment can reach it
    assert finder.find(frame, detection)[0] is ArrowDirection.NONE


def test_tiny_oblique_marks_are_read_or_said_none_never_a_wrong_direction():
    """Marks of 18 to 22 px on faces seen 45 to 60 degrees off, sharp or blurred: most are blurs
    that fit the mark's model as well pointing any way, and must not be given a direction."""
    finder = MarkArrows()
    read = wrong = 0
    for size in (18.0, 20.0, 22.0):
        for tilt in (45.0, 60.0):
            for blur in (0, 3):
                for seed in range(12):
                    case = make_case(seed, up_deg=360 * ((seed * 0.618) % 1), size_px=size, tilt_deg=tilt, blur_px=blur)
                    if near_diagonal(case.up_deg):
                        continue
                    direction = finder.find(case.frame, case.detection)[0]
                    read += direction is case.expected
                    wrong += direction not in (case.expected, ArrowDirection.NONE)
    assert wrong == 0
    assert read >= 20  # of 120 or so: the larger and less oblique ones (22 px at 45 degrees: nearly all)
