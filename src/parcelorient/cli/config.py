"""`parcelorient config`: a config file with every key and its default, or a file checked."""

from __future__ import annotations

import argparse

from parcelorient.config import DEFAULT_TOML, load_config


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("config", help="print a config file with every key and its default, or check one")
    p.add_argument("--check", metavar="FILE", help="validate FILE and say what is wrong")


def command(args: argparse.Namespace) -> int:
    if args.check:
        load_config(args.check)
        print(f"{args.check}: ok")
        return 0
    print(DEFAULT_TOML, end="")
    return 0
