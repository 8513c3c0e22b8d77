"""`parcelorient bench`: frames/s and latency of each method and of the simulator (parcelorient.bench)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from parcelorient.cli.options import add_detector_arguments, with_detector
from parcelorient.config import ConfigError, load_config
from parcelorient.sim.scenario import load_scenario


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("bench", help="frames/s and latency of each method and of the simulator")
    p.add_argument("--config", help="TOML config file")
    p.add_argument("--scenario", default="bench", help="scenario to render (default: bench)")
    p.add_argument("--frames", type=int, default=150, help="frames per camera (default 150)")
    p.add_argument("--model-frames", type=int, default=20,
                   help="frames per camera on which the learned detectors are timed alone (default 20)")
    add_detector_arguments(p)
    p.add_argument("--json", metavar="FILE", help="write the figures as JSON")


def command(args: argparse.Namespace) -> int:
    from rich.console import Console

    from parcelorient.bench import run_bench

    if args.frames < 2:
        raise ConfigError(f"--frames {args.frames} must be at least 2")
    console = Console(stderr=True)
    with console.status("benchmarking") as status:
        config = with_detector(load_config(args.config), args)
        result = run_bench(config, load_scenario(args.scenario), args.frames,
                           progress=lambda what, i, n: status.update(f"{what} {i}/{n}"),
                           model_frames=min(args.model_frames, args.frames))
    print_result(result)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return 0


def print_result(result: dict) -> None:
    """The figures of run_bench, one line each: simulator, methods, dashboard, detectors, tracking."""
    print(f"simulator: {result['render_fps']} frames/s per camera (1280x720 colour + depth), "
          f"p50 {result['render_ms']['p50']} ms")
    for name, m in result["methods"].items():
        print(f"{name:8s}: {m['fps_per_camera']} frames/s per camera on one thread, "
              f"latency p50 {m['latency_ms']['p50']} ms, p99 {m['latency_ms']['p99']} ms")
    b = result["dashboard"]
    print(f"dashboard ({b['frames_per_s']:g} pictures/s per camera, {b['width']} px): "
          f"adds {b['ms_per_frame']['mean']} ms per camera frame to the default method: "
          f"{b['fps_without']} -> {b['fps_with']} frames/s per camera ({b['cost_pct']}% of its frame rate)")
    detectors = result["detectors"]
    for key, d in detectors.items():
        if isinstance(d, dict):
            print(f"detector {key} ({d['model']}, input {d['input_wh'][0]}x{d['input_wh'][1]}): "
                  f"{d['fps']} frames/s on one thread, p50 {d['latency_ms']['p50']} ms")
    if "speedup_shipped_over_yolov3" in detectors:
        print(f"the shipped model detects {detectors['speedup_shipped_over_yolov3']}x faster "
              "than the thesis's YOLOv3-416")
    lens = result["lens"]
    print(f"lens: undistorting a frame (colour and depth, distortion {lens['distortion']}) takes "
          f"{lens['ms_per_frame']['mean']} ms, p99 {lens['ms_per_frame']['p99']} ms")
    g = result["load"]
    print(f"load: the default camera stage takes {g['one_ms']} ms a frame with one parcel in view, {g['crowd_ms']} ms "
          f"with {g['crowd_at_least']} or more: {g['ratio']}x")
    t = result["tracking"]
    print(f"line: pairing, tracking, decision, fusion ({t['scenario']}, {t['parcels_per_frame']} parcels per "
          f"frame, up to {t['parcels_per_frame_max']}): {t['ms_per_frame']['mean']} ms per camera frame, "
          f"p99 {t['ms_per_frame']['p99']} ms; by observations + tracks: "
          + ", ".join(f"{n}: {v} ms" for n, v in t["ms_by_load"].items()))
