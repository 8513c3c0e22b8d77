"""`parcelorient cameras`: the connected RealSense cameras."""

from __future__ import annotations

import argparse
import sys


def add_parser(subparsers) -> None:
    subparsers.add_parser("cameras", help="list connected RealSense cameras and their serial numbers")


def command(args: argparse.Namespace) -> int:
    from parcelorient.sources.realsense import list_cameras

    cams = list_cameras()
    if not cams:
        print("no RealSense camera connected", file=sys.stderr)
        return 1
    for c in cams:
        print(f"{c.serial}\t{c.name}\tfirmware {c.firmware}\tusb {c.usb}")
    return 0
