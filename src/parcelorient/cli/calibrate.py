"""`parcelorient calibrate`: a camera's pose in the belt frame (parcelorient.camera_calibration)
from a printed board on the belt, from the belt plane in a depth frame (--plane), or imported as a
4 x 4 matrix (--pose-matrix); the pose printed and, with --write, written into the config file."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from parcelorient.calibrate import Board, BoardKind, BoardPlacement, BoardPose, default_centre_mm
from parcelorient.camera import Intrinsics
from parcelorient.camera_calibration import (CameraCalibration, calibrate_camera, calibrate_from_plane, import_pose,
                                             write_calibration)
from parcelorient.cli.options import choices
from parcelorient.config import ConfigError, load_config
from parcelorient.pose_matrix import AxesConvention, Units
from parcelorient.sources.base import SourceKind
from parcelorient.types import View

PRINT_PX_PER_MM = 10.0  # --print-board's resolution


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("calibrate", help="a camera's pose in the belt frame: from a printed board on the "
                              "belt, the belt plane in depth (--plane), or a 4 x 4 matrix (--pose-matrix)")
    p.add_argument("--camera", choices=choices(View), required=True, help="which camera to calibrate")
    p.add_argument("--image", metavar="FILE", help="an image of the board from that camera (default: a frame from "
                   "the configured source; on the simulator, the board rendered into its view)")
    p.add_argument("--config", help="TOML config file (the source, and where --write puts the pose)")
    p.add_argument("--source", choices=choices(SourceKind), help="frame source (default: the config's)")
    p.add_argument("--scenario", help="sim: the scenario whose rig is calibrated (default: the config's)")
    p.add_argument("--write", action="store_true", help="write the pose into --config (comments kept)")
    p.add_argument("--board", choices=choices(BoardKind), default=BoardKind.CHARUCO.value, help="default: charuco")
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
    p.add_argument("--plane", action="store_true",
                   help="no board: the belt plane in a depth frame (the source's, or --depth) gives height and tilt")
    p.add_argument("--depth", metavar="PNG",
                   help="--plane: a 16-bit depth PNG in mm (with --intrinsics or the config's)")
    p.add_argument("--belt-axis-deg", type=float, default=0.0, metavar="DEG",
                   help="--plane: the belt's running direction in the image, counter-clockwise from its right, "
                        "image-up positive (default 0: left to right)")
    p.add_argument("--camera-at", type=float, nargs=2, default=(0.0, 0.0), metavar=("X", "Y"),
                   help="--plane: where the camera stands over the belt frame, mm (default 0 0: above the origin)")
    p.add_argument("--pose-matrix", metavar="FILE",
                   help="no board: a 4 x 4 camera-to-belt pose (JSON or 16 numbers), as robot cells give it")
    p.add_argument("--pose-units", choices=choices(Units), default=Units.M.value,
                   help="--pose-matrix: its translation's unit (default m)")
    p.add_argument("--pose-axes", choices=choices(AxesConvention), default=AxesConvention.OPENCV.value,
                   help="--pose-matrix: the camera axes it uses (default opencv: x right, y down, z forward)")


def command(args: argparse.Namespace) -> int:
    board, placement = _board(args)
    if args.print_board:
        return _print_board(board, args.print_board)
    if args.write and not args.config:
        raise ConfigError("--write needs --config FILE: the config file to write the pose into")
    if args.plane and args.pose_matrix:
        raise ConfigError("--plane and --pose-matrix are two ways to the pose: give one")
    fresh = args.write and not Path(args.config).exists()  # --write makes the file, from the defaults
    config = load_config(None if fresh else args.config).with_overrides(
        source=SourceKind(args.source) if args.source else None, scenario=args.scenario)
    view, intrinsics = View(args.camera), _intrinsics(args.intrinsics)
    if args.pose_matrix:
        found = import_pose(config, view, Path(args.pose_matrix), Units(args.pose_units),
                            AxesConvention(args.pose_axes), intrinsics)
    elif args.plane:
        found = calibrate_from_plane(config, view, args.belt_axis_deg, tuple(args.camera_at),
                                     Path(args.depth) if args.depth else None, intrinsics)
    else:
        found = calibrate_camera(config, view, board, placement, image_path=Path(args.image) if args.image else None,
                                 intrinsics=intrinsics)
    _print(found)
    if args.write:
        write_calibration(Path(args.config), found)
        print(f"wrote cameras.{found.view.value}.eye_mm and rotation to {args.config}")
    return 0


def _board(args: argparse.Namespace) -> tuple[Board, BoardPlacement]:
    """The board and where it lies, from --board, --board-size ... --standing."""
    try:
        cols, rows = (int(n) for n in args.board_size.lower().split("x"))
        board = Board(BoardKind(args.board), cols, rows, args.square_mm, args.marker_mm, args.dictionary)
        pose = BoardPose.STANDING if args.standing else BoardPose.FLAT
        centre = tuple(args.board_at) if args.board_at else default_centre_mm(board, pose)
        return board, BoardPlacement(centre, args.board_yaw, pose)
    except ValueError as e:
        raise ConfigError(f"board: {e} (--board-size is COLSxROWS squares, e.g. 7x5)") from None


def _intrinsics(values: list[float] | None) -> Intrinsics | None:
    if values is None:
        return None
    try:
        return Intrinsics.from_values(values)
    except ValueError as e:
        raise ConfigError(f"--intrinsics: {e}") from None


def _print_board(board: Board, path: str) -> int:
    import cv2

    if not cv2.imwrite(path, board.image(PRINT_PX_PER_MM)):
        raise ConfigError(f"cannot write {path}; give a writable .png path")
    w, h = board.size_mm
    print(f"wrote {path}: print it at 10 px/mm, {w:.0f} x {h:.0f} mm, and check a square is {board.square_mm:g} mm")
    return 0


def _print(found: CameraCalibration) -> None:
    c, r = found.camera.centre_mm, found.camera.rotation
    print(f"{found.view.value} camera: centre {np.round(c, 1).tolist()} mm, image right {np.round(r[0], 4).tolist()}, "
          f"down {np.round(r[1], 4).tolist()}, viewing {np.round(r[2], 4).tolist()}; {found.found_by}")
    if found.centre_error_mm is not None:
        print(f"against the simulator's own calibration: centre off by {found.centre_error_mm:.1f} mm, "
              f"orientation by {found.angle_error_deg:.2f} deg")
