"""The resolution cap in front of the mark finder keeps directions and maps the tip back."""

import pytest

from conftest import sim_with
from parcelorient.detect.belt import BeltDetector
from parcelorient.measure.arrows import MarkArrows
from parcelorient.measure.base import Downscaled
from parcelorient.types import ArrowDirection, View


@pytest.mark.parametrize("yaw,direction", [(0.0, ArrowDirection.DOWN), (90.0, ArrowDirection.RIGHT)])
def test_a_big_face_is_read_at_lower_resolution_with_the_same_answer(yaw, direction):
    sim = sim_with({"family": "vertical", "size_class": "large", "yaw_deg": yaw})
    frame, truth = sim.render(View.TOP, 0)
    (d,) = BeltDetector().detect(frame)
    full = MarkArrows().find(frame, d)
    capped = Downscaled(MarkArrows(), max_side_px=200).find(frame, d)
    assert full[0] is capped[0] is direction is truth.parcels[0].arrow_direction
    assert abs(full[3][0] - capped[3][0]) < 12 and abs(full[3][1] - capped[3][1]) < 12  # tip in full-frame pixels


def test_a_small_face_is_passed_through_untouched():
    sim = sim_with({"family": "vertical", "size_class": "small", "yaw_deg": 90.0})
    frame, _ = sim.render(View.TOP, 0)
    (d,) = BeltDetector().detect(frame)
    assert Downscaled(MarkArrows(), max_side_px=2000).find(frame, d) == MarkArrows().find(frame, d)
