"""The live console: one status line while running, with a progress bar for finite sources."""

from __future__ import annotations

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from parcelorient.pipeline import Status


def status_line(s: Status) -> str:
    parts = []
    for view in ("top", "side"):
        fps = s.fps.get(view, 0.0)
        dropped = s.dropped.get(view, 0)
        parts.append(f"{view} {fps:4.1f} fps {s.process_ms.get(view, 0.0):4.1f} ms" + (f" ({dropped} dropped)" if dropped else ""))
    parts.append(f"in view {s.in_view}")
    parts.append(f"rows {s.rows}")
    parts.append(f"parcels {s.parcels}")
    if s.belt_speed_mm_s is not None:
        parts.append(f"belt {s.belt_speed_mm_s / 1000.0:.2f} m/s")
    if s.last_parcel:
        parts.append(f"last parcel {s.last_parcel}")
    elif s.last_decision:
        parts.append(f"last {s.last_decision}")
    return " | ".join(parts)


class LiveStatus:
    """Context manager; `update(status)` redraws the line (and the bar, when `total_frames` is known)."""

    def __init__(self, total_frames: int | None, console: Console | None = None) -> None:
        self.console = console or Console(stderr=True)
        self.total = total_frames
        self._progress = Progress(TextColumn("{task.description}"), BarColumn(bar_width=24) if total_frames else TextColumn(""),
                                  TextColumn("{task.completed}/{task.total}" if total_frames else ""), TimeElapsedColumn(),
                                  console=self.console, transient=False, refresh_per_second=5)
        self._task = None

    def __enter__(self) -> LiveStatus:
        self._progress.__enter__()
        self._task = self._progress.add_task("starting", total=self.total)
        return self

    def update(self, s: Status) -> None:
        done = min(s.frames.values()) if s.frames else 0
        self._progress.update(self._task, description=status_line(s), completed=done)

    def __exit__(self, *exc: object) -> None:
        self._progress.__exit__(*exc)
