"""Top and side frames matched by time: the merged pairs the decision is made on (thesis 4.3.12).

Frames wait here until their partner comes: the other camera's frame within `tolerance_s` of its
timestamp. A frame is decided without a partner once none can come: the other camera has sent a
later frame, has ended, or has stalled (sent nothing for `stall_s` while this one has frames
waiting). Times are given by the caller: parcelorient.line.Line gives the stream's own.
"""

from __future__ import annotations

from collections import deque

from parcelorient.types import FrameObservations, View

Pair = tuple[FrameObservations | None, FrameObservations | None]  # (top, side)


class Pairing:
    """See the module docstring."""

    def __init__(self, tolerance_s: float, stall_s: float) -> None:
        self.tolerance_s, self.stall_s = tolerance_s, stall_s
        self._pending: dict[View, deque[FrameObservations]] = {v: deque() for v in View}
        self._last_arrival: dict[View, float] = {}

    def add(self, obs: FrameObservations, now_s: float, ended: frozenset[View]) -> list[Pair]:
        """Queue one camera's frame (arrived at `now_s`); the pairs it lets out."""
        self._pending[obs.view].append(obs)
        self._last_arrival[obs.view] = now_s
        return self.flush(now_s, ended)

    def flush(self, now_s: float, ended: frozenset[View]) -> list[Pair]:
        """The pairs that can be decided now: matched ones, and frames no partner can come for."""
        top, side = self._pending[View.TOP], self._pending[View.SIDE]
        out: list[Pair] = []
        while top and side:
            t, s = top[0], side[0]
            if abs(t.timestamp_s - s.timestamp_s) <= self.tolerance_s:
                out.append((top.popleft(), side.popleft()))
            elif t.timestamp_s < s.timestamp_s:
                out.append((top.popleft(), None))
            else:
                out.append((None, side.popleft()))
        for view, waiting in self._pending.items():
            other = View.SIDE if view is View.TOP else View.TOP
            silent = now_s - self._last_arrival.get(other, now_s) > self.stall_s
            while waiting and (other in ended or silent):
                o = waiting.popleft()
                out.append((o, None) if view is View.TOP else (None, o))
        return out

    @property
    def waiting(self) -> int:
        """Frames waiting for a partner."""
        return sum(len(q) for q in self._pending.values())
