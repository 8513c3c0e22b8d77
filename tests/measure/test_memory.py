"""ArrowMemory: which readings are carried from frame to frame, on hand-laid parcels moving along the belt."""

import numpy as np
import pytest

from parcelorient.measure.memory import ArrowMemory
from parcelorient.types import ArrowDirection, Detection, Frame, View

FPS = 30.0
MM_PER_PX = 2.0  # the boxes below move one pixel per 2 mm of belt


class CountingFinder:
    """Answers LEFT with its tip at the box's centre, and records which parcels (by box x) it read."""

    def __init__(self) -> None:
        self.reads: list[tuple[int, int]] = []  # (frame index, box x0)

    def find(self, frame, detection):
        x0, y0, x1, y1 = detection.box_xyxy
        self.reads.append((frame.index, x0))
        return ArrowDirection.LEFT, 0.9, 180.0, ((x0 + x1) / 2.0, (y0 + y1) / 2.0)


def frame(i: int, t_s: float | None = None) -> Frame:
    return Frame(View.SIDE, i, i / FPS if t_s is None else t_s, np.zeros((4, 4, 3), np.uint8))


def parcel(x_mm: float, y_mm: float = 0.0, length_mm: float = 200.0, calibrated: bool = True) -> Detection:
    """A parcel whose seen surface is centred at x_mm along the belt; its box follows it in the image."""
    x0 = int(round(500 + x_mm / MM_PER_PX))
    box = (x0, 100, x0 + int(length_mm / MM_PER_PX), 200)
    outline = np.array([[box[0], 100], [box[2], 100], [box[2], 200], [box[0], 200]], float)
    return Detection(box, outline, 0.9, centre_mm=(x_mm, y_mm, 150.0) if calibrated else None)


def run(memory: ArrowMemory, frames: list[tuple[Frame, list[Detection]]]):
    return [memory.find_all(f, ds) for f, ds in frames]


def test_every_frame_is_read_when_every_is_one():
    finder = CountingFinder()
    run(ArrowMemory(finder, 1), [(frame(i), [parcel(33.3 * i)]) for i in range(6)])
    assert [i for i, _ in finder.reads] == [0, 1, 2, 3, 4, 5]


def test_a_parcel_is_read_every_n_frames_and_its_tip_moves_with_it():
    finder = CountingFinder()
    moving = [(frame(i), [parcel(1000.0 / FPS * i)]) for i in range(9)]  # 1 m/s
    answers = run(ArrowMemory(finder, 4), moving)
    assert [i for i, _ in finder.reads] == [0, 4, 8]
    for (_, (d,)), (answer,) in zip(moving, answers, strict=True):
        x0, y0, x1, y1 = d.box_xyxy
        assert answer[0] is ArrowDirection.LEFT
        assert answer[3] == pytest.approx(((x0 + x1) / 2, (y0 + y1) / 2))  # carried tips follow the box


class FaceFinder(CountingFinder):
    """Answers LEFT with its tip at the middle of the outlined face."""

    def find(self, frame, detection):
        super().find(frame, detection)
        (u0, v0), (u1, v1) = detection.outline_uv.min(axis=0), detection.outline_uv.max(axis=0)
        return ArrowDirection.LEFT, 0.9, 180.0, ((u0 + u1) / 2.0, (v0 + v1) / 2.0)


def test_a_carried_tip_moves_with_the_face_not_with_the_sides_in_the_box():
    """A tall parcel coming towards the image's middle: its box also holds the side the camera
    sees in perspective, which narrows by 6 px a frame, while its face moves on by 17 px. A
    reading carried over moves as the face does."""
    finder = FaceFinder()
    frames = []
    for i in range(4):
        d = parcel(1000.0 / FPS * i)
        x0, y0, x1, y1 = d.box_xyxy
        frames.append((frame(i), [Detection((x0 - 40 + 6 * i, y0, x1, y1), d.outline_uv, 0.9, centre_mm=d.centre_mm)]))
    answers = run(ArrowMemory(finder, 4), frames)
    assert [i for i, _ in finder.reads] == [0]
    for (_, (d,)), (answer,) in zip(frames, answers, strict=True):
        (u0, v0), (u1, v1) = d.outline_uv.min(axis=0), d.outline_uv.max(axis=0)
        assert answer[3] == pytest.approx(((u0 + u1) / 2, (v0 + v1) / 2))


class UnsureFinder(CountingFinder):
    """Finds no mark, with the confidence it is given."""

    def __init__(self, confidence: float) -> None:
        super().__init__()
        self.confidence = confidence

    def find(self, frame, detection):
        super().find(frame, detection)
        return ArrowDirection.NONE, self.confidence, None, None


@pytest.mark.parametrize(("confidence", "reads"), [(0.9, [0, 4, 8]), (0.6, list(range(9)))])
def test_a_reading_less_sure_than_asked_is_read_again_in_the_next_frame(confidence, reads):
    finder = UnsureFinder(confidence)
    run(ArrowMemory(finder, 4, sure=0.65), [(frame(i), [parcel(1000.0 / FPS * i)]) for i in range(9)])
    assert [i for i, _ in finder.reads] == reads


