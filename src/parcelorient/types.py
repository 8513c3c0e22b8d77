"""The small typed values that flow through the pipeline.

Strings appear only at the edges (CSV, JSON, console); inside, closed sets are enums.

Convention (belt frame, used by every type here that holds a position or an angle):
    x: along the belt's running direction (downstream is +x), millimetres.
    y: across the belt, +y to the left when looking downstream (so z = x cross y).
    z: up from the belt surface.
    The origin lies on the belt surface, on its centreline, under the top camera.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from parcelorient.camera import CameraModel


class View(enum.Enum):
    """Which of the two cameras a value belongs to."""

    TOP = "top"
    SIDE = "side"


class Face(enum.Enum):
    """Which face of a parcel a camera's detector outlines."""

    HORIZONTAL = "horizontal"  # the top face (the top camera)
    VERTICAL = "vertical"  # the side face turned most towards the camera (the side camera)
    ANY = "any"  # whichever of the two the camera sees more squarely


class ArrowPosition(enum.Enum):
    """Where the "this way up" mark was seen (thesis Figure 4.11)."""

    TOP = "Top"
    SIDE = "Side"
    NONE = "None"


class ArrowDirection(enum.Enum):
    """Which way the mark's arrows point in the image of the camera that saw them (thesis Fig. 4.12).

    Up is towards the top row of the image, right towards the last column.
    """

    LEFT = "Left"
    RIGHT = "Right"
    UP = "Up"
    DOWN = "Down"
    NONE = "None"

    @classmethod
    def from_image_vector(cls, du: float, dv: float) -> ArrowDirection:
        """The direction nearest to the image vector (du right, dv down); NONE for a zero vector."""
        if du == 0 and dv == 0:
            return cls.NONE
        if abs(du) >= abs(dv):
            return cls.RIGHT if du > 0 else cls.LEFT
        return cls.DOWN if dv > 0 else cls.UP


class BeltDirection(enum.Enum):
    """The axis direction of the belt frame nearest to a vector (see the module's Convention)."""

    UP = "up"  # +z
    DOWN = "down"  # -z
    DOWNSTREAM = "downstream"  # +x
    UPSTREAM = "upstream"  # -x
    LEFT = "left"  # +y, the belt's left looking downstream
    RIGHT = "right"  # -y
    NONE = "none"

    @classmethod
    def from_vector(cls, v) -> BeltDirection:
        """The nearest of the six; NONE for a zero or non-finite vector."""
        v = np.asarray(v, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(v)) or not np.any(v):
            return cls.NONE
        axis = int(np.argmax(np.abs(v)))
        positive = v[axis] > 0
        return ((cls.DOWNSTREAM, cls.UPSTREAM), (cls.LEFT, cls.RIGHT), (cls.UP, cls.DOWN))[axis][0 if positive else 1]


class UpDirection(enum.Enum):
    """Where a parcel's "this way up" side points, in the terms of the line (a parcel record)."""

    UP = "up"
    DOWN = "down"
    DOWNSTREAM = "downstream"
    UPSTREAM = "upstream"
    TOWARD_SIDE_CAMERA = "toward-side-camera"
    AWAY_FROM_SIDE_CAMERA = "away-from-side-camera"
    UNKNOWN = "unknown"

    @classmethod
    def of(cls, direction: BeltDirection, side_camera_y_mm: float) -> UpDirection:
        """A belt direction told relative to the side camera, which stands at `side_camera_y_mm`."""
        if direction is BeltDirection.LEFT:
            return cls.AWAY_FROM_SIDE_CAMERA if side_camera_y_mm < 0 else cls.TOWARD_SIDE_CAMERA
        if direction is BeltDirection.RIGHT:
            return cls.TOWARD_SIDE_CAMERA if side_camera_y_mm < 0 else cls.AWAY_FROM_SIDE_CAMERA
        return {BeltDirection.UP: cls.UP, BeltDirection.DOWN: cls.DOWN, BeltDirection.DOWNSTREAM: cls.DOWNSTREAM,
                BeltDirection.UPSTREAM: cls.UPSTREAM}.get(direction, cls.UNKNOWN)


