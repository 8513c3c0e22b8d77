"""The decision side of the line as one object: both cameras' observations in, steps out.

`Line.push(observations)` takes one camera's frame of observations (parcelorient.observe) and
returns the steps it let out: one `Step` per merged pair of top and side frames (pairing by time,
parcelorient.line.pairing), each with
    top, side   the pair's observations, numbered by parcel id (tracking in belt coordinates,
                parcelorient.line.track; None for a camera whose frame had no partner),
    decisions   one per parcel in the pair (the thesis's rule, parcelorient.line.decide: the
                history's rows),
    records     the parcels whose tracks ended with this pair, fused into one record each
                (parcelorient.line.fuse), with the tracks they were fused from.
A push returns no step while the frame's partner may still come, and several when it lets out a
backlog. `end(view)` says a camera has ended, `tick(now)` lets a stalled camera's partner frames
be decided alone, and `finish()` decides what is left and hands out every parcel still in view.

Time is the stream's own: the newest timestamp pushed (pairing by timestamp already assumes the
cameras share a clock). A camera is stalled when it has sent nothing for STALL_S of that time
while the other's frames went on; a busy machine that pauses a worker cannot make it look stalled,
so a replay decides the same pairs however fast it runs. The same object runs in
`parcelorient run` (in the decision process), in `evaluate` and in `bench` (in-process), so their
figures are figures of the code that runs. It does no I/O: where the steps go is the sinks'
business (parcelorient.sinks).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from parcelorient.line.angle_type import AngleTypes
from parcelorient.line.decide import decide_frame
from parcelorient.line.fuse import fuse
from parcelorient.line.pairing import Pair, Pairing
from parcelorient.line.sightings import FinishedTrack
from parcelorient.line.track import Tracker, TrackSettings
from parcelorient.types import Decision, FrameObservations, ParcelRecord, View

if TYPE_CHECKING:
    from parcelorient.config import Config

STALL_S = 1.0  # a camera silent this long (stream time) is stalled: the other's frames are decided alone
PAIR_TOLERANCE_S = 0.05


@dataclass(frozen=True, slots=True)
class Step:
    """What one merged pair of frames produced (see the module docstring). A step that ends the
    line (`Line.finish`) may hold records and no frames. In the Line's steps `tracks[i]` is what
    `records[i]` was fused from."""

    top: FrameObservations | None = None
    side: FrameObservations | None = None
    decisions: tuple[Decision, ...] = ()
    records: tuple[ParcelRecord, ...] = ()
    tracks: tuple[FinishedTrack, ...] = ()

    def frame(self, view: View) -> FrameObservations | None:
        return self.top if view is View.TOP else self.side

    @property
    def frames(self) -> tuple[FrameObservations, ...]:
        """The pair's frames that are there, top first."""
        return tuple(f for f in (self.top, self.side) if f is not None)


@dataclass(frozen=True, slots=True)
class LineStats:
    """What the line has done so far. `merged`, `pieces`, `flickers`, `joined`: the tracker's
    counts (observations of two touching parcels, pieces dropped, tracks too short to be a parcel,
    tracks joined as one parcel)."""

    frames: dict[View, int] = field(default_factory=lambda: {v: 0 for v in View})
    pairs: int = 0
    decisions: int = 0
    records: int = 0
    in_view: int = 0  # parcels in the last pair, the larger of the two cameras' counts
    waiting: int = 0  # frames waiting for their partner
    belt_speed_mm_s: float | None = None  # as the tracks show it
    last_decision: Decision | None = None
    last_record: ParcelRecord | None = None
    ended: frozenset[View] = frozenset()
    merged: int = 0
    pieces: int = 0
    flickers: int = 0
    joined: int = 0


