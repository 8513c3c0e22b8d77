"""Wiring: one worker process per camera and a decision process, joined by a bounded queue.

Camera workers (capture, detect, measure: parcelorient.observe.CameraStage) send small typed
messages (parcelorient.messages), never frames. The decision process is a short loop: take a
message, push it into the Line (parcelorient.line: pairing, tracking, decision, fusion) and hand
every step it returns to every sink (parcelorient.sinks: history, parcels, the dashboard's feed).

The thesis gave each camera its own queue; here both feed one bounded queue, so the decision
process can block on a single get with a timeout. When it is full a worker applies the configured
QueuePolicy (drop-oldest: the oldest waiting observation is dropped and counted; block: the camera
waits). End of a source is an explicit EndOfStream; Ctrl-C, SIGTERM and --duration set a stop
event that every process honours, and the decision process writes every observation it received
before it exits.

With the live dashboard, camera workers also offer it a few pictures a second and take new
regions of interest from it; all of it through bounded queues that are never waited on, so the
dashboard can drop what it cannot take but never slow the line.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import queue
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from parcelorient.config import Config
from parcelorient.health import Meter
from parcelorient.line import Line, Step
from parcelorient.messages import (Decided, EndOfStream, Hello, Observed, Picture, QueuePolicy, RoiChange, Status,
                                   Tracked, WorkerFailed, put, send)
from parcelorient.sinks import close_sinks, open_sinks
from parcelorient.sinks.base import Sink
from parcelorient.sinks.csv import HistoryError
from parcelorient.detect.kinds import check_detector
from parcelorient.marks.reader import MarkNet
from parcelorient.measure.base import MarkReader
from parcelorient.sources.base import SourceError
from parcelorient.sources.factory import Serials, kind_of
from parcelorient.sources.factory import preflight as source_preflight
from parcelorient.types import Method, View

log = logging.getLogger(__name__)

GET_TIMEOUT_S = 0.2  # the processes wait this long for a message before they look at stop and the clock
QUIET_AFTER_STOP_S = 3.0  # after a stop, this long without a message means a worker died without saying so
STATUS_EVERY_S = 0.2  # the decision process reports its status this often
CONTROL_TIMEOUT_S = 10.0  # a control message (Hello, EndOfStream, WorkerFailed) waits at most this for room
JOIN_CAMERA_S = 10.0  # at the end, a camera worker gets this long to finish before it is terminated
JOIN_DECISION_S = 15.0  # ... and the decision process this long, to write what it has
STATUS_QUEUE = 32
PICTURE_QUEUE = 8
EVENTS_QUEUE = 1024
CONTROL_QUEUE = 8
FEED_BATCH = 256  # dashboard messages passed on per turn of the main loop, per queue


@dataclass(frozen=True, slots=True)
class RunSummary:
    status: Status
    error: str | None
    elapsed_s: float
    stopped_by: str


def camera_worker(config: Config, view: View, out_q, stop, serial: str | None = None, picture_q=None,
                  control_q=None) -> None:
    """Capture, detect and measure one camera until the source ends or `stop` is set. With a
    dashboard, offer it pictures on `picture_q` and take new regions of interest from `control_q`."""
    import cv2

    from parcelorient.annotate import FrameAnnotator
    from parcelorient.observe import CameraStage
    from parcelorient.sinks.dashboard import PicturePublisher
    from parcelorient.sources.factory import open_source

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process turns Ctrl-C into `stop`
    cv2.setNumThreads(1)
    frames = dropped = 0
    reason = "end of source"
    try:
        stage = CameraStage.from_config(config, config.cameras[view])
        roi = tuple((u, v) for u, v in config.cameras[view].roi)
        pictures = None if picture_q is None else PicturePublisher(picture_q, config.dashboard.frames_per_s,
                                                                      config.dashboard.width)
        annotator = (FrameAnnotator(Path(config.annotate), config.annotate_every, config.angle_types)
                     if config.annotate else None)
        with open_source(config, view, serial) as source:
            out_q.put(Hello(view, source.description, source.length), timeout=CONTROL_TIMEOUT_S)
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
                dropped += put(out_q, Observed(obs, dropped, captured), config.queue.policy)
                if pictures is not None:
                    pictures.offer(frame, roi)
                if annotator is not None:
                    annotator.offer(frame, obs, np.asarray(roi, dtype=np.float64) if roi else None)
        out_q.put(EndOfStream(view, frames, reason), timeout=CONTROL_TIMEOUT_S)
    except SourceError as e:
        out_q.put(WorkerFailed(view, str(e)), timeout=CONTROL_TIMEOUT_S)
    except Exception as e:  # a bug: report it in one line, keep the traceback in the log
        log.exception("camera worker %s failed", view.value)
        out_q.put(WorkerFailed(view, f"{view.value} camera worker failed: {e!r}"), timeout=CONTROL_TIMEOUT_S)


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


def decision_worker(config: Config, in_q, status_q, stop, events_q=None) -> None:
    """Push every camera message into the Line and every step into every sink; report status.
    With a dashboard, `events_q` is its feed (a sink)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        sinks = open_sinks(config, events_q)
    except HistoryError as e:
        put(status_q, WorkerFailed(None, str(e)), QueuePolicy.DROP_OLDEST)
        return
    line = Line.from_config(config)
    meter = Meter(config.views)
    last_report = 0.0
    quiet_since = time.monotonic()
    try:
        while not line.ended:
            try:
                msg = in_q.get(timeout=GET_TIMEOUT_S)
            except queue.Empty:
                if stop.is_set() and time.monotonic() - quiet_since > QUIET_AFTER_STOP_S:
                    break  # a worker died without saying so: keep what we have
                continue
            quiet_since = time.monotonic()
            _write(sinks, _take(msg, line, meter, status_q, stop))
            if quiet_since - last_report > STATUS_EVERY_S:
                put(status_q, meter.status(line.stats), QueuePolicy.DROP_OLDEST)
                last_report = quiet_since
        _write(sinks, line.finish())
    finally:
        close_sinks(sinks)
        put(status_q, meter.status(line.stats, done=True), QueuePolicy.DROP_OLDEST)