def test_two_parcels_side_by_side_keep_their_own_readings():
    finder = CountingFinder()
    frames = [(frame(i), [parcel(66.7 * i, y_mm=-150.0), parcel(66.7 * i - 20.0, y_mm=150.0)]) for i in range(4)]
    run(ArrowMemory(finder, 4), frames)  # 2 m/s, one beside the other across the belt
    assert [i for i, _ in finder.reads] == [0, 0]


def test_small_touching_parcels_at_speed_are_read_afresh():
    # 50 mm parcels touching, 2 m/s: after one frame (67 mm) the rear parcel has come within reach
    # of where the front one was, so it fits both, and the front one's old reading fits two parcels
    finder = CountingFinder()
    frames = [(frame(i), [parcel(66.7 * i, length_mm=50.0), parcel(66.7 * i - 50.0, length_mm=50.0)]) for i in range(3)]
    run(ArrowMemory(finder, 4), frames)
    assert [i for i, _ in finder.reads] == [0, 0, 1, 1, 2, 2]


def test_a_parcel_entering_behind_one_that_left_is_read():
    finder = CountingFinder()
    run(ArrowMemory(finder, 4), [(frame(0), [parcel(400.0)]), (frame(1), [parcel(-200.0)])])  # upstream: a new one
    assert [i for i, _ in finder.reads] == [0, 1]


def test_a_gap_in_time_and_an_uncalibrated_camera_mean_fresh_readings():
    finder = CountingFinder()
    run(ArrowMemory(finder, 4), [(frame(0), [parcel(0.0)]), (frame(5, t_s=0.5), [parcel(10.0)])])  # 0.5 s apart
    assert [i for i, _ in finder.reads] == [0, 5]
    finder = CountingFinder()
    run(ArrowMemory(finder, 4), [(frame(i), [parcel(33.3 * i, calibrated=False)]) for i in range(3)])
    assert [i for i, _ in finder.reads] == [0, 1, 2]


def test_a_faster_move_than_the_belt_allows_is_not_a_link():
    finder = CountingFinder()
    memory = ArrowMemory(finder, 4, max_speed_mm_s=1000.0)
    run(memory, [(frame(0), [parcel(0.0)]), (frame(1), [parcel(150.0)])])  # 4.5 m/s
    assert [i for i, _ in finder.reads] == [0, 1]


def test_every_must_be_positive():
    with pytest.raises(ValueError, match="every"):
        ArrowMemory(CountingFinder(), 0)


EDGE_MM = 600.0  # the image's downstream edge: a parcel past it is cut there


def cut_parcel(x_low: float, x_high: float) -> Detection:
    """A parcel from x_low to x_high along the belt, cut where it runs past the image's edge at
    EDGE_MM (downstream) or 0 mm (upstream): its box and its seen extent are of what is in view."""
    lo, hi = max(x_low, 0.0), min(x_high, EDGE_MM)
    x0, x1 = int(round(500 + lo / MM_PER_PX)), int(round(500 + hi / MM_PER_PX))
    outline = np.array([[x0, 100], [x1, 100], [x1, 200], [x0, 200]], float)
    return Detection((x0, 100, x1, 200), outline, 0.9, centre_mm=((lo + hi) / 2, 0.0, 150.0),
                     truncated=lo > x_low or hi < x_high, extent_mm=((lo, -100.0, 0.0), (hi, 100.0, 300.0)))


def test_a_parcel_leaving_the_view_is_read_once_as_nothing_more_of_it_comes_into_view():
    # 1 m/s: its upstream end moves on with the belt, its downstream end is the image's edge; no
    # mark was found on it (one that was is read again once its tip leaves the view, below)
    finder = UnsureFinder(0.9)
    step = 1000.0 / FPS
    run(ArrowMemory(finder, 4), [(frame(i), [cut_parcel(200.0 + step * i, 700.0 + step * i)]) for i in range(9)])
    assert [i for i, _ in finder.reads] == [0]


def test_a_parcel_wider_than_the_view_is_read_again_only_once_more_of_it_is_in_view():
    # cut across the belt (its box and its extent end at the image's sides), whole along it: both
    # its ends move on with the belt, and what is seen of it stays the same until, from frame 5,
    # it has come 40 mm further in across the belt (a parcel turning, a camera seeing the belt's edge)
    finder = CountingFinder()
    step = 1000.0 / FPS

    def wide(i: int) -> Detection:
        d = cut_parcel(100.0 + step * i, 400.0 + step * i)
        (x0, y0, z0), (x1, y1, z1) = d.extent_mm
        return Detection(d.box_xyxy, d.outline_uv, 0.9, centre_mm=d.centre_mm, truncated=True,
                         extent_mm=((x0, y0 - (40.0 if i >= 5 else 0.0), z0), (x1, y1, z1)))

    run(ArrowMemory(finder, 4), [(frame(i), [wide(i)]) for i in range(9)])
    assert [i for i, _ in finder.reads] == [0, 5]


