"""`parcelorient run`: the pipeline on the simulated conveyor, recordings or RealSense cameras."""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from parcelorient import __version__
from parcelorient.cli.options import add_camera_arguments, add_detector_arguments, choices, with_cameras, with_detector
from parcelorient.config import Config, load_config, parse_method
from parcelorient.sources.factory import kind_of
from parcelorient.types import Method

if TYPE_CHECKING:
    from parcelorient.dashboard.live import LiveState
    from parcelorient.dashboard.server import DashboardServer
    from parcelorient.pipeline import RunSummary

log = logging.getLogger("parcelorient")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("run", help="run the pipeline (the simulated conveyor by default)")
    p.add_argument("--config", help="TOML config file (see `parcelorient config`)")
    add_camera_arguments(p)
    p.add_argument("--scenario", help="simulator scenario: a .toml file or a built-in name (default: default)")
    p.add_argument("--method", choices=choices(Method), help="measurement method (default: default)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (simulated seconds on the sim)")
    p.add_argument("--history", metavar="CSV", help="history CSV to append to (default: history.csv)")
    p.add_argument("--parcels", metavar="CSV", help="parcel records CSV to append to (default: parcels.csv)")
    p.add_argument("--annotate", metavar="DIR",
                   help="write every Nth frame of each camera, annotated, into DIR (N: --annotate-every)")
    p.add_argument("--annotate-every", type=int, metavar="N", help="frames between annotated pictures (default 30)")
    add_detector_arguments(p)
    p.add_argument("--no-realtime", action="store_true", help="sim: render as fast as possible instead of at 30 fps")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    p.add_argument("--dashboard-port", type=int, metavar="N",
                   help="serve the live dashboard on port N (default 8000; 0: any free one)")
    p.add_argument("--dashboard-host", metavar="ADDR",
                   help="address the dashboard listens on (default 127.0.0.1; any other needs the access token)")
    p.add_argument("--dashboard-token", metavar="TOKEN",
                   help="the dashboard's access token (default: a new one, printed)")
    p.add_argument("--no-dashboard", action="store_true", help="do not serve the dashboard")


def command(args: argparse.Namespace) -> int:
    from parcelorient.console import LiveStatus
    from parcelorient.pipeline import preflight, run

    config = run_config(args)
    serials = preflight(config)  # a bad scenario, missing camera, recording or model, or unusable CSV file fails here
    total = kind_of(config).duration_frames(config)  # the progress bar's end, where the source counts frames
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
    return _report(config, summary)


def _report(config: Config, summary: RunSummary) -> int:
    """What the run wrote, on stderr; exit code 2 where it stopped on an error."""
    line, cameras = summary.status.line, summary.status.cameras
    speed = "" if line.belt_speed_mm_s is None else f"; belt speed {line.belt_speed_mm_s / 1000.0:.2f} m/s"
    print(f"{line.records} parcel records written to {config.parcels or '(no parcels file)'}{speed}", file=sys.stderr)
    frames = ", ".join(f"{view.value} {camera.frames}" for view, camera in cameras.items())
    print(f"{line.decisions} history rows written to {config.history or '(no history file)'}; frames {frames}; "
          f"{summary.elapsed_s:.1f} s ({summary.stopped_by})", file=sys.stderr)
    if summary.error:
        print(f"parcelorient: {summary.error}", file=sys.stderr)
        return 2
    return 0


def run_config(args: argparse.Namespace) -> Config:
    """The config file with the command line's choices over it."""
    config = with_cameras(load_config(args.config), args)
    given: dict[str, Any] = {k: v for k, v in (
        ("enabled", False if args.no_dashboard else None), ("port", args.dashboard_port),
        ("host", args.dashboard_host), ("token", args.dashboard_token)) if v is not None}
    dashboard = replace(config.dashboard, **given)
    return with_detector(config, args).with_overrides(
        scenario=args.scenario, method=parse_method(args.method) if args.method else None,
        annotate=args.annotate, annotate_every=args.annotate_every,
        duration_s=args.duration, history=Path(args.history) if args.history else None,
        parcels=Path(args.parcels) if args.parcels else None,
        realtime=False if args.no_realtime else None, dashboard=dashboard)


def _dashboard(config: Config) -> tuple[LiveState | None, DashboardServer | None]:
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
