"""The live console: one status line while running, with a progress bar for finite sources."""

from __future__ import annotations

from types import TracebackType

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from parcelorient.messages import Status
from parcelorient.types import Decision, ParcelRecord


def _angle(deg: float | None) -> str:
    return "-" if deg is None else f"{deg:.1f} deg"


def decision_text(d: Decision) -> str:
    return f"#{d.box_number} {d.orientation_type.value} {_angle(d.rotate_angle_deg)}"


def record_text(r: ParcelRecord) -> str:
    return f"#{r.parcel_id} {r.orientation_type.value} {_angle(r.rotate_angle_deg)} up {r.up.value}"


def status_line(s: Status) -> str:
    parts = []
    for view, c in s.cameras.items():
        parts.append(f"{view.value} {c.fps:4.1f} fps {c.process_ms:4.1f} ms"
                     + (f" ({c.dropped} dropped)" if c.dropped else ""))
    line = s.line
    parts.append(f"in view {line.in_view}")
    parts.append(f"rows {line.decisions}")
    parts.append(f"parcels {line.records}")
    if line.belt_speed_mm_s is not None:
        parts.append(f"belt {line.belt_speed_mm_s / 1000.0:.2f} m/s")
    if line.last_record is not None:
        parts.append(f"last parcel {record_text(line.last_record)}")
    elif line.last_decision is not None:
        parts.append(f"last {decision_text(line.last_decision)}")
    return " | ".join(parts)


class LiveStatus:
    """Context manager; `update(status)` redraws the line (and the bar, when `total_frames` is known)."""

    def __init__(self, total_frames: int | None, console: Console | None = None) -> None:
        self.console = console or Console(stderr=True)
        self.total = total_frames
        self._progress = Progress(TextColumn("{task.description}"),
                                  BarColumn(bar_width=24) if total_frames else TextColumn(""),
                                  TextColumn("{task.completed}/{task.total}" if total_frames else ""),
                                  TimeElapsedColumn(), console=self.console, transient=False, refresh_per_second=5)
        self._task: TaskID | None = None

    def __enter__(self) -> LiveStatus:
        self._progress.__enter__()
        self._task = self._progress.add_task("starting", total=self.total)
        return self

    def update(self, s: Status) -> None:
        done = min(c.frames for c in s.cameras.values())
        assert self._task is not None, "update() inside the with block"
        self._progress.update(self._task, description=status_line(s), completed=done)

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._progress.__exit__(exc_type, exc, tb)
