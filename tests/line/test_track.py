"""The tracker on hand-laid observations: known parcels moving on a known belt."""

from __future__ import annotations

import pytest

from parcelorient.line.track import Tracker, TrackSettings
from parcelorient.types import NO_ARROW, BeltPlacement, FrameObservations, ParcelObservation, View

FPS = 30.0
TOP_SPAN = (-800.0, 800.0)


def obs(low, high, *, angle=30.0, truncated=False, size=True, open_low=(False,) * 3, open_high=(False,) * 3):
    centre = tuple((a + b) / 2 for a, b in zip(low, high, strict=True))
    size_mm = (high[0] - low[0], high[1] - low[1], high[2]) if size and not truncated else None
    return ParcelObservation(box_number=1, box_xyxy=(0, 0, 10, 10), confidence=0.9, angle_deg=angle,
                             arrow=NO_ARROW,
                             belt=BeltPlacement(centre, tuple(low), tuple(high), size_mm, open_low, open_high),
                             truncated=truncated)


def top_box(x: float, y: float = 0.0, length: float = 400.0, width: float = 300.0, height: float = 250.0):
    """A parcel's top face as the top camera sees it, centre (x, y)."""
    return (x - length / 2, y - width / 2, height - 5), (x + length / 2, y + width / 2, height + 5)


def side_box(x: float, y: float = 0.0, length: float = 400.0, width: float = 300.0, height: float = 250.0):
    """Its near face as a side camera at -y sees it."""
    return (x - length / 2, y - width / 2 - 10, 15.0), (x + length / 2, y - width / 2 + 10, height)


def frame(view: View, i: int, parcels, t_offset: float = 0.0, span=TOP_SPAN, camera=(0.0, 0.0, 1200.0)):
    return FrameObservations(view, i, i / FPS + t_offset, tuple(parcels), camera_mm=camera, view_x_mm=span)


def ids(f: FrameObservations) -> list[int]:
    return [p.box_number for p in f.parcels]


def run(tracker: Tracker, frames):
    out, done = [], []
    for f in frames:
        numbered, finished = tracker.update(f)
        out.append(numbered)
        done += finished
    return out, done + tracker.finish()


def test_one_parcel_keeps_its_id_through_missed_frames_and_is_handed_out_once():
    speed = 1000.0
    frames = [frame(View.TOP, i, [] if 10 <= i < 14 else [obs(*top_box(-700 + speed * i / FPS))]) for i in range(45)]
    numbered, done = run(Tracker(), frames)
    assert {n for f in numbered for n in ids(f)} == {1}
    assert len(done) == 1 and len(done[0].sightings) == 41


def test_the_belt_speed_is_estimated_from_the_tracks():
    tracker = Tracker()
    run(tracker, [frame(View.TOP, i, [obs(*top_box(-700 + 1500.0 * i / FPS))]) for i in range(20)])
    assert tracker.estimated_speed_mm_s == pytest.approx(1500.0, abs=1.0)


def test_the_speed_is_not_taken_from_a_face_that_grew_or_shrank():
    """A parcel whose face the detector sometimes takes in with its neighbour's (or cuts in two)
    moves its centre by half the difference: those views give no speed; the same face does."""
    frames = []
    for i in range(20):
        x = -700 + 1500.0 * i / FPS
        if i % 3:  # two frames in three: 200 mm of a touching parcel taken in, downstream
            (lo, _), (_, hi) = top_box(x), top_box(x + 100.0)
            frames.append(frame(View.TOP, i, [obs(lo, hi)]))
        else:
            frames.append(frame(View.TOP, i, [obs(*top_box(x))]))
    tracker = Tracker()
    run(tracker, frames)
    assert tracker.estimated_speed_mm_s == pytest.approx(1500.0, abs=1.0)


def test_a_track_no_top_face_ever_placed_is_no_parcel_where_top_faces_are_seen():
    """The side camera sees a part of a parcel hidden behind another, which the top camera never
    matches: that track is not handed out as a parcel of its own."""
    speed, frames = 1000.0, []
    for i in range(40):
        x = -700 + speed * i / FPS
        frames.append(frame(View.TOP, i, [obs(*top_box(x))]))
        lo, hi = side_box(x + 800.0, width=200.0)  # nowhere near the parcel the top camera sees
        frames.append(frame(View.SIDE, i, [obs(lo, hi, angle=None, size=False)], t_offset=0.5 / FPS))
    tracker = Tracker(TrackSettings(belt_speed_mm_s=speed))
    _, done = run(tracker, frames)
    assert len(done) == 1 and {s.view for s in done[0].sightings} == {View.TOP}
    # with no camera that sees top faces (no depth), the side camera's tracks are parcels
    side_only = [f for f in frames if f.view is View.SIDE]
    _, done = run(Tracker(TrackSettings(belt_speed_mm_s=speed)), side_only)
    assert len(done) == 1 and {s.view for s in done[0].sightings} == {View.SIDE}


