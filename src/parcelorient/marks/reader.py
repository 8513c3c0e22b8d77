"""MarkNet: the ArrowFinder that reads the ISO 780 mark with a trained network (ONNX Runtime, CPU).

The face is the detection's box in the frame with everything outside its outline (and its mask)
filled with the face's median colour, turned so that the outline's edges run along the picture's
(real marks are printed square to a carton's edges, so they then point one of four ways). The
network reads it at every level of a pyramid (parcelorient.marks): from the scale that brings a
mark of the smallest size it looks for to MARK_PX / sqrt(LEVEL_STEP), the smallest a level reads,
down to where a mark would fill the face's shorter side. That smallest size is SMALLEST_PX, or,
where depth gives the face's scale, the larger of that and the smallest mark looked for in
millimetres (`smallest_mm`, `[measure] smallest_mark_mm`): a face seen from near holds no mark of
SMALLEST_PX, and its pyramid starts that much smaller. A window's score is one
less its "no mark" class; the strongest windows inside the face are read again in the three
other quarter turns of their neighbourhood (`read`), and the best of them so scored is the mark
when it reaches `threshold`: its class says where the arrows point, its level how large the
mark is. The tip is the point 0.4 of the mark's side from its centre along that direction
(parcelorient.iso780's arrows end there), in frame pixels.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from parcelorient.detect.yolo import ModelError
from parcelorient.marks import LEVEL_STEP, MARK_PX, SMALLEST_PX, STRIDE_PX, WINDOW_PX
from parcelorient.measure.base import face_region, image_direction_deg
from parcelorient.types import ArrowDirection, Detection, Frame

SHIPPED = Path(__file__).resolve().parent.parent / "models" / "marks.onnx"  # docs/MODEL.md
TIP_FRACTION = 0.4
THRESHOLD = 0.95  # the score from which a mark is reported, where the model's metadata does not say (MarkNet)
THRESHOLD_KEY = "threshold"  # ... the metadata's key (parcelorient.marks.train chooses and writes it)
LOCAL_SIGMA_PX = 12.0  # the reach of the normalisation's local mean and spread
LOCAL_COARSE = 4  # ... worked out on a picture this many times smaller (a 12 px Gaussian is that smooth)
SPREAD_FLOOR = 6.0  # added to the local spread, so flat board stays flat rather than blown-up noise
LARGEST_SHARE = 0.95  # a mark spans at most this share of the face's shorter side
VECTORS = ((1.0, 0.0), (0.0, -1.0), (-1.0, 0.0), (0.0, 1.0))  # classes 1..4 as image (u right, v down)
# the class a mark of class c shows as in the picture turned by q quarters counter-clockwise (np.rot90)
TURNED = np.array([[0, 1, 2, 3, 4], [0, 2, 3, 4, 1], [0, 3, 4, 1, 2], [0, 4, 1, 2, 3]])
TURNS = 4  # the reader reads a face in this many quarter turns
CANDIDATE_SCORE = 0.3  # windows scored this much or more are candidates ...
CANDIDATES_PER_LEVEL = 12  # ... the strongest this many of each level
FRONTAL_MIN_DEG = 10.0  # a face turned less than this from the camera is read as it is ...
PLANE_MM = 15.0  # ... and one whose depth, four fifths of it, lies no nearer a plane than this
MAX_GROWTH = 3.0  # a face seen square on may take up to this many times the pixels of its crop
FILL_STEP = 4  # the face's median colour, that fills the crop outside it, from every this many pixels each way
SMALLEST_MM = 20.0  # the smallest mark looked for where depth gives a face's scale ([measure] smallest_mark_mm)

Run = Callable[[np.ndarray], np.ndarray]  # (1, 3, H, W) float32 -> (1, 5, h, w) logits


def normalised(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 or float -> (H, W, 3) float32: each channel less its local mean, over its
    local spread (Gaussians of LOCAL_SIGMA_PX); in training and at run time alike."""
    d = image.astype(np.float32)  # a copy: the arithmetic below works in place, on pictures of megabytes
    d -= _local(d)
    spread = _local(d * d)  # >= 0: every weight of the smoothing is
    cv2.sqrt(spread, spread)
    spread += SPREAD_FLOOR
    d /= spread
    return d


