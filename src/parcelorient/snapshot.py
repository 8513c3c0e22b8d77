"""`parcelorient snapshot`: one frame of each of the line's cameras, from any source, to files a
person can look at: <view>.png, <view>_depth.png (a picture of depth, where the camera has it),
<view>_annotated.png (what the camera stage found) and <view>_observations.json. The simulator's
own snapshot, with its exact truth, is `parcelorient sim snapshot`."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np

from parcelorient.annotate import annotate, depth_image
from parcelorient.config import Config
from parcelorient.observe import CameraStage
from parcelorient.sources.base import SourceError
from parcelorient.sources.factory import frame_at, preflight


def write_source_snapshot(config: Config, out_dir: Path, frame_index: int = 0) -> list[Path]:
    """Frame `frame_index` of each camera of the line, written as the module docstring says."""
    serials = preflight(config)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SourceError(f"--out {out_dir}: cannot write there ({e.strerror}); give a writable folder") from None
    written: list[Path] = []
    for view in config.views:
        frame = frame_at(config, view, frame_index, serials.get(view))
        obs, _ = CameraStage.from_config(config, config.cameras[view]).process(frame)
        roi = np.asarray(config.cameras[view].roi, dtype=np.float64) if config.cameras[view].roi else None
        pictures = {f"{view.value}.png": frame.color,
                    f"{view.value}_annotated.png": annotate(frame.color, obs, roi, config.angle_types)}
        if frame.depth_mm is not None:
            pictures[f"{view.value}_depth.png"] = depth_image(frame.depth_mm)
        for name, image in pictures.items():
            cv2.imwrite(str(out_dir / name), image)
            written.append(out_dir / name)
        path = out_dir / f"{view.value}_observations.json"
        path.write_text(json.dumps(asdict(obs), indent=1, default=_plain))
        written.append(path)
    return written


def _plain(value):
    """JSON for the enums of an observation."""
    return getattr(value, "value", str(value))
