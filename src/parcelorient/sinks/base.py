"""The sink interface: where decisions go."""

from __future__ import annotations

from typing import Protocol

from parcelorient.types import Decision


class Sink(Protocol):
    def write(self, decisions: list[Decision]) -> None:
        """Record decisions; must not lose what was recorded before if it fails."""
        ...

    def close(self) -> None: ...
