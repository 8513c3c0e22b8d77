"""The final decision (thesis 4.3.12.2): merge the top and side cameras' results per box number.

Rule: the top camera's arrow is preferred. An arrow on top gives Vertical-{direction}; otherwise an
arrow on the side pointing left/right gives Horizontal-{direction} and up/down gives
Z-Horizontal-{direction}; no arrow gives None. Boxes are paired by their number in each camera's
frame, as in the thesis (numbers follow the position along the belt, downstream first).
"""

from __future__ import annotations

from parcelorient.line.angle_type import AngleTypes
from parcelorient.types import (ArrowDirection, ArrowPosition, Decision, FrameObservations, OrientationType,
                                ParcelObservation)

_VERTICAL = {ArrowDirection.LEFT: OrientationType.VERTICAL_LEFT, ArrowDirection.RIGHT: OrientationType.VERTICAL_RIGHT,
             ArrowDirection.UP: OrientationType.VERTICAL_UP, ArrowDirection.DOWN: OrientationType.VERTICAL_DOWN}
_SIDE = {ArrowDirection.LEFT: OrientationType.HORIZONTAL_LEFT, ArrowDirection.RIGHT: OrientationType.HORIZONTAL_RIGHT,
         ArrowDirection.UP: OrientationType.Z_HORIZONTAL_UP, ArrowDirection.DOWN: OrientationType.Z_HORIZONTAL_DOWN}

Arrow = tuple[ArrowPosition, ArrowDirection]
NO_ARROW: Arrow = (ArrowPosition.NONE, ArrowDirection.NONE)


def orientation_type(top: Arrow, side: Arrow) -> tuple[OrientationType, ArrowPosition, ArrowDirection]:
    """(orientation type, chosen arrow position, chosen arrow direction) from both cameras' arrows."""
    if top[0] is not ArrowPosition.NONE and top[1] is not ArrowDirection.NONE:
        return _VERTICAL[top[1]], ArrowPosition.TOP, top[1]
    if side[0] is not ArrowPosition.NONE and side[1] is not ArrowDirection.NONE:
        return _SIDE[side[1]], ArrowPosition.SIDE, side[1]
    return OrientationType.NONE, ArrowPosition.NONE, ArrowDirection.NONE


def _arrow(obs: ParcelObservation | None) -> Arrow:
    return (obs.arrow.position, obs.arrow.direction) if obs is not None else NO_ARROW


def decide_frame(top: FrameObservations | None, side: FrameObservations | None,
                 angle_types: AngleTypes) -> list[Decision]:
    """One Decision per box number seen by either camera in a pair of frames (thesis merging)."""
    tops = {p.box_number: p for p in top.parcels} if top else {}
    sides = {p.box_number: p for p in side.parcels} if side else {}
    total = max(len(tops), len(sides))
    stamp = max((o.timestamp_s for o in (top, side) if o is not None), default=0.0)
    out = []
    for number in sorted(set(tops) | set(sides)):
        t, s = tops.get(number), sides.get(number)
        kind, position, direction = orientation_type(_arrow(t), _arrow(s))
        angle = t.angle_deg if t is not None else None
        out.append(Decision(
            box_number=number, rotate_angle_deg=angle, arrow_position=position, arrow_direction=direction,
            orientation_type=kind, confidence_top=t.confidence if t else None,
            confidence_side=s.confidence if s else None, total_boxes=total,
            angle_type=angle_types.classify(angle), timestamp_s=stamp,
        ))
    return out
