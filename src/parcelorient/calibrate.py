"""A camera's pose in the belt frame from one image of a printed board (checkerboard or ChArUco).

Convention:
    Board frame: OpenCV's for its boards: origin at the printed board's top-left corner, x to the
    right of the print, y down the print, z into the paper; millimetres.
    The board lies where `BoardPlacement` says, in the belt frame of parcelorient.types:
      flat      face up on the belt, its centre at (x, y, z), the print's right pointing
                `yaw_deg` counter-clockwise from downstream (0: the print's right is downstream
                and its top is the belt's left, +y);
      standing  upright, its face turned to -y (towards a side camera on the belt's right), the
                print's right pointing downstream turned by `yaw_deg` about z, its centre at
                (x, y, z) (z = half the board's height when it stands on the belt).
    By default the board's centre defines the belt frame's origin (x = 0, y = 0): lay the board
    under the top camera, centred on the belt. For the side camera, stand it at a place you
    measure in that frame (or calibrate both cameras from one board placement both can see).

OpenCV finds the board's corners (`findChessboardCornersSB`; `CharucoDetector`) and the pose
(`solvePnP`, iterative, after `SOLVEPNP_IPPE` for a plane); the camera's pose in the belt frame
follows from the board's. A checkerboard looks the same turned half round: of the two poses, the
one whose image +u axis points most downstream is taken (true of both default cameras); a
ChArUco board (the default) has no such ambiguity.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import cv2
import numpy as np

from parcelorient.camera import CameraModel, Intrinsics

SUPERSAMPLE = 4


class BoardKind(enum.Enum):
    """The printed pattern: a ChArUco board (no half-turn ambiguity) or a plain checkerboard."""

    CHARUCO = "charuco"
    CHECKERBOARD = "checkerboard"


class BoardPose(enum.Enum):
    """How the board lies in the belt frame (see the module's Convention)."""

    FLAT = "flat"
    STANDING = "standing"


def _member(enum_cls: type[enum.Enum], value, what: str):
    """`value` as a member of `enum_cls` (its string accepted); ValueError naming the choices."""
    try:
        return enum_cls(value)
    except ValueError:
        choices = ", ".join(m.value for m in enum_cls)
        raise ValueError(f"{what} {value!r} must be one of {choices}") from None


class CalibrationError(RuntimeError):
    """The board was not found or the pose cannot be trusted; the message says what to do."""


@dataclass(frozen=True, slots=True)
class Board:
    """A printed board: `cols` x `rows` squares of `square_mm`; ChArUco markers of `marker_mm`
    from OpenCV's predefined `dictionary`."""

    kind: BoardKind = BoardKind.CHARUCO  # a string ("charuco", "checkerboard") is taken as its member
    cols: int = 7
    rows: int = 5
    square_mm: float = 55.0
    marker_mm: float = 41.0
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", _member(BoardKind, self.kind, "board"))
        if self.cols < 3 or self.rows < 3:
            raise ValueError(f"a board of {self.cols} x {self.rows} squares is too small (at least 3 x 3)")
        charuco = self.kind is BoardKind.CHARUCO
        if self.square_mm <= 0 or (charuco and not 0 < self.marker_mm < self.square_mm):
            raise ValueError("square_mm must be > 0, and a ChArUco marker smaller than its square")
        if charuco and not hasattr(cv2.aruco, self.dictionary):
            raise ValueError(f"unknown ArUco dictionary {self.dictionary!r} (e.g. DICT_5X5_100)")

    @property
    def size_mm(self) -> tuple[float, float]:
        return self.cols * self.square_mm, self.rows * self.square_mm

    def _charuco(self):
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_mm, self.marker_mm, d)

    def corners_mm(self) -> np.ndarray:
        """The board's inner corners (N x 3) in the board frame, in the order `find` reports them."""
        if self.kind is BoardKind.CHARUCO:
            return np.asarray(self._charuco().getChessboardCorners(), dtype=np.float64)
        c, r = np.meshgrid(np.arange(1, self.cols), np.arange(1, self.rows))
        return np.column_stack([c.ravel(), r.ravel(), np.zeros(c.size)]) * self.square_mm

    def image(self, px_per_mm: float = 10.0) -> np.ndarray:
        """The board to print (grey, uint8), `px_per_mm` pixels per millimetre, no margin."""
        w, h = (int(round(s * px_per_mm)) for s in self.size_mm)
        if self.kind is BoardKind.CHARUCO:
            return self._charuco().generateImage((w, h), marginSize=0)
        c, r = np.meshgrid(np.arange(w) / px_per_mm // self.square_mm, np.arange(h) / px_per_mm // self.square_mm)
        return np.where((c + r) % 2 == 0, 0, 255).astype(np.uint8)

    def find(self, grey: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(image points N x 2, board points N x 3) of the corners found; CalibrationError if too few."""
        if self.kind is BoardKind.CHARUCO:
            corners, ids, _, _ = cv2.aruco.CharucoDetector(self._charuco()).detectBoard(grey)
            if corners is None or ids is None or len(ids) < 6:
                raise CalibrationError(f"the ChArUco board ({self.cols} x {self.rows}, {self.dictionary}) was not "
                                       "found (fewer than 6 corners); check the board settings, the light and that "
                                       "it is in view")
            refined = cv2.cornerSubPix(grey, corners.reshape(-1, 1, 2).astype(np.float32), (5, 5), (-1, -1),
                                       (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.01))
            return refined.reshape(-1, 2).astype(np.float64), self.corners_mm()[ids.ravel().astype(np.intp)]
        found, corners = cv2.findChessboardCornersSB(grey, (self.cols - 1, self.rows - 1))
        if not found:
            raise CalibrationError(f"the {self.cols} x {self.rows} checkerboard was not found; check --board-size "
                                   "(squares, not inner corners), the light and that the whole board is in view")
        return corners.reshape(-1, 2).astype(np.float64), self.corners_mm()


@dataclass(frozen=True, slots=True)
class BoardPlacement:
    """Where the board lies in the belt frame (see the module's Convention)."""

    centre_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    pose: BoardPose = BoardPose.FLAT  # a string ("flat", "standing") is taken as its member

    def __post_init__(self) -> None:
        object.__setattr__(self, "pose", _member(BoardPose, self.pose, "board placement"))

    def to_belt(self, board: Board) -> tuple[np.ndarray, np.ndarray]:
        """(R, t): a board-frame point q lies at R @ q + t in the belt frame."""
        a = math.radians(self.yaw_deg)
        along = np.array([math.cos(a), math.sin(a), 0.0])
        if self.pose is BoardPose.FLAT:
            down_print = np.array([math.sin(a), -math.cos(a), 0.0])  # the print's down is the belt's right
        else:
            down_print = np.array([0.0, 0.0, -1.0])
        r = np.column_stack([along, down_print, np.cross(along, down_print)])
        w, h = board.size_mm
        t = np.asarray(self.centre_mm, dtype=np.float64) - r @ np.array([w / 2, h / 2, 0.0])
        return r, t


def default_centre_mm(board: Board, pose: BoardPose) -> tuple[float, float, float]:
    """Where the board lies unless told (mm, belt frame): flat, its centre the belt frame's origin;
    standing on the belt 250 mm right of the centre line, facing the side camera."""
    return (0.0, -250.0, board.size_mm[1] / 2) if pose is BoardPose.STANDING else (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Calibration:
    """The camera found, with how well it explains the corners (RMS reprojection error, px)."""

    camera: CameraModel
    rms_px: float
    corners: int


def calibrate(image: np.ndarray, intrinsics: Intrinsics, board: Board, placement: BoardPlacement,
              distortion: np.ndarray | None = None) -> Calibration:
    """The camera's pose in the belt frame from one image of the board (see module docstring)."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if grey.shape[:2] != (intrinsics.height, intrinsics.width):
        raise CalibrationError(f"the image is {grey.shape[1]} x {grey.shape[0]} but the intrinsics are for "
                               f"{intrinsics.width} x {intrinsics.height}; give the intrinsics of this image")
    uv, q = board.find(grey)
    k = intrinsics.matrix
    if distortion is not None and np.any(distortion):  # the corners where a pinhole camera sees them
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-6)
        uv = cv2.undistortPoints(uv.reshape(-1, 1, 2), k, np.asarray(distortion, np.float64), None, None, k,
                                 criteria).reshape(-1, 2)
    dist = np.zeros(5)
    poses = [_pnp(q, uv, k, dist)]
    if board.kind is BoardKind.CHECKERBOARD:  # the same corners a half turn round
        poses.append(_pnp(q, uv[::-1].copy(), k, dist))
    r_bb, t_bb = placement.to_belt(board)
    cameras = []
    for r_cb, t_cb in poses:
        r = r_cb @ r_bb.T  # belt -> camera
        centre = -r.T @ (t_cb - r @ t_bb)
        cameras.append(CameraModel(intrinsics, r, centre))
    camera = max(cameras, key=lambda c: c.rotation[0][0])  # image +u most downstream
    q_belt = (q @ r_bb.T) + t_bb
    projected, _ = camera.project(q_belt)
    if camera is not cameras[0]:
        uv = uv[::-1]
    rms = float(np.sqrt(np.mean(np.sum((projected - uv) ** 2, axis=1))))
    if camera.centre_mm[2] <= 0:
        raise CalibrationError("the camera comes out below the belt: check the board's placement (flat or standing)")
    return Calibration(camera, round(rms, 3), len(uv))


def _pnp(q: np.ndarray, uv: np.ndarray, k: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ok, rvec, tvec = cv2.solvePnP(q, uv, k, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationError("no camera pose explains the board's corners; "
                               "is the board flat and the intrinsics right?")
    ok, rvec, tvec = cv2.solvePnP(q, uv, k, dist, rvec, tvec, useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
    return cv2.Rodrigues(rvec)[0], tvec.reshape(3)


def render_board(camera: CameraModel, board: Board, placement: BoardPlacement, background: np.ndarray,
                 px_per_mm: float = 8.0, gain: float = 0.85) -> np.ndarray:
    """The camera's view of the board over `background` (BGR): the test image a real board would give."""
    r_bb, t_bb = placement.to_belt(board)
    r_cb = camera.rotation @ r_bb
    t_cb = camera.rotation @ (t_bb - camera.centre_mm)
    scale = np.diag([1.0 / px_per_mm, 1.0 / px_per_mm, 1.0])  # print pixel -> board mm
    k = camera.intrinsics
    n = SUPERSAMPLE  # drawn at n times the resolution, then averaged down as a sensor would
    fine = np.diag([n, n, 1.0]) @ np.array([[1.0, 0, 0.5], [0, 1.0, 0.5], [0, 0, 1.0]]) @ k.matrix
    fine[:2, 2] -= 0.5
    h = fine @ np.column_stack([r_cb[:, 0], r_cb[:, 1], t_cb]) @ scale
    art = board.image(px_per_mm).astype(np.float32) * gain + 20.0 * (1 - gain)  # printed ink is never pure black
    size = (k.width * n, k.height * n)
    warped = cv2.resize(cv2.warpPerspective(art, h, size, flags=cv2.INTER_LINEAR), (k.width, k.height),
                        interpolation=cv2.INTER_AREA)
    cover = cv2.resize(cv2.warpPerspective(np.ones(art.shape, np.float32), h, size), (k.width, k.height),
                       interpolation=cv2.INTER_AREA)[..., None]
    out = background.astype(np.float32) * (1.0 - cover) + warped[..., None] * cover
    return np.clip(out, 0, 255).astype(np.uint8)


def pose_error(found: CameraModel, truth: CameraModel) -> tuple[float, float]:
    """(distance between the centres in mm, angle between the orientations in degrees)."""
    d = float(np.linalg.norm(found.centre_mm - truth.centre_mm))
    rel = found.rotation @ truth.rotation.T
    angle = math.degrees(math.acos(float(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0))))
    return d, angle