class Line:
    """See the module docstring.
    `views`: the cameras the line has; a missing one counts as ended from the start, so the other's
    frames are decided alone, and the records say what only it could have told."""

    def __init__(self, tracking: TrackSettings, angle_types: AngleTypes, pair_tolerance_s: float = PAIR_TOLERANCE_S,
                 stall_s: float = STALL_S,
                 views: tuple[View, ...] = tuple(View)) -> None:
        if not views:
            raise ValueError("a line needs at least one camera")
        self.angle_types = angle_types
        self.views = frozenset(views)
        self._tracker = Tracker(tracking)
        self._pairing = Pairing(pair_tolerance_s, stall_s)
        self._stream_s = 0.0
        self._ended: frozenset[View] = frozenset(View) - self.views
        self._frames = {v: 0 for v in View}
        self._pairs = self._decisions = self._records = self._in_view = 0
        self._last_decision: Decision | None = None
        self._last_record: ParcelRecord | None = None

    @classmethod
    def from_config(cls, config: Config) -> Line:
        """The line a parcelorient.config.Config describes."""
        return cls(config.tracking, config.angle_types, config.pair_tolerance_s, views=config.views)

    def push(self, observations: FrameObservations) -> tuple[Step, ...]:
        """One camera's frame in; the steps it let out."""
        if observations.view not in self.views:
            raise ValueError(f"the {observations.view.value} camera is not one of this line's")
        self._stream_s = max(self._stream_s, observations.timestamp_s)
        self._frames[observations.view] += 1
        return self._decide(self._pairing.add(observations, self._now(), self._ended))

    def end(self, view: View) -> tuple[Step, ...]:
        """The camera has no more frames: the other's waiting frames need not wait for it."""
        self._ended = self._ended | {view}
        return self._decide(self._pairing.flush(self._now(), self._ended))

    def tick(self, now_s: float | None = None) -> tuple[Step, ...]:
        """Decide the frames whose partner camera has stalled by `now_s` (stream time; default the newest
        timestamp pushed)."""
        return self._decide(self._pairing.flush(self._now() if now_s is None else now_s, self._ended))

    def finish(self) -> tuple[Step, ...]:
        """The end of the run: every waiting frame decided, every parcel still in view handed out."""
        steps = self._decide(self._pairing.flush(self._now(), frozenset(View)))
        last = self._step(None, None, self._tracker.finish())
        return steps + ((last,) if last.records else ())

    @property
    def ended(self) -> bool:
        """Every camera of the line has ended."""
        return self._ended == frozenset(View)

    @property
    def tracks(self) -> int:
        """Parcels being tracked now."""
        return self._tracker.active

    @property
    def stats(self) -> LineStats:
        t = self._tracker
        return LineStats(frames=dict(self._frames), pairs=self._pairs, decisions=self._decisions, records=self._records,
                         in_view=self._in_view, waiting=self._pairing.waiting, belt_speed_mm_s=t.estimated_speed_mm_s,
                         last_decision=self._last_decision, last_record=self._last_record, ended=self._ended,
                         merged=t.merged, pieces=t.pieces, flickers=t.flickers, joined=t.joined)

    def _now(self) -> float:
        return self._stream_s

    def _decide(self, pairs: list[Pair]) -> tuple[Step, ...]:
        out = []
        for top, side in pairs:
            finished: list[FinishedTrack] = []
            if top is not None:
                top, done = self._tracker.update(top)
                finished += done
            if side is not None:
                side, done = self._tracker.update(side)
                finished += done
            out.append(self._step(top, side, finished))
        return tuple(out)

    def _step(self, top: FrameObservations | None, side: FrameObservations | None,
              finished: list[FinishedTrack]) -> Step:
        decisions = tuple(decide_frame(top, side, self.angle_types)) if top or side else ()
        records = tuple(fuse(track, self.angle_types, self.views) for track in finished)
        if top or side:
            self._pairs += 1
            self._in_view = max(len(top.parcels) if top else 0, len(side.parcels) if side else 0)
        self._decisions += len(decisions)
        self._records += len(records)
        self._last_decision = decisions[0] if decisions else self._last_decision
        self._last_record = records[-1] if records else self._last_record
        return Step(top, side, decisions, records, tuple(finished))