class OrientationType(enum.Enum):
    """How a parcel lies, by the thesis's rules (thesis Fig. 4.3 and 4.3.12.2)."""

    VERTICAL_LEFT = "Vertical-Left"
    VERTICAL_RIGHT = "Vertical-Right"
    VERTICAL_UP = "Vertical-Up"
    VERTICAL_DOWN = "Vertical-Down"
    HORIZONTAL_LEFT = "Horizontal-Left"
    HORIZONTAL_RIGHT = "Horizontal-Right"
    Z_HORIZONTAL_UP = "Z-Horizontal-Up"
    Z_HORIZONTAL_DOWN = "Z-Horizontal-Down"
    NONE = "None"
    UNKNOWN = "Unknown"  # a parcel record whose evidence was not enough (never a per-frame decision)

    @property
    def family(self) -> str:
        """"vertical", "horizontal", "z-horizontal" or "none" (the thesis's three types)."""
        if self in (OrientationType.NONE, OrientationType.UNKNOWN):
            return self.value.lower()
        return self.value.rsplit("-", 1)[0].lower()


class AngleType(enum.Enum):
    """The thesis's names for ranges of the rotation angle (thesis Table 4.4)."""

    ACUTE = "Acute"
    RIGHT = "Right"
    OBTUSE = "Obtuse"
    STRAIGHT = "Straight"
    NONE = "None"


class Method(enum.Enum):
    """Which implementation of the measurement stages runs: ours, or the thesis's own algorithms."""

    DEFAULT = "default"
    THESIS = "thesis"


def _check_box(box: tuple[float, float, float, float]) -> None:
    x0, y0, x1, y1 = box
    if not (x1 >= x0 and y1 >= y0):
        raise ValueError(f"box {box} must be (x0, y0, x1, y1) with x1 >= x0 and y1 >= y0")


@dataclass(frozen=True, slots=True, eq=False)
class Frame:
    """One image from one camera: BGR colour and, where the camera has it, depth aligned to colour.

    `depth_mm` holds the distance along the optical axis in millimetres (a RealSense z16 stream);
    0 means no measurement. `camera` is the calibrated model of the camera that took the frame, or
    None where nothing is known about it (a plain video file).
    """

    view: View
    index: int
    timestamp_s: float
    color: np.ndarray
    depth_mm: np.ndarray | None = None
    camera: CameraModel | None = None

    def __post_init__(self) -> None:
        if self.color.ndim != 3 or self.color.shape[2] != 3 or self.color.dtype != np.uint8:
            raise ValueError(f"colour must be an HxWx3 uint8 BGR image, got {self.color.shape} {self.color.dtype}")
        if self.depth_mm is not None and self.depth_mm.shape != self.color.shape[:2]:
            raise ValueError(f"depth {self.depth_mm.shape} is not aligned to colour {self.color.shape[:2]}")


