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
    face_mm: float = float("-inf")  # the height of its highest whole top face's middle (other views reach higher)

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


@dataclass(frozen=True, slots=True)
class BoxFit:
    """How J observations' boxes lie against K tracks' boxes, each track moved along the belt by
    the shift that fits best (parcelorient.line.track, "Matching"). (J, K) arrays:
    cost    how far one box sticks out of the other, plus a tenth of the centres' distance along
            the belt; infinite where an observation a placed parcel claims meets another track;
    holds   the observation holds the track, a parcel placed by a whole top face, as high as it;
    within  the observation lies within the track;
    level   ... which a whole top face placed, at that face's level."""

    cost: np.ndarray
    holds: np.ndarray
    within: np.ndarray
    level: np.ndarray

    @staticmethod
    def empty(n: int) -> BoxFit:
        none = np.zeros((n, 0), bool)
        return BoxFit(np.full((n, 0), np.inf), none, none, none)


def fit_boxes(obs: list[ParcelObservation], tracks: list[TrackState], shifts: np.ndarray, tol: float,
              gate: float) -> BoxFit:
    """The BoxFit of the observations against the tracks, trying the moves `shifts` (K, S) along the belt."""
    boxes = [box_of(placement_of(o)) for o in obs]
    o_low, o_high, o_open_low, o_open_high = (np.array([b[n] for b in boxes])[:, None, None, :] for n in range(4))
    step = np.zeros(shifts.shape + (3,))
    step[..., 0] = shifts
    t_low = np.array([tr.low for tr in tracks])[:, None, :] + step  # (K, S, 3)
    t_high = np.array([tr.high for tr in tracks])[:, None, :] + step
    t_open_low = np.array([tr.open_low for tr in tracks])[:, None, :]
    t_open_high = np.array([tr.open_high for tr in tracks])[:, None, :]
    # (J, K, S, 3): observation out of track, and track out of observation
    a = sticks_out(o_low, o_high, t_low, t_high, t_open_low, t_open_high, tol)
    b = sticks_out(t_low, t_high, o_low, o_high, o_open_low, o_open_high, tol)
    centre = np.abs(o_low[..., 0] + o_high[..., 0] - t_low[..., 0] - t_high[..., 0]) / 2
    total = np.minimum(a, b).sum(axis=-1) + 0.1 * centre  # (J, K, S)
    best = np.argmin(total, axis=2)[..., None]
    cost = np.take_along_axis(total, best, axis=2)[..., 0]
    b3 = np.take_along_axis(b, best[..., None], axis=2)[:, :, 0, :]  # (J, K, 3), at the best shift
    a3 = np.take_along_axis(a, best[..., None], axis=2)[:, :, 0, :]
    a, b = a3[..., :2], b3[..., :2]
    nested = (np.minimum(a, b) == 0).all(axis=-1)
    # the observation holds a parcel placed by a whole top face, along the belt or across it,
    # and as high as it (not one standing on the parcel the observation shows)
    measured = np.array([tr.measured for tr in tracks])
    holds = nested & (b == 0).any(axis=-1) & (b3[..., 2] == 0) & measured[None, :]
    within = (a == 0).all(axis=-1)  # the observation lies within the track
    # ... and as high: a part of a parcel its whole top face measured, at that face's level
    # (not the box's: a side view of a stack raises it to the top of the parcel standing on it)
    faces = np.array([tr.face_mm for tr in tracks])
    middles = np.array([placement_of(o).centre_mm[2] for o in obs])
    level = within & measured[None, :] & (np.abs(middles[:, None] - faces[None, :]) <= tol)
    # an observation within a parcel a whole top face placed, and no higher than that face (the
    # side camera's view of its near face reaches down to the belt; a parcel standing on it reaches
    # higher) is that parcel's, not one of a track only other views placed (which may have grown
    # over two parcels seen as one)
    below = o_high[:, 0, 0, 2][:, None] <= faces[None, :] + tol
    claimed = (within & below & measured[None, :] & (cost <= gate)).any(axis=1)
    cost[np.ix_(claimed, ~measured)] = np.inf
    return BoxFit(cost, holds, within, level)
