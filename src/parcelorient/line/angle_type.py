"""Angle types by range (thesis Table 4.4), configurable.

Thesis ranges (degrees, open intervals): Acute 50-85, Right 85-100, Obtuse 100-130, Straight 40-50
or 130-150. The thesis leaves 0-40, 150-180 and the exact borders unnamed; here a range includes its
lower bound and excludes its upper one ([50, 85) and so on), and an angle in no range is NONE.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

from parcelorient.config_keys import ConfigError, key
from parcelorient.types import AngleType

THESIS_RANGES: dict[AngleType, tuple[tuple[float, float], ...]] = {
    AngleType.ACUTE: ((50.0, 85.0),),
    AngleType.RIGHT: ((85.0, 100.0),),
    AngleType.OBTUSE: ((100.0, 130.0),),
    AngleType.STRAIGHT: ((40.0, 50.0), (130.0, 150.0)),
}


def parse_spans(name: str, value: Any) -> tuple[tuple[float, float], ...]:
    """The config value of key `name`, [[low, high], ...], as the ranges of one angle type."""
    if not isinstance(value, list) or not all(isinstance(s, list) and len(s) == 2 for s in value):
        raise ConfigError(f"{name} must be a list of [low, high] pairs, e.g. [[50, 85]]")
    return tuple((float(a), float(b)) for a, b in value)


@dataclass(frozen=True, slots=True)
class AngleTypes:
    """Named angle ranges; `classify` gives the first type whose range holds the angle."""

    ranges: dict[AngleType, tuple[tuple[float, float], ...]] = key(
        THESIS_RANGES, "[[low, high], ...] degrees, low included, high not; ranges may not overlap",
        entries=True, parse=parse_spans)

    def __post_init__(self) -> None:
        for kind, spans in self.ranges.items():
            if kind is AngleType.NONE:
                raise ValueError("angle type None cannot have a range: it is what no range holds")
            for lo, hi in spans:
                if not (0.0 <= lo < hi <= 180.0):
                    raise ValueError(f"angle range {lo}-{hi} for {kind.value} must satisfy 0 <= low < high <= 180")
        named = sorted((lo, hi, kind.value) for kind, ss in self.ranges.items() for lo, hi in ss)
        for (lo0, hi0, k0), (lo1, hi1, k1) in itertools.pairwise(named):
            if lo1 < hi0:
                raise ValueError(f"angle ranges overlap: {k0} {lo0}-{hi0} and {k1} {lo1}-{hi1}")

    def classify(self, angle_deg: float | None) -> AngleType:
        if angle_deg is None:
            return AngleType.NONE
        for kind, spans in self.ranges.items():
            if any(lo <= angle_deg < hi for lo, hi in spans):
                return kind
        return AngleType.NONE
