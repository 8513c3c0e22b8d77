"""One identity per parcel: tracking in belt coordinates across frames and both cameras.

The thesis numbered boxes by their order in each frame and merged the cameras by that number
(thesis 4.3.12.2); with two parcels in view, or a parcel seen by one camera before the other,
the numbers stop naming the same parcel. Here every observation is placed in the belt frame
(parcelorient.placement) and a track is a parcel's box in the belt frame, moving downstream with
the belt. Both cameras' observations update the same tracks, so the top and side views of a
parcel are joined by where and when they were seen, not by list position.

Matching (`Tracker.update`, one camera's frame at a time, in time order):
    predict  every track's box to the frame's time: x moves by belt speed x elapsed time (the
             configured speed, or the one estimated from the tracks; before there is one, every
             speed from 0 to `max_speed_mm_s` is tried);
    cost     per axis, how far one box sticks out of the other (the smaller of "observation in
             track" and "track in observation", less `tolerance_mm`): a camera sees all or part
             of a parcel (the side camera its near face, an entering parcel its front), never
             another parcel; plus a tenth of the distance of the centres along the belt;
    assign   the least total cost (Hungarian), a pair only when its cost is within `gate_mm`;
             an observation within a track a whole top face placed, and no higher than that
             face, is that parcel's, and goes to no track only other views placed (one the side
             camera started before the top camera saw the parcel may have grown over two parcels
             seen as one).
An observation that holds two or more tracks placed by a whole top face (across the belt and
along it, and as high as they are: a parcel standing on the one it shows is no second parcel
in it) is two touching parcels seen as one: it joins the nearest track but is not used to
measure it. An unassigned observation that lies within a track matched in the same frame is a
piece of that parcel and is dropped; one that shows a whole top face of its own is a piece
only of a track a whole top face measured, and only at that face's level (a parcel standing
on it, or one beside it where the track's box had grown over it, is not; nor one whose height
only the box reaches, raised by a side view of a stack). Any other unassigned observation
starts a track. Two tracks whose boxes turn out to lie one within the other, and
which no camera ever saw in one frame, are one parcel seen first in pieces (or by each camera
before either saw it whole): they are joined under the older id. So are two tracks that whole
top faces placed as the same box (each within the other, height and all: not a parcel standing
on another, a taller one beside it, or two touching ones once seen as one), where no camera ever
saw both whole top faces in one frame: one parcel that began as two tracks while it came into
view (a flap, or the part first seen of it, started one), each then measured by its whole top
face in turn.

A track's box is the parcel's footprint once a whole top face has been seen (its corners, not
the seen surface, which includes the side a camera sees in perspective); before that, the union
of what was seen, open on the sides cut by an image's edge. While the belt's speed is unknown, a
box is moved by how far each new view lies from it, except a box whole top faces placed: only the
next whole top face moves it (the side camera's view of a part of the parcel does not say how
far the parcel has moved). The belt speed is the median of the moves of whole top faces, each
over at least SPEED_BASELINE_S.

A track ends when its box has left every camera's view downstream, or when no camera has seen
it for `lost_after_s`; it is handed out then (`FinishedTrack`) if it was seen at least
`min_observations` times, once at least whole (less is a flicker, or a sliver at a view's edge,
not a parcel), and, on a line where a camera places parcels by their whole top faces, if one
placed it (a parcel crosses that camera's view; a track no top face ever placed is a part of a
parcel hidden behind others, or of two seen as one, not a parcel of its own). A view handed out
with it that reaches higher than its whole top faces (by more than `tolerance_mm`) shows more
than this parcel - a taller one behind it that the side camera saw over it and took for one with
it, or one standing on it - and is not usable to measure or read it. Observations
without a placement (an uncalibrated camera) are not tracked and keep the thesis's per-frame
number.
"""

from __future__ import annotations

import statistics
from collections import deque
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import linear_sum_assignment

from parcelorient.config_keys import key, not_a_key
from parcelorient.line.boxes import BoxFit, TrackState, box_of, coverage, fit_boxes, placement_of, sticks_out
from parcelorient.line.sightings import FinishedTrack, Sighting
from parcelorient.types import FrameObservations, ParcelObservation, Point3, View

