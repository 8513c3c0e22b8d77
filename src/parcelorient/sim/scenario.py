"""Scenario files: the thesis's test parameters (Tables 6.2 and 6.3) and more, as small TOML files.

A scenario may name a `base` scenario file (relative to itself) whose keys it overrides, so each
test file states only the parameter it varies. Every key, its unit and default is documented here
and in docs/SIMULATOR.md."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

SIZE_CLASSES_MM: dict[str, tuple[float, float, float]] = {
    # length x width x height (height = the parcel's "this way up" axis); thesis Table 4.1 gives
    # three classes without figures: these are common small / medium / large shipping cartons.
    "small": (250.0, 180.0, 120.0),
    "medium": (400.0, 300.0, 250.0),
    "large": (600.0, 400.0, 400.0),
}
SPACING_MM: dict[str, float] = {"attached": 0.0, "short": 50.0, "medium": 200.0, "long": 500.0}
SPEEDS_MM_S: dict[str, float] = {"slow": 300.0, "normal": 1000.0, "high": 2000.0}
COLOURS = ("kraft", "white", "black", "blue", "printed")
ORIENTATIONS = ("vertical", "horizontal", "z-horizontal")
PRINTS, MARKS = ("plain", "real"), ("none", "two", "four")
LIGHTS = ("dim", "normal", "bright")
NOISES = ("clean", "medium", "hard")

BUILTIN_DIR = Path(__file__).resolve().parent.parent / "scenarios"


class ScenarioError(ValueError):
    """A scenario file is missing, unreadable or holds a bad value; the message names the key."""


def _one_of(key: str, value: Any, allowed) -> None:
    if value not in allowed:
        raise ScenarioError(f"{key} = {value!r} is not one of {', '.join(map(str, allowed))}")


def _positive(key: str, value: float) -> None:
    if not isinstance(value, (int, float)) or value <= 0:
        raise ScenarioError(f"{key} = {value!r} must be a positive number")


@dataclass(frozen=True, slots=True)
class BeltSpec:
    """speed_mm_s: belt speed (slow 300, normal 1000, high 2000); width_mm: usable belt width."""

    speed_mm_s: float = 1000.0
    width_mm: float = 700.0

    def __post_init__(self) -> None:
        _positive("belt.speed_mm_s", self.speed_mm_s)
        _positive("belt.width_mm", self.width_mm)


@dataclass(frozen=True, slots=True)
class RigSpec:
    """Where the two cameras are (belt frame, mm) and what they are like.

    top_height_mm: top camera above the belt surface, looking straight down at x = 0.
    side_distance_mm: side camera from the belt's centreline, on its right (-y) side.
    side_height_mm: side camera above the belt; side_target_height_mm: where it aims, above the belt.
    side_offset_x_mm: side camera's position along the belt relative to the top camera.
    hfov_deg, width, height, fps: both colour streams (RealSense D435-like defaults).
    exposure_ms: shutter time (sets motion blur).
    exposure_drift: auto-exposure's drift, the largest share by which the colour's brightness
    wanders from frame to frame (0: none); both cameras drift on their own.
    rolling_shutter_ms: the colour sensor's readout time from its first row to its last (0: a global
    shutter); parcels moving along the rows lean by speed x readout. Depth stays global shutter,
    as on a RealSense D4xx, so colour and depth disagree at speed.
    distortion: both cameras' lens distortion, OpenCV's [k1, k2, p1, p2, k3] ([]: a pinhole
    lens). The images are taken through it, and undistorted with it before they are measured, as
    a source does with its camera's calibration (parcelorient.lens).
    """

    top_height_mm: float = 1200.0
    side_distance_mm: float = 1300.0
    side_height_mm: float = 450.0
    side_target_height_mm: float = 120.0
    side_offset_x_mm: float = 0.0
    hfov_deg: float = 69.0
    width: int = 1280
    height: int = 720
    fps: float = 30.0
    exposure_ms: float = 4.0
    exposure_drift: float = 0.0
    rolling_shutter_ms: float = 0.0
    distortion: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.distortion and (len(self.distortion) != 5 or not all(
                isinstance(c, (int, float)) and abs(c) <= 1.0 for c in self.distortion)):
            raise ScenarioError(f"cameras.distortion = {list(self.distortion)} must be [] or [k1, k2, p1, p2, k3], "
                                "each within +-1")
        for name in ("top_height_mm", "side_distance_mm", "hfov_deg", "width", "height", "fps", "exposure_ms"):
            _positive(f"cameras.{name}", getattr(self, name))
        if self.hfov_deg >= 170:
            raise ScenarioError(f"cameras.hfov_deg = {self.hfov_deg} must be below 170")
        if not 0.0 <= self.exposure_drift < 1.0:
            raise ScenarioError(f"cameras.exposure_drift = {self.exposure_drift} must be in [0, 1)")
        if not 0.0 <= self.rolling_shutter_ms < 1000.0 / self.fps:
            raise ScenarioError(f"cameras.rolling_shutter_ms = {self.rolling_shutter_ms} must be >= 0 and below "
                                f"a frame's time ({1000.0 / self.fps:.1f} ms)")


@dataclass(frozen=True, slots=True)
class ParcelSpec:
    """The parcel stream.

    sizes / colours / orientations: each parcel draws one of the listed values.
    marks: faces printed with the ISO 780 mark: "none", "two" (two opposing side faces) or "four".
    unmarked_fraction: share of parcels with no mark at all, whatever `marks` says.
    count_in_view: parcels travelling together as one group (1 to 10), so that many are in view.
    spacing: gap between parcels of a group: attached 0, short 50, medium 200, long 500 mm.
    yaw_deg: [min, max] of the parcel's turn on the belt; the default is any yaw.
    lateral_jitter_mm: random shift across the belt.
    """

    sizes: tuple[str, ...] = ("medium",)
    colours: tuple[str, ...] = ("kraft",)
    orientations: tuple[str, ...] = ORIENTATIONS
    marks: str = "two"
    unmarked_fraction: float = 0.0
    count_in_view: int = 1
    spacing: str = "long"
    yaw_deg: tuple[float, float] = (0.0, 360.0)
    lateral_jitter_mm: float = 60.0

    def __post_init__(self) -> None:
        for key, values, allowed in (("sizes", self.sizes, SIZE_CLASSES_MM), ("colours", self.colours, COLOURS),
                                     ("orientations", self.orientations, ORIENTATIONS)):
            if not values:
                raise ScenarioError(f"parcels.{key} must list at least one value")
            for v in values:
                _one_of(f"parcels.{key}", v, tuple(allowed))
        _one_of("parcels.marks", self.marks, MARKS)
        _one_of("parcels.spacing", self.spacing, tuple(SPACING_MM))
        if not 0.0 <= self.unmarked_fraction <= 1.0:
            raise ScenarioError(f"parcels.unmarked_fraction = {self.unmarked_fraction} must be in [0, 1]")
        if not 1 <= self.count_in_view <= 10:
            raise ScenarioError(f"parcels.count_in_view = {self.count_in_view} must be 1 to 10")
        if len(self.yaw_deg) != 2 or self.yaw_deg[0] > self.yaw_deg[1]:
            raise ScenarioError(f"parcels.yaw_deg = {self.yaw_deg} must be [min, max]")


@dataclass(frozen=True, slots=True)
class SceneSpec:
    """light: dim / normal / bright; noise: clutter level clean / medium / hard (stickers, stains,
    loose paper on the belt, objects beside it); light_dir: direction towards the light (belt frame)."""

    light: str = "normal"
    noise: str = "clean"
    light_dir: tuple[float, float, float] = (-0.35, -0.45, 1.0)

    def __post_init__(self) -> None:
        _one_of("scene.light", self.light, LIGHTS)
        _one_of("scene.noise", self.noise, NOISES)


def _range(key: str, value: tuple[float, float], lo: float, hi: float) -> None:
    if len(value) != 2 or not lo <= value[0] <= value[1] <= hi:
        raise ScenarioError(f"{key} = {list(value)} must be [min, max] within [{lo}, {hi}]")


@dataclass(frozen=True, slots=True)
class CartonSpec:
    """What real cartons do that ideal boxes do not; all off by default, so the older suites
    render as they always did.

    edge_mm: the top face's edges are rounded, drawn as a 45-degree bevel this wide (worn,
    darker): touching parcels meet at a groove in depth and a dark line in colour.
    gap_mm: [min, max] of the gap between neighbours of a group, drawn anew for each pair,
    in place of `parcels.spacing` (for parcels packed "attached" with real gaps of 0 to 5 mm).
    tilt_deg: a top face tilts by up to this much (each parcel draws 0 to it, about a random
    horizontal axis), as on a parcel resting on something or a crushed corner.
    bulge_mm: [min, max] of how far the middle of the top face bulges up (> 0) or sags (< 0).
    cable_fraction: the share of parcels with a cable or strap lying across the top (12 mm wide,
    10 mm thick, dark), which must not cut the parcel in two.
    stacked_fraction: the chance that a parcel carries another one on its top (drawn as any
    other, lying square and wholly on it); stack_max: how many high a stack may grow (2 or 3).
    open_flaps: the share of parcels whose two outer top flaps (along the top's long sides, each
    half the top's width deep) stand open, each at 20 to 90 degrees from flat outward.
    """

    edge_mm: float = 0.0
    gap_mm: tuple[float, float] | None = None
    tilt_deg: float = 0.0
    bulge_mm: tuple[float, float] = (0.0, 0.0)
    cable_fraction: float = 0.0
    stacked_fraction: float = 0.0
    stack_max: int = 2
    open_flaps: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.stacked_fraction <= 1.0:
            raise ScenarioError(f"cartons.stacked_fraction = {self.stacked_fraction} must be in [0, 1]")
        if not 0.0 <= self.open_flaps <= 1.0:
            raise ScenarioError(f"cartons.open_flaps = {self.open_flaps} must be in [0, 1]")
        if self.stack_max not in (2, 3):
            raise ScenarioError(f"cartons.stack_max = {self.stack_max!r} must be 2 or 3")
        if not 0.0 <= self.edge_mm <= 30.0:
            raise ScenarioError(f"cartons.edge_mm = {self.edge_mm} must be 0 to 30")
        if self.gap_mm is not None:
            _range("cartons.gap_mm", self.gap_mm, 0.0, 500.0)
        if not 0.0 <= self.tilt_deg <= 20.0:
            raise ScenarioError(f"cartons.tilt_deg = {self.tilt_deg} must be 0 to 20")
        _range("cartons.bulge_mm", self.bulge_mm, -30.0, 30.0)
        if not 0.0 <= self.cable_fraction <= 1.0:
            raise ScenarioError(f"cartons.cable_fraction = {self.cable_fraction} must be in [0, 1]")


@dataclass(frozen=True, slots=True)
class DepthSpec:
    """The depth camera's errors beyond the stereo model's (parcelorient.sim.render.DepthModel:
    RMS error growing with the square of the distance, no data beside near edges), as a
    RealSense D4xx shows them; all off (1 for `noise`) by default.

    noise: scales the RMS error (1: a D435 at its default settings; 2: a poorer exposure).
    bias_mm: every depth off by this much (an imperfect depth calibration).
    holes: the share of the surfaces lost to holes (blobs a few cm across without depth).
    flying_pixels: the share of pixels along depth edges that take a depth between the two
    surfaces (the matcher mixes them).
    speckle: the IR pattern's texture: a fixed fine pattern in the depth error, in units of
    the RMS error (it does not average out over frames).
    """

    noise: float = 1.0
    bias_mm: float = 0.0
    holes: float = 0.0
    flying_pixels: float = 0.0
    speckle: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.noise <= 10.0:
            raise ScenarioError(f"depth.noise = {self.noise} must be 0 to 10")
        if abs(self.bias_mm) > 100.0:
            raise ScenarioError(f"depth.bias_mm = {self.bias_mm} must be within +-100")
        for name in ("holes", "flying_pixels"):
            if not 0.0 <= getattr(self, name) <= 0.5:
                raise ScenarioError(f"depth.{name} = {getattr(self, name)} must be in [0, 0.5]")
        if not 0.0 <= self.speckle <= 5.0:
            raise ScenarioError(f"depth.speckle = {self.speckle} must be 0 to 5")

    @property
    def is_plain(self) -> bool:
        """No error beyond the stereo model's."""
        return (self.noise, self.bias_mm, self.holes, self.flying_pixels, self.speckle) == (1.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class PrintSpec:
    """How cartons are printed (docs/SIMULATOR.md, "Real print"): style "plain", the crisp mark of
    parcelorient.iso780 on flat board; or "real" (parcelorient.sim.printing): corrugated board,
    `marks` [min, max] per marked face of `mark_mm` [min, max], a share `panel` among pictograms,
    `wear`, a share `cover` under tape or labels, one of `inks` at a strength in `contrast`, and
    `distractors` [min, max] arrow-like graphics that are no mark on every face."""

    style: str = "plain"
    mark_mm: tuple[float, float] = (20.0, 150.0)
    marks: tuple[int, int] = (1, 2)
    panel: float = 0.5
    cover: float = 0.2
    wear: float = 0.6
    inks: tuple[str, ...] = ("black", "red", "green", "blue")
    contrast: tuple[float, float] = (0.35, 1.0)
    distractors: tuple[int, int] = (0, 2)

    def __post_init__(self) -> None:
        from parcelorient.sim.printing import INKS

        _one_of("print.style", self.style, PRINTS)
        _range("print.mark_mm", self.mark_mm, 5.0, 1000.0)
        _range("print.contrast", self.contrast, 0.0, 1.0)
        for key, pair in (("marks", self.marks), ("distractors", self.distractors)):
            if not all(isinstance(v, int) for v in pair) or len(pair) != 2 or not 0 <= pair[0] <= pair[1] <= 8:
                raise ScenarioError(f"print.{key} = {list(pair)} must be [min, max], whole numbers 0 to 8")
        if bad := [k for k in ("panel", "cover", "wear") if not 0.0 <= getattr(self, k) <= 1.0]:
            raise ScenarioError(f"print.{bad[0]} = {getattr(self, bad[0])} must be in [0, 1]")
        for ink in self.inks or ("none",):
            _one_of("print.inks", ink, tuple(INKS))


@dataclass(frozen=True, slots=True)
class Scenario:
    """One simulated run. duration_s: default length of a run on it (0 = endless). bucket: the
    parameter and value this scenario stands for in an evaluation ("parcels=2"); its name if empty."""

    name: str = "default"
    seed: int = 1
    duration_s: float = 0.0
    bucket: str = ""
    belt: BeltSpec = field(default_factory=BeltSpec)
    cameras: RigSpec = field(default_factory=RigSpec)
    parcels: ParcelSpec = field(default_factory=ParcelSpec)
    scene: SceneSpec = field(default_factory=SceneSpec)
    cartons: CartonSpec = field(default_factory=CartonSpec)
    depth: DepthSpec = field(default_factory=DepthSpec)
    print: PrintSpec = field(default_factory=PrintSpec)

    def with_seed(self, seed: int) -> Scenario:
        return replace(self, seed=seed)


_SECTIONS = {"belt": BeltSpec, "cameras": RigSpec, "parcels": ParcelSpec, "scene": SceneSpec,
             "cartons": CartonSpec, "depth": DepthSpec, "print": PrintSpec}
# [min, max] pairs, not lists of choices
_RANGES = ("yaw_deg", "gap_mm", "bulge_mm", "mark_mm", "marks", "contrast", "distractors")
_NAMED_VALUES = {("belt", "speed_mm_s"): SPEEDS_MM_S}


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _read_toml(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    if path in seen:
        raise ScenarioError(f"scenario {path} includes itself through 'base'")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {path} not found; see {BUILTIN_DIR} for examples") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"cannot read scenario file {path}: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"scenario file {path} is not valid TOML: {e}") from None
    base = data.pop("base", None)
    if base is None:
        return data
    return _merge(_read_toml((path.parent / base).resolve(), seen + (path,)), data)


def _section(name: str, cls, values: dict):
    if not isinstance(values, dict):
        raise ScenarioError(f"[{name}] must be a table")
    known = {f.name: f for f in fields(cls)}
    kwargs = {}
    for key, value in values.items():
        if key not in known:
            raise ScenarioError(f"unknown key {name}.{key}; known: {', '.join(known)}")
        named = _NAMED_VALUES.get((name, key))
        if named and isinstance(value, str):
            if value not in named:
                raise ScenarioError(f"{name}.{key} = {value!r} is not a number or one of {', '.join(named)}")
            value = named[value]
        if isinstance(value, list):
            value = tuple(value)
        if isinstance(value, str) and isinstance(getattr(cls(), key), tuple) and key not in _RANGES:
            value = (value,)
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except TypeError as e:
        raise ScenarioError(f"[{name}]: {e}") from None


def scenario_from_dict(data: dict, default_name: str = "scenario") -> Scenario:
    """Build a Scenario from parsed TOML, checking every key and value."""
    data = dict(data)
    top = {}
    for key in ("name", "seed", "duration_s", "bucket"):
        if key in data:
            top[key] = data.pop(key)
    for key in ("name", "bucket"):
        if key in top and not isinstance(top[key], str):
            raise ScenarioError(f"{key} = {top[key]!r} must be a string")
    if "seed" in top and not isinstance(top["seed"], int):
        raise ScenarioError(f"seed = {top['seed']!r} must be an integer")
    if "duration_s" in top and (not isinstance(top["duration_s"], (int, float)) or top["duration_s"] < 0):
        raise ScenarioError(f"duration_s = {top['duration_s']!r} must be a number >= 0")
    sections = {}
    for key, value in data.items():
        if key not in _SECTIONS:
            raise ScenarioError(f"unknown section [{key}]; known: name, seed, duration_s, bucket, "
                                f"{', '.join(_SECTIONS)}")
        sections[key] = _section(key, _SECTIONS[key], value)
    return Scenario(name=top.get("name", default_name), seed=top.get("seed", 1),
                    duration_s=float(top.get("duration_s", 0.0)), bucket=top.get("bucket", ""), **sections)


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A path as given, or the name of a built-in scenario ("default", "lab/light_bright")."""
    p = Path(name_or_path)
    if p.exists():
        return p.resolve()
    builtin = BUILTIN_DIR / (str(name_or_path) if str(name_or_path).endswith(".toml") else f"{name_or_path}.toml")
    if builtin.exists():
        return builtin
    raise ScenarioError(f"scenario {name_or_path} not found: give a path to a .toml file or a built-in name "
                        f"(e.g. 'default', 'lab/light_bright'; see {BUILTIN_DIR})")


def load_scenario(name_or_path: str | Path = "default") -> Scenario:
    """Read a scenario file (following its `base` chain) into a validated Scenario."""
    path = resolve_scenario_path(name_or_path)
    return scenario_from_dict(_read_toml(path), default_name=path.stem)