@dataclass(frozen=True, slots=True, eq=False)
class Detection:
    """One parcel found in one frame, before measurement.

    `box_xyxy` is the axis-aligned box of everything seen of the parcel, in pixels.
    `outline_uv` is the polygon (Nx2, pixels) of the face that looks most squarely at the camera:
    the top face for the top camera, the face turned to the camera for the side camera.
    `mask` is a boolean image of the parcel's pixels inside `box_xyxy` (shape = box height x width).
    `face_height_mm` is the height above the belt of the outlined face when it is horizontal (the top
    face), and `centre_mm` the centre of the parcel's seen surface in the belt frame, where depth
    and calibration give them. `truncated` says the parcel runs out of the image or the region of
    interest, so its outline is not the whole face. `other_faces_uv` are the outlines of the other
    faces of the same kind that the camera sees (the second side face a turned parcel shows the side
    camera), where a mark may be printed too. `extent_mm` is the (low, high) corner of the belt-frame
    box around the parcel's seen surface, where depth gives it. `face_slope` is the rise of a top
    face's plane along the belt's x and y (mm per mm; (0, 0) level), where depth gives it.
    `rests_on_mm` is the height of what the parcel stands on: 0 the belt, more where its top sits
    on the top of a parcel below, seen around it (parcelorient.detect.belt.stacks).
    """

    box_xyxy: tuple[int, int, int, int]
    outline_uv: np.ndarray
    confidence: float
    mask: np.ndarray | None = None
    face_height_mm: float | None = None
    centre_mm: tuple[float, float, float] | None = None
    truncated: bool = False
    other_faces_uv: tuple[np.ndarray, ...] = ()
    extent_mm: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    face_slope: tuple[float, float] | None = None
    rests_on_mm: float = 0.0

    def __post_init__(self) -> None:
        _check_box(self.box_xyxy)
        if not 0.0 <= self.confidence <= 1.0:
            raise ValueError(f"confidence {self.confidence} is not in [0, 1]")


@dataclass(frozen=True, slots=True)
class ArrowReading:
    """The "this way up" mark found on one parcel by one camera, or its absence.

    `direction_deg` is the arrows' pointing direction in the image, counter-clockwise from the
    image's +u axis with image-up positive (so 90 is up); None when no arrow was found. `up` is
    where the arrows point in the belt frame, where the camera is calibrated.
    """

    position: ArrowPosition = ArrowPosition.NONE
    direction: ArrowDirection = ArrowDirection.NONE
    confidence: float = 0.0
    direction_deg: float | None = None
    tip_uv: tuple[float, float] | None = None
    up: BeltDirection = BeltDirection.NONE

    def __post_init__(self) -> None:
        if (self.position is ArrowPosition.NONE) != (self.direction is ArrowDirection.NONE):
            raise ValueError(f"arrow position {self.position} and direction {self.direction} must both be NONE "
                             "or neither")

    @property
    def found(self) -> bool:
        return self.position is not ArrowPosition.NONE


NO_ARROW = ArrowReading()

Point3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class BeltPlacement:
    """Where one camera saw a parcel, in the belt frame (mm).

    `centre_mm` is the centre of the parcel's seen surface, `low_mm` and `high_mm` the corners of
    the axis-aligned box around it (with depth: the seen points; without: the outline on the belt
    plane, so z is 0 to 0). `size_mm` is the parcel's length >= width (its top face) and height,
    where the camera saw the whole top face with depth; None otherwise; its height is the
    parcel's own where it stands on another (`rests_on_mm`, the height of what it stands on: 0
    the belt; the box starts there). `open_low` / `open_high` say, per axis, that the parcel runs
    out of the image on that side of the box, so it may reach further than the box does.
    """

    centre_mm: Point3
    low_mm: Point3
    high_mm: Point3
    size_mm: Point3 | None = None
    open_low: tuple[bool, bool, bool] = (False, False, False)
    open_high: tuple[bool, bool, bool] = (False, False, False)
    rests_on_mm: float = 0.0

    def __post_init__(self) -> None:
        if any(lo > hi for lo, hi in zip(self.low_mm, self.high_mm, strict=True)):
            raise ValueError(f"placement low {self.low_mm} must not exceed high {self.high_mm}")


