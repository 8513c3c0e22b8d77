"""Exact ground truth of every simulated frame: per parcel and camera, what is really there.

Truth per camera follows the same rules the pipeline is judged by:
    arrow on TOP   (top camera): a marked face is the parcel's top face and the mark is in view.
    arrow on SIDE  (side camera): a marked side face is turned to the camera (at most ~70 degrees
                   off) and the mark's centre is in view, not hidden by another parcel.
    either camera: no cable lies over the mark's centre (one that does covers it in part, as tape
                   can: the mark is excused, below).
    either camera: the mark is MIN_MARK_PX or more across in the image, and the exposure's motion
                   blur smears it along the belt by no more than MAX_BLUR_SHARE of that (at 2.5
                   m/s and 12 ms the belt moves 30 mm: a 40 mm mark is a smudge, an 80 mm one
                   still shows its arrows and bar).
    arrow direction: where the mark's arrows point in that camera's image, nearest of the four.
    excused direction: where no mark is readable by these rules, that of a mark the camera still
                   sees (its face turned to it, its centre in view, not hidden) beyond their
                   limits: seen further off square on, smaller, smeared more, under a cable, or
                   with less than printing.LEGIBLE of its ink left by wear and cover; a reader may
                   read it, rightly, or not (parcelorient.evaluate.frames), as the per-parcel judge allows
                   (parcelorient.evaluate.parcels.ParcelOutcome.type_right).
    orientation type: how the parcel lies by the thesis's types (4.3.12.2, Fig. 4.3), from the
                   marks the cameras can really read: a mark on its top face (it lies on a marked
                   side) is Vertical, named by where the arrows point in the top camera's image;
                   else a mark on a side face turned to the side camera is Horizontal where its
                   arrows point along the belt and Z-Horizontal where they point up or down;
                   else None. The table is written out here (TRUE_TYPES), not taken from the
                   pipeline's decision (parcelorient.line.decide), so that a wrong row there shows.
    rotation angle: the long edge of the top face, convention of types.ParcelObservation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.camera import CameraModel
from parcelorient.sim.render import CODE_PARCEL0
from parcelorient.sim.scene import FACE_NAMES, MarkPlaces, Parcel
from parcelorient.types import ArrowDirection, ArrowPosition, OrientationType, View

MIN_MARK_COS = 0.34  # a mark seen more than ~70 degrees off its face normal is not legible
MIN_MARK_PX = 14.0
MAX_BLUR_SHARE = 0.5  # a mark smeared by more than this share of its side is not legible


# a top's sides this close are alike to a depth camera over a belt (two grid cells at 1.5 m, or
# the depth's noise): which is the long edge is a coin's toss, so its angle is judged modulo 90
SQUARE_MM = 10.0

@dataclass(frozen=True, slots=True)
class ParcelViewTruth:
    """One parcel as one camera sees it in one frame."""

    parcel_id: int
    size_mm: tuple[float, float, float]
    size_class: str
    colour: str
    centre_mm: tuple[float, float, float]
    rotation: tuple[tuple[float, ...], ...]
    yaw_deg: float
    rotate_angle_deg: float
    angle_symmetry_deg: float
    box_xyxy: tuple[int, int, int, int] | None
    visible_fraction: float
    top_face_uv: tuple[tuple[float, float], ...]
    visible_faces: tuple[str, ...]
    arrow_position: ArrowPosition
    arrow_direction: ArrowDirection
    marked_faces: tuple[str, ...]
    excused_direction: ArrowDirection = ArrowDirection.NONE  # module docstring

    def to_dict(self) -> dict:
        return {
            "id": self.parcel_id, "size_mm": list(self.size_mm), "size_class": self.size_class,
            "colour": self.colour, "centre_mm": list(self.centre_mm),
            "rotation": [list(r) for r in self.rotation], "yaw_deg": self.yaw_deg,
            "rotate_angle_deg": self.rotate_angle_deg, "angle_symmetry_deg": self.angle_symmetry_deg,
            "box_xyxy": list(self.box_xyxy) if self.box_xyxy else None,
            "visible_fraction": self.visible_fraction,
            "top_face_uv": [list(p) for p in self.top_face_uv], "visible_faces": list(self.visible_faces),
            "arrow_position": self.arrow_position.value, "arrow_direction": self.arrow_direction.value,
            "marked_faces": list(self.marked_faces), "excused_direction": self.excused_direction.value,
        }


@dataclass(frozen=True, slots=True)
class FrameTruth:
    view: View
    index: int
    timestamp_s: float
    parcels: tuple[ParcelViewTruth, ...]

    def to_dict(self) -> dict:
        return {"view": self.view.value, "index": self.index, "timestamp_s": self.timestamp_s,
                "parcels": [p.to_dict() for p in self.parcels]}

    def by_id(self) -> dict[int, ParcelViewTruth]:
        return {p.parcel_id: p for p in self.parcels}


def rotate_angle(parcel: Parcel) -> tuple[float, float]:
    """(angle in [0, 180), symmetry) of the parcel's top face long edge, seen from above. A top
    whose sides differ by less than SQUARE_MM has no long edge a camera could tell: its angle is
    known modulo 90 degrees only (symmetry 90)."""
    top = parcel.top_face
    _, right, up, hw, hh = parcel.face_in_belt(top)
    edge = right if hw >= hh else up
    symmetry = 90.0 if 2.0 * abs(hw - hh) < SQUARE_MM else 180.0
    return math.degrees(math.atan2(edge[1], edge[0])) % 180.0 % 180.0, symmetry


def mark_centre(parcel: Parcel, face: str, centre: np.ndarray, mark_uv_frac: tuple[float, float]) -> np.ndarray:
    """Belt-frame centre of the mark printed on `face`, from its place in the face texture (fractions)."""
    n, right, up, hw, hh = parcel.face_in_belt(face)
    fc = parcel.face_centre(face, centre)
    fu, fv = mark_uv_frac
    return fc + right * (2 * fu - 1) * hw + up * (1 - 2 * fv) * hh


def _mark_seen(parcel: Parcel, face: str, centre: np.ndarray, camera: CameraModel, codes: np.ndarray, slot: int,
               place: tuple[float, float, float], blur_px: float = 0.0) -> tuple[float, ArrowDirection, bool] | None:
    """(how squarely the camera sees it, where its arrows point in the image, whether it is
    readable) of one mark printed on `face` at `place` (fractions of the texture and of its
    shorter side), the image being smeared by `blur_px` along the belt, or None where the camera
    does not see it at all (module docstring)."""
    k = camera.intrinsics
    n, _, _, hw, hh = parcel.face_in_belt(face)
    fu, fv, side_frac = place
    m = mark_centre(parcel, face, centre, (fu, fv))
    to_cam = camera.centre_mm - m
    dist = float(np.linalg.norm(to_cam))
    cos = float(n @ to_cam) / dist
    if cos <= 0.0:
        return None
    size_mm = side_frac * 2 * min(hw, hh)
    side_px = size_mm * k.fx / dist * math.sqrt(cos)
    readable = cos >= MIN_MARK_COS and side_px >= MIN_MARK_PX and blur_px <= MAX_BLUR_SHARE * side_px
    uv, _ = camera.project(np.array([m, m + parcel.up_axis_belt * 40.0]))
    u, v = int(round(uv[0, 0])), int(round(uv[0, 1]))
    if not (0 <= u < k.width and 0 <= v < k.height):
        return None
    if codes[v, u] != CODE_PARCEL0 + 6 * slot + FACE_NAMES.index(face):
        return None
    readable = readable and not parcel.under_cable(face, (fu, fv))  # partly covered: as tape over it
    d = uv[1] - uv[0]
    return cos, ArrowDirection.from_image_vector(float(d[0]), float(d[1])), readable


def arrow_truth(parcel: Parcel, centre: np.ndarray, view: View, camera: CameraModel, codes: np.ndarray,
                slot: int, mark_places: MarkPlaces,
                worn_places: MarkPlaces | None = None, blur_px: float = 0.0,
                ) -> tuple[ArrowPosition, ArrowDirection, ArrowDirection]:
    """(position, direction) of the mark this camera can really read on the parcel, and the
    excused direction, by the rules in the module docstring (`worn_places`: the marks too worn
    or covered to be asked for, placed as in `mark_places`; `blur_px`: the motion blur's length
    in the image)."""
    top = parcel.top_face
    best: dict[bool, tuple[float, ArrowDirection]] = {}  # readable or not: the squarest seen
    for face in parcel.marked_faces:
        is_top = face == top
        if (view is View.TOP) != is_top:
            continue
        for worn, places in ((False, mark_places.get(face, [])), (True, (worn_places or {}).get(face, []))):
            for place in places:
                seen = _mark_seen(parcel, face, centre, camera, codes, slot, place, blur_px)
                if seen is None:
                    continue
                readable = seen[2] and not worn
                if readable not in best or seen[0] > best[readable][0]:
                    best[readable] = seen[:2]
    if True not in best:
        return ArrowPosition.NONE, ArrowDirection.NONE, best[False][1] if False in best else ArrowDirection.NONE
    return (ArrowPosition.TOP if view is View.TOP else ArrowPosition.SIDE), best[True][1], ArrowDirection.NONE


def parcel_view_truth(parcel: Parcel, centre: np.ndarray, view: View, camera: CameraModel, codes: np.ndarray,
                      slot: int, mark_places: MarkPlaces,
                      worn_places: MarkPlaces | None = None,
                      blur_px: float = 0.0) -> ParcelViewTruth | None:
    """Truth of one parcel in one rendered frame (smeared by `blur_px` along the belt), or None
    when none of it is in view."""
    corners = parcel.corners(centre)
    uv, z = camera.project(corners)
    if np.any(z <= 0):
        return None
    k = camera.intrinsics
    x0, y0 = max(0, int(np.floor(uv[:, 0].min()))), max(0, int(np.floor(uv[:, 1].min())))
    x1, y1 = min(k.width, int(np.ceil(uv[:, 0].max())) + 1), min(k.height, int(np.ceil(uv[:, 1].max())) + 1)
    if x1 <= x0 or y1 <= y0:
        return None
    roi = codes[y0:y1, x0:x1]
    first = CODE_PARCEL0 + 6 * slot
    mine = cv2.inRange(roi, first, first + 5)
    count = cv2.countNonZero(mine)
    if count == 0:
        return None
    bx, by, bw, bh = cv2.boundingRect(mine)
    box = (bx + x0, by + y0, bx + bw + x0, by + bh + y0)
    visible = tuple(face for f, face in enumerate(FACE_NAMES)
                    if parcel.face_in_belt(face)[0] @ (camera.centre_mm - parcel.face_centre(face, centre)) > 0
                    and cv2.countNonZero(cv2.compare(roi, first + f, cv2.CMP_EQ)) > 0)  # type: ignore[call-overload]  # cv2 stubs: no scalar src2
    projected = 0.0
    for face in FACE_NAMES:
        n, right, up, hw, hh = parcel.face_in_belt(face)
        fc = parcel.face_centre(face, centre)
        if n @ (camera.centre_mm - fc) <= 0:
            continue
        quad = np.array([fc - right * hw + up * hh, fc + right * hw + up * hh,
                         fc + right * hw - up * hh, fc - right * hw - up * hh])
        q, _ = camera.project(quad)
        projected += 0.5 * abs(float(np.dot(q[:, 0], np.roll(q[:, 1], 1)) - np.dot(q[:, 1], np.roll(q[:, 0], 1))))
    top = parcel.top_face
    n, right, up, hw, hh = parcel.face_in_belt(top)
    fc = parcel.face_centre(top, centre)
    top_uv, _ = camera.project(np.array([fc - right * hw + up * hh, fc + right * hw + up * hh,
                                         fc + right * hw - up * hh, fc - right * hw - up * hh]))
    angle, symmetry = rotate_angle(parcel)
    position, direction, excused = arrow_truth(parcel, centre, view, camera, codes, slot, mark_places, worn_places,
                                                   blur_px)
    cx, cy, cz = (float(c) for c in centre)
    return ParcelViewTruth(
        parcel_id=parcel.id, size_mm=parcel.size_mm, size_class=parcel.size_class, colour=parcel.colour,
        centre_mm=(cx, cy, cz), rotation=tuple(tuple(float(x) for x in r) for r in parcel.rotation),
        yaw_deg=parcel.yaw_deg, rotate_angle_deg=round(angle, 4), angle_symmetry_deg=symmetry,
        box_xyxy=box, visible_fraction=round(min(1.0, count / max(projected, 1.0)), 4),
        top_face_uv=tuple((round(float(a), 2), round(float(b), 2)) for a, b in top_uv),
        visible_faces=visible, arrow_position=position, arrow_direction=direction,
        marked_faces=parcel.marked_faces, excused_direction=excused,
    )


A, T = ArrowDirection, OrientationType
TRUE_TYPES: dict[tuple[ArrowPosition, ArrowDirection], OrientationType] = {
    (ArrowPosition.TOP, A.LEFT): T.VERTICAL_LEFT, (ArrowPosition.TOP, A.RIGHT): T.VERTICAL_RIGHT,
    (ArrowPosition.TOP, A.UP): T.VERTICAL_UP, (ArrowPosition.TOP, A.DOWN): T.VERTICAL_DOWN,
    (ArrowPosition.SIDE, A.LEFT): T.HORIZONTAL_LEFT, (ArrowPosition.SIDE, A.RIGHT): T.HORIZONTAL_RIGHT,
    (ArrowPosition.SIDE, A.UP): T.Z_HORIZONTAL_UP, (ArrowPosition.SIDE, A.DOWN): T.Z_HORIZONTAL_DOWN,
}


def true_type(top: tuple[ArrowPosition, ArrowDirection],
              side: tuple[ArrowPosition, ArrowDirection]) -> tuple[OrientationType, ArrowPosition, ArrowDirection]:
    """(type, the mark it rests on: position, direction) from what each camera can really read
    (module docstring): the top camera's mark first, then the side camera's."""
    for position, direction in (top, side):
        if position is not ArrowPosition.NONE and direction is not ArrowDirection.NONE:
            return TRUE_TYPES[(position, direction)], position, direction
    return OrientationType.NONE, ArrowPosition.NONE, ArrowDirection.NONE


def true_orientation(top: ParcelViewTruth | None, side: ParcelViewTruth | None) -> OrientationType:
    """The orientation type of one parcel from its two cameras' truths in one pair of frames."""
    none = (ArrowPosition.NONE, ArrowDirection.NONE)
    return true_type((top.arrow_position, top.arrow_direction) if top else none,
                     (side.arrow_position, side.arrow_direction) if side else none)[0]
