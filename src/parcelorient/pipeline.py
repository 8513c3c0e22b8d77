"""Wiring: one worker process per camera and a decision process, joined by a bounded queue.

The decision process tracks every parcel in belt coordinates (parcelorient.track), writes the
per-frame history with the parcel's id as its box number, and a parcel record (parcelorient.fuse)
to parcels.csv as each parcel leaves the views.

Camera workers (capture, detect, measure) send small FrameObservations, never frames. The thesis
gave each camera its own queue; here both feed one bounded queue, so the decision process can
block on a single get with a timeout. When it is full a worker applies the configured policy
(drop-oldest: the oldest waiting observation is dropped and counted; block: the camera waits).
End of a source is an explicit EndOfStream; Ctrl-C, SIGTERM and --duration set a stop event that
every process honours, and the decision process writes every observation it received before it
exits.

With the live dashboard (parcelorient.dashboard), camera workers also offer it a few pictures a
second and take new regions of interest from it, and the decision process sends it every frame's
tracked parcels, the rows and the records; all of it through bounded queues that are never
waited on, so the dashboard can drop what it cannot take but never slow the line.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import queue
import signal
import time
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Callable

from parcelorient.config import Config
from parcelorient.decide import decide_frame
from parcelorient.fuse import fuse
from parcelorient.sinks.csv import HistoryCsv, HistoryError, ParcelsCsv
from parcelorient.track import FinishedTrack, Tracker
from parcelorient.sources.base import SourceError
from parcelorient.types import EndOfStream, FrameObservations, ParcelRecord, View, WorkerFailed

log = logging.getLogger(__name__)
STALL_S = 1.0  # a camera silent this long is treated as stalled: the other's frames are decided alone


@dataclass(frozen=True, slots=True)
class Status:
    """What the decision process reports to the main process, a few times a second."""

    frames: dict[str, int] = field(default_factory=dict)
    fps: dict[str, float] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)
    process_ms: dict[str, float] = field(default_factory=dict)
    in_view: int = 0
    rows: int = 0
    last_decision: str = ""
    sources: dict[str, str] = field(default_factory=dict)
    ended: tuple[str, ...] = ()
    done: bool = False
    parcels: int = 0  # parcel records written
    last_parcel: str = ""
    belt_speed_mm_s: float | None = None  # as the tracks show it
    latency_ms: dict[str, float] = field(default_factory=dict)  # capture to decision, per camera
    frame_age_s: dict[str, float] = field(default_factory=dict)  # since each camera's last frame came


@dataclass(frozen=True, slots=True)
class RunSummary:
    status: Status
    error: str | None
    elapsed_s: float
    stopped_by: str


@dataclass(frozen=True, slots=True)
class Hello:
    """First message of a camera worker: its source is open."""

    view: View
    description: str
    length: int | None


def _put(q, item, policy: str) -> int:
    """Put with the queue policy; returns how many items were dropped to make room."""
    if policy == "block":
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
            if isinstance(oldest, (tuple, Status)) and not getattr(oldest, "done", False):
                dropped += 1  # an observation or a routine status report: drop it
            else:  # a control message (Hello, EndOfStream, WorkerFailed, the final status) is never dropped
                q.put(oldest)


def camera_worker(config: Config, view: View, out_q, stop, serial: str | None = None, picture_q=None,
                  control_q=None) -> None:
    """Capture, detect and measure one camera until the source ends or `stop` is set. With a
    dashboard, offer it pictures on `picture_q` and take new regions of interest from `control_q`."""
    import cv2

    from parcelorient.dashboard.feed import PicturePublisher
    from parcelorient.observe import CameraStage
    from parcelorient.sources.factory import open_source

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process turns Ctrl-C into `stop`
    cv2.setNumThreads(1)
    frames = 0
    dropped = 0
    reason = "end of source"
    try:
        stage = CameraStage.from_config(config, config.cameras[view])
        roi = tuple(tuple(p) for p in config.cameras[view].roi)
        pictures = None if picture_q is None else PicturePublisher(picture_q, config.dashboard.frames_per_s,
                                                                      config.dashboard.width)
        with open_source(config, view, serial) as source:
            out_q.put(Hello(view, source.description, source.length), timeout=10)
            while True:
                if stop.is_set():
                    reason = "stopped"
                    break
                if control_q is not None and not control_q.empty():
                    roi, stage = _new_roi(config, view, control_q, roi, stage)
                frame = source.read()
                if frame is None:
                    break
                captured = time.monotonic()
                obs, _ = stage.process(frame)
                frames += 1
                dropped += _put(out_q, (obs, dropped, captured), config.queue.policy)
                if pictures is not None:
                    pictures.offer(frame, roi)
        out_q.put(EndOfStream(view, frames, reason), timeout=10)
    except SourceError as e:
        out_q.put(WorkerFailed(view, str(e)), timeout=10)
    except Exception as e:  # a bug: report it in one line, keep the traceback in the log
        log.exception("camera worker %s failed", view.value)
        out_q.put(WorkerFailed(view, f"{view.value} camera worker failed: {e!r}"), timeout=10)


def _new_roi(config: Config, view: View, control_q, roi, stage):
    """The latest region of interest on `control_q` and a camera stage that applies it."""
    from parcelorient.observe import CameraStage

    while True:
        try:
            roi = control_q.get_nowait().roi_uv
        except queue.Empty:
            break
    camera = replace(config.cameras[view], roi=roi)
    log.info("%s camera: region of interest %s", view.value, list(roi) or "none (the belt area)")
    return roi, CameraStage.from_config(config, camera)


class _Pairing:
    """Matches top and side observations by timestamp. A frame is decided without a partner once
    no partner can come: the other camera has sent a later frame, has ended, or has stalled."""

    def __init__(self, tolerance_s: float) -> None:
        self.tolerance_s = tolerance_s
        self.pending: dict[View, deque[FrameObservations]] = {View.TOP: deque(), View.SIDE: deque()}
        self.last_arrival: dict[View, float] = {}

    def add(self, obs: FrameObservations, ended: set[View]) -> list[tuple[FrameObservations | None, FrameObservations | None]]:
        self.pending[obs.view].append(obs)
        self.last_arrival[obs.view] = time.monotonic()
        return self.flush(ended)

    def flush(self, ended: set[View]) -> list[tuple[FrameObservations | None, FrameObservations | None]]:
        top, side = self.pending[View.TOP], self.pending[View.SIDE]
        out = []
        while top and side:
            t, s = top[0], side[0]
            if abs(t.timestamp_s - s.timestamp_s) <= self.tolerance_s:
                out.append((top.popleft(), side.popleft()))
            elif t.timestamp_s < s.timestamp_s:
                out.append((top.popleft(), None))
            else:
                out.append((None, side.popleft()))
        now = time.monotonic()
        for view, q in ((View.TOP, top), (View.SIDE, side)):
            other = View.SIDE if view is View.TOP else View.TOP
            silent = now - self.last_arrival.get(other, now) > STALL_S
            while q and (other in ended or silent):
                o = q.popleft()
                out.append((o, None) if view is View.TOP else (None, o))
        return out


def decision_worker(config: Config, in_q, status_q, stop, events_q=None) -> None:
    """Merge both cameras' observations, write the history, report status; see module docstring.
    With a dashboard, send it every frame's tracked parcels, the rows and the records on `events_q`."""
    from parcelorient.dashboard.feed import Decided, send, tracked

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        history = HistoryCsv(config.history)
        records = ParcelsCsv(config.parcels)
    except HistoryError as e:
        _put(status_q, WorkerFailed(None, str(e)), "drop-oldest")
        return
    tracker = Tracker(config.tracking)
    pairing = _Pairing(config.pair_tolerance_s)
    ended: set[View] = set()
    frames = {v: 0 for v in View}
    dropped = {v: 0 for v in View}
    ms = {v: 0.0 for v in View}
    latency = {v: 0.0 for v in View}
    sources: dict[str, str] = {}
    recent: dict[View, deque[float]] = {v: deque(maxlen=30) for v in View}
    state = {"in_view": 0, "last": "", "parcel": ""}
    last_report = 0.0
    quiet_since = time.monotonic()

    def status(done: bool = False) -> Status:
        fps = {}
        for v in View:
            r = recent[v]
            fps[v.value] = round((len(r) - 1) / (r[-1] - r[0]), 1) if len(r) > 1 and r[-1] > r[0] else 0.0
        now = time.monotonic()
        return Status({v.value: n for v, n in frames.items()}, fps, {v.value: n for v, n in dropped.items()},
                      {v.value: round(x, 2) for v, x in ms.items()}, state["in_view"], history.rows, state["last"],
                      dict(sources), tuple(v.value for v in ended), done, records.rows, state["parcel"],
                      tracker.estimated_speed_mm_s, {v.value: round(x, 1) for v, x in latency.items()},
                      {v.value: round(now - recent[v][-1], 2) for v in View if recent[v]})

    def record(finished: list[FinishedTrack]) -> list[ParcelRecord]:
        out = []
        for track in finished:
            r = fuse(track, config.angle_types)
            records.write_record(r)
            out.append(r)
            angle = "-" if r.rotate_angle_deg is None else f"{r.rotate_angle_deg:.1f} deg"
            state["parcel"] = f"#{r.parcel_id} {r.orientation_type.value} {angle} up {r.up.value}"
        return out

    def decide(pairs) -> None:
        for top, side in pairs:
            finished: list[FinishedTrack] = []
            if top is not None:
                top, done = tracker.update(top)
                finished += done
            if side is not None:
                side, done = tracker.update(side)
                finished += done
            decisions = decide_frame(top, side, config.angle_types)
            history.write(decisions)
            written = record(finished)
            if events_q is not None:
                for obs in (top, side):
                    if obs is not None:
                        send(events_q, tracked(obs))
                if decisions or written:
                    send(events_q, Decided(tuple(decisions), tuple(written)))
            state["in_view"] = max(len(top.parcels) if top else 0, len(side.parcels) if side else 0)
            if decisions:
                d = decisions[0]
                angle = "-" if d.rotate_angle_deg is None else f"{d.rotate_angle_deg:.1f} deg"
                state["last"] = f"#{d.box_number} {d.orientation_type.value} {angle}"

    try:
        while len(ended) < 2:
            try:
                msg = in_q.get(timeout=0.2)
            except queue.Empty:
                if stop.is_set() and time.monotonic() - quiet_since > 3.0:
                    break  # a worker died without saying so: keep what we have
                decide(pairing.flush(ended))  # a stalled camera: decide the other's frames alone
                continue
            quiet_since = time.monotonic()
            if isinstance(msg, Hello):
                sources[msg.view.value] = msg.description
            elif isinstance(msg, EndOfStream):
                ended.add(msg.view)
                decide(pairing.flush(ended))
            elif isinstance(msg, WorkerFailed):
                _put(status_q, msg, "drop-oldest")
                ended.add(msg.view)
                stop.set()
            else:
                obs, dropped_so_far, captured = msg
                frames[obs.view] += 1
                dropped[obs.view] = dropped_so_far
                ms[obs.view] = obs.process_ms
                recent[obs.view].append(time.monotonic())
                latency[obs.view] = (time.monotonic() - captured) * 1000.0
                decide(pairing.add(obs, ended))
            now = time.monotonic()
            if now - last_report > 0.2:
                _put(status_q, status(), "drop-oldest")
                last_report = now
        decide(pairing.flush(set(View)))
        last = record(tracker.finish())
        if events_q is not None and last:
            send(events_q, Decided((), tuple(last)))
    finally:
        history.close()
        records.close()
        _put(status_q, status(done=True), "drop-oldest")