def test_views_before_the_top_camera_placed_the_parcel_get_their_coverage_too():
    """The side camera looks upstream of the top camera and sees the parcel first, its lower part
    hidden behind a parcel nearer to it: those views, taken before a whole top face placed the
    parcel, cover 40% of it (100 of its 250 mm height), which is known once the track is handed out."""
    speed, side_span, frames = 1000.0, (-1800.0, -200.0), []
    for i in range(75):
        t = i / FPS
        x = -1700 + speed * t
        if TOP_SPAN[0] < x - 200 and x + 200 < TOP_SPAN[1]:
            frames.append(frame(View.TOP, i, [obs(*top_box(x))]))
        x = -1700 + speed * (t + 0.5 / FPS)
        if side_span[0] < x - 200 and x + 200 < side_span[1]:
            (lo, hi), hidden = side_box(x), 150.0
            frames.append(frame(View.SIDE, i, [obs((lo[0], lo[1], hidden), hi, angle=None, size=False)],
                                t_offset=0.5 / FPS, span=side_span, camera=(-1000.0, -1300.0, 450.0)))
    _, done = run(Tracker(TrackSettings(belt_speed_mm_s=speed)), frames)
    assert len(done) == 1
    side = [s for s in done[0].sightings if s.view is View.SIDE]
    first_top = min(s.timestamp_s for s in done[0].sightings if s.view is View.TOP)
    assert len(side) >= 20 and sum(s.timestamp_s < first_top for s in side) >= 10
    assert all(s.coverage == pytest.approx(0.4, abs=0.01) for s in side)
    assert all(s.coverage == 1.0 for s in done[0].sightings if s.view is View.TOP)


def test_a_parcel_that_leaves_the_views_is_finished_at_once():
    tracker = Tracker(TrackSettings(belt_speed_mm_s=1000.0))
    done_at = None
    for i in range(80):
        x = -700 + 1000.0 * i / FPS
        parcels = [obs(*top_box(x))] if x - 200 < TOP_SPAN[1] else []
        _, done = tracker.update(frame(View.TOP, i, parcels))
        if done:
            done_at = x
            break
    assert done_at is not None and done_at - 200 <= TOP_SPAN[1] + 30 + 1000.0 / FPS + 1e-6
    assert done[0].reason == "left the views"


def test_touching_parcels_keep_their_own_ids():
    """Two parcels end to end, then two side by side: never swapped, never merged."""
    frames = []
    for i in range(12):  # all four in view
        x = -500 + 2000.0 * i / FPS
        frames.append(frame(View.TOP, i, [obs(*top_box(x + 400)), obs(*top_box(x)),
                                          obs(*top_box(x, 320, width=320)), obs(*top_box(x, -320, width=320))]))
    numbered, done = run(Tracker(), frames)
    assert all(ids(f) == ids(numbered[0]) for f in numbered)
    assert len(set(ids(numbered[0]))) == 4 and len(done) == 4


def test_two_touching_parcels_seen_as_one_are_not_a_new_parcel():
    frames = []
    for i in range(20):
        x = -500 + 1000.0 * i / FPS
        if 8 <= i < 11:  # the detector sees one box over both
            (lo, _), (_, hi) = top_box(x), top_box(x + 400)
            parcels = [obs(lo, hi)]
        else:
            parcels = [obs(*top_box(x + 400)), obs(*top_box(x))]
        frames.append(frame(View.TOP, i, parcels))
    tracker = Tracker()
    numbered, done = run(tracker, frames)
    assert len(done) == 2 and tracker.merged == 3
    merged = [s for d in done for s in d.sightings if not s.usable]
    assert len(merged) == 3  # filed under one of them, not used to measure it
    assert ids(numbered[0]) == ids(numbered[-1])