def _take(msg, line: Line, meter: Meter, status_q, stop) -> tuple[Step, ...]:
    """One message from a camera worker into the line; the steps it let out."""
    match msg:
        case Observed():
            meter.observed(msg)
            return line.push(msg.observations)
        case Hello():
            meter.hello(msg)
        case EndOfStream():
            meter.ended(msg.view)
            return line.end(msg.view)
        case WorkerFailed():
            put(status_q, msg, QueuePolicy.DROP_OLDEST)
            stop.set()
            if msg.view is not None:
                meter.ended(msg.view)
                return line.end(msg.view)
        case _:
            log.error("decision process: unknown message %r dropped", type(msg).__name__)
    return ()


def _write(sinks: list[Sink], steps: tuple[Step, ...]) -> None:
    for step in steps:
        for sink in sinks:
            sink.write(step)


def preflight(config: Config) -> Serials:
    """Check the sources, detectors and output files can be had before any process starts (once
    per run); the serials the cameras are to open (RealSense)."""
    serials = source_preflight(config)  # a missing camera, recording or scenario fails here
    for view in config.views:
        check_detector(config, config.cameras[view])  # so does a missing or broken model file
    if config.method is Method.DEFAULT and config.measure.reader is MarkReader.LEARNED:
        MarkNet(config.measure.mark_model)  # and the mark reader's
    if config.annotate:
        _writable_folder(Path(config.annotate))
    close_sinks(open_sinks(config))  # and an unusable CSV file, once all else is known to be there
    return serials


def _writable_folder(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / ".parcelorient-check").touch()
        (folder / ".parcelorient-check").unlink()
    except OSError as e:
        raise SourceError(f"--annotate {folder}: cannot write there ({e.strerror}); give a writable folder") from None


