"""Learned parcel detection: any YOLO model exported to ONNX, run by ONNX Runtime.

The output layout is recognised from the model's output shape and metadata (Ultralytics writes
`task`, `names` and `imgsz` into its exports):
  v5   (1, N, 5 + nc): cx, cy, w, h, objectness, class scores (YOLOv5 and our darknet YOLOv3 export)
  v8   (1, 4 + nc, N): cx, cy, w, h, class scores (YOLOv8, YOLO11 detect)
  obb  (1, 5 + nc, N): cx, cy, w, h, class scores, angle in radians (YOLOv8, YOLO11 OBB)
all in the letterboxed input's pixels. An oriented box rotates its width axis by the angle in
image coordinates (v down): corners = centre +- w/2 (cos a, sin a) +- h/2 (-sin a, cos a), the
convention of Ultralytics and of OpenCV's RotatedRect. Frames are letterboxed (aspect kept,
padded with grey 114 on both sides, as Ultralytics trains), boxes mapped back exactly, then
overlapping boxes suppressed per class by OpenCV's NMS (rotated NMS for oriented boxes).

With depth and a calibrated camera, each detection also gets the belt-frame centre of what is
seen inside its outline and, for a top-face detector, that face's height (so the angle is
measured on the belt plane, as with the model-free detector).
"""

from __future__ import annotations

import ast
import enum
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from parcelorient.config_keys import key
from parcelorient.detect.base import iou
from parcelorient.detect.belt import SURFACE_PCT, seen_surface
from parcelorient.types import Detection, Face, Frame

PROVIDERS = {"cpu": "CPUExecutionProvider", "cuda": "CUDAExecutionProvider", "tensorrt": "TensorrtExecutionProvider",
             "openvino": "OpenVINOExecutionProvider"}
_PROVIDER_PACKAGES = {"cuda": "onnxruntime-gpu", "tensorrt": "onnxruntime-gpu (and TensorRT)",
                      "openvino": "onnxruntime-openvino"}
PAD_GREY = 114
SHIPPED_MODEL = Path(__file__).resolve().parent.parent / "models" / "parcels-obb.onnx"  # docs/MODEL.md
CARTONS_MODEL = SHIPPED_MODEL.with_name("cartons-obb.onnx")  # the colour model for cartons, docs/MODEL.md


class ModelError(ValueError):
    """A model file cannot be used; the message says why and what to do."""


class Layout(enum.Enum):
    V5 = "v5"
    V8 = "v8"
    OBB = "obb"


@dataclass(frozen=True, slots=True)
class Letterbox:
    """How a frame of `image_wh` goes into a model input of `input_wh`: scaled by `scale` (aspect
    kept) to `resized_wh`, placed at (`left`, `top`) on a grey canvas."""

    image_wh: tuple[int, int]
    input_wh: tuple[int, int]
    resized_wh: tuple[int, int]
    left: int
    top: int

    @classmethod
    def fit(cls, image_wh: tuple[int, int], input_wh: tuple[int, int]) -> Letterbox:
        (w, h), (iw, ih) = image_wh, input_wh
        r = min(iw / w, ih / h)
        rw, rh = min(iw, max(1, round(w * r))), min(ih, max(1, round(h * r)))
        return cls(image_wh, input_wh, (rw, rh), (iw - rw) // 2, (ih - rh) // 2)

    def apply(self, image: np.ndarray, grey: int = PAD_GREY) -> np.ndarray:
        """The image resized and padded (with `grey`) to the input size."""
        iw, ih = self.input_wh
        canvas = np.full((ih, iw, 3), grey, np.uint8)
        rw, rh = self.resized_wh
        interp = cv2.INTER_AREA if rw < self.image_wh[0] else cv2.INTER_LINEAR
        canvas[self.top:self.top + rh, self.left:self.left + rw] = cv2.resize(image, (rw, rh), interpolation=interp)
        return canvas

    def to_input(self, points) -> np.ndarray:
        """Frame pixel coordinates (N x 2) in the model input's (where `apply` puts them)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        sx, sy = self.resized_wh[0] / self.image_wh[0], self.resized_wh[1] / self.image_wh[1]
        return np.column_stack([p[:, 0] * sx + self.left, p[:, 1] * sy + self.top])

    def to_image(self, points: np.ndarray) -> np.ndarray:
        """Input pixel coordinates (N x 2) back to the frame's (the exact inverse of `apply`'s geometry)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        sx, sy = self.resized_wh[0] / self.image_wh[0], self.resized_wh[1] / self.image_wh[1]
        return np.column_stack([(p[:, 0] - self.left) / sx, (p[:, 1] - self.top) / sy])


