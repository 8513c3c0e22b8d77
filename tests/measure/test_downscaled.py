"""The resolution cap in front of the mark finder keeps directions and maps the tip back."""

import numpy as np
import pytest

from conftest import sim_with
from parcelorient.detect.belt import BeltDetector
from parcelorient.measure.arrows import MarkArrows
from parcelorient.measure.base import Downscaled, shrink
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


@pytest.mark.parametrize("size", [(300, 200), (97, 61), (640, 360)])
def test_shrink_gives_the_size_asked_for_and_averages_fine_detail(size):
    """A one-pixel checkerboard has no detail left at a lower resolution: it must come out grey
    (a plain subsampling would keep black or white), and a ramp keeps its mean."""
    board = (np.indices((720, 1280)).sum(axis=0) % 2 * 255).astype(np.uint8)
    small = shrink(board, size)
    assert small.shape == (size[1], size[0])
    assert abs(float(small.mean()) - 127.5) < 3 and small.min() > 90 and small.max() < 165
    ramp = np.tile(np.linspace(0, 255, 1280), (720, 1)).astype(np.uint8)
    assert abs(float(shrink(ramp, size).mean()) - float(ramp.mean())) < 2
