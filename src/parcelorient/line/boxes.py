"""A track's box in the belt frame, and how boxes lie within one another (parcelorient.line.track)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from parcelorient.line.sightings import Sighting
from parcelorient.types import BeltPlacement, ParcelObservation, View

@dataclass(slots=True)
class TrackState:
    id: int
    low: np.ndarray  # box in the belt frame at time t_s
    high: np.ndarray
    open_low: np.ndarray  # per axis: the box may not reach the parcel's end on that side yet
    open_high: np.ndarray
    t_s: float
    last_seen_s: float
    sightings: list[Sighting] = field(default_factory=list)
    # per camera: when, where (x) and how large (L, W) its whole top face was seen, the latest WHOLE_KEPT
    whole: dict[View, deque[tuple[float, float, np.ndarray]]] = field(default_factory=dict)
    measured: bool = False  # a whole top face has placed it: only such views move its box across the belt

    def shifted(self, dx: float) -> tuple[np.ndarray, np.ndarray]:
        step = np.array([dx, 0.0, 0.0])
        return self.low + step, self.high + step


def sticks_out(a_low: np.ndarray, a_high: np.ndarray, b_low: np.ndarray, b_high: np.ndarray,
               b_open_low: np.ndarray, b_open_high: np.ndarray, tol: float) -> np.ndarray:
    """Per axis, how far box a sticks out of box b beyond `tol` (0 where it lies inside, or
    where b is open on that side: the parcel may reach further than b shows)."""
    return (np.where(b_open_low, 0.0, np.maximum(0.0, b_low - tol - a_low))
            + np.where(b_open_high, 0.0, np.maximum(0.0, a_high - b_high - tol)))


def placement_of(obs: ParcelObservation) -> BeltPlacement:
    """The belt placement of an observation a track holds (only placed observations are tracked)."""
    assert obs.belt is not None, "an unplaced observation is never tracked"
    return obs.belt


def box_of(p: BeltPlacement) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(low, high, open low, open high) of a placement as arrays."""
    return (np.asarray(p.low_mm, dtype=np.float64), np.asarray(p.high_mm, dtype=np.float64),
            np.asarray(p.open_low, dtype=bool), np.asarray(p.open_high, dtype=bool))


def coverage(low: np.ndarray, high: np.ndarray, obs: ParcelObservation) -> float | None:
    """How much of the parcel's extent along the belt and of its height (its box low..high at the
    observation's time) the observation spans."""
    belt = placement_of(obs)
    if belt.size_mm is not None:
        return 1.0
    lo, hi = belt.low_mm, belt.high_mm
    length = high[0] - low[0]
    height = high[2]
    if length <= 0 or height <= 0:
        return None
    along = max(0.0, min(hi[0], high[0]) - max(lo[0], low[0])) / length
    up = max(0.0, min(hi[2], height) - max(lo[2], 0.0)) / height
    return round(min(1.0, along) * min(1.0, up), 3)
