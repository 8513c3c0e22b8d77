"""`parcelorient sim ...`: the simulated conveyor's snapshots and built-in scenarios."""

from __future__ import annotations

import argparse
from pathlib import Path

from parcelorient.config import Config, ConfigError
from parcelorient.sim.scenario import load_scenario


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("sim", help="the simulated conveyor")
    simsub = p.add_subparsers(dest="sim_command", required=True)
    s = simsub.add_parser("snapshot", help="write top/side PNGs, depth pictures and the ground truth JSON")
    s.add_argument("--scenario", default="default", help="a .toml file or a built-in name")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--frame", type=int, default=45, help="frame index (at 30 fps; default 45)")
    s.add_argument("--seed", type=int, help="override the scenario's seed")
    s.add_argument("--no-annotate", action="store_true", help="skip the annotated pictures")
    simsub.add_parser("scenarios", help="list the built-in scenarios")


def command(args: argparse.Namespace) -> int:
    if args.sim_command == "scenarios":
        return _scenarios()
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


def _scenarios() -> int:
    from parcelorient.sim.scenario import BUILTIN_DIR

    for p in sorted(BUILTIN_DIR.rglob("*.toml")):
        print(p.relative_to(BUILTIN_DIR).with_suffix(""))
    return 0
