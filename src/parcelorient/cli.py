"""The `parcelorient` command line: main(argv) -> exit code; one add_<cmd>_parser() per subcommand."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from parcelorient import __version__
from parcelorient.config import DEFAULT_TOML, Config, ConfigError, load_config, parse_method
from parcelorient.datasets import DatasetError
from parcelorient.train import TrainingError
from parcelorient.detect.yolo import ModelError
from parcelorient.evaluate import EvaluationError
from parcelorient.sim.scenario import ScenarioError, load_scenario
from parcelorient.detect.base import DetectorKind
from parcelorient.sim.suites import Suite
from parcelorient.sinks.csv import HistoryError
from parcelorient.sources.base import SourceError, SourceKind
from parcelorient.types import Method, View

log = logging.getLogger("parcelorient")
USER_ERRORS = (ConfigError, ScenarioError, SourceError, HistoryError, EvaluationError, ModelError, DatasetError,
               TrainingError)


def add_detector_arguments(p) -> None:
    p.add_argument("--detector", choices=[k.value for k in DetectorKind],
                   help="both cameras' detector: belt (model-free, default), model (the shipped one), onnx, darknet")
    p.add_argument("--model", metavar="FILE", help="--detector onnx: a YOLO .onnx file; darknet: its .cfg")
    p.add_argument("--weights", metavar="FILE", help="--detector darknet: its .weights file")


def add_run_parser(sub) -> None:
    p = sub.add_parser("run", help="run the pipeline (the simulated conveyor by default)")
    p.add_argument("--config", help="TOML config file (see `parcelorient config`)")
    p.add_argument("--source", choices=[k.value for k in SourceKind], help="frame source (default: sim)")
    p.add_argument("--scenario", help="simulator scenario: a .toml file or a built-in name (default: default)")
    p.add_argument("--method", choices=[m.value for m in Method], help="measurement method (default: default)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (simulated seconds on the sim)")
    p.add_argument("--history", metavar="CSV", help="history CSV to append to (default: history.csv)")
    p.add_argument("--parcels", metavar="CSV", help="parcel records CSV to append to (default: parcels.csv)")
    p.add_argument("--top", metavar="PATH", help="top camera recording (video, image folder or .bag); implies --source video")
    p.add_argument("--side", metavar="PATH", help="side camera recording; implies --source video")
    add_detector_arguments(p)
    p.add_argument("--no-realtime", action="store_true", help="sim: render as fast as possible instead of at 30 fps")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    p.add_argument("--dashboard-port", type=int, metavar="N",
                   help="serve the live dashboard on port N (default 8000; 0: any free one)")
    p.add_argument("--dashboard-host", metavar="ADDR",
                   help="address the dashboard listens on (default 127.0.0.1; any other needs the access token)")
    p.add_argument("--dashboard-token", metavar="TOKEN", help="the dashboard's access token (default: a new one, printed)")
    p.add_argument("--no-dashboard", action="store_true", help="do not serve the dashboard")


def add_sim_parser(sub) -> None:
    p = sub.add_parser("sim", help="the simulated conveyor")
    simsub = p.add_subparsers(dest="sim_command", required=True)
    s = simsub.add_parser("snapshot", help="write top/side PNGs, depth pictures and the ground truth JSON")
    s.add_argument("--scenario", default="default", help="a .toml file or a built-in name")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--frame", type=int, default=45, help="frame index (at 30 fps; default 45)")
    s.add_argument("--seed", type=int, help="override the scenario's seed")
    s.add_argument("--no-annotate", action="store_true", help="skip the annotated pictures")
    simsub.add_parser("scenarios", help="list the built-in scenarios")


def add_cameras_parser(sub) -> None:
    sub.add_parser("cameras", help="list connected RealSense cameras and their serial numbers")


def add_bench_parser(sub) -> None:
    p = sub.add_parser("bench", help="frames/s and latency of each method and of the simulator")
    p.add_argument("--config", help="TOML config file")
    p.add_argument("--scenario", default="bench", help="scenario to render (default: bench)")
    p.add_argument("--frames", type=int, default=150, help="frames per camera (default 150)")
    p.add_argument("--model-frames", type=int, default=20,
                   help="frames per camera on which the learned detectors are timed alone (default 20)")
    add_detector_arguments(p)
    p.add_argument("--json", metavar="FILE", help="write the figures as JSON")


def add_evaluate_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="the thesis's lab and field tests on the simulator, and labelled real images")
    p.add_argument("--suite", choices=[s.value for s in Suite],
                   help="built-in scenario suite: thesis Table 6.2 (lab), 6.3 (field), both (thesis), parcels close "
                        "together at speed (tracking) or every one (default: all, unless --scenario or --dataset is given)")
    p.add_argument("--scenario", nargs="+", default=[], metavar="FILE", help="scenario files (or built-in names) to evaluate")
    p.add_argument("--dataset", metavar="DIR", help="labelled real images (YOLO-OBB or labelme, and/or arrows.csv)")
    p.add_argument("--method", choices=[m.value for m in Method] + ["both"], default="both", help="default: both")
    p.add_argument("--seed", type=int, help="override every scenario's seed")
    p.add_argument("--step-mm", type=float, default=None, metavar="MM",
                   help="belt travel between frames judged one by one (default 250; 0: every frame)")
    p.add_argument("--groups", type=int, default=None, metavar="N",
                   help="passages (groups of parcels) per scenario, every frame through the line (default 8)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: one per CPU)")
    add_detector_arguments(p)
    p.add_argument("--config", help="TOML config file")
    p.add_argument("--report", metavar="DIR", help="write DIR/report.md with its plots")
    p.add_argument("--json", metavar="FILE", help="write every figure as JSON (schema in docs/EVALUATION.md)")


def add_dataset_parser(sub) -> None:
    p = sub.add_parser("dataset", help="training data: simulator frames with YOLO labels; label conversions")
    dsub = p.add_subparsers(dest="dataset_command", required=True)
    e = dsub.add_parser("export", help="simulator frames of both cameras with YOLO or YOLO-OBB labels and a data.yaml")
    e.add_argument("--scenario", nargs="+", default=[], metavar="FILE", help="scenario files or built-in names")
    e.add_argument("--suite", choices=[s.value for s in Suite],
                   help="built-in suite (thesis: lab and field; default: all, unless --scenario)")
    e.add_argument("--frames", type=int, default=100, help="frames per scenario, one every 250 mm of belt (default 100)")
    e.add_argument("--out", required=True, help="a new or empty folder")
    e.add_argument("--format", choices=("yolo", "yolo-obb"), default="yolo-obb", help="label format (default yolo-obb)")
    e.add_argument("--val-fraction", type=float, default=0.2, help="last share of each scenario's frames for validation")
    e.add_argument("--seed", type=int, help="override every scenario's seed")
    e.add_argument("--all-colours", action="store_true",
                   help="parcels of every colour (kraft, white, black, blue, printed) in every scenario")
    o = dsub.add_parser("from-openimages", help="Open Images v6 box annotations (CSV) of one class as a YOLO dataset")
    o.add_argument("csv", help="an Open Images box annotation CSV (e.g. oidv6-train-annotations-bbox.csv)")
    o.add_argument("--images", required=True, help="the folder of its images, IMAGEID.jpg")
    o.add_argument("--out", required=True, help="a new or empty folder")
    o.add_argument("--label", default="/m/025dyy", help="the class's LabelName (default /m/025dyy, Box)")
    o.add_argument("--val-every", type=int, default=5, help="every Nth image goes to validation (default 5)")
    lm = dsub.add_parser("from-labelme", help="labelme polygons as a YOLO-OBB dataset")
    lm.add_argument("folder", help="a folder with labelme JSON files (searched below)")
    lm.add_argument("--out", required=True, help="a new or empty folder")
    lm.add_argument("--val-every", type=int, default=5, help="every Nth image goes to validation (default 5)")


def add_train_parser(sub) -> None:
    p = sub.add_parser("train", help="train a YOLO model offline on a dataset and export it to ONNX (train extra)")
    p.add_argument("--data", required=True, help="a dataset folder with data.yaml (parcelorient dataset export)")
    p.add_argument("--out", default="runs/train", help="where the run, its weights and the ONNX file go")
    p.add_argument("--model", default="yolo11n-obb", help="architecture trained from scratch, or a local .pt checkpoint")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--imgsz", type=int, default=320, help="input size (a multiple of 32; default 320)")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-steps", type=int, default=0, help="a smoke run: about this many batches per epoch")


def add_model_parser(sub) -> None:
    p = sub.add_parser("model", help="model files: convert the thesis's darknet YOLOv3 to ONNX")
    msub = p.add_subparsers(dest="model_command", required=True)
    c = msub.add_parser("convert-darknet", help="a darknet .cfg + .weights as one ONNX file (YOLOv5 output layout)")
    c.add_argument("cfg")
    c.add_argument("weights")
    c.add_argument("out", help="the .onnx file to write")


def add_calibrate_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="a camera's pose in the belt frame from a printed board on the belt")
    p.add_argument("--camera", choices=[v.value for v in View], required=True, help="which camera to calibrate")
    p.add_argument("--image", metavar="FILE", help="an image of the board from that camera (default: a frame from "
                   "the configured source; on the simulator, the board rendered into its view)")
    p.add_argument("--config", help="TOML config file (the source, and where --write puts the pose)")
    p.add_argument("--source", choices=[k.value for k in SourceKind], help="frame source (default: the config's)")
    p.add_argument("--scenario", help="sim: the scenario whose rig is calibrated (default: the config's)")
    p.add_argument("--write", action="store_true", help="write the pose into --config (comments kept)")
    p.add_argument("--board", choices=("charuco", "checkerboard"), default="charuco", help="default: charuco")
    p.add_argument("--board-size", default="7x5", metavar="COLSxROWS", help="squares across x down (default 7x5)")
    p.add_argument("--square-mm", type=float, default=55.0, help="printed square side (default 55)")
    p.add_argument("--marker-mm", type=float, default=41.0, help="ChArUco marker side (default 41)")
    p.add_argument("--dictionary", default="DICT_5X5_100", help="ChArUco dictionary (default DICT_5X5_100)")
    p.add_argument("--board-at", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="the board's centre in the belt frame, mm (default 0 0 0 flat; 0 -250 H/2 standing)")
    p.add_argument("--board-yaw", type=float, default=0.0, metavar="DEG", help="the print's right from downstream")
    p.add_argument("--standing", action="store_true", help="the board stands upright facing the side camera")
    p.add_argument("--intrinsics", type=float, nargs=6, metavar=("W", "H", "FX", "FY", "CX", "CY"),
                   help="--image: its camera's intrinsics (default: the config's cameras.<view>.intrinsics)")
    p.add_argument("--print-board", metavar="PNG", help="write the board to print (10 px/mm) and stop")


def add_config_parser(sub) -> None:
    p = sub.add_parser("config", help="print a config file with every key and its default, or check one")
    p.add_argument("--check", metavar="FILE", help="validate FILE and say what is wrong")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="parcelorient", description="How each parcel lies on a conveyor belt.")
    parser.add_argument("--version", action="version", version=f"parcelorient {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (add_run_parser, add_sim_parser, add_cameras_parser, add_bench_parser, add_evaluate_parser,
                add_dataset_parser, add_train_parser, add_model_parser, add_calibrate_parser, add_config_parser):
        add(sub)
    return parser


def _with_detector(config: Config, args) -> Config:
    return config.with_detector(DetectorKind(args.detector) if args.detector else None, args.model, args.weights)


def _run_config(args) -> Config:
    config = load_config(args.config)
    source = SourceKind(args.source) if args.source else None
    if args.top or args.side:
        source = source or SourceKind.VIDEO
        cams = dict(config.cameras)
        from dataclasses import replace

        for view, path in ((View.TOP, args.top), (View.SIDE, args.side)):
            if path:
                cams[view] = replace(cams[view], path=path)
        config = config.with_overrides(cameras=cams)
    from dataclasses import replace

    dashboard = replace(config.dashboard, **{k: v for k, v in (
        ("enabled", False if args.no_dashboard else None), ("port", args.dashboard_port),
        ("host", args.dashboard_host), ("token", args.dashboard_token)) if v is not None})
    return _with_detector(config, args).with_overrides(
        source=source, scenario=args.scenario, method=parse_method(args.method) if args.method else None,
        duration_s=args.duration, history=Path(args.history) if args.history else None,
        parcels=Path(args.parcels) if args.parcels else None,
        realtime=False if args.no_realtime else None, dashboard=dashboard)


def cmd_run(args) -> int:
    from parcelorient.console import LiveStatus
    from parcelorient.pipeline import preflight, run

    config = _run_config(args)
    serials = preflight(config)  # a bad scenario, missing camera, recording or model, or unusable CSV file fails here
    total = None
    if config.source is SourceKind.SIM and config.duration_s > 0:
        total = int(round(config.duration_s * load_scenario(config.scenario).cameras.fps))
    log.info("parcelorient %s: source %s, method %s, history %s", __version__, config.source.value, config.method.value,
             config.history)
    board, server = _dashboard(config)
    try:
        if args.quiet:
            summary = run(config, live=board, serials=serials)
        else:
            with LiveStatus(total) as status:
                summary = run(config, status.update, live=board, serials=serials)
    finally:
        if server is not None:
            server.stop()
    line, cameras = summary.status.line, summary.status.cameras
    speed = "" if line.belt_speed_mm_s is None else f"; belt speed {line.belt_speed_mm_s / 1000.0:.2f} m/s"
    print(f"{line.records} parcel records written to {config.parcels or '(no parcels file)'}{speed}", file=sys.stderr)
    print(f"{line.decisions} history rows written to {config.history or '(no history file)'}; frames top "
          f"{cameras[View.TOP].frames}, side {cameras[View.SIDE].frames}; {summary.elapsed_s:.1f} s ({summary.stopped_by})",
          file=sys.stderr)
    if summary.error:
        print(f"parcelorient: {summary.error}", file=sys.stderr)
        return 2
    return 0


def _dashboard(config: Config):
    """(LiveState, DashboardServer) serving the dashboard, its address printed; (None, None) without one."""
    if not config.dashboard.enabled:
        return None, None
    from parcelorient.dashboard.access import Access
    from parcelorient.dashboard.live import LiveState
    from parcelorient.dashboard.server import DashboardServer

    d = config.dashboard
    access = Access.for_server(d.host, d.token, d.allowed_hosts)
    board = LiveState(config)
    server = DashboardServer(board, d.host, d.port, access, config.history, config.parcels)
    try:
        server.start()
    except RuntimeError as e:  # the line matters more than its dashboard: it runs on without one
        print(f"parcelorient: warning: {e}; running without the dashboard", file=sys.stderr, flush=True)
        return None, None
    where = "" if access.loopback else " (reachable from other computers: keep the token secret)"
    print(f"dashboard: {server.url}{where}", file=sys.stderr, flush=True)
    return board, server


def cmd_sim(args) -> int:
    from parcelorient.sim.scenario import BUILTIN_DIR

    if args.sim_command == "scenarios":
        for p in sorted(BUILTIN_DIR.rglob("*.toml")):
            print(p.relative_to(BUILTIN_DIR).with_suffix(""))
        return 0
    from parcelorient.sim.snapshot import write_snapshot

    scenario = load_scenario(args.scenario)
    if args.seed is not None:
        scenario = scenario.with_seed(args.seed)
    if args.frame < 0:
        raise ConfigError(f"--frame {args.frame} must be >= 0")
    written = write_snapshot(scenario, Path(args.out), args.frame, None if args.no_annotate else Config())
    for p in written:
        print(p)
    return 0


def cmd_cameras(args) -> int:
    from parcelorient.sources.realsense import list_cameras

    cams = list_cameras()
    if not cams:
        print("no RealSense camera connected", file=sys.stderr)
        return 1
    for c in cams:
        print(f"{c.serial}\t{c.name}\tfirmware {c.firmware}\tusb {c.usb}")
    return 0


def cmd_bench(args) -> int:
    from rich.console import Console

    from parcelorient.bench import run_bench

    if args.frames < 2:
        raise ConfigError(f"--frames {args.frames} must be at least 2")
    console = Console(stderr=True)
    with console.status("benchmarking") as status:
        config = _with_detector(load_config(args.config), args)
        result = run_bench(config, load_scenario(args.scenario), args.frames,
                           progress=lambda what, i, n: status.update(f"{what} {i}/{n}"),
                           model_frames=min(args.model_frames, args.frames))
    print(f"simulator: {result['render_fps']} frames/s per camera (1280x720 colour + depth), "
          f"p50 {result['render_ms']['p50']} ms")
    for name, m in result["methods"].items():
        print(f"{name:8s}: {m['fps_per_camera']} frames/s per camera on one thread, latency p50 {m['latency_ms']['p50']} ms, "
              f"p99 {m['latency_ms']['p99']} ms")
    b = result["dashboard"]
    print(f"dashboard ({b['frames_per_s']:g} pictures/s per camera, {b['width']} px): adds {b['ms_per_frame']['mean']} ms "
          f"per camera frame to the default method: {b['fps_without']} -> {b['fps_with']} frames/s per camera "
          f"({b['cost_pct']}% of its frame rate)")
    detectors = result["detectors"]
    for key, d in detectors.items():
        if isinstance(d, dict):
            print(f"detector {key} ({d['model']}, input {d['input_wh'][0]}x{d['input_wh'][1]}): {d['fps']} frames/s on one "
                  f"thread, p50 {d['latency_ms']['p50']} ms")
    if "speedup_shipped_over_yolov3" in detectors:
        print(f"the shipped model detects {detectors['speedup_shipped_over_yolov3']}x faster than the thesis's YOLOv3-416")
    t = result["tracking"]
    print(f"tracking + fusion ({t['scenario']}, {t['parcels_per_frame']} parcels per frame, up to "
          f"{t['parcels_per_frame_max']}): {t['ms_per_frame']['mean']} ms per camera frame, p99 {t['ms_per_frame']['p99']} ms; "
          "by observations + tracks: " + ", ".join(f"{n}: {v} ms" for n, v in t["ms_by_load"].items()))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return 0


def cmd_evaluate(args) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from parcelorient.evaluate.command import EvaluationRequest, evaluate, print_summary
    from parcelorient.evaluate.frames import STEP_MM
    from parcelorient.evaluate.simrun import DEFAULT_GROUPS
    from parcelorient.sim.suites import Suite
    from parcelorient.types import Method

    suite = args.suite or (None if args.scenario or args.dataset else "all")
    request = EvaluationRequest(
        suite=None if suite is None else Suite(suite), scenarios=tuple(args.scenario),
        dataset=Path(args.dataset) if args.dataset else None,
        methods=tuple(Method) if args.method == "both" else (Method(args.method),), seed=args.seed,
        step_mm=STEP_MM if args.step_mm is None else args.step_mm,
        groups=DEFAULT_GROUPS if args.groups is None else args.groups, workers=args.workers,
        json_path=Path(args.json) if args.json else None, report_dir=Path(args.report) if args.report else None)
    config = _with_detector(load_config(args.config), args)
    console = Console(stderr=True)
    with Progress(TextColumn("simulated frames"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TimeRemainingColumn(), console=console, transient=True) as bar:
        task = bar.add_task("frames", total=None)
        result = evaluate(request, config, progress=lambda done, total: bar.update(task, completed=done, total=total))
    print_summary(result, console=Console())
    if "report" in result:
        console.print(f"report written to {result['report']}")
    return 0


def cmd_config(args) -> int:
    if args.check:
        load_config(args.check)
        print(f"{args.check}: ok")
        return 0
    print(DEFAULT_TOML, end="")
    return 0


def cmd_dataset(args) -> int:
    from parcelorient.datasets.command import dataset

    return dataset(args)


def cmd_train(args) -> int:
    from parcelorient.train import train

    result = train(Path(args.data), Path(args.out), args.model, args.epochs, args.imgsz, args.batch,
                   seed=args.seed, max_steps=args.max_steps)
    shown = {k: round(v, 4) for k, v in result.metrics.items() if k.startswith("metrics/")}
    print(f"trained {result.epochs} epochs in {result.seconds:.0f} s: {shown}")
    print(f"weights {result.weights}")
    print(f"onnx {result.onnx}")
    return 0


def cmd_model(args) -> int:
    import onnx

    from parcelorient.detect.darknet import convert

    model = convert(Path(args.cfg), Path(args.weights))
    out = Path(args.out)
    try:
        onnx.save(model, str(out))
    except OSError as e:
        raise ModelError(f"cannot write {out}: {e.strerror}") from None
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0


def cmd_calibrate(args) -> int:
    import cv2
    import numpy as np

    from parcelorient.calibrate import Board, BoardPlacement, CalibrationError, calibrate, pose_error

    try:
        cols, rows = (int(n) for n in args.board_size.lower().split("x"))
        board = Board(args.board, cols, rows, args.square_mm, args.marker_mm, args.dictionary)
        centre = args.board_at or ((0.0, -250.0, board.size_mm[1] / 2) if args.standing else (0.0, 0.0, 0.0))
        placement = BoardPlacement(tuple(centre), args.board_yaw, "standing" if args.standing else "flat")
    except ValueError as e:
        raise ConfigError(f"board: {e} (--board-size is COLSxROWS squares, e.g. 7x5)") from None
    if args.print_board:
        if not cv2.imwrite(args.print_board, board.image(10.0)):
            raise ConfigError(f"cannot write {args.print_board}; give a writable .png path")
        w, h = board.size_mm
        print(f"wrote {args.print_board}: print it at 10 px/mm, {w:.0f} x {h:.0f} mm, and check a square is {args.square_mm:g} mm")
        return 0
    if args.write and not args.config:
        raise ConfigError("--write needs --config FILE: the config file to write the pose into")
    config = load_config(args.config).with_overrides(source=SourceKind(args.source) if args.source else None,
                                                     scenario=args.scenario)
    view = View(args.camera)
    image, intrinsics, truth = _calibration_image(args, config, view, board, placement)
    try:
        found = calibrate(image, intrinsics, board, placement)
    except CalibrationError as e:
        raise SourceError(str(e)) from None
    c, r = found.camera.centre_mm, found.camera.rotation
    print(f"{view.value} camera: centre {np.round(c, 1).tolist()} mm, image right {np.round(r[0], 4).tolist()}, "
          f"down {np.round(r[1], 4).tolist()}, viewing {np.round(r[2], 4).tolist()}; "
          f"{found.corners} corners, reprojection error {found.rms_px:.3f} px RMS")
    if truth is not None:
        d, a = pose_error(found.camera, truth)
        print(f"against the simulator's own calibration: centre off by {d:.1f} mm, orientation by {a:.2f} deg")
    if args.write:
        from parcelorient.config import write_pose

        keep = None if config.source is SourceKind.REALSENSE else (intrinsics.width, intrinsics.height, intrinsics.fx,
                                                          intrinsics.fy, intrinsics.cx, intrinsics.cy)
        write_pose(Path(args.config), view, c, r, keep if args.image or config.source is SourceKind.VIDEO else None)
        print(f"wrote cameras.{view.value}.eye_mm and rotation to {args.config}")
    return 0


def _calibration_image(args, config, view: View, board, placement):
    """(image, intrinsics, the true camera where the simulator knows it) to calibrate from."""
    from dataclasses import replace

    import cv2

    from parcelorient.camera import Intrinsics

    if args.image:
        image = cv2.imread(args.image)
        if image is None:
            raise SourceError(f"cannot read image {args.image}; give a PNG or JPEG of the board")
        k = args.intrinsics or config.cameras[view].intrinsics
        if not k:
            raise ConfigError(f"--image needs the camera's intrinsics: --intrinsics W H FX FY CX CY, or "
                              f"cameras.{view.value}.intrinsics in the config")
        return image, Intrinsics(int(k[0]), int(k[1]), *map(float, k[2:])), None
    if config.source is SourceKind.SIM:
        from parcelorient.calibrate import render_board
        from parcelorient.sim.conveyor import ConveyorSim

        sim = ConveyorSim(load_scenario(config.scenario), parcels=[])
        camera = sim.cameras[view]
        return render_board(camera, board, placement, sim.render(view, 0)[0].color), camera.intrinsics, camera
    from parcelorient.sources.factory import open_source

    if config.source is SourceKind.REALSENSE:  # a placeholder pose: the frame then carries the device's intrinsics
        config = replace(config, cameras={**config.cameras, view: replace(config.cameras[view], eye_mm=(0.0, 0.0, 1.0),
                                                                          target_mm=(0.0, 0.0, 0.0), rotation=())})
    with open_source(config, view) as source:
        frame = source.read()
    if frame is None:
        raise SourceError(f"the {view.value} camera gave no frame to calibrate from")
    if frame.camera is None:
        raise ConfigError(f"the {view.value} recording has no intrinsics: set cameras.{view.value}.intrinsics "
                          "(and a placeholder eye_mm/target_mm), or use --image with --intrinsics")
    return frame.color, frame.camera.intrinsics, None


COMMANDS = {"run": cmd_run, "sim": cmd_sim, "cameras": cmd_cameras, "bench": cmd_bench, "evaluate": cmd_evaluate,
            "dataset": cmd_dataset, "train": cmd_train, "model": cmd_model, "calibrate": cmd_calibrate,
            "config": cmd_config}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        return COMMANDS[args.command](args)
    except USER_ERRORS as e:
        print(f"parcelorient: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("parcelorient: interrupted", file=sys.stderr)
        return 130