@dataclass(frozen=True, slots=True)
class Candidates:
    """Boxes of one output in input pixels, before NMS: centres, sizes, angles (radians, 0 for
    upright boxes), scores and class ids."""

    cxcywh: np.ndarray  # (N, 4)
    angle: np.ndarray  # (N,)
    score: np.ndarray  # (N,)
    cls: np.ndarray  # (N,) int

    def corners(self) -> np.ndarray:
        """(N, 4, 2) corners, in the order: -w-h, +w-h, +w+h, -w+h (clockwise on screen)."""
        c, s = np.cos(self.angle), np.sin(self.angle)
        half_w = self.cxcywh[:, 2:3] / 2 * np.column_stack([c, s])
        half_h = self.cxcywh[:, 3:4] / 2 * np.column_stack([-s, c])
        centre = self.cxcywh[:, :2]
        return np.stack([centre - half_w - half_h, centre + half_w - half_h, centre + half_w + half_h,
                         centre - half_w + half_h], axis=1)


def recognise_layout(shape: tuple[int, ...], n_classes: int | None, task: str | None) -> Layout:
    """The layout of a YOLO output of `shape`, given the class count and task from the metadata if known."""
    if len(shape) != 3 or shape[0] != 1:
        raise ModelError(f"a YOLO output is (1, rows, columns); this model gives {tuple(shape)}")
    _, a, b = shape
    channels_first_fits, rows_fit = a >= 5, b >= 6  # v8/obb: >= 4 + 1 rows; v5: >= 5 + 1 columns
    if not channels_first_fits and not rows_fit:
        raise ModelError(f"output {tuple(shape)} is too small for a YOLO head (cx, cy, w, h and scores)")
    # a real head has far more boxes than values per box: the longer axis is the boxes
    if channels_first_fits and (not rows_fit or a < b):
        if task == "obb" or (n_classes is not None and a == 5 + n_classes):
            return Layout.OBB
        return Layout.V8
    return Layout.V5


def decode(output: np.ndarray, layout: Layout, score_threshold: float) -> Candidates:
    """The boxes of one output (batch of 1) scoring at least `score_threshold`."""
    out = np.asarray(output, dtype=np.float32)[0]
    if layout is Layout.V5:
        rows = out
        cls_scores = rows[:, 5:] * rows[:, 4:5]
        angle = np.zeros(len(rows), np.float32)
    else:
        rows = out.T
        end = rows.shape[1] - 1 if layout is Layout.OBB else rows.shape[1]
        cls_scores = rows[:, 4:end]
        angle = rows[:, -1] if layout is Layout.OBB else np.zeros(len(rows), np.float32)
    if cls_scores.shape[1] == 0:
        raise ModelError(f"a {layout.value} output of {output.shape} leaves no class scores")
    cls = np.argmax(cls_scores, axis=1)
    score = cls_scores[np.arange(len(rows)), cls]
    finite = np.isfinite(rows[:, :4]).all(axis=1) & np.isfinite(angle) & (rows[:, 2:4] > 0).all(axis=1)
    keep = (score >= score_threshold) & finite  # an untrained net's exp() overflows: no box
    return Candidates(rows[keep, :4].astype(np.float64), angle[keep].astype(np.float64), score[keep].astype(np.float64),
                      cls[keep].astype(int))