def preflight(config: Config) -> dict[View, str | None]:
    """Check the sources and detectors can be had before any process starts; the serials to use for RealSense."""
    from parcelorient.observe import detector_for

    for view in View:
        detector_for(config, config.cameras[view])  # a missing or broken model file fails here
    serials: dict[View, str | None] = {View.TOP: None, View.SIDE: None}
    if config.source == "realsense":
        from parcelorient.sources.realsense import select_serials

        top, side = select_serials((config.cameras[View.TOP].serial or None, config.cameras[View.SIDE].serial or None))
        serials = {View.TOP: top, View.SIDE: side}
    elif config.source == "video":
        from pathlib import Path

        for view in View:
            path = config.cameras[view].path
            if not path:
                raise SourceError(f"--source video needs both recordings: --top PATH --side PATH (missing: {view.value})")
            if not Path(path).exists():
                raise SourceError(f"{view.value} recording {path} does not exist")
    return serials


def run(config: Config, on_status: Callable[[Status], None] | None = None, live=None) -> RunSummary:
    """Run the pipeline until the sources end, --duration passes, or Ctrl-C / SIGTERM. `live`: a
    parcelorient.dashboard.live.LiveState to feed (pictures, tracked parcels, rows, records,
    status) and to take regions of interest from."""
    serials = preflight(config)
    HistoryCsv(config.history).close()  # fail before starting anything if a CSV file is unusable
    ParcelsCsv(config.parcels).close()
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    obs_q = ctx.Queue(maxsize=config.queue.size)
    status_q = ctx.Queue(maxsize=32)
    picture_q = ctx.Queue(maxsize=8) if live is not None else None
    events_q = ctx.Queue(maxsize=1024) if live is not None else None
    control = {v: ctx.Queue(maxsize=8) for v in View} if live is not None else {v: None for v in View}
    workers = [ctx.Process(target=camera_worker, args=(config, v, obs_q, stop, serials[v], picture_q, control[v]),
                           name=f"camera-{v.value}", daemon=True) for v in View]
    decider = ctx.Process(target=decision_worker, args=(config, obs_q, status_q, stop, events_q), name="decision",
                          daemon=True)
    stopped_by = {"why": "end of source"}

    def on_signal(signum, _frame) -> None:
        stopped_by["why"] = signal.Signals(signum).name
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    start = time.monotonic()
    last = Status()
    error = None
    wall_limit = config.duration_s if config.duration_s > 0 and config.source != "sim" else None
    try:
        decider.start()
        for w in workers:
            w.start()
        while True:
            try:
                msg = status_q.get(timeout=0.2 if live is None else 0.05)
            except queue.Empty:
                msg = None
            if live is not None:
                try:
                    _feed(live, picture_q, events_q, control)
                except Exception:  # a fault of the dashboard's must never stop the line
                    log.exception("dashboard feed failed; the pipeline goes on")
            if isinstance(msg, WorkerFailed):
                error = error or msg.message
                stop.set()
                if live is not None:
                    live.on_error(msg.message)
            elif isinstance(msg, Status):
                last = msg
                if on_status:
                    on_status(msg)
                if live is not None:
                    live.on_status(msg, _depth(obs_q))
                if msg.done:
                    break
            if wall_limit is not None and time.monotonic() - start >= wall_limit and not stop.is_set():
                stopped_by["why"] = "duration"
                stop.set()
            if msg is None and not decider.is_alive():
                break
    finally:
        stop.set()
        for w in workers:
            w.join(timeout=10)
            if w.is_alive():
                w.terminate()
        decider.join(timeout=15)
        if decider.is_alive():
            decider.terminate()
        for s, handler in old.items():
            signal.signal(s, handler)
    return RunSummary(last, error, time.monotonic() - start, stopped_by["why"])


def _depth(q) -> int:
    try:
        return q.qsize()
    except NotImplementedError:  # macOS
        return -1


def _feed(live, picture_q, events_q, control) -> None:
    """Pass what the workers sent on to the dashboard, and its regions of interest to the cameras."""
    from parcelorient.dashboard.feed import Decided, Picture, Tracked, send

    for q in (picture_q, events_q):
        for _ in range(256):
            try:
                item = q.get_nowait()
            except queue.Empty:
                break
            if isinstance(item, Picture):
                live.on_picture(item)
            elif isinstance(item, Tracked):
                live.on_tracked(item)
            elif isinstance(item, Decided):
                live.on_decided(item)
    while live.roi_changes:
        change = live.roi_changes.popleft()
        send(control[change.view], change)
