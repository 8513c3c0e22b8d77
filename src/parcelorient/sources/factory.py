"""Every source kind in one registry (KINDS): each kind's module checks the configured cameras
before a run (`preflight`, in the main process) and opens one camera (`open_camera`, in its
worker). A new source is one module with those two functions and one line here."""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Protocol

from parcelorient.config import Config
from parcelorient.sources.base import Source, SourceKind
from parcelorient.types import View

Serials = dict[View, str | None]  # the device each camera is to open (RealSense), None where a kind has none

KINDS: dict[SourceKind, str] = {
    SourceKind.SIM: "parcelorient.sources.sim",
    SourceKind.REALSENSE: "parcelorient.sources.realsense",
    SourceKind.VIDEO: "parcelorient.sources.video",
}


class KindModule(Protocol):
    def preflight(self, config: Config) -> Serials:
        """Raise SourceError (or ScenarioError) now if a camera of the config cannot be opened."""
        ...

    def open_camera(self, config: Config, view: View, serial: str | None) -> Source:
        """The source for `view`, not yet opened."""
        ...


def _kind(kind: SourceKind) -> ModuleType:
    return importlib.import_module(KINDS[kind])  # imported when used: a kind's extra may be missing


def preflight(config: Config) -> Serials:
    """Check both cameras of the configured source can be opened; the serials to open them by."""
    return _kind(config.source).preflight(config)


def open_source(config: Config, view: View, serial: str | None = None) -> Source:
    """The source for `view` (not yet opened). Raises SourceError with what to do on bad settings."""
    return _kind(config.source).open_camera(config, view, serial)
