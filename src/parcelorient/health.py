"""How each camera is doing, as the decision process sees its messages arrive (wall clock)."""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

from parcelorient.line.line import LineStats
from parcelorient.messages import CameraHealth, Hello, Observed, Status
from parcelorient.types import View

FPS_WINDOW = 30  # frames over which a camera's rate is measured


@dataclass(slots=True)
class _Camera:
    source: str = ""
    frames: int = 0
    dropped: int = 0
    process_ms: float = 0.0
    latency_ms: float = 0.0
    ended: bool = False
    arrivals: deque[float] = field(default_factory=lambda: deque(maxlen=FPS_WINDOW))


class Meter:
    """Counts what each of the line's cameras sent; `status(line_stats)` is the report for the main process."""

    def __init__(self, views: tuple[View, ...] = tuple(View)) -> None:
        self._cameras = {v: _Camera() for v in views}

    def hello(self, msg: Hello) -> None:
        self._cameras[msg.view].source = msg.description

    def observed(self, msg: Observed, now_s: float | None = None) -> None:
        now = time.monotonic() if now_s is None else now_s
        c = self._cameras[msg.observations.view]
        c.frames += 1
        c.dropped = msg.dropped
        c.process_ms = msg.observations.process_ms
        c.latency_ms = (now - msg.captured_s) * 1000.0
        c.arrivals.append(now)

    def ended(self, view: View) -> None:
        self._cameras[view].ended = True

    def status(self, line: LineStats, done: bool = False, now_s: float | None = None) -> Status:
        now = time.monotonic() if now_s is None else now_s
        return Status({v: _health(c, now) for v, c in self._cameras.items()}, line, done)


def _health(c: _Camera, now: float) -> CameraHealth:
    r = c.arrivals
    fps = round((len(r) - 1) / (r[-1] - r[0]), 1) if len(r) > 1 and r[-1] > r[0] else 0.0
    return CameraHealth(source=c.source, frames=c.frames, fps=fps, dropped=c.dropped, process_ms=round(c.process_ms, 2),
                        latency_ms=round(c.latency_ms, 1), frame_age_s=round(now - r[-1], 2) if r else None,
                        ended=c.ended)
