"""`parcelorient bench`: speed of each method and of the simulator, on the same frames, in one run.

Frames are rendered first (that also times the simulator), then each method's camera stage
(detection and measurement) runs over the same frames of both cameras on one thread, as in a
camera worker. Figures go to the console and, with --json, to a file:
    {"methods": {"<name>": {"fps_per_camera": F, "latency_ms": {"p50": F, "p99": F},
                            "per_view": {"top": {...}, "side": {...}}}},
     "render_fps": F, "render_ms": {"p50": F, "p99": F}, "frames": N, "scenario": S, "machine": {...},
     "detectors": {"shipped": {...}, "yolov3_416": {...}, "speedup_shipped_over_yolov3": F},
     "tracking": {"scenario": S, "camera_frames": N, "parcels_per_frame": F, "ms_per_frame": {...}}}
The learned detectors are timed alone (detection only) on the first `model_frames` frames of each camera.
The dashboard's cost is what it adds to the default method's camera worker and decision process
per camera frame (a JPEG picture at dashboard.frames_per_s of a 30 fps camera, and every frame's
tracked parcels sent on), timed on the same frames right after the frame's own work:
    "dashboard": {"ms_per_frame": {...}, "fps_without": F, "fps_with": F, "cost_pct": F}
The load: the default camera stage per camera frame with one parcel in view and with seven or
more (a group of ten), and their ratio:
    "load": {"one_ms": F, "crowd_ms": F, "crowd_at_least": 7, "frames": {...}, "ratio": F}
The lens: what a source whose camera has a distorting lens adds per frame (parcelorient.lens:
the colour and the depth remapped onto the pinhole image), on the same frames, with the
scenario's lens or, where it has none, `realistic/base`'s:
    "lens": {"distortion": [...], "ms_per_frame": {...}}
Tracking (the decision process's Line: pairing, tracking, decision and per-parcel fusion) is timed
alone on the observations of both cameras over one passage of `tracking/parcels_10` (10 parcels
travelling together at 2 m/s).
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from parcelorient.config import Config
from parcelorient.observe import CameraStage
from parcelorient.sim.conveyor import ConveyorSim
from parcelorient.sim.scenario import Scenario
from parcelorient.types import Frame, Method, View


def _pcts(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"p50": round(float(np.percentile(a, 50)), 3), "p99": round(float(np.percentile(a, 99)), 3),
            "mean": round(float(a.mean()), 3)}


def run_bench(config: Config, scenario: Scenario, frames: int, progress=None, model_frames: int = 20) -> dict:
    cv2.setNumThreads(1)
    sim = ConveyorSim(scenario)
    for view in View:
        sim.renderer(view)
    rendered: dict[View, list[Frame]] = {v: [] for v in View}
    render_ms = []
    for i in range(frames):
        for view in View:
            t0 = time.perf_counter()
            frame, _ = sim.render(view, i)
            render_ms.append((time.perf_counter() - t0) * 1000)
            rendered[view].append(frame)
        if progress:
            progress("render", i + 1, frames)
    result: dict[str, Any] = {
        "scenario": scenario.name, "frames": frames, "render_fps": round(1000.0 / float(np.mean(render_ms)), 1),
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
    result["dashboard"] = dashboard_cost(config, rendered, progress)
    result["lens"] = lens_cost(scenario, rendered)
    result["detectors"] = detector_costs(config, rendered, model_frames, progress)
    result["tracking"] = tracking_cost(config, progress)
    result["load"] = load_cost(config, progress)
    return result


def dashboard_cost(config: Config, rendered: dict, progress=None) -> dict:
    """What the dashboard adds per camera frame to the default method (module docstring): each
    frame's stage is timed, then the dashboard's work on it, so that the VM's drift cancels."""
    import queue as queue_mod
    import threading

    from parcelorient.line import Step
    from parcelorient.sinks.dashboard import DashboardSink, PicturePublisher

    cfg = replace(config, method=Method.DEFAULT)
    out: queue_mod.Queue = queue_mod.Queue(maxsize=64)
    done = threading.Event()

    def drain() -> None:
        while not done.is_set():
            try:
                out.get(timeout=0.05)
            except queue_mod.Empty:
                pass

    drainer = threading.Thread(target=drain, daemon=True)
    drainer.start()
    stage_ms, board_ms = [], []
    sink = DashboardSink(out, cfg.angle_types)
    for view in View:
        stage = CameraStage.from_config(cfg, cfg.cameras[view])
        pictures = PicturePublisher(out, cfg.dashboard.frames_per_s, cfg.dashboard.width)
        stage.process(rendered[view][0])
        for k, frame in enumerate(rendered[view]):
            t0 = time.perf_counter()
            obs, _ = stage.process(frame)
            t1 = time.perf_counter()
            pictures.offer(frame, (), now=k / 30.0)  # as a 30 fps camera would offer them
            sink.write(Step(obs, None) if view is View.TOP else Step(None, obs))
            t2 = time.perf_counter()
            stage_ms.append((t1 - t0) * 1000)
            board_ms.append((t2 - t1) * 1000)
            if progress:
                progress(f"dashboard {view.value}", k + 1, len(rendered[view]))
    done.set()
    drainer.join(timeout=1)
    without = float(np.mean(stage_ms))
    added = float(np.mean(board_ms))
    return {"ms_per_frame": _pcts(board_ms), "fps_without": round(1000.0 / without, 1),
            "fps_with": round(1000.0 / (without + added), 1), "cost_pct": round(100.0 * added / (without + added), 2),
            "frames_per_s": cfg.dashboard.frames_per_s, "width": cfg.dashboard.width}