UNKNOWN_SPEED_STEPS = 9  # speeds tried between 0 and max_speed_mm_s while none is known
MIN_SPEED_SAMPLES = 5
SPEED_BASELINE_S = 0.1
SAME_FACE_MM = 15.0  # a whole top face this close in length and width to an earlier one is the same face
WHOLE_KEPT = 64


@dataclass(frozen=True, slots=True)
class TrackSettings:
    """belt_speed_mm_s: the belt's speed, or 0 to estimate it from the tracks.
    max_speed_mm_s: the fastest the belt can run (bounds the search while no speed is known).
    tolerance_mm: how far a box may stick out of another's and still count as inside it.
    gate_mm: the largest matching cost accepted. lost_after_s: a track nobody saw this long ends.
    min_observations: the fewest sightings for a track to be a parcel."""

    belt_speed_mm_s: float = key(0.0, "the belt's speed, m/s; 0: estimated from the tracks (shown live)",
                                 details="the estimate is the median of recent moves of whole top faces",
                                 toml="belt_speed_m_s", scale=1000.0, check=(lambda v: v >= 0, ">= 0 (0: estimate it)"))
    max_speed_mm_s: float = not_a_key("from [measure] max_belt_speed_m_s (Config.tracking)", 2500.0)
    tolerance_mm: float = key(30.0, "how far one box may stick out of another and still lie inside it, mm")
    gate_mm: float = key(60.0, "the largest matching cost accepted, mm")
    lost_after_s: float = key(0.5, "a parcel no camera has seen this long, seconds, is finished")
    min_observations: int = key(3, "the fewest sightings (one of them whole) of a parcel for a record "
                                "(fewer: a flicker)")

    def __post_init__(self) -> None:
        for name, ok, what in (("belt_speed_mm_s", self.belt_speed_mm_s >= 0, ">= 0 (0: estimate it)"),
                               ("max_speed_mm_s", self.max_speed_mm_s > 0, "> 0"),
                               ("tolerance_mm", self.tolerance_mm >= 0, ">= 0"), ("gate_mm", self.gate_mm > 0, "> 0"),
                               ("lost_after_s", self.lost_after_s > 0, "> 0"),
                               ("min_observations",
                                isinstance(self.min_observations, int) and self.min_observations >= 1,
                                "an integer >= 1")):
            if not ok:
                raise ValueError(f"{name} = {getattr(self, name)!r} must be {what}")