def suppress(c: Candidates, iou_threshold: float, rotated: bool) -> np.ndarray:
    """Indices of the candidates kept by per-class non-maximum suppression (OpenCV's)."""
    if len(c.score) == 0:
        return np.zeros(0, int)
    keep: list[int] = []
    for k in np.unique(c.cls):
        idx = np.flatnonzero(c.cls == k)
        if rotated:
            rects = [((float(x), float(y)), (float(w), float(h)), math.degrees(float(a)))
                     for (x, y, w, h), a in zip(c.cxcywh[idx], c.angle[idx], strict=True)]
            kept = cv2.dnn.NMSBoxesRotated(rects, c.score[idx].tolist(), 0.0, iou_threshold)
        else:
            xywh = c.cxcywh[idx].copy()
            xywh[:, :2] -= xywh[:, 2:] / 2
            kept = cv2.dnn.NMSBoxes(xywh.tolist(), c.score[idx].tolist(), 0.0, iou_threshold)
        keep.extend(int(idx[i]) for i in np.asarray(kept, dtype=int).reshape(-1))
    return np.array(sorted(keep, key=lambda i: -c.score[i]), dtype=int)


def _names(meta: dict[str, str]) -> dict[int, str] | None:
    text = meta.get("names")
    if not text:
        return None
    try:
        names = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        try:
            names = json.loads(text)
        except ValueError:
            return None
    if isinstance(names, list):
        names = dict(enumerate(names))
    return {int(k): str(v) for k, v in names.items()} if isinstance(names, dict) else None


def _input_size(shape: list, meta: dict[str, str], imgsz: int) -> tuple[int, int]:
    """(width, height) of the model input: fixed in the graph, else `imgsz`, else the metadata's."""
    h, w = shape[2], shape[3]
    if isinstance(h, int) and isinstance(w, int) and h > 0 and w > 0:
        return w, h
    if imgsz > 0:
        return imgsz, imgsz
    try:
        size = ast.literal_eval(meta.get("imgsz", ""))
        size = [size, size] if isinstance(size, int) else list(size)
        return int(size[1]), int(size[0])
    except (ValueError, SyntaxError, TypeError, IndexError):
        raise ModelError("the model's input size is dynamic and not in its metadata; set model.imgsz") from None


@dataclass(frozen=True, slots=True)
class YoloSettings:
    """How a YOLO model is run (see the [model] section of the config)."""

    provider: str = key("cpu", "ONNX Runtime execution provider: cpu | cuda | tensorrt | openvino",
                        details="`cuda` and `tensorrt` need the package `onnxruntime-gpu`, `openvino` "
                        "`onnxruntime-openvino`, installed in place of `onnxruntime`")
    threads: int = key(1, "ONNX Runtime's threads per camera (0: its own choice)")
    imgsz: int = key(0, "input size, pixels, for models with a dynamic input: a multiple of 32 (0: the model's own)")
    score_threshold: float = key(0.25, "lowest class score kept, between 0 and 1")
    iou_threshold: float = key(0.45, "NMS overlap above which the weaker box is dropped, up to 1 "
                               "(rotated IoU for oriented boxes)")
    layout: str = key("auto", "output layout, if it cannot be recognised: auto | v5 | v8 | obb")
    classes: tuple[str, ...] = key((), 'class names kept, e.g. ["box"]; [] = all')

    def __post_init__(self) -> None:
        if self.provider not in PROVIDERS:
            raise ValueError(f"provider {self.provider!r} must be one of {', '.join(PROVIDERS)}")
        if self.threads < 0 or self.imgsz < 0 or (self.imgsz and self.imgsz % 32):
            raise ValueError("threads must be >= 0 (0: ONNX Runtime's choice), imgsz 0 or a multiple of 32")
        if not (0.0 < self.score_threshold < 1.0 and 0.0 < self.iou_threshold <= 1.0):
            raise ValueError("score_threshold must be in (0, 1) and iou_threshold in (0, 1]")
        if self.layout not in ("auto", *(m.value for m in Layout)):
            raise ValueError(f"layout {self.layout!r} must be auto, v5, v8 or obb")


