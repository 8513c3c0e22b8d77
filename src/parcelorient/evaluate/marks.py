"""Real printed marks: the arrow finder of each method on crops cut from real photographs.

A crops file (JSON) names boxes on photographs kept elsewhere (the photos are not ours to copy):
    {"crops": [{"image": "images/NAME.jpg", "crop": [x0, y0, x1, y1], "mark": "up", "note": "..."}, ...]}
`image` is relative to the image root (`--dataset DIR`, or the crops file's folder); `crop` is in
the photo's full-resolution pixels; `mark` is where the "this way up" arrows point in the photo
(left, right, up, down), or none for a crop with other pictograms and no mark. Each crop is read
as one face (the whole crop), as it is and turned by a quarter, a half and three quarters, through
the side camera's arrow finder of the method; the truth turns with it.

Figures per method: of the crops with a mark, the share read with the right direction (and how
many were missed or read another way); of those without, the share in which a mark was found.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from parcelorient.config import Config
from parcelorient.evaluate import EvaluationError
from parcelorient.observe import CameraStage
from parcelorient.types import ArrowDirection, Detection, Frame, Method, View

# the crop turned clockwise by a quarter (cv2's codes), and where an arrow pointing up then points
TURNS = ((None, 0), (cv2.ROTATE_90_CLOCKWISE, 1), (cv2.ROTATE_180, 2), (cv2.ROTATE_90_COUNTERCLOCKWISE, 3))
CLOCKWISE = (ArrowDirection.UP, ArrowDirection.RIGHT, ArrowDirection.DOWN, ArrowDirection.LEFT)


@dataclass(frozen=True, slots=True)
class MarkCrop:
    """One labelled crop: the photo, the box in it, where its mark's arrows point (NONE: no mark)."""

    image: Path
    box: tuple[int, int, int, int]
    mark: ArrowDirection


def turned(direction: ArrowDirection, quarters: int) -> ArrowDirection:
    """Where an arrow pointing `direction` points once its image is turned `quarters` quarter turns clockwise."""
    if direction is ArrowDirection.NONE:
        return direction
    return CLOCKWISE[(CLOCKWISE.index(direction) + quarters) % 4]


def read_mark_crops(path: Path, root: Path) -> list[MarkCrop]:
    """The crops of a crops file, their images relative to `root`; a clear error for a bad file."""
    try:
        rows = json.loads(path.read_text())["crops"]
        crops = []
        for row in rows:
            box = tuple(int(v) for v in row["crop"])
            if len(box) != 4 or box[2] <= box[0] or box[3] <= box[1]:
                raise ValueError(f"crop {row['crop']} must be [x0, y0, x1, y1] with x1 > x0 and y1 > y0")
            mark = ArrowDirection(str(row["mark"]).capitalize())
            crops.append(MarkCrop(root / row["image"], box, mark))  # type: ignore[arg-type]
    except OSError as e:
        raise EvaluationError(f"--marks {path}: cannot read it ({e.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as e:
        raise EvaluationError(f"--marks {path} is not a crops file ({e}): give JSON with \"crops\": [{{\"image\", "
                              f"\"crop\": [x0, y0, x1, y1], \"mark\": up/down/left/right/none}}]") from None
    if not crops:
        raise EvaluationError(f"--marks {path} lists no crops")
    return crops


def cut(crops: list[MarkCrop]) -> list[tuple[np.ndarray, ArrowDirection]]:
    """Each crop's pixels with its truth, in its four turns; each photo read once."""
    photos: dict[Path, np.ndarray] = {}
    out = []
    for c in crops:
        if c.image not in photos:
            image = cv2.imread(str(c.image), cv2.IMREAD_COLOR)
            if image is None:
                raise EvaluationError(f"--marks: cannot read the photo {c.image} (is the image root, --dataset, "
                                      "right?)")
            photos[c.image] = image
        photo = photos[c.image]
        x0, y0, x1, y1 = c.box
        h, w = photo.shape[:2]
        if x1 > w or y1 > h or x0 < 0 or y0 < 0:
            raise EvaluationError(f"--marks: crop {list(c.box)} lies outside {c.image} ({w} x {h})")
        pixels = np.ascontiguousarray(photo[y0:y1, x0:x1])
        for code, quarters in TURNS:
            out.append((pixels if code is None else cv2.rotate(pixels, code), turned(c.mark, quarters)))
    return out


def read_as_face(stage: CameraStage, image: np.ndarray) -> ArrowDirection:
    """The direction the stage's arrow finder reads on `image`, the whole of it one face."""
    h, w = image.shape[:2]
    face = Detection(box_xyxy=(0, 0, w, h), outline_uv=np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64),
                     confidence=1.0)
    return stage.arrows.finder.find(Frame(View.SIDE, 0, 0.0, image, None, None), face)[0]


def evaluate_mark_crops(path: Path, root: Path, methods: tuple[Method, ...], config: Config) -> dict:
    """{"path", "crops", "per_method": {m: {"marks": {"n", "right", "missed", "wrong"}, "direction_right",
    "panels": {"n", "false"}, "false_marks"}}} (counts over the crops in their four turns)."""
    samples = cut(read_mark_crops(path, root))
    per_method = {}
    for method in methods:
        cfg = replace(config, method=method)
        stage = CameraStage.from_config(cfg, cfg.cameras[View.SIDE])
        right = missed = wrong = false = 0
        for image, truth in samples:
            found = read_as_face(stage, image)
            if truth is ArrowDirection.NONE:
                false += found is not ArrowDirection.NONE
            else:
                right += found is truth
                missed += found is ArrowDirection.NONE
                wrong += found not in (truth, ArrowDirection.NONE)
        marks = sum(t is not ArrowDirection.NONE for _, t in samples)
        panels = len(samples) - marks
        per_method[method.value] = {
            "marks": {"n": marks, "right": right, "missed": missed, "wrong": wrong},
            "direction_right": round(right / marks, 4) if marks else None,
            "panels": {"n": panels, "false": false},
            "false_marks": round(false / panels, 4) if panels else None}
    return {"path": str(path), "crops": len(samples) // len(TURNS), "per_method": per_method}
