"""The sink interface: where the line's steps go (parcelorient.line.Step)."""

from __future__ import annotations

from typing import Protocol

from parcelorient.line.line import Step


class Sink(Protocol):
    """Takes every step of the line, in order, in the decision process."""

    def write(self, step: Step) -> None:
        """Record what the step holds; must not lose what was recorded before if it fails."""
        ...

    def close(self) -> None:
        """Make everything written durable and let go of the sink's resources."""
        ...