class Tracker:
    """See the module docstring. One Tracker per line: it sees both cameras' frames."""

    def __init__(self, settings: TrackSettings | None = None) -> None:
        self.settings = settings or TrackSettings()
        self._tracks: list[TrackState] = []
        self._next_id = 1
        self._speeds: deque[float] = deque(maxlen=200)
        self._exit_x: dict[View, float] = {}
        self._cameras: dict[View, Point3] = {}
        self._now_s: float | None = None
        self.merged = 0  # observations that held two touching parcels
        self.pieces = 0  # observations dropped as a piece of a parcel already matched
        self.flickers = 0  # tracks too short to be a parcel
        self.joined = 0  # tracks found to be the same parcel as another, and joined to it
        self.measuring = False  # a camera has placed a parcel by its whole top face

    @property
    def estimated_speed_mm_s(self) -> float | None:
        """The belt speed the tracks show, once there are enough: the median of recent moves of
        whole top faces, each over at least SPEED_BASELINE_S."""
        if len(self._speeds) < MIN_SPEED_SAMPLES:
            return None
        return float(statistics.median(self._speeds))

    @property
    def active(self) -> int:
        return len(self._tracks)

    def _speed(self) -> float | None:
        return self.settings.belt_speed_mm_s or self.estimated_speed_mm_s

    def update(self, frame: FrameObservations) -> tuple[FrameObservations, list[FinishedTrack]]:
        """The frame with each placed observation numbered by its parcel id, and the tracks that ended."""
        if frame.camera_mm is not None:
            self._cameras[frame.view] = frame.camera_mm
        if frame.view_x_mm is not None:
            self._exit_x[frame.view] = frame.view_x_mm[1]
        t = frame.timestamp_s
        self._now_s = t if self._now_s is None else max(self._now_s, t)
        placed = [i for i, p in enumerate(frame.parcels) if p.belt is not None]
        numbered: list[ParcelObservation | None] = list(frame.parcels)
        if placed:
            updated = []
            for i, track, usable, merged in self._assign(frame, placed):
                if track is None:
                    numbered[i] = None
                    continue
                obs = frame.parcels[i]
                numbered[i] = replace(obs, box_number=track.id)
                self._absorb(track, frame, obs, usable, merged)
                updated.append(track)
            renamed = self._join_twins(updated, t)
            for i in placed:
                o = numbered[i]
                if o is not None and o.box_number in renamed:
                    numbered[i] = replace(o, box_number=renamed[o.box_number])
        out = replace(frame, parcels=tuple(p for p in numbered if p is not None))
        return out, self._finished()

    def _join_twins(self, updated: list[TrackState], t: float) -> dict[int, int]:
        """Join tracks that turn out to be one parcel: their boxes lie one within the other, and
        no camera ever saw both in one frame (a parcel first seen in pieces, or by the two cameras
        before either saw it whole), or whole top faces placed both as one box, and no camera
        saw both of them whole in one frame (see the module docstring). The older id stays;
        returns {dropped id: kept id}."""
        renamed: dict[int, int] = {}
        if not updated or len(self._tracks) < 2:
            return renamed
        tol = self.settings.tolerance_mm
        speed = self._speed() or 0.0
        tracks = list(self._tracks)
        step = np.array([[speed * (t - tr.t_s), 0.0, 0.0] for tr in tracks])
        low = np.array([tr.low for tr in tracks]) + step  # (K, 3), all at time t
        high = np.array([tr.high for tr in tracks]) + step
        open_low = np.array([tr.open_low for tr in tracks])
        open_high = np.array([tr.open_high for tr in tracks])
        index = {id(tr): k for k, tr in enumerate(tracks)}
        for a in updated:
            if a.id in renamed or id(a) not in index:
                continue
            k = index[id(a)]
            out_of = sticks_out(low[k], high[k], low, high, open_low, open_high, tol)  # (K, 3): a out of each
            holds = sticks_out(low, high, low[k], high[k], open_low[k], open_high[k], tol)  # each out of a
            inside = np.minimum(out_of, holds)[:, :2].sum(axis=1) == 0
            inside[k] = False
            same = np.maximum(out_of, holds).sum(axis=1) == 0  # each within the other: one box, height and all
            candidates = [(tracks[j], bool(same[j])) for j in np.flatnonzero(inside) if tracks[j].id not in renamed]
            if not candidates:
                continue
            seen_a, whole_a = _frames_of(a)
            for b, same_box in candidates:
                seen_b, whole_b = _frames_of(b)
                if seen_a & seen_b and not (a.measured and b.measured and same_box and not whole_a & whole_b):
                    continue
                keep, drop = (a, b) if a.id < b.id else (b, a)
                if drop.measured and not keep.measured:
                    keep.low, keep.high = drop.shifted(speed * (t - drop.t_s))
                    keep.open_low, keep.open_high = drop.open_low.copy(), drop.open_high.copy()
                    keep.t_s, keep.measured = t, True
                keep.face_mm = max(keep.face_mm, drop.face_mm)
                keep.sightings = sorted(keep.sightings + drop.sightings, key=lambda s: s.timestamp_s)
                keep.last_seen_s = max(keep.last_seen_s, drop.last_seen_s)
                self._tracks.remove(drop)
                renamed[drop.id] = keep.id
                self.joined += 1
                if drop is a:
                    break
        return renamed

    def finish(self) -> list[FinishedTrack]:
        """Every track still open (the end of the run), handed out as if it had left the views."""
        done = [self._hand_out(tr, "end of run") for tr in self._tracks]
        self._tracks = []
        return [d for d in done if d is not None]

    # -- matching ---------------------------------------------------------------------------------
    def _assign(self, frame: FrameObservations, placed: list[int]) -> list[tuple[int, TrackState | None, bool, bool]]:
        """(observation index, its track or None to drop it, usable, merged) for every placed observation."""
        s = self.settings
        tracks = self._tracks
        obs = [frame.parcels[i] for i in placed]
        if tracks:
            shifts = self._shifts(np.array([frame.timestamp_s - tr.t_s for tr in tracks]))  # (K, S)
            fit = fit_boxes(obs, tracks, shifts, s.tolerance_mm, s.gate_mm)
        else:
            fit = BoxFit.empty(len(obs))
        cost, holds, within, level = fit.cost, fit.holds, fit.within, fit.level
        gated = cost <= s.gate_mm
        merged = {j for j in range(len(obs)) if np.count_nonzero(holds[j] & gated[j]) >= 2}
        pairs: dict[int, int] = {}
        if tracks:
            free = np.where(gated, cost, 1e9)
            free[sorted(merged)] = 1e9
            rows, cols = linear_sum_assignment(free)
            pairs = {int(j): int(k) for j, k in zip(rows, cols, strict=True) if free[j, k] < 1e9}
        out: list[tuple[int, TrackState | None, bool, bool]] = []
        matched = set(pairs.values())
        for j, i in enumerate(placed):
            if j in pairs:
                out.append((i, tracks[pairs[j]], not obs[j].truncated, False))
            elif j in merged:  # two touching parcels seen as one: filed under the nearest, not measured
                self.merged += 1
                free_tracks = [k for k in np.argsort(cost[j]) if holds[j, k] and gated[j, k] and k not in matched]
                if free_tracks:
                    matched.add(int(free_tracks[0]))
                out.append((i, tracks[int(free_tracks[0])] if free_tracks else None, False, True))
            elif any(gated[j, k] and (level[j, k] if placement_of(obs[j]).size_mm else within[j, k]) for k in matched):
                self.pieces += 1
                out.append((i, None, False, False))
            else:
                track = self._new_track(frame.timestamp_s, box_of(placement_of(obs[j])))
                out.append((i, track, not obs[j].truncated, False))
        return out

    def _shifts(self, dt: np.ndarray) -> np.ndarray:
        """(K, S): the moves along the belt tried for each track, `dt` (K,) seconds on."""
        speed = self._speed()
        if speed is not None:
            return (speed * dt)[:, None]
        return dt[:, None] * np.linspace(0.0, self.settings.max_speed_mm_s, UNKNOWN_SPEED_STEPS)[None, :]

    def _new_track(self, t: float, box: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]) -> TrackState:
        track = TrackState(self._next_id, box[0].copy(), box[1].copy(), box[2].copy(), box[3].copy(), t, t)
        self._next_id += 1
        self._tracks.append(track)
        return track

    def _absorb(self, track: TrackState, frame: FrameObservations, obs: ParcelObservation, usable: bool,
                merged: bool) -> None:
        """Move the track to the frame's time and fold the observation into its box (a merged
        observation, of two parcels, only moves it). While the belt's speed is unknown, a box a
        whole top face placed stays where and when it was placed until the next such face: a
        part of the parcel (the side camera's near face) does not say how far it has moved."""
        t = frame.timestamp_s
        belt = placement_of(obs)
        o_low, o_high, o_open_low, o_open_high = box_of(belt)
        whole = usable and belt.size_mm is not None
        speed = self._speed()
        if track.sightings and (speed is not None or whole or not track.measured):
            dx = speed * (t - track.t_s) if speed is not None else self._fitted_shift(track, obs)
            track.low, track.high = track.shifted(dx)
            track.t_s = t
        if whole:  # the whole top face: it says where the parcel is
            track.low[:2], track.high[:2] = o_low[:2], o_high[:2]
            track.open_low[:2] = track.open_high[:2] = False
            track.low[2], track.high[2] = min(track.low[2], o_low[2]), max(track.high[2], o_high[2])
            track.face_mm = max(track.face_mm, float(belt.centre_mm[2]))
            track.measured = self.measuring = True
        elif track.measured:  # other views only tell its height
            track.low[2], track.high[2] = min(track.low[2], o_low[2]), max(track.high[2], o_high[2])
        elif not merged:  # a part of the parcel, which may reach further where the view was cut
            track.low, track.high = np.minimum(track.low, o_low), np.maximum(track.high, o_high)
            track.open_low |= o_open_low
            track.open_high |= o_open_high
        track.last_seen_s = max(track.last_seen_s, t)
        track.sightings.append(Sighting(frame.view, frame.frame_index, t, obs, usable))
        self._speed_sample(track, frame.view, t, obs, usable)

    def _speed_sample(self, track: TrackState, view: View, t: float, obs: ParcelObservation, usable: bool) -> None:
        """A belt speed from how far the centre of the parcel's whole top face has moved since this
        camera first saw the face as large as now (within SAME_FACE_MM: not a touching parcel's
        face taken in, nor a piece of it), at least SPEED_BASELINE_S before (a longer baseline, a
        smaller error). Other views are left out: what is seen of a parcel cut by the image's
        edge, or of its sides in perspective, does not move with it."""
        belt = placement_of(obs)
        if not usable or belt.size_mm is None:
            return
        x, size = belt.centre_mm[0], np.asarray(belt.size_mm[:2])
        seen = track.whole.setdefault(view, deque(maxlen=WHOLE_KEPT))
        for t0, x0, size0 in seen:  # the earliest sighting of the same face
            if t - t0 < SPEED_BASELINE_S:
                break
            if np.all(np.abs(size - size0) <= SAME_FACE_MM):
                self._speeds.append((x - x0) / (t - t0))
                break
        seen.append((t, x, size))

    def _fitted_shift(self, track: TrackState, obs: ParcelObservation) -> float:
        """Without a known speed: the move that best lays the track's box over the observation."""
        centre_t = (track.low[0] + track.high[0]) / 2
        belt = placement_of(obs)
        centre_o = (belt.low_mm[0] + belt.high_mm[0]) / 2
        return float(np.clip(centre_o - centre_t, 0.0, None))

    # -- ending -----------------------------------------------------------------------------------
    def _finished(self) -> list[FinishedTrack]:
        if self._now_s is None:
            return []
        exit_x = max(self._exit_x.values()) if self._exit_x else None
        speed = self._speed() or 0.0
        done, keep = [], []
        for tr in self._tracks:
            low_x = tr.low[0] + speed * (self._now_s - tr.t_s)
            if exit_x is not None and low_x > exit_x + self.settings.tolerance_mm:
                done.append((tr, "left the views"))
            elif self._now_s - tr.last_seen_s > self.settings.lost_after_s:
                done.append((tr, "lost"))
            else:
                keep.append(tr)
        self._tracks = keep
        return [f for f in (self._hand_out(tr, why) for tr, why in done) if f is not None]

    def _hand_out(self, track: TrackState, reason: str) -> FinishedTrack | None:
        if (len(track.sightings) < self.settings.min_observations or not any(s.usable for s in track.sightings)
                or (self.measuring and not track.measured)):
            self.flickers += 1
            return None
        sightings = tuple(track.sightings)
        if track.measured:
            speed = self._speed() or 0.0
            top_mm = max(p.high_mm[2] for s in sightings  # its whole top faces, of any track joined into it too
                         if s.usable and (p := placement_of(s.observation)).size_mm is not None)
            sightings = tuple(self._judged(track, s, speed, top_mm) for s in sightings)
        return FinishedTrack(track.id, sightings, dict(self._cameras), reason)

    def _judged(self, track: TrackState, s: Sighting, speed: float, top_mm: float) -> Sighting:
        """A sighting of a track a whole top face placed, against the box those faces placed (as
        high as the highest of them, `top_mm`, not as high as other views reached): its coverage,
        and whether it is usable. A view, other than of a whole top face, that reaches higher than
        them by more than tolerance_mm shows more than this parcel (a taller one behind it, seen
        over it by the side camera and taken for one with it, or one standing on it) and is not."""
        low, high = track.shifted(speed * (s.timestamp_s - track.t_s))
        high[2] = top_mm
        belt = placement_of(s.observation)
        above = belt.size_mm is None and belt.high_mm[2] > top_mm + self.settings.tolerance_mm
        return replace(s, coverage=coverage(low, high, s.observation), usable=s.usable and not above)


def _frames_of(track: TrackState) -> tuple[set[tuple[View, int]], set[tuple[View, int]]]:
    """The (camera, frame) pairs that saw the track, and those that saw its whole top face."""
    seen = {(s.view, s.frame_index) for s in track.sightings}
    whole = {(s.view, s.frame_index) for s in track.sightings if s.usable and placement_of(s.observation).size_mm}
    return seen, whole
