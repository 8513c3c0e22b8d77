"""MarkNet: the ArrowFinder that reads the ISO 780 mark with a trained network (ONNX Runtime, CPU).

The face is the detection's box in the frame with everything outside its outline (and its mask)
filled with the face's median colour, scaled so that its longer side is at most INPUT_PX (never
up), padded with the same colour to a multiple of PAD_TO, and each colour channel standardised
over it: what the network was trained on (parcelorient.marks.data). Of the network's heat map,
only cells inside the face count; the strongest is the mark when it reaches `threshold`, and its
cell says where the arrows point (the mean of the direction vectors around it, weighted by the
heat) and how large the mark is. The tip is the point 0.4 of the mark's side from its centre
along that direction (parcelorient.iso780's arrows end there).
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from parcelorient.detect.yolo import ModelError
from parcelorient.marks import INPUT_PX, PAD_TO, STRIDE_PX
from parcelorient.measure.base import image_direction_deg
from parcelorient.types import ArrowDirection, Detection, Frame

TIP_FRACTION = 0.4


def standardised(images: np.ndarray) -> np.ndarray:
    """(H, W, 3) or (N, H, W, 3) uint8 BGR -> (1 or N, 3, H, W) float32, each colour channel of
    each picture standardised over it (in training and at run time alike)."""
    x = images.astype(np.float32).reshape(-1, *images.shape[-3:])
    mean = x.mean(axis=(1, 2), keepdims=True)
    std = x.std(axis=(1, 2), keepdims=True) + 4.0
    return np.ascontiguousarray(((x - mean) / std).transpose(0, 3, 1, 2))


class MarkNet:
    """The learned ArrowFinder (module docstring). `threshold`: the heat from which a mark is reported."""

    def __init__(self, path: str | Path, *, threshold: float = 0.5, threads: int = 1) -> None:
        import onnxruntime as ort

        if not 0.0 < threshold < 1.0:
            raise ValueError(f"threshold {threshold} must be in (0, 1)")
        self.path, self.threshold = Path(path), float(threshold)
        if not self.path.is_file():
            raise ModelError(f"mark model {self.path} does not exist (parcelorient train-marks makes one)")
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            self._session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types for a broken or foreign file
            raise ModelError(f"cannot load mark model {self.path}: {str(e).splitlines()[0]}") from None

    def find(self, frame: Frame, detection: Detection) -> tuple[ArrowDirection, float, float | None,
                                                               tuple[float, float] | None]:
        prepared = self._prepare(frame, detection)
        if prepared is None:
            return ArrowDirection.NONE, 0.5, None, None
        image, inside, scale, origin = prepared
        maps = self._session.run(None, {"image": standardised(image)})[0][0]
        heat = 1.0 / (1.0 + np.exp(-maps[0]))
        heat = np.where(inside, heat, 0.0)
        cell = np.unravel_index(int(np.argmax(heat)), heat.shape)
        peak = float(heat[cell])
        if peak < self.threshold:
            return ArrowDirection.NONE, 1.0 - peak, None, None
        r, c = cell
        win = (slice(max(0, r - 1), r + 2), slice(max(0, c - 1), c + 2))
        w = heat[win]
        du, dv = float((maps[1][win] * w).sum()), float((maps[2][win] * w).sum())
        norm = math.hypot(du, dv)
        if norm < 1e-6:
            return ArrowDirection.NONE, 1.0 - peak, None, None
        du, dv = du / norm, dv / norm
        side = math.exp(float(maps[3][cell])) / scale
        u = ((c + 0.5) * STRIDE_PX - 0.5) / scale + origin[0]
        v = ((r + 0.5) * STRIDE_PX - 0.5) / scale + origin[1]
        tip = (u + TIP_FRACTION * side * du, v + TIP_FRACTION * side * dv)
        return ArrowDirection.from_image_vector(du, dv), peak, image_direction_deg(du, dv), tip

    def _prepare(self, frame: Frame, d: Detection):
        """(input picture, the output cells inside the face, scale, crop origin), or None for a face too small."""
        h, w = frame.color.shape[:2]
        x0, y0, x1, y1 = max(0, d.box_xyxy[0]), max(0, d.box_xyxy[1]), min(w, d.box_xyxy[2]), min(h, d.box_xyxy[3])
        if x1 - x0 < 8 or y1 - y0 < 8:
            return None
        crop = frame.color[y0:y1, x0:x1]
        face: np.ndarray = np.zeros(crop.shape[:2], np.uint8)
        outline = np.asarray(d.outline_uv, np.float64).reshape(-1, 2) - (x0, y0)
        if len(outline) >= 3:
            cv2.fillPoly(face, [np.round(outline * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
        else:
            face[:] = 1
        if d.mask is not None:
            bx0, by0, bx1, by1 = d.box_xyxy
            if d.mask.shape != (by1 - by0, bx1 - bx0):
                raise ValueError(f"detection mask {d.mask.shape} does not match its box {d.box_xyxy}")
            face &= d.mask[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0].astype(np.uint8)
        if face.sum() < 64:
            return None
        fill = np.median(crop[face > 0], axis=0).astype(np.uint8)
        scale = min(1.0, INPUT_PX / max(crop.shape[:2]))
        size = (max(8, round(crop.shape[1] * scale)), max(8, round(crop.shape[0] * scale)))
        if scale < 1.0:
            crop = cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
            face = cv2.resize(face, size, interpolation=cv2.INTER_NEAREST)
        ph, pw = -(-size[1] // PAD_TO) * PAD_TO, -(-size[0] // PAD_TO) * PAD_TO
        image = np.empty((ph, pw, 3), np.uint8)
        image[:] = fill
        image[:size[1], :size[0]] = np.where(face[..., None] > 0, crop, fill)
        cells = np.zeros((ph // STRIDE_PX, pw // STRIDE_PX), bool)
        small = cv2.resize(face, (size[0] // STRIDE_PX or 1, size[1] // STRIDE_PX or 1), interpolation=cv2.INTER_AREA)
        cells[:small.shape[0], :small.shape[1]] = small > 0
        return image, cells, scale, (x0, y0)
