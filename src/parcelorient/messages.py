"""What crosses a process boundary: small frozen messages, and the policy of a full queue.

camera worker -> decision process   Hello, Observed, EndOfStream, WorkerFailed
decision process -> main process    Status (a few times a second and once at the end), WorkerFailed
camera worker -> dashboard          Picture
decision process -> dashboard       Tracked, Decided
dashboard -> camera worker          RoiChange
Frames never cross: they stay in the camera process. A camera's end is an explicit EndOfStream,
never a sentinel. Messages to the dashboard are sent without waiting (`send`): what does not fit
is dropped, so the page can never slow the line; the CSV files have every row.
"""

from __future__ import annotations

import enum
import queue
from dataclasses import dataclass, field

from parcelorient.line.line import LineStats
from parcelorient.types import Decision, FrameObservations, ParcelRecord, View


class QueuePolicy(enum.Enum):
    """What a camera worker does when the queue to the decision process is full."""

    DROP_OLDEST = "drop-oldest"  # drop the oldest waiting observation (counted and shown), never a control message
    BLOCK = "block"  # wait: the camera falls behind instead


@dataclass(frozen=True, slots=True)
class Hello:
    """First message of a camera worker: its source is open."""

    view: View
    description: str
    length: int | None


@dataclass(frozen=True, slots=True)
class Observed:
    """One camera frame's observations; `dropped`: this camera's observations dropped so far
    (QueuePolicy.DROP_OLDEST); `captured_s`: when the frame was read (monotonic clock)."""

    observations: FrameObservations
    dropped: int
    captured_s: float


@dataclass(frozen=True, slots=True)
class EndOfStream:
    """A camera worker's source has no more frames (or it was told to stop)."""

    view: View
    frames: int
    reason: str = "end of source"


@dataclass(frozen=True, slots=True)
class WorkerFailed:
    """A worker cannot go on, with a message a user can act on (`view`: None for the decision process)."""

    view: View | None
    message: str


@dataclass(frozen=True, slots=True)
class CameraHealth:
    """One camera as the decision process sees it."""

    source: str = ""  # what its frames come from (Hello)
    frames: int = 0
    fps: float = 0.0  # over its last 30 frames' arrivals
    dropped: int = 0
    process_ms: float = 0.0  # the camera stage's time on its last frame
    latency_ms: float = 0.0  # from capture to decision, its last frame
    frame_age_s: float | None = None  # since its last frame came
    ended: bool = False


@dataclass(frozen=True, slots=True)
class Status:
    """What the decision process reports to the main process (`cameras`: the line's); `done` on the last report."""

    cameras: dict[View, CameraHealth] = field(default_factory=lambda: {v: CameraHealth() for v in View})
    line: LineStats = field(default_factory=LineStats)
    done: bool = False


@dataclass(frozen=True, slots=True)
class Picture:
    """A camera worker's frame as the dashboard shows it: `jpeg` is `width` pixels wide; `size` is
    the frame's own (w, h), in whose pixels overlays and regions of interest are given. `roi_uv` is
    the region of interest the worker applies now."""

    view: View
    frame_index: int
    timestamp_s: float
    jpeg: bytes
    size: tuple[int, int]
    roi_uv: tuple[tuple[float, float], ...]


@dataclass(frozen=True, slots=True)
class Tracked:
    """One camera frame's parcels, numbered by their parcel ids (after tracking), as the page draws them."""

    view: View
    frame_index: int
    timestamp_s: float
    parcels: tuple[dict, ...]


@dataclass(frozen=True, slots=True)
class Decided:
    """The history rows of one merged pair of frames, and the parcel records that ended with it."""

    decisions: tuple[Decision, ...]
    records: tuple[ParcelRecord, ...]


@dataclass(frozen=True, slots=True)
class RoiChange:
    """A new region of interest for one camera ([] for none), full-frame pixels."""

    view: View
    roi_uv: tuple[tuple[float, float], ...]


def _droppable(item: object) -> bool:
    """An observation or a routine status report may be dropped; a control message never is."""
    return isinstance(item, Observed) or (isinstance(item, Status) and not item.done)


def put(q, item: object, policy: QueuePolicy) -> int:
    """Put with the queue policy; returns how many waiting items were dropped to make room."""
    if policy is QueuePolicy.BLOCK:
        q.put(item)
        return 0
    dropped = 0
    while True:
        try:
            q.put_nowait(item)
            return dropped
        except queue.Full:
            try:
                oldest = q.get_nowait()
            except queue.Empty:
                continue
            if _droppable(oldest):
                dropped += 1
            else:
                q.put(oldest)


def send(q, item: object) -> bool:
    """Put without waiting; False (the item dropped) when the queue is full."""
    try:
        q.put_nowait(item)
        return True
    except queue.Full:
        return False