def test_a_parcel_standing_on_a_tracked_one_is_a_parcel_of_its_own_and_a_face_within_one_is_a_piece():
    """Seen from above, a parcel on a parcel lies within the lower one's footprint: it is no piece
    of it (it is higher), while a whole face at the lower parcel's own level, within it, is."""
    frames = []
    for i in range(20):
        x = -500 + 1000.0 * i / FPS
        parcels = [obs(*top_box(x, length=600, width=400))]
        if i >= 5:  # a flat pack on it is first told apart: 300 x 200 x 45
            parcels.append(obs(*top_box(x - 100, length=300, width=200, height=295)))
        if i >= 10:  # a whole face at the lower parcel's level, within it (a rim strip the detector sized)
            parcels.append(obs(*top_box(x + 200, length=150, width=400)))
        frames.append(frame(View.TOP, i, parcels))
    tracker = Tracker()
    numbered, done = run(tracker, frames)
    assert len(done) == 2, "the lower parcel and the one on it"
    assert tracker.pieces == 10
    assert sorted(len(d.sightings) for d in done) == [15, 20]


def test_top_and_side_are_joined_by_belt_position_when_they_see_the_parcel_at_different_times():
    """The side camera looks 1 m further downstream and takes its frames half a frame later:
    it sees each parcel after the top camera has, and never in the same frame as the other one."""
    speed = 1000.0
    side_span = (200.0, 1800.0)
    frames = []
    for i in range(90):
        xs = [-700 + speed * i / FPS, -1300 + speed * i / FPS]
        frames.append(frame(View.TOP, i, [obs(*top_box(x)) for x in xs
                                          if TOP_SPAN[0] < x - 200 and x + 200 < TOP_SPAN[1]]))
        t = i / FPS + 0.5 / FPS
        xs = [-700 + speed * t, -1300 + speed * t]
        frames.append(frame(View.SIDE, i, [obs(*side_box(x), angle=None, size=False) for x in xs
                                           if side_span[0] < x - 200 and x + 200 < side_span[1]],
                            t_offset=0.5 / FPS, span=side_span, camera=(1000.0, -1300.0, 450.0)))
    _, done = run(Tracker(), frames)
    assert len(done) == 2
    for d in done:
        views = {s.view for s in d.sightings}
        assert views == {View.TOP, View.SIDE}
    assert done[0].cameras_mm[View.SIDE] == (1000.0, -1300.0, 450.0)


def test_a_side_view_that_reaches_above_the_parcel_shows_a_taller_one_behind_and_is_not_used():
    """Two parcels side by side across the belt: a low one (150 mm) nearer the side camera and a
    tall one (400 mm) behind it. In every other frame the side camera takes the tall one's face
    over the low one for part of it: one view from the low one's near face to the tall one's,
    400 mm high. Filed under the low parcel, such a view is no view of it alone; and the low
    one's own views (15 to 150 mm up) cover 135 of the 155 mm its top faces reach, not of the
    400 mm those views reached."""
    speed = 1000.0
    frames = []
    for i in range(40):
        x = -700 + speed * i / FPS
        near, far = top_box(x, -150.0, 400.0, 200.0, 150.0), top_box(x, 150.0, 400.0, 300.0, 400.0)
        frames.append(frame(View.TOP, i, [obs(*near), obs(*far)]))
        lo, hi = side_box(x, -150.0, 400.0, 200.0, 150.0)
        if i % 2:
            hi = (hi[0], 0.0, 400.0)  # on to the tall one's near face, and up it
        frames.append(frame(View.SIDE, i, [obs(lo, hi, angle=None, size=False)], camera=(0.0, -1300.0, 450.0)))
    _, done = run(Tracker(TrackSettings(belt_speed_mm_s=speed)), frames)
    assert len(done) == 2
    low = next(d for d in done if any(s.view is View.SIDE for s in d.sightings))
    side = [s for s in low.sightings if s.view is View.SIDE]
    assert len(side) == 40
    assert [s.usable for s in side] == [i % 2 == 0 for i in range(40)]
    assert all(s.coverage == pytest.approx(135.0 / 155.0, abs=0.005) for s in side[::2])
    assert all(s.usable for s in low.sightings if s.view is View.TOP)


def test_a_parcel_entering_cut_by_the_image_edge_stays_one_parcel():
    """While it comes into view its box grows from the edge; the track is open on that side."""
    frames = []
    for i in range(25):
        x = -900 + 1000.0 * i / FPS
        lo, hi = top_box(x)
        cut = lo[0] < TOP_SPAN[0]
        lo = (max(lo[0], TOP_SPAN[0]), lo[1], lo[2])
        frames.append(frame(View.TOP, i, [obs(lo, hi, truncated=cut, open_low=(cut, False, False))]))
    numbered, done = run(Tracker(), frames)
    assert {n for f in numbered for n in ids(f)} == {1}
    assert len(done) == 1


