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

    @property
    def family(self) -> str:
        """"vertical", "horizontal", "z-horizontal" or "none" (the thesis's three types)."""
        if self is OrientationType.NONE:
            return "none"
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
    camera), where a mark may be printed too.
    """

    box_xyxy: tuple[int, int, int, int]
    outline_uv: np.ndarray
    confidence: float
    mask: np.ndarray | None = None
    face_height_mm: float | None = None
    centre_mm: tuple[float, float, float] | None = None
    truncated: bool = False
    other_faces_uv: tuple[np.ndarray, ...] = ()

    def __post_init__(self) -> None:
        _check_box(self.box_xyxy)
        if not 0.0 <= self.confidence <= 1.0:
            raise ValueError(f"confidence {self.confidence} is not in [0, 1]")


@dataclass(frozen=True, slots=True)
class ArrowReading:
    """The "this way up" mark found on one parcel by one camera, or its absence.

    `direction_deg` is the arrows' pointing direction in the image, counter-clockwise from the
    image's +u axis with image-up positive (so 90 is up); None when no arrow was found.
    """

    position: ArrowPosition = ArrowPosition.NONE
    direction: ArrowDirection = ArrowDirection.NONE
    confidence: float = 0.0
    direction_deg: float | None = None
    tip_uv: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if (self.position is ArrowPosition.NONE) != (self.direction is ArrowDirection.NONE):
            raise ValueError(f"arrow position {self.position} and direction {self.direction} must both be NONE or neither")

    @property
    def found(self) -> bool:
        return self.position is not ArrowPosition.NONE


NO_ARROW = ArrowReading()


@dataclass(frozen=True, slots=True)
class ParcelObservation:
    """What one camera measured of one parcel in one frame. Small: it crosses process boundaries.

    Convention for `angle_deg` (the thesis's rotate_angle, measured on the top camera):
        the angle of the long edge of the parcel's top face, seen from above, measured
        counter-clockwise from the belt's running direction (+x towards +y), in [0, 180).
        0 means the parcel lies lengthwise along the belt, 90 across it. Because a rectangle looks
        the same turned by 180 degrees, 0 and 180 are the same reading; for a square face 0 and 90
        are too. None where the camera does not measure it (the side camera) or could not.
    """

    box_number: int
    box_xyxy: tuple[int, int, int, int]
    confidence: float
    angle_deg: float | None
    angle_type: AngleType
    arrow: ArrowReading
    outline_uv: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        _check_box(self.box_xyxy)
        if self.box_number < 1:
            raise ValueError(f"box_number {self.box_number} must be >= 1")
        if self.angle_deg is not None and not (0.0 <= self.angle_deg < 180.0 and math.isfinite(self.angle_deg)):
            raise ValueError(f"angle_deg {self.angle_deg} is outside [0, 180)")


@dataclass(frozen=True, slots=True)
class FrameObservations:
    """Everything one camera measured in one frame, with how long it took."""

    view: View
    frame_index: int
    timestamp_s: float
    parcels: tuple[ParcelObservation, ...]
    process_ms: float = 0.0


@dataclass(frozen=True, slots=True)
class EndOfStream:
    """Sent by a camera worker when its source has no more frames (or it was told to stop)."""

    view: View
    frames: int
    reason: str = "end of source"


@dataclass(frozen=True, slots=True)
class WorkerFailed:
    """Sent by a worker that cannot go on, with a message a user can act on."""

    view: View | None
    message: str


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