def lens_cost(scenario: Scenario, rendered: dict[View, list[Frame]]) -> dict:
    """Milliseconds a source's undistortion (parcelorient.lens.Undistortion) takes per frame, both
    cameras, with the scenario's lens or `realistic/base`'s (module docstring)."""
    from parcelorient.lens import Lens, Undistortion
    from parcelorient.sim.scenario import load_scenario

    coefficients = scenario.cameras.distortion or load_scenario("realistic/base").cameras.distortion
    ms = []
    for view in View:
        first = rendered[view][0]
        assert first.camera is not None, "the simulator's frames carry their camera"
        undo = Undistortion(Lens(tuple(coefficients)), first.camera.intrinsics)
        undo.frame(first)  # warm-up
        for frame in rendered[view]:
            t0 = time.perf_counter()
            undo.frame(frame)
            ms.append((time.perf_counter() - t0) * 1000)
    return {"distortion": list(coefficients), "ms_per_frame": _pcts(ms)}


def tracking_cost(config: Config, progress=None, repeats: int = 5) -> dict:
    """Milliseconds the decision side (parcelorient.line.Line: pairing, tracking, the per-frame
    decision and the fusion of finished parcels) adds per camera frame, on the observations of one
    passage of 10 parcels at 2 m/s (measured once, replayed `repeats` times)."""
    from parcelorient.evaluate.simrun import passages
    from parcelorient.line import Line
    from parcelorient.sim.scenario import load_scenario

    scenario = load_scenario("tracking/parcels_10")
    job = passages(scenario, 1)[0]
    sim = ConveyorSim(scenario)
    cfg = replace(config, method=Method.DEFAULT)
    stages = {v: CameraStage.from_config(cfg, cfg.cameras[v]) for v in View}
    frames = []
    for i in range(job.start, job.stop):
        for view in View:
            frames.append(stages[view].process(sim.render(view, i)[0])[0])
        if progress:
            progress("tracking: measuring", i - job.start + 1, job.stop - job.start)
    ms, counts = [], []
    for _ in range(repeats):
        line = Line.from_config(cfg)
        for f in frames:
            t0 = time.perf_counter()
            line.push(f)
            ms.append((time.perf_counter() - t0) * 1000)
            counts.append(len(f.parcels) + line.tracks)
    by_load: dict[int, list[float]] = {}
    for n, t in zip(counts, ms, strict=True):
        by_load.setdefault(n, []).append(t)
    return {"scenario": scenario.name, "camera_frames": len(frames),
            "parcels_per_frame": round(float(np.mean([len(f.parcels) for f in frames])), 1),
            "parcels_per_frame_max": max(len(f.parcels) for f in frames), "ms_per_frame": _pcts(ms),
            # by how many parcels the frame held plus how many the tracker was following
            "ms_by_load": {str(n): round(float(np.mean(v)), 3) for n, v in sorted(by_load.items())}}