def test_a_view_within_a_placed_parcel_at_its_level_is_a_piece_of_it_not_a_second_parcel():
    """For its first three frames the detector sees one parcel twice: its top face, placed 25 mm
    downstream of where it is (an open flap over its front edge), and the parcel without a level
    top. The second lies within the parcel the first placed, at its level: a piece of it, not a
    parcel of its own (the one track it started in the first frame is a flicker). Stood on each
    other (another height), they stay two."""
    def frames(second_height: float):
        out = []
        for i in range(25):
            x = -500 + 1000.0 * i / FPS
            if i < 3:
                parcels = [obs(*top_box(x + 25.0)), obs(*top_box(x, height=second_height), size=False)]
            else:
                parcels = [obs(*top_box(x, height=second_height))]
            out.append(frame(View.TOP, i, parcels))
        return out
    tracker = Tracker(TrackSettings(belt_speed_mm_s=1000.0))
    _, done = run(tracker, frames(250.0))
    assert len(done) == 1 and len(done[0].sightings) == 25
    assert tracker.pieces == 2 and tracker.flickers == 1
    _, done = run(Tracker(TrackSettings(belt_speed_mm_s=1000.0)), frames(400.0))
    assert len(done) == 2


def test_the_side_cameras_views_go_to_the_parcel_a_top_face_placed_not_to_a_box_grown_over_two():
    """The side camera sees a parcel before the top camera does, and in its first view takes in a
    low parcel in front of it (its box reaches 200 mm nearer the camera). The track those views
    started spans both parcels across the belt, so the parcel's top face, once seen, places a
    track of its own. The side camera's later views of the parcel lie within both: they are the
    parcel's whose top face placed it, and its record holds them."""
    speed = 1000.0
    frames = []
    for i in range(40):
        x = -700 + speed * i / FPS
        if i >= 8:
            frames.append(frame(View.TOP, i, [obs(*top_box(x))]))
        lo, hi = side_box(x)
        if i == 0:
            lo = (lo[0], lo[1] - 200.0, lo[2])
        frames.append(frame(View.SIDE, i, [obs(lo, hi, angle=None, size=False)], camera=(0.0, -1300.0, 450.0)))
    _, done = run(Tracker(TrackSettings(belt_speed_mm_s=speed)), frames)
    assert len(done) == 1
    side = [s.frame_index for s in done[0].sightings if s.view is View.SIDE]
    assert side == list(range(8, 40))


def test_a_placed_parcel_is_not_moved_by_a_part_of_it_while_the_speed_is_unknown():
    """Before the belt's speed is known, a track's box is moved by how far each new view lies from
    it. The side camera sees only the downstream 30% of the parcel's near face (the rest is hidden
    behind a parcel in front), 140 mm from the middle of the box its top face placed: that view
    does not say the parcel moved, and the top camera's next view of it is the same parcel."""
    frames = []
    for i in range(7):
        x = -300 + 1000.0 * i / FPS
        frames.append(frame(View.TOP, i, [obs(*top_box(x))]))
        lo, hi = side_box(x)
        lo = (hi[0] - 120.0, lo[1], lo[2])
        frames.append(frame(View.SIDE, i, [obs(lo, hi, angle=None, size=False)], camera=(0.0, -1300.0, 450.0)))
    tracker = Tracker()
    numbered, done = run(tracker, frames)
    assert tracker.estimated_speed_mm_s is None, "the speed stays unknown over these frames"
    assert {n for f in numbered for n in ids(f)} == {1}
    assert len(done) == 1


def test_a_flicker_is_not_a_parcel():
    tracker = Tracker()
    _, done = run(tracker, [frame(View.TOP, 0, [obs(*top_box(0))]), frame(View.TOP, 1, [])])
    assert done == [] and tracker.flickers == 1


def test_observations_without_a_placement_keep_their_numbers():
    plain = ParcelObservation(2, (0, 0, 10, 10), 0.9, None, NO_ARROW)
    numbered, done = Tracker().update(frame(View.TOP, 0, [plain]))
    assert ids(numbered) == [2] and done == []


@pytest.mark.parametrize("kwargs", [dict(belt_speed_mm_s=-1.0), dict(gate_mm=0.0), dict(lost_after_s=0.0),
                                    dict(min_observations=0), dict(max_speed_mm_s=0.0)])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        TrackSettings(**kwargs)