def test_a_parcel_entering_the_view_is_read_every_n_frames_its_tip_moving_with_its_free_end():
    # the upstream end is cut at the image's edge, the downstream one moves on with the belt
    step = 1000.0 / FPS
    frames = [(frame(i), [cut_parcel(-400.0 + step * i, 100.0 + step * i)]) for i in range(9)]
    finder = TipAtTheFront(20.0)
    answers = run(ArrowMemory(finder, 4), frames)
    assert [i for i, _ in finder.reads] == [0, 4, 8]
    for i in (1, 2, 3):  # carried from frame 0: 20 px inside the downstream end, which moved on i steps
        assert answers[i][0][3] == pytest.approx((500 + 100.0 / MM_PER_PX - 20.0 + i * step / MM_PER_PX, 150.0),
                                                 abs=1.0)


def test_a_parcel_cut_at_both_ends_is_read_in_every_frame():
    finder = CountingFinder()
    step = 1000.0 / FPS
    run(ArrowMemory(finder, 4), [(frame(i), [cut_parcel(-100.0 + step * i, 900.0 + step * i)]) for i in range(4)])
    assert [i for i, _ in finder.reads] == [0, 1, 2, 3]


def test_an_unsure_reading_of_a_cut_parcel_is_carried_as_a_sure_one_is():
    # a cut view never counts in the record: reading it again in the next frame buys nothing
    step = 1000.0 / FPS
    frames = [(frame(i), [cut_parcel(-400.0 + step * i, 100.0 + step * i)]) for i in range(9)]  # entering
    unsure = UnsureFinder(0.6)
    run(ArrowMemory(unsure, 4, sure=0.65), frames)
    assert [i for i, _ in unsure.reads] == [0, 4, 8]


def rising(i: int) -> Detection:
    """A tall parcel entering the view, cut at the image's upstream edge: more of its side comes
    into view frame by frame, so the centre of what is seen rises 40 mm a frame."""
    d = cut_parcel(-400.0 + 1000.0 / FPS * i, 100.0 + 1000.0 / FPS * i)
    x, y, _ = d.centre_mm
    return Detection(d.box_xyxy, d.outline_uv, d.confidence, centre_mm=(x, y, 100.0 + 40.0 * i), truncated=True,
                     extent_mm=d.extent_mm)


def test_a_cut_parcel_whose_seen_part_rises_as_it_enters_is_still_linked():
    finder = CountingFinder()
    run(ArrowMemory(finder, 4), [(frame(i), [rising(i)]) for i in range(9)])
    assert [i for i, _ in finder.reads] == [0, 4, 8]


def test_a_cut_view_is_not_linked_across_heights_to_a_whole_one():
    # the height is compared wherever one of the two views is whole: a cut view 40 mm higher
    # beside where a whole parcel was does not fit it, so the whole parcel, moved on, is still
    # its own one fit and is carried; only the cut view is read
    finder = CountingFinder()
    cut = Detection((0, 0, 10, 10), np.zeros((4, 2)), 0.9, centre_mm=(40.0, 0.0, 190.0), truncated=True,
                    extent_mm=((0.0, -100.0, 0.0), (80.0, 100.0, 300.0)))
    run(ArrowMemory(finder, 4), [(frame(0), [parcel(0.0)]), (frame(1), [parcel(33.0), cut])])
    assert finder.reads == [(0, 500), (1, 0)]


def test_a_whole_parcels_reading_is_not_carried_to_its_cut_view():
    finder = CountingFinder()
    step = 1000.0 / FPS
    frames = [(frame(i), [cut_parcel(300.0 + step * i, 590.0 + step * i)]) for i in range(3)]  # whole, then cut
    run(ArrowMemory(finder, 4), frames)
    assert [i for i, _ in finder.reads] == [0, 1]


class TipAtTheFront(CountingFinder):
    """Answers LEFT with its tip `margin_px` inside the box's downstream end."""

    def __init__(self, margin_px: float) -> None:
        super().__init__()
        self.margin_px = margin_px

    def find(self, frame, detection):
        super().find(frame, detection)
        x0, y0, x1, y1 = detection.box_xyxy
        return ArrowDirection.LEFT, 0.9, 180.0, (x1 - self.margin_px, (y0 + y1) / 2.0)


def test_a_leaving_mark_is_carried_only_while_its_tip_stays_in_view():
    # the tip moves with the parcel's free end, 16.7 px a frame: from 60 px inside the cut end it
    # stays inside the shrinking box by a tenth of it for two frames, from 25 px it leaves it at once
    step = 1000.0 / FPS
    frames = [(frame(i), [cut_parcel(200.0 + step * i, 700.0 + step * i)]) for i in range(4)]
    far, near = TipAtTheFront(60.0), TipAtTheFront(25.0)
    answers = run(ArrowMemory(far, 4), frames)
    run(ArrowMemory(near, 4), frames)
    assert [i for i, _ in far.reads] == [0, 3]
    assert answers[1][0][3] == pytest.approx((500 + EDGE_MM / MM_PER_PX - 60.0 + step / MM_PER_PX, 150.0), abs=1.0)
    assert [i for i, _ in near.reads] == [0, 1, 2, 3]
