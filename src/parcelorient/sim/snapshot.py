"""`parcelorient sim snapshot`: one frame of both cameras to files a person can look at."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from parcelorient.annotate import depth_image
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import Scenario
from parcelorient.types import View


def write_snapshot(scenario: Scenario, out_dir: Path, frame_index: int, annotate_with=None) -> list[Path]:
    """Write <view>.png, <view>_depth.png, <view>_depth_mm.png (16-bit) and truth.json for both
    cameras; with `annotate_with` (a config), also <view>_annotated.png from that pipeline."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sim = ConveyorSim(scenario)
    written: list[Path] = []
    annotated: list[np.ndarray] = []
    views: dict[str, dict] = {}
    truth = {"scenario": scenario.name, "seed": scenario.seed, "frame": frame_index, "views": views}
    for view in View:
        frame, ft = sim.render(view, frame_index)
        cam = frame.camera
        assert frame.depth_mm is not None and cam is not None, "the simulator's frames have depth and a camera"
        paths = {"color": out_dir / f"{view.value}.png", "depth": out_dir / f"{view.value}_depth.png",
                 "depth_mm": out_dir / f"{view.value}_depth_mm.png"}
        cv2.imwrite(str(paths["color"]), frame.color)
        cv2.imwrite(str(paths["depth"]), depth_image(frame.depth_mm))
        cv2.imwrite(str(paths["depth_mm"]), frame.depth_mm)
        written.extend(paths.values())
        k = cam.intrinsics
        views[view.value] = {
            "camera": {"intrinsics": {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy,
                                      "cx": k.cx, "cy": k.cy},
                       "rotation": cam.rotation.tolist(), "centre_mm": cam.centre_mm.tolist()},
            **ft.to_dict(),
        }
        if annotate_with is not None:
            from parcelorient.annotate import annotate
            from parcelorient.observe import CameraStage

            stage = CameraStage.from_config(annotate_with, annotate_with.cameras[view])
            obs, _ = stage.process(frame)
            p = out_dir / f"{view.value}_annotated.png"
            picture = annotate(frame.color, obs, angle_types=annotate_with.angle_types)
            cv2.imwrite(str(p), picture)
            written.append(p)
            annotated.append(cv2.resize(picture, (picture.shape[1] // 2, picture.shape[0] // 2),
                                        interpolation=cv2.INTER_AREA))
    if len(annotated) == 2:
        p = out_dir / "overview.jpg"  # both annotated views side by side, half size (README picture)
        cv2.imwrite(str(p), np.hstack(annotated), [cv2.IMWRITE_JPEG_QUALITY, 90])
        written.append(p)
    p = out_dir / "truth.json"
    p.write_text(json.dumps(truth, indent=1))
    written.append(p)
    return written