def _local(x: np.ndarray) -> np.ndarray:
    """A Gaussian of LOCAL_SIGMA_PX over x, taken LOCAL_COARSE times smaller and brought back:
    the same to a few hundredths of the spread, at a fraction of the cost."""
    h, w = x.shape[:2]
    if min(h, w) < 8 * LOCAL_COARSE:
        return cv2.GaussianBlur(x, (0, 0), LOCAL_SIGMA_PX)
    small = cv2.resize(x, (w // LOCAL_COARSE, h // LOCAL_COARSE), interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), LOCAL_SIGMA_PX / LOCAL_COARSE)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


@dataclass(frozen=True, slots=True)
class Level:
    """One level of the pyramid as the network read it: its scale (level px per face px), the
    padded normalised picture (H, W, 3), and per window the score of a mark there (one less the
    "no mark" class, (h, w)) and where its arrows point (class 1 to 4), window (i, j) being
    centred on level pixel (STRIDE_PX * j, STRIDE_PX * i)."""

    scale: float
    picture: np.ndarray
    score: np.ndarray
    cls: np.ndarray


def scales(h: int, w: int, smallest_px: float = SMALLEST_PX) -> Iterator[float]:
    """The pyramid's scales for an h x w face whose marks are `smallest_px` or larger (module docstring)."""
    k = MARK_PX / max(SMALLEST_PX, smallest_px) / math.sqrt(LEVEL_STEP)
    while MARK_PX / k <= LARGEST_SHARE * min(h, w):
        yield k
        k /= LEVEL_STEP


def pyramid(face: np.ndarray, run: Run, smallest_px: float = SMALLEST_PX) -> Iterator[Level]:
    """The network (`run`) over every level of the face (uint8 BGR) for marks `smallest_px` or larger."""
    h, w = face.shape[:2]
    pad = WINDOW_PX // 2
    shrunk: list[np.ndarray] = []  # the levels shrunk so far (INTER_AREA reads all of its source)
    for k in scales(h, w, smallest_px):
        size = (max(pad, round(w * k)), max(pad, round(h * k)))
        source = shrunk[-2] if len(shrunk) >= 2 else face  # two levels up: 2.56 times larger
        level = cv2.resize(source, size, interpolation=cv2.INTER_AREA if k < 1 else cv2.INTER_LINEAR)
        if k < 1:
            shrunk.append(level)
        x = cv2.copyMakeBorder(normalised(level), pad, pad, pad, pad, cv2.BORDER_REFLECT)
        probs = _classes(run, x)
        yield Level(k, x, 1.0 - probs[0], 1 + np.argmax(probs[1:], axis=0))


def _classes(run: Run, picture: np.ndarray) -> np.ndarray:
    """The network's class probabilities (5, h, w) over a normalised picture (H, W, 3): those of
    the windows wholly inside it (a network whose first layer is strided may answer one more row
    or column, of a window that hangs over the edge)."""
    h, w = (n // STRIDE_PX - WINDOW_PX // STRIDE_PX + 1 for n in picture.shape[:2])
    logits = run(np.ascontiguousarray(picture.transpose(2, 0, 1)[None]))[0, :, :h, :w].astype(np.float64)
    e = np.exp(logits - logits.max(axis=0))
    return e / e.sum(axis=0)


def read(face: np.ndarray, inside: np.ndarray, run: Run, turns: int = TURNS,
         floor: float = CANDIDATE_SCORE, smallest_px: float = SMALLEST_PX) -> tuple[float, int, float, float, float]:
    """(score, class 1..4, centre u, v and side in face pixels) of the face's mark, of
    `smallest_px` or larger.

    The network is not turn-invariant, and what it mistakes for a mark it seldom mistakes the
    same way in every quarter turn; so each candidate window of the face's pyramid (`candidates`
    from `floor`) is read again in the other `turns` - 1 quarter turns of its neighbourhood at its
    level, and scores the least of its turns' scores (in a turn: the strongest window within half
    a mark's side of it that points the same way). The strongest candidate so scored is the mark;
    score 0 where there is none. A candidate is read no further once it scores under `floor`: a
    reader that reports marks from a threshold passes it as `floor`, and only the candidates that
    can still reach it cost turned reads (the mark it reports is the same)."""
    levels = list(pyramid(face, run, smallest_px))
    best = (0.0, 1, 0.0, 0.0, 0.0)
    for score, cls, i, j, lv in sorted(candidates(levels, inside, floor), key=lambda c: -c[0]):
        if score <= best[0]:
            break
        for q in range(1, turns):
            if score < floor:
                break
            score = min(score, _turned_score(lv, i, j, cls, q, run))
        if score > best[0]:
            best = (score, cls, STRIDE_PX * j / lv.scale, STRIDE_PX * i / lv.scale, MARK_PX / lv.scale)
    return best


def _turned_score(lv: Level, i: int, j: int, cls: int, q: int, run: Run) -> float:
    """The score of window (i, j) of level `lv` as a mark of class `cls`, read in its
    neighbourhood turned by `q` quarters (`read`)."""
    reach = 2  # windows each way: half a mark's side
    gh, gw = lv.score.shape
    i0, j0 = max(0, min(i - reach, gh - 1 - 2 * reach)), max(0, min(j - reach, gw - 1 - 2 * reach))
    side = WINDOW_PX + 2 * reach * STRIDE_PX
    patch = lv.picture[STRIDE_PX * i0:STRIDE_PX * i0 + side, STRIDE_PX * j0:STRIDE_PX * j0 + side]
    # read turned, then turned back into the level's cells and classes
    probs = np.rot90(_classes(run, np.rot90(patch, q)), -q, axes=(1, 2))[TURNED[q]]
    a, b = i - i0, j - j0
    near = probs[:, max(0, a - reach):a + reach + 1, max(0, b - reach):b + reach + 1]
    same = 1 + np.argmax(near[1:], axis=0) == cls
    return float(np.max(np.where(same, 1.0 - near[0], 0.0)))


def candidates(levels: list[Level], inside: np.ndarray, floor: float = CANDIDATE_SCORE,
               per_level: int = CANDIDATES_PER_LEVEL) -> list[tuple[float, int, int, int, Level]]:
    """(score, class 1..4, window row and column, level) of the strongest windows of each level
    (at most `per_level`, scored `floor` or more) whose centres lie inside the face (`inside`,
    a face-sized mask)."""
    out = []
    h, w = inside.shape
    for lv in levels:
        gh, gw = lv.score.shape
        uu = np.minimum(w - 1, (STRIDE_PX * np.arange(gw) / lv.scale).astype(int))
        vv = np.minimum(h - 1, (STRIDE_PX * np.arange(gh) / lv.scale).astype(int))
        score = np.where(inside[np.ix_(vv, uu)], lv.score, 0.0)
        cells = np.argwhere(score >= floor)
        for i, j in cells[np.argsort(-score[cells[:, 0], cells[:, 1]])][:per_level]:
            out.append((float(score[i, j]), int(lv.cls[i, j]), int(i), int(j), lv))
    return out


class MarkNet:
    """The learned ArrowFinder (module docstring): the model in `path`, or "" for the shipped one.
    `threshold`: the score from which a mark is reported; by default the model's own (its
    metadata's THRESHOLD_KEY, which train-marks writes), else THRESHOLD. `smallest_mm`: the
    smallest mark looked for on a face whose scale depth gives."""

    def __init__(self, path: str | Path = "", *, threshold: float | None = None, threads: int = 1,
                 smallest_mm: float = SMALLEST_MM) -> None:
        import onnxruntime as ort

        if not (math.isfinite(smallest_mm) and smallest_mm > 0):
            raise ValueError(f"smallest_mm = {smallest_mm} must be a number > 0")
        self.smallest_mm = float(smallest_mm)

        self.path = Path(path) if str(path) else SHIPPED
        if not self.path.is_file():
            made = ("is missing from this install; reinstall parcelorient" if self.path == SHIPPED
                    else "does not exist (parcelorient train-marks makes one)")
            raise ModelError(f"mark model {self.path} {made}")
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            self._session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types for a broken or foreign file
            raise ModelError(f"cannot load mark model {self.path}: {str(e).splitlines()[0]}") from None
        if threshold is None:
            own = self._session.get_modelmeta().custom_metadata_map.get(THRESHOLD_KEY)
            try:
                threshold = THRESHOLD if own is None else float(own)
            except ValueError:
                raise ModelError(f"mark model {self.path}: its {THRESHOLD_KEY} {own!r} is not a number") from None
        if not 0.0 < threshold < 1.0:
            raise ModelError(f"mark model {self.path}: threshold {threshold} must be in (0, 1)")
        self.threshold = float(threshold)
        self._input = self._session.get_inputs()[0].name

    def run(self, x: np.ndarray) -> np.ndarray:
        return self._session.run(None, {self._input: x})[0]

    def find(self, frame: Frame, detection: Detection) -> tuple[ArrowDirection, float, float | None,
                                                               tuple[float, float] | None]:
        face = face_of(frame, detection)
        if face is None:
            return ArrowDirection.NONE, 0.5, None, None
        smallest_px = SMALLEST_PX if face.px_per_mm is None else self.smallest_mm * face.px_per_mm
        score, cls, u, v, side = read(face.picture, face.inside, self.run, floor=self.threshold,
                                      smallest_px=smallest_px)
        if score < self.threshold:
            return ArrowDirection.NONE, 1.0 - score, None, None
        vu, vv = VECTORS[cls - 1]
        ends = np.array([[[u, v], [u + TIP_FRACTION * side * vu, v + TIP_FRACTION * side * vv]]], np.float64)
        centre, tip = cv2.perspectiveTransform(ends, face.to_frame)[0]
        du, dv = tip - centre
        norm = max(math.hypot(du, dv), 1e-9)
        du, dv = du / norm, dv / norm
        return (ArrowDirection.from_image_vector(du, dv), score, image_direction_deg(du, dv),
                (float(tip[0]), float(tip[1])))


@dataclass(frozen=True, slots=True)
class SquaredFace:
    """A face as the reader reads it (`face_of`): its picture (uint8 BGR), the mask of its pixels
    there, the 3 x 3 homography from the picture's pixels to the frame's, and the picture's pixels
    per millimetre on the face where depth gives them (else None)."""

    picture: np.ndarray
    inside: np.ndarray
    to_frame: np.ndarray
    px_per_mm: float | None


@dataclass(frozen=True, slots=True)
class _Plane:
    """A face's plane fitted to its depth: its unit normal towards the camera in the camera's axes,
    and how far it lies from the camera's centre (along the normal) and ahead of it, mm."""

    normal: np.ndarray
    distance_mm: float
    ahead_mm: float


def face_of(frame: Frame, d: Detection) -> SquaredFace | None:
    """The face seen square on and turned square to the picture, or None for a face too small to
    hold a mark. Square on: where depth gives the face's plane, the picture a camera turned to
    face it from the same place would take (`_frontal`), so a side face turned from the camera is
    not foreshortened; its scale is then known too (a camera of focal length f px looking
    straight at a plane d mm away sees f / d px per mm)."""
    (x0, y0, x1, y1), inside = face_region(d, *frame.color.shape[:2])
    if min(x1 - x0, y1 - y0) < SMALLEST_PX:
        return None
    crop = frame.color[y0:y1, x0:x1]
    mask = inside.astype(np.uint8)
    outline = np.asarray(d.outline_uv, np.float64).reshape(-1, 2) - (x0, y0)
    if mask.sum() < SMALLEST_PX * SMALLEST_PX:
        return None
    grid = (slice(None, None, FILL_STEP), slice(None, None, FILL_STEP))
    some = crop[grid][mask[grid] > 0]
    fill = np.median(some if len(some) else crop[mask > 0], axis=0).astype(np.uint8)
    face = np.empty_like(crop)
    face.reshape(len(face), -1)[:] = np.tile(fill, crop.shape[1])  # row by row: numpy's broadcast of 3 is slow
    cv2.copyTo(crop, mask, face)
    crop_to_frame = np.array([[1.0, 0.0, x0], [0.0, 1.0, y0], [0.0, 0.0, 1.0]])
    plane = _plane(frame, inside, x0, y0)
    square_on = None if plane is None else _frontal(frame, plane, x0, y0)
    frontal = np.eye(3) if square_on is None else square_on
    focal = None if frame.camera is None else math.sqrt(frame.camera.intrinsics.fx * frame.camera.intrinsics.fy)
    px_per_mm = None if plane is None or focal is None else focal / (
        plane.ahead_mm if square_on is None else plane.distance_mm)
    turn = 0.0
    if len(outline) >= 3:
        seen = cv2.perspectiveTransform(outline[None].astype(np.float64), frontal)[0]
        if square_on is not None:  # sized so that the outline's least foreshortened edge keeps its pixels
            grow = np.linalg.norm(np.roll(outline, -1, 0) - outline, axis=1) / np.maximum(
                np.linalg.norm(np.roll(seen, -1, 0) - seen, axis=1), 1e-9)
            frontal = np.diag([grow.max(), grow.max(), 1.0]) @ frontal
            seen = seen * grow.max()
            px_per_mm = None if px_per_mm is None else px_per_mm * float(grow.max())
        turn = _square_turn_deg(seen)
    if abs(turn) < 2.0 and square_on is None:
        return SquaredFace(face, mask > 0, crop_to_frame, px_per_mm)
    rot = np.vstack([cv2.getRotationMatrix2D((0.0, 0.0), turn, 1.0), [0.0, 0.0, 1.0]])  # counter-clockwise
    warp = rot @ frontal  # crop -> out, before the shift that brings the face's corners in view
    ch, cw = face.shape[:2]
    ends = outline if len(outline) >= 3 else np.array([[0, 0], [cw, 0], [cw, ch], [0, ch]], np.float64)
    corners = cv2.perspectiveTransform(ends[None].astype(np.float64), warp)[0]  # the face's, in the out picture
    low, high = corners.min(axis=0) - 1.0, corners.max(axis=0) + 1.0
    tw, th = (int(math.ceil(v)) for v in high - low)
    if tw * th > MAX_GROWTH * cw * ch:  # a plane seen nearly edge on: read it as it is, its scale unknown
        return SquaredFace(face, mask > 0, crop_to_frame, None)
    warp = np.array([[1.0, 0.0, -low[0]], [0.0, 1.0, -low[1]], [0.0, 0.0, 1.0]]) @ warp
    turned = cv2.warpPerspective(face, warp, (tw, th), flags=cv2.INTER_LINEAR,
                                 borderValue=tuple(int(f) for f in fill))
    inside = cv2.warpPerspective(mask, warp, (tw, th), flags=cv2.INTER_NEAREST, borderValue=0) > 0
    return SquaredFace(turned, inside, crop_to_frame @ np.linalg.inv(warp), px_per_mm)


def _plane(frame: Frame, inside: np.ndarray, x0: int, y0: int) -> _Plane | None:
    """The plane fitted to the depth of the face's pixels (`inside`, of the crop at x0, y0 of the
    frame); None where there is no depth or no plane."""
    if frame.depth_mm is None or frame.camera is None:
        return None
    h, w = inside.shape
    z = frame.depth_mm[y0:y0 + h, x0:x0 + w]
    core = cv2.erode(inside.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0  # not the edges' mixed depths
    at = np.flatnonzero(core & (z > 0))  # flat: numpy finds a 2-d array's nonzero pixels far slower
    if len(at) < 50:
        return None
    vv, uu = np.divmod(at[np.linspace(0, len(at) - 1, min(len(at), 3000)).astype(int)], w)
    camera = frame.camera
    pts = camera.from_depth(np.stack([uu + x0, vv + y0], axis=1), z[vv, uu].astype(np.float64))
    for _ in range(2):  # fitted, then fitted again to the points within PLANE_MM of the first fit
        centre = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
        near = np.abs((pts - centre) @ vt[2]) <= PLANE_MM
        if near.sum() < 0.8 * len(pts):
            return None
        pts = pts[near]
    towards = vt[2] if vt[2] @ (camera.centre_mm - centre) > 0 else -vt[2]
    return _Plane(camera.rotation @ towards, float(abs(towards @ (camera.centre_mm - centre))),
                  float((centre - camera.centre_mm) @ camera.rotation[2]))


def _frontal(frame: Frame, plane: _Plane, x0: int, y0: int) -> np.ndarray | None:
    """The homography (3 x 3) from crop pixels (the crop at x0, y0 of the frame) to those of the
    camera turned about its centre to look straight at the face's plane; None where it faces the
    camera already."""
    assert frame.camera is not None, "a plane is fitted only where the frame has a camera"
    facing = np.array([0.0, 0.0, -1.0])
    angle = math.acos(float(np.clip(plane.normal @ facing, -1.0, 1.0)))
    if math.degrees(angle) < FRONTAL_MIN_DEG:
        return None
    axis = np.cross(plane.normal, facing)
    r, _ = cv2.Rodrigues(axis / np.linalg.norm(axis) * angle)
    km = frame.camera.intrinsics.matrix
    return km @ r @ np.linalg.inv(km) @ np.array([[1.0, 0.0, x0], [0.0, 1.0, y0], [0.0, 0.0, 1.0]])


def _square_turn_deg(outline: np.ndarray) -> float:
    """The turn (degrees, counter-clockwise in the picture, within +-45) that brings the outline's
    edges square to the picture's axes."""
    (_, _), (_, _), a = cv2.minAreaRect(outline.astype(np.float32))
    a = ((a + 45.0) % 90.0) - 45.0
    return float(a)
