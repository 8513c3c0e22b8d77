"""A camera's pose imported as the 4 x 4 camera-to-world matrix robot cells and datasets give.

The file is JSON (a list of four rows, or an object with it under "matrix", "pose",
"transform", "T" or "camera_to_world") or text (16 numbers, row by row, whitespace or commas;
lines starting with # are comments). World is the belt frame (parcelorient.types); the matrix
maps a point in the camera's frame to the belt frame: p_belt = R p_cam + t. Its translation is in
metres or millimetres (`units`), and the camera's axes follow OpenCV (x right, y down, z forward,
as parcelorient.camera) or OpenGL (x right, y up, z backward: flipped to OpenCV's here). A
rotation block printed with few decimals is not quite orthonormal: it is replaced by the nearest
rotation (SVD), and refused where it is more than MAX_SKEW from one.
"""

from __future__ import annotations

import enum
import json
import re
from pathlib import Path

import numpy as np

MAX_SKEW = 1e-3  # the largest |R R^T - I| entry accepted before the rotation is made exact
KEYS = ("matrix", "pose", "transform", "T", "camera_to_world")


class PoseError(ValueError):
    """The pose file cannot be used; the message says why and what it must hold."""


class Units(enum.Enum):
    M = "m"
    MM = "mm"


class AxesConvention(enum.Enum):
    OPENCV = "opencv"  # x right, y down, z forward
    OPENGL = "opengl"  # x right, y up, z backward


def read_pose_matrix(path: Path) -> np.ndarray:
    """The 4 x 4 matrix in the file (module docstring)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise PoseError(f"cannot read pose file {path}: {e}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        kept = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))
        numbers = re.split(r"[\s,;\[\]]+", kept)
        try:
            data = [float(x) for x in numbers if x]
        except ValueError:
            raise PoseError(f"{path} is neither JSON nor 16 numbers (a 4 x 4 matrix, row by row)") from None
    if isinstance(data, dict):
        data = next((data[k] for k in KEYS if k in data), None)
    try:
        m = np.asarray(data, dtype=np.float64).reshape(4, 4)
    except (TypeError, ValueError):
        raise PoseError(f"{path} does not hold a 4 x 4 matrix (16 numbers, row by row; JSON rows, or under one of "
                        f"{', '.join(KEYS)})") from None
    if not np.all(np.isfinite(m)) or not np.allclose(m[3], [0, 0, 0, 1]):
        raise PoseError(f"{path}: the matrix's last row must be 0 0 0 1 and every value finite")
    return m


def camera_pose(matrix: np.ndarray, units: Units = Units.M,
                axes: AxesConvention = AxesConvention.OPENCV) -> tuple[np.ndarray, np.ndarray]:
    """(rotation, centre_mm) as parcelorient.camera.CameraModel holds them (rows: the camera's
    axes in belt coordinates; centre in mm) from a camera-to-world matrix."""
    r = matrix[:3, :3].copy()
    if axes is AxesConvention.OPENGL:
        r = r @ np.diag([1.0, -1.0, -1.0])  # OpenGL's camera axes to OpenCV's
    skew = float(np.abs(r @ r.T - np.eye(3)).max())
    if skew > MAX_SKEW or np.linalg.det(r) <= 0:
        raise PoseError(f"the matrix's rotation block is not a rotation (|R R^T - I| up to {skew:.2g}, "
                        f"det {np.linalg.det(r):.3f}); is it camera-to-world, row by row?")
    u, _, vt = np.linalg.svd(r)
    exact = u @ vt  # the nearest rotation
    scale = 1000.0 if units is Units.M else 1.0
    return exact.T, matrix[:3, 3] * scale
