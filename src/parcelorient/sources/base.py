"""The contract every frame source keeps: open, read frames until None, close."""

from __future__ import annotations

import enum
from typing import Protocol, Self

from parcelorient.types import Frame, View


class SourceKind(enum.Enum):
    """Where frames come from (each kind's module: parcelorient.sources.factory.KINDS)."""

    SIM = "sim"  # the simulated conveyor
    REALSENSE = "realsense"  # live Intel RealSense cameras
    VIDEO = "video"  # a recording per camera: a video file, an image folder or a RealSense .bag


class SourceError(RuntimeError):
    """A source cannot deliver frames; the message says what the user can do about it."""


class Source(Protocol):
    """Frames of one camera, in order, with timestamps from the source itself.

    `read()` returns None at the end of a finite source. A source is used as a context manager:
    `with source: ...` opens it and always closes it.
    """

    view: View

    @property
    def description(self) -> str:
        """One line naming what the frames come from (shown in the console and the dashboard)."""
        ...

    @property
    def length(self) -> int | None:
        """Number of frames of a finite source, None for a live or endless one."""
        ...

    def open(self) -> None: ...

    def read(self) -> Frame | None: ...

    def close(self) -> None: ...

    def __enter__(self) -> Source: ...

    def __exit__(self, *exc: object) -> None: ...


class SourceBase:
    """Context-manager plumbing shared by the concrete sources."""

    def open(self) -> None:
        raise NotImplementedError  # each source opens (and closes) in its own way

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