def load_cost(config: Config, progress=None, crowd: int = 7) -> dict:
    """The default camera stage's milliseconds per camera frame with one parcel in view
    (`tracking/parcels_1`) and with a crowd of them (`tracking/parcels_10`, frames where the stage
    found at least `crowd`: ten travel together, at most eight fit in one view), on one passage of
    each, both cameras; and their ratio, which the speed goal bounds at 2."""
    from parcelorient.evaluate.simrun import passages
    from parcelorient.sim.scenario import load_scenario

    cfg = replace(config, method=Method.DEFAULT)
    by_count: dict[str, list[float]] = {"one": [], "crowd": []}
    for name, key, wanted in (("tracking/parcels_1", "one", lambda n: n == 1),
                              ("tracking/parcels_10", "crowd", lambda n: n >= crowd)):
        scenario = load_scenario(name)
        job = passages(scenario, 1)[0]
        sim = ConveyorSim(scenario)
        for view in View:
            stage = CameraStage.from_config(cfg, cfg.cameras[view])
            stage.process(sim.render(view, job.start)[0])  # warm-up
            for i in range(job.start, job.stop):
                frame = sim.render(view, i)[0]
                t0 = time.perf_counter()
                obs, _ = stage.process(frame)
                ms = (time.perf_counter() - t0) * 1000
                if wanted(len(obs.parcels)):
                    by_count[key].append(ms)
        if progress:
            progress(f"load: {name}", 1, 1)
    one, crowded = (float(np.mean(v)) if v else None for v in by_count.values())
    return {"one_ms": None if one is None else round(one, 3),
            "crowd_ms": None if crowded is None else round(crowded, 3),
            "crowd_at_least": crowd, "frames": {k: len(v) for k, v in by_count.items()},
            "ratio": None if not one or crowded is None else round(crowded / one, 2)}


def _time_detector(detector, frames: list, progress, label: str) -> dict:
    detector.detect(frames[0])  # warm-up: ONNX Runtime plans its kernels on the first run
    ms = []
    for k, frame in enumerate(frames):
        t0 = time.perf_counter()
        detector.detect(frame)
        ms.append((time.perf_counter() - t0) * 1000)
        if progress:
            progress(label, k + 1, len(frames))
    return {"fps": round(1000.0 / float(np.mean(ms)), 1), "latency_ms": _pcts(ms), "frames": len(frames)}


def detector_costs(config: Config, rendered: dict, frames: int, progress=None) -> dict:
    """Learned detectors alone on the first `frames` frames of both cameras, one thread (model.threads
    as configured): the shipped model, and the thesis's YOLOv3-416 (darknet's architecture with
    random weights: its cost does not depend on them), converted and run the same way."""
    from parcelorient.detect import darknet
    from parcelorient.detect.darknet_files import write_weights, yolov3_cfg
    from parcelorient.detect.yolo import SHIPPED_MODEL, YoloDetector

    sample = [f for v in View for f in rendered[v][:frames]]
    out: dict = {}
    if SHIPPED_MODEL.is_file():
        shipped = YoloDetector(SHIPPED_MODEL, config.model)
        out["shipped"] = {"model": SHIPPED_MODEL.name, "input_wh": list(shipped.input_wh),
                          **_time_detector(shipped, sample, progress, "shipped model")}
    with tempfile.TemporaryDirectory() as tmp:
        cfg, weights = Path(tmp) / "yolov3.cfg", Path(tmp) / "yolov3.weights"
        cfg.write_text(yolov3_cfg(classes=1, size=416))
        write_weights(weights, cfg.read_text(), np.random.default_rng(0))
        session = darknet.darknet_session(cfg, weights, config.model)
        thesis = YoloDetector(cfg, config.model, session=session, pad_grey=darknet.PAD_GREY)
        out["yolov3_416"] = {"model": "darknet YOLOv3-416, 1 class, random weights", "input_wh": [416, 416],
                             **_time_detector(thesis, sample, progress, "YOLOv3-416")}
    if "shipped" in out:
        out["speedup_shipped_over_yolov3"] = round(out["yolov3_416"]["latency_ms"]["mean"]
                                                   / out["shipped"]["latency_ms"]["mean"], 1)
    return out
