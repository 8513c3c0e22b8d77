"""`parcelorient bench`: speed of each method and of the simulator, on the same frames, in one run.

Frames are rendered first (that also times the simulator), then each method's camera stage
(detection and measurement) runs over the same frames of both cameras on one thread, as in a
camera worker. Figures go to the console and, with --json, to a file:
    {"methods": {"<name>": {"fps_per_camera": F, "latency_ms": {"p50": F, "p99": F},
                            "per_view": {"top": {...}, "side": {...}}}},
     "render_fps": F, "render_ms": {"p50": F, "p99": F}, "frames": N, "scenario": S, "machine": {...}}
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import replace

import cv2
import numpy as np

from parcelorient.config import Config
from parcelorient.observe import CameraStage
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import Scenario
from parcelorient.types import Method, View


def _pcts(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"p50": round(float(np.percentile(a, 50)), 3), "p99": round(float(np.percentile(a, 99)), 3),
            "mean": round(float(a.mean()), 3)}


def run_bench(config: Config, scenario: Scenario, frames: int, progress=None) -> dict:
    cv2.setNumThreads(1)
    sim = ConveyorSim(scenario)
    for view in View:
        sim.renderer(view)
    rendered = {v: [] for v in View}
    render_ms = []
    for i in range(frames):
        for view in View:
            t0 = time.perf_counter()
            frame, _ = sim.render(view, i)
            render_ms.append((time.perf_counter() - t0) * 1000)
            rendered[view].append(frame)
        if progress:
            progress("render", i + 1, frames)
    result = {"scenario": scenario.name, "frames": frames, "render_fps": round(1000.0 / float(np.mean(render_ms)), 1),
              "render_ms": _pcts(render_ms), "methods": {},
              "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "opencv": cv2.__version__,
                          "threads": 1}}
    for method in Method:
        cfg = replace(config, method=method)
        per_view = {}
        all_ms = []
        for view in View:
            stage = CameraStage.from_config(cfg, cfg.cameras[view])
            stage.process(rendered[view][0])  # warm-up (grid set-up, first allocations)
            ms = []
            for k, frame in enumerate(rendered[view]):
                t0 = time.perf_counter()
                stage.process(frame)
                ms.append((time.perf_counter() - t0) * 1000)
                if progress:
                    progress(f"{method.value} {view.value}", k + 1, frames)
            per_view[view.value] = {"fps": round(1000.0 / float(np.mean(ms)), 1), "latency_ms": _pcts(ms)}
            all_ms.extend(ms)
        result["methods"][method.value] = {"fps_per_camera": round(1000.0 / float(np.mean(all_ms)), 1),
                                           "latency_ms": _pcts(all_ms), "per_view": per_view}
    return result