def open_session(path: Path, settings: YoloSettings, model_bytes: bytes | None = None):
    """An ONNX Runtime session on the model file (or on `model_bytes`, made from `path`), on the
    chosen execution provider (CPU as fallback)."""
    import onnxruntime as ort

    if model_bytes is None and not path.is_file():
        raise ModelError(f"model file {path} does not exist; check cameras.<view>.model or --model")
    provider = PROVIDERS[settings.provider]
    if provider not in ort.get_available_providers():
        raise ModelError(f"ONNX Runtime here has no {provider}; install {_PROVIDER_PACKAGES[settings.provider]} "
                         "in place of onnxruntime, or set model.provider = \"cpu\"")
    options = ort.SessionOptions()
    options.intra_op_num_threads = settings.threads
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    providers = [provider] + (["CPUExecutionProvider"] if provider != "CPUExecutionProvider" else [])
    try:
        return ort.InferenceSession(model_bytes if model_bytes is not None else str(path), options, providers=providers)
    except Exception as e:  # onnxruntime raises its own exception types for a broken or foreign file
        raise ModelError(f"cannot load model {path}: {str(e).splitlines()[0]}; is it an ONNX file?") from None


class YoloDetector:
    """A Detector on a YOLO ONNX model (see the module docstring).

    `horizontal_face`: the model outlines top faces (the top camera), so with depth a detection
    carries its face height. `roi_uv`: detections whose centre lies outside it are dropped.
    """

    def __init__(self, path: str | Path, settings: YoloSettings | None = None, *, horizontal_face: bool = True,
                 roi_uv: np.ndarray | None = None, session=None, pad_grey: int = PAD_GREY, refine=None) -> None:
        self.path = Path(path)
        self.pad_grey = pad_grey
        self.refine = refine
        self.settings = settings or YoloSettings()
        self.session = session if session is not None else open_session(self.path, self.settings)
        self.horizontal_face = horizontal_face
        self.roi_uv = None if roi_uv is None else np.asarray(roi_uv, dtype=np.float32).reshape(-1, 1, 2)
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4:
            raise ModelError(f"model {self.path} must take one image tensor (1, 3, H, W)")
        meta = dict(self.session.get_modelmeta().custom_metadata_map)
        self.names = _names(meta)
        self.input_name = inputs[0].name
        self.half = inputs[0].type == "tensor(float16)"
        self.input_wh = _input_size(list(inputs[0].shape), meta, self.settings.imgsz)
        self.output_name = outputs[0].name
        shape = tuple(d if isinstance(d, int) else -1 for d in outputs[0].shape)
        self.layout: Layout | None
        if self.settings.layout != "auto":
            self.layout = Layout(self.settings.layout)
        elif all(d > 0 for d in shape):
            self.layout = recognise_layout(shape, None if self.names is None else len(self.names), meta.get("task"))
        else:
            self.layout = None  # recognised on the first output
        self._task = meta.get("task")
        self._keep = None
        if self.settings.classes:
            if self.names is None:
                raise ModelError(f"model {self.path} has no class names in its metadata; leave model.classes empty")
            missing = [c for c in self.settings.classes if c not in self.names.values()]
            if missing:
                raise ModelError(f"model {self.path} has no class {', '.join(missing)}; its classes: "
                                 f"{', '.join(self.names.values())}")
            self._keep = {k for k, v in self.names.items() if v in self.settings.classes}

    def infer(self, image: np.ndarray) -> tuple[Candidates, Letterbox]:
        """The model's candidates on a BGR image (before NMS), in input pixels, and the letterbox used."""
        h, w = image.shape[:2]
        box = Letterbox.fit((w, h), self.input_wh)
        blob = cv2.cvtColor(box.apply(image, self.pad_grey), cv2.COLOR_BGR2RGB).transpose(2, 0, 1)[None]
        dtype: type[np.floating] = np.float16 if self.half else np.float32
        blob = blob.astype(dtype) / 255.0
        output = self.session.run([self.output_name], {self.input_name: blob})[0]
        if self.layout is None:
            self.layout = recognise_layout(output.shape, None if self.names is None else len(self.names), self._task)
        return decode(output, self.layout, self.settings.score_threshold), box

    def detect(self, frame: Frame) -> list[Detection]:
        candidates, box = self.infer(frame.color)
        kept = suppress(candidates, self.settings.iou_threshold, rotated=self.layout is Layout.OBB)
        h, w = frame.color.shape[:2]
        corners = candidates.corners()
        out = []
        for i in kept:
            if self._keep is not None and candidates.cls[i] not in self._keep:
                continue
            outline = box.to_image(corners[i])
            d = self._detection(frame, outline, float(candidates.score[i]), w, h)
            if d is not None:
                out.append(d)
        if self.refine is not None and out:
            return self._refined(frame, out)
        return [self._placed(frame, d) for d in out]

    def _refined(self, frame: Frame, found: list[Detection]) -> list[Detection]:
        """Each detection takes the geometry (face outline, mask, height, centre, other faces, and
        the box those belong to) of the model-free detection that matches it best, keeping the
        model's confidence. An upright box says nothing of the rotation, and an oriented box at the
        model's input resolution (320 px for 1280) is a few degrees off; the depth outline is
        exact. Oriented boxes are matched on the face they outline, upright boxes on the parcel's
        box (IoU >= 0.5); a detection without a match (say two touching parcels that the
        model-free detector sees as one) keeps its own geometry."""
        faces = self.refine.detect(frame)
        oriented = self.layout is Layout.OBB
        taken: set[int] = set()
        out = []
        for d in found:
            mine = _outline_box(d) if oriented else d.box_xyxy
            scores = [(iou(mine, _outline_box(f) if oriented else f.box_xyxy), k)
                      for k, f in enumerate(faces) if k not in taken]
            best = max(scores, default=(0.0, -1))
            if best[0] < 0.5:
                out.append(self._placed(frame, d))
                continue
            taken.add(best[1])
            out.append(replace(faces[best[1]], confidence=d.confidence))
        return out

    def _detection(self, frame: Frame, outline: np.ndarray, score: float, w: int, h: int) -> Detection | None:
        centre_uv = outline.mean(axis=0)
        if self.roi_uv is not None and cv2.pointPolygonTest(self.roi_uv, tuple(map(float, centre_uv)), False) < 0:
            return None
        x0, y0 = np.floor(outline.min(axis=0)).astype(int)
        x1, y1 = np.ceil(outline.max(axis=0)).astype(int)
        box = (max(0, int(x0)), max(0, int(y0)), min(w, int(x1)), min(h, int(y1)))
        if box[2] - box[0] < 2 or box[3] - box[1] < 2:
            return None
        truncated = bool(x0 <= 1 or y0 <= 1 or x1 >= w - 2 or y1 >= h - 2)
        return Detection(box, outline, float(np.clip(score, 0.0, 1.0)), truncated=truncated)

    def _placed(self, frame: Frame, d: Detection) -> Detection:
        """The detection with its belt-frame centre (and, for a top face, height) from the depth
        inside its outline; unchanged without depth or calibration."""
        if frame.depth_mm is None or frame.camera is None:
            return d
        outline = np.asarray(d.outline_uv, dtype=np.float64)
        x0, y0, x1, y1 = d.box_xyxy
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(mask, [np.round((outline - (x0, y0)) * 16).astype(np.int32)], 1, shift=4)
        step = max(1, int(math.sqrt((x1 - x0) * (y1 - y0) / 400)))  # about 400 samples
        vs, us = np.nonzero(mask[::step, ::step])
        vs, us = vs * step + y0, us * step + x0
        depth = frame.depth_mm[vs, us]
        uv = np.column_stack([us, vs]).astype(np.float64)
        seen = depth > 0
        if np.count_nonzero(seen) < 10:
            return d
        pct = SURFACE_PCT[Face.HORIZONTAL if self.horizontal_face else Face.VERTICAL]
        centre, extent = seen_surface(frame.camera.from_depth(uv[seen], depth[seen]), pct)
        return replace(d, centre_mm=centre, extent_mm=extent,
                       face_height_mm=centre[2] if self.horizontal_face else None)


def _outline_box(d: Detection) -> tuple[float, float, float, float]:
    outline = np.asarray(d.outline_uv, dtype=np.float64).reshape(-1, 2)
    (x0, y0), (x1, y1) = outline.min(axis=0), outline.max(axis=0)
    return float(x0), float(y0), float(x1), float(y1)
