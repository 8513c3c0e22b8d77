"""What the dashboard shows, held in the main process: fed by the pipeline's messages, read by the
web server's threads (one lock; every read is a copy).

A camera's picture is shown with the parcels of that very frame, numbered by parcel id: the
tracked parcels come from the decision process a little after the picture from the camera, so a
picture waits (at most PAIR_WAIT_S) for its frame's parcels before it is shown.
"""

from __future__ import annotations

import socket
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from parcelorient.config import Config, ConfigError, write_roi
from parcelorient.messages import Decided, Picture, RoiChange, Status, Tracked
from parcelorient.sources.factory import kind_of
from parcelorient.sinks.csv import COLUMNS, PARCEL_COLUMNS, decision_row, record_row
from parcelorient.types import View

PAIR_WAIT_S = 0.5
KEPT_ROWS = 300  # history rows kept for the page (the CSV file has them all)
KEPT_RECORDS = 300
KEPT_PICTURES = 4  # per camera: the page asks for the one it was told of, a moment later
MIN_ROI_SHARE = 0.01  # a region of interest covers at least this share of the image


@dataclass(slots=True)
class _View:
    shown: Picture | None = None
    parcels: tuple[dict, ...] = ()
    pictures: dict[int, Picture] = field(default_factory=dict)  # frame index -> picture, shown ones
    waiting: deque = field(default_factory=lambda: deque(maxlen=8))  # (received, Picture)
    tracked: dict[int, Tracked] = field(default_factory=dict)
    received_s: float | None = None  # when its latest picture came (monotonic)


