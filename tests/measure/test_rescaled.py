"""The resolution fit in front of the mark finder keeps directions and maps the tip back."""

import numpy as np
import pytest

from conftest import scenario_view, sim_with
from parcelorient.detect.belt import BeltDetector
from parcelorient.measure.arrows import MarkArrows
from parcelorient.measure.base import EveryFace, Rescaled
from parcelorient.types import ArrowDirection, View


@pytest.mark.parametrize("size,rescaled,tip_px", [
    ("large", lambda span: Rescaled(MarkArrows(), max_side_px=200), 12),  # read at lower resolution
    ("small", lambda span: Rescaled(MarkArrows(), max_side_px=2000, min_side_px=int(2.5 * span), max_up=2.5), 6),
])
@pytest.mark.parametrize("yaw,direction", [(0.0, ArrowDirection.DOWN), (90.0, ArrowDirection.RIGHT)])
def test_a_face_read_at_another_resolution_gives_the_same_answer_with_the_tip_mapped_back(size, rescaled, tip_px,
                                                                                          yaw, direction):
    sim = sim_with({"family": "vertical", "size_class": size, "yaw_deg": yaw})
    frame, truth = sim.render(View.TOP, 0)
    (d,) = BeltDetector().detect(frame)
    full = MarkArrows().find(frame, d)
    span = float((np.ptp(np.asarray(d.outline_uv).reshape(-1, 2), axis=0)).min())
    other = rescaled(span).find(frame, d)
    assert full[0] is other[0] is direction is truth.parcels[0].arrow_direction
    assert abs(full[3][0] - other[3][0]) < tip_px and abs(full[3][1] - other[3][1]) < tip_px  # full-frame pixels


def test_a_face_within_the_range_is_passed_through_untouched():
    sim = sim_with({"family": "vertical", "size_class": "small", "yaw_deg": 90.0})
    frame, _ = sim.render(View.TOP, 0)
    (d,) = BeltDetector().detect(frame)
    assert Rescaled(MarkArrows(), max_side_px=2000, min_side_px=0).find(frame, d) == MarkArrows().find(frame, d)


@pytest.mark.parametrize("scenario,index,parcel", [("field/size_small", 28, 2), ("field/size_small", 245, 7),
                                                    ("field/orientation_z_horizontal", 252, 6)])
def test_a_mark_too_small_to_read_at_its_own_resolution_is_read_scaled_up(scenario, index, parcel):
    """Side views of small parcels, faces under 120 px across: at the face's own resolution the
    finder misses their marks (shafts a pixel or two wide); at up to three times the pixels it
    reads them, the way they point."""
    frame, t, d = scenario_view(scenario, View.SIDE, index, parcel)
    assert t.arrow_direction is not ArrowDirection.NONE
    assert EveryFace(Rescaled(MarkArrows(), min_side_px=0)).find(frame, d)[0] is ArrowDirection.NONE
    assert EveryFace(Rescaled(MarkArrows())).find(frame, d)[0] is t.arrow_direction