@dataclass(frozen=True, slots=True)
class ParcelObservation:
    """What one camera measured of one parcel in one frame. Small: it crosses process boundaries.

    Convention for `angle_deg` (the thesis's rotate_angle, measured on the top camera):
        the angle of the long edge of the parcel's top face, seen from above, measured
        counter-clockwise from the belt's running direction (+x towards +y), in [0, 180).
        0 means the parcel lies lengthwise along the belt, 90 across it. Because a rectangle looks
        the same turned by 180 degrees, 0 and 180 are the same reading; for a square face 0 and 90
        are too. None where the camera does not measure it (the side camera) or could not. The
        angle's name (its type, thesis Table 4.4) is the decision's (parcelorient.line.angle_type).
    """

    box_number: int
    box_xyxy: tuple[int, int, int, int]
    confidence: float
    angle_deg: float | None
    arrow: ArrowReading
    outline_uv: tuple[tuple[float, float], ...] = ()
    belt: BeltPlacement | None = None
    truncated: bool = False

    def __post_init__(self) -> None:
        _check_box(self.box_xyxy)
        if self.box_number < 1:
            raise ValueError(f"box_number {self.box_number} must be >= 1")
        if self.angle_deg is not None and not (0.0 <= self.angle_deg < 180.0 and math.isfinite(self.angle_deg)):
            raise ValueError(f"angle_deg {self.angle_deg} is outside [0, 180)")


@dataclass(frozen=True, slots=True)
class FrameObservations:
    """Everything one camera measured in one frame, with how long it took.

    Where the camera is calibrated, `camera_mm` is its centre in the belt frame and `view_x_mm`
    the stretch of the belt's centreline (x from, to) that it sees.
    """

    view: View
    frame_index: int
    timestamp_s: float
    parcels: tuple[ParcelObservation, ...]
    process_ms: float = 0.0
    camera_mm: Point3 | None = None
    view_x_mm: tuple[float, float] | None = None


@dataclass(frozen=True, slots=True)
class Decision:
    """The final decision for one box number in one merged pair of frames (one history row).

    `rotate_angle_deg` follows the convention of ParcelObservation.angle_deg.
    """

    box_number: int
    rotate_angle_deg: float | None
    arrow_position: ArrowPosition
    arrow_direction: ArrowDirection
    orientation_type: OrientationType
    confidence_top: float | None
    confidence_side: float | None
    total_boxes: int
    angle_type: AngleType
    timestamp_s: float
    write_time: str = field(default="")


@dataclass(frozen=True, slots=True)
class ParcelRecord:
    """The one final answer for one parcel, given when it has left the cameras' views (parcels.csv).

    `rotate_angle_deg` follows the convention of ParcelObservation.angle_deg; `angle_spread_deg`
    is the spread of the readings it was fused from. `arrow_position`, `arrow_direction` and
    `orientation_type` follow the thesis's rule (4.3.12.2) on the arrows each camera read over the
    parcel's passage; `orientation_type` is UNKNOWN where the cameras could not tell, never a guess.
    `up` is where the parcel's "this way up" side points; `upright` whether that is straight up
    (None where `up` is unknown). `size_mm` is length >= width (the top face) and height, where
    depth gave them: its own height where it stands on another parcel, else its top's above the
    belt. `resting_on_mm` is the height of what it stands on where depth showed it (0: the belt;
    more: the top of the parcel below it), None where the size is unknown. `unknown_reason` says,
    for each unknown value, why ("" when all are known).
    """

    parcel_id: int
    first_seen_s: float
    last_seen_s: float
    sightings_top: int
    sightings_side: int
    rotate_angle_deg: float | None
    angle_spread_deg: float | None
    angle_type: AngleType
    arrow_position: ArrowPosition
    arrow_direction: ArrowDirection
    orientation_type: OrientationType
    up: UpDirection
    upright: bool | None
    size_mm: Point3 | None
    confidence_top: float | None
    confidence_side: float | None
    arrow_confidence: float | None
    unknown_reason: str = ""
    ended: str = ""
    resting_on_mm: float | None = None
    arrow_views: int | None = None
    arrow_agreed: int | None = None

    def __post_init__(self) -> None:
        if self.parcel_id < 1:
            raise ValueError(f"parcel_id {self.parcel_id} must be >= 1")
        if self.last_seen_s < self.first_seen_s:
            raise ValueError(f"last seen {self.last_seen_s} is before first seen {self.first_seen_s}")
        if self.rotate_angle_deg is not None and not 0.0 <= self.rotate_angle_deg < 180.0:
            raise ValueError(f"rotate_angle_deg {self.rotate_angle_deg} is outside [0, 180)")