class LiveState:
    """See the module docstring. `config_file`: where a region of interest drawn on the page is
    saved (the run's --config file, else parcelorient.toml in the working directory)."""

    def __init__(self, config: Config, line: str = "") -> None:
        self._lock = threading.Lock()
        self.config_file = config.config_path or Path("parcelorient.toml")
        self.line = line or socket.gethostname()
        self.source = kind_of(config).describe(config)
        self.serials = {v.value: config.cameras[v].serial for v in View}
        self._views = {v: _View() for v in View}
        self._roi = {v: tuple(tuple(p) for p in config.cameras[v].roi) for v in View}
        self._status: Status | None = None
        self._queue_depth = 0
        self._rows: deque[dict] = deque(maxlen=KEPT_ROWS)
        self._records: deque[dict] = deque(maxlen=KEPT_RECORDS)
        self._types: Counter[str] = Counter()
        self._record_times: deque[float] = deque(maxlen=1000)
        self._state = "starting"
        self._error = ""
        self.roi_changes: deque[RoiChange] = deque()  # for the main loop to pass on to the workers

    # -- fed by the pipeline (main process loop) ---------------------------------------------------
    def on_status(self, status: Status, queue_depth: int) -> None:
        with self._lock:
            self._status, self._queue_depth = status, queue_depth
            self._state = "finished" if status.done else "running"

    def on_error(self, message: str) -> None:
        with self._lock:
            self._state, self._error = "failed", message

    def on_picture(self, picture: Picture) -> None:
        with self._lock:
            v = self._views[picture.view]
            v.received_s = time.monotonic()
            v.waiting.append((v.received_s, picture))
            self._pair(v)

    def on_tracked(self, t: Tracked) -> None:
        with self._lock:
            v = self._views[t.view]
            v.tracked[t.frame_index] = t
            if v.shown is not None and v.shown.frame_index == t.frame_index:  # shown before its parcels came
                v.parcels = t.parcels
            if len(v.tracked) > 120:
                for k in sorted(v.tracked)[:-60]:
                    del v.tracked[k]
            self._pair(v)

    def on_decided(self, d: Decided) -> None:
        with self._lock:
            self._rows.extend(dict(zip(COLUMNS, decision_row(x), strict=True)) for x in d.decisions)
            now = time.monotonic()
            for r in d.records:
                self._records.append(dict(zip(PARCEL_COLUMNS, record_row(r), strict=True)))
                self._types[r.orientation_type.value] += 1
                self._record_times.append(now)

    def _pair(self, v: _View) -> None:
        """Show the newest waiting picture whose frame's parcels have come (or that waited long enough)."""
        now = time.monotonic()
        ready = [i for i, (received, p) in enumerate(v.waiting)
                 if p.frame_index in v.tracked or now - received > PAIR_WAIT_S]
        if not ready:
            return
        for _ in range(ready[-1]):
            v.waiting.popleft()
        p = v.waiting.popleft()[1]
        v.shown = p
        t = v.tracked.get(p.frame_index)
        v.parcels = t.parcels if t is not None else ()
        v.pictures[p.frame_index] = p
        for k in sorted(v.pictures)[:-KEPT_PICTURES]:
            del v.pictures[k]

    # -- read by the web server --------------------------------------------------------------------
    def picture(self, view: View, frame_index: int | None) -> Picture | None:
        with self._lock:
            v = self._views[view]
            if frame_index is not None and frame_index in v.pictures:
                return v.pictures[frame_index]
            return v.shown

    def snapshot(self, rows: int = 100, records: int = 100) -> dict:
        """Everything the page shows, as JSON-ready values."""
        with self._lock:
            now = time.monotonic()
            s = self._status
            last_minute = sum(1 for t in self._record_times if now - t <= 60.0)
            views = {}
            for view, v in self._views.items():
                p = v.shown
                views[view.value] = {
                    "frame_index": None if p is None else p.frame_index,
                    "timestamp_s": None if p is None else p.timestamp_s,
                    "size": None if p is None else list(p.size),
                    "roi": [list(q) for q in (p.roi_uv if p is not None else self._roi[view])],
                    "parcels": list(v.parcels),
                    "picture_age_s": None if v.received_s is None else round(now - v.received_s, 2),
                }
            health = {}
            for view in View:
                c = None if s is None else s.cameras.get(view)
                health[view.value] = {
                    "fps": None if c is None else c.fps, "process_ms": None if c is None else c.process_ms,
                    "latency_ms": None if c is None else c.latency_ms, "frames": None if c is None else c.frames,
                    "dropped": None if c is None else c.dropped,
                    "last_frame_age_s": None if c is None else c.frame_age_s,
                }
            return {
                "header": {"line": self.line, "source": self.source, "state": self._state, "error": self._error,
                           "cameras": {view.value: {"serial": self.serials[view.value],
                                                    "source": "" if s is None or view not in s.cameras
                                                    else s.cameras[view].source}
                                       for view in View},
                           "belt_speed_m_s": None if s is None or s.line.belt_speed_mm_s is None
                           else round(s.line.belt_speed_mm_s / 1000.0, 2),
                           "config_file": str(self.config_file)},
                "health": {"cameras": health, "queue_depth": self._queue_depth,
                           "in_view": None if s is None else s.line.in_view,
                           "rows": None if s is None else s.line.decisions,
                           "parcels": None if s is None else s.line.records,
                           "parcels_per_min": last_minute,  # records in the last 60 s
                           "types": dict(self._types)},
                "views": views,
                "rows": list(self._rows)[-rows:],
                "records": list(self._records)[-records:],
            }

    # -- changed from the page ---------------------------------------------------------------------
    def set_roi(self, view: View, points) -> dict:
        """Check a region of interest drawn on the page, save it to the config file and queue it
        for the camera; ValueError with the reason when it is not a region of this camera's image."""
        with self._lock:
            p = self._views[view].shown
            size = None if p is None else p.size
        roi = _checked_roi(points, size)
        try:
            write_roi(self.config_file, view, roi)
        except ConfigError as e:
            raise ValueError(str(e)) from None
        with self._lock:
            self._roi[view] = roi
            self.roi_changes.append(RoiChange(view, roi))
        return {"view": view.value, "roi": [list(q) for q in roi], "saved_to": str(self.config_file)}


def _checked_roi(points, size: tuple[int, int] | None) -> tuple[tuple[float, float], ...]:
    if not isinstance(points, list):
        raise ValueError("points must be a list of [u, v] pixel pairs ([] clears the region)")
    if not points:
        return ()
    try:
        roi = np.array(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("points must be a list of [u, v] pixel pairs") from None
    if roi.ndim != 2 or roi.shape[1] != 2 or len(roi) < 3 or len(roi) > 64 or not np.all(np.isfinite(roi)):
        raise ValueError("a region of interest needs 3 to 64 points [u, v]")
    if size is not None:
        w, h = size
        if roi[:, 0].min() < 0 or roi[:, 1].min() < 0 or roi[:, 0].max() > w or roi[:, 1].max() > h:
            raise ValueError(f"the region must lie within the camera's image ({w} x {h} pixels)")
        x, y = roi[:, 0], roi[:, 1]
        area = 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))
        if area < MIN_ROI_SHARE * w * h:
            raise ValueError("the region is too small: draw it around the belt")
    return tuple((round(float(u), 1), round(float(v), 1)) for u, v in roi)