@dataclass(frozen=True, slots=True, eq=False)
class _Processes:
    """The processes of one run and the queues between them (the dashboard's only with one)."""

    stop: Any
    observations: Any
    status: Any
    pictures: Any
    events: Any
    control: dict[View, Any]
    workers: tuple[Any, ...]
    decider: Any

    @classmethod
    def make(cls, config: Config, serials: Serials, dashboard: bool) -> _Processes:
        ctx = mp.get_context("spawn")
        stop = ctx.Event()
        obs_q, status_q = ctx.Queue(maxsize=config.queue.size), ctx.Queue(maxsize=STATUS_QUEUE)
        picture_q = ctx.Queue(maxsize=PICTURE_QUEUE) if dashboard else None
        events_q = ctx.Queue(maxsize=EVENTS_QUEUE) if dashboard else None
        control = {v: ctx.Queue(maxsize=CONTROL_QUEUE) if dashboard else None for v in config.views}
        workers = tuple(ctx.Process(target=camera_worker, name=f"camera-{v.value}", daemon=True,
                                    args=(config, v, obs_q, stop, serials.get(v), picture_q, control[v]))
                        for v in config.views)
        decider = ctx.Process(target=decision_worker, args=(config, obs_q, status_q, stop, events_q), name="decision",
                              daemon=True)
        return cls(stop, obs_q, status_q, picture_q, events_q, control, workers, decider)

    def start(self) -> None:
        self.decider.start()
        for w in self.workers:
            w.start()

    def join(self) -> None:
        """Stop every process: the cameras first, then the decision process, which writes what it has."""
        self.stop.set()
        for w in self.workers:
            w.join(timeout=JOIN_CAMERA_S)
            if w.is_alive():
                w.terminate()
        self.decider.join(timeout=JOIN_DECISION_S)
        if self.decider.is_alive():
            self.decider.terminate()


def run(config: Config, on_status: Callable[[Status], None] | None = None, live=None,
        serials: Serials | None = None) -> RunSummary:
    """Run the pipeline until the sources end, --duration passes, or Ctrl-C / SIGTERM. `serials`:
    what `preflight` gave (it runs here when not given). `live`: a
    parcelorient.dashboard.live.LiveState to feed (pictures, tracked parcels, rows, records,
    status) and to take regions of interest from."""
    p = _Processes.make(config, preflight(config) if serials is None else serials, live is not None)
    stopped_by = {"why": "end of source"}

    def on_signal(signum, _frame) -> None:
        stopped_by["why"] = signal.Signals(signum).name
        p.stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    start = time.monotonic()
    on_wall_clock = kind_of(config).duration_frames(config) is None  # the simulator counts its own frames
    wall_limit = config.duration_s if config.duration_s > 0 and on_wall_clock else None
    try:
        p.start()
        last, error = _watch(p, live, on_status, lambda: _over(p, start, wall_limit, stopped_by))
    finally:
        p.join()
        for s, handler in old.items():
            signal.signal(s, handler)
    return RunSummary(last, error, time.monotonic() - start, stopped_by["why"])


def _over(p: _Processes, start: float, wall_limit: float | None, stopped_by: dict[str, str]) -> None:
    """Stop the run once --duration has passed on the wall clock."""
    if wall_limit is not None and time.monotonic() - start >= wall_limit and not p.stop.is_set():
        stopped_by["why"] = "duration"
        p.stop.set()


def _watch(p: _Processes, live, on_status: Callable[[Status], None] | None,
           check_time: Callable[[], None]) -> tuple[Status, str | None]:
    """The main process's loop: take the decision process's reports (and a worker's failure),
    feed the dashboard, until the last report; (the last status, the first error)."""
    last, error = Status(), None
    while True:
        try:
            msg = p.status.get(timeout=GET_TIMEOUT_S if live is None else GET_TIMEOUT_S / 4)
        except queue.Empty:
            msg = None
        if live is not None:
            try:
                _feed(live, p.pictures, p.events, p.control)
            except Exception:  # a fault of the dashboard's must never stop the line
                log.exception("dashboard feed failed; the pipeline goes on")
        match msg:
            case WorkerFailed():
                error = error or msg.message
                p.stop.set()
                if live is not None:
                    live.on_error(msg.message)
            case Status():
                last = msg
                if on_status:
                    on_status(msg)
                if live is not None:
                    live.on_status(msg, _depth(p.observations))
                if msg.done:
                    return last, error
        check_time()
        if msg is None and not p.decider.is_alive():
            return last, error


def _depth(q) -> int:
    try:
        return q.qsize()
    except NotImplementedError:  # macOS
        return -1


def _feed(live, picture_q, events_q, control) -> None:
    """Pass what the workers sent on to the dashboard, and its regions of interest to the cameras."""
    for q in (picture_q, events_q):
        for _ in range(FEED_BATCH):
            try:
                item = q.get_nowait()
            except queue.Empty:
                break
            match item:
                case Picture():
                    live.on_picture(item)
                case Tracked():
                    live.on_tracked(item)
                case Decided():
                    live.on_decided(item)
    while live.roi_changes:
        change: RoiChange = live.roi_changes.popleft()
        send(control[change.view], change)
