"""The simulated world: cameras on their stands, the belt, static surroundings and the parcel stream.

Parcels are cuboids. In its own frame a parcel spans length (x_p), width (y_p) and height (z_p);
z_p is its "this way up" axis, where the ISO 780 mark's arrows point. The two default marked faces
are the +/-y_p faces (the long side faces). Orientation families (thesis Fig. 4.3), by what points up:
    z-horizontal: z_p up or down (upright, or upside down); marks on the sides, arrows up/down.
    vertical:     y_p up or down; a marked face lies on top, its arrows point along the belt plane.
    horizontal:   x_p up or down (the parcel stands on its end); marked faces to the sides,
                  arrows pointing along the belt plane.
Then the parcel is turned by its yaw about the belt's z axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from parcelorient.camera import CameraModel, Intrinsics
from parcelorient.sim.scenario import SIZE_CLASSES_MM, SPACING_MM, Scenario
from parcelorient.types import View

# face name -> (outward normal, texture "up" axis), in the parcel frame; texture right = up x normal
FACES: dict[str, tuple[np.ndarray, np.ndarray]] = {
    "+x": (np.array([1.0, 0, 0]), np.array([0, 0, 1.0])),
    "-x": (np.array([-1.0, 0, 0]), np.array([0, 0, 1.0])),
    "+y": (np.array([0, 1.0, 0]), np.array([0, 0, 1.0])),
    "-y": (np.array([0, -1.0, 0]), np.array([0, 0, 1.0])),
    "+z": (np.array([0, 0, 1.0]), np.array([0, 1.0, 0])),
    "-z": (np.array([0, 0, -1.0]), np.array([0, 1.0, 0])),
}
FACE_NAMES = tuple(FACES)
# where a face's marks are printed, per face name: (u, v) of each mark's centre as fractions of
# the face texture's width and height, and its side as a fraction of the texture's shorter side
MarkPlaces = dict[str, list[tuple[float, float, float]]]
MARKED_FACES = {"none": (), "two": ("+y", "-y"), "four": ("+x", "-x", "+y", "-y")}
FLOOR_Z_MM = -750.0
RAIL_HEIGHT_MM = 35.0


def tilt(axis_deg: float, deg: float) -> np.ndarray:
    """A turn by `deg` about the horizontal axis at `axis_deg` from the belt's x (Rodrigues)."""
    k = np.array([np.cos(np.radians(axis_deg)), np.sin(np.radians(axis_deg)), 0.0])
    a = np.radians(deg)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * kx + (1 - np.cos(a)) * kx @ kx


def rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


CABLE_WIDTH_MM = 12.0  # a cable or strap lying across a top (Parcel.cable)
STACK_TOP_MM = 900.0  # a stack is no higher (a robot unloading a truck sets parcels down, it builds no towers)


def base_rotation(family: str, flip: bool) -> np.ndarray:
    """Parcel-to-belt rotation before yaw for an orientation family (columns: images of x_p, y_p, z_p)."""
    s = -1.0 if flip else 1.0
    cols: tuple[list[float], list[float], list[float]]
    if family == "z-horizontal":
        cols = ([1, 0, 0], [0, s, 0], [0, 0, s])
    elif family == "vertical":
        cols = ([1, 0, 0], [0, 0, s], [0, -s, 0])
    elif family == "horizontal":
        cols = ([0, 0, s], [0, 1, 0], [-s, 0, 0])
    else:
        raise ValueError(f"unknown orientation family {family!r}")
    return np.array(cols, dtype=np.float64).T


@dataclass(frozen=True, slots=True, eq=False)
class Parcel:
    """One simulated parcel; its centre moves along +x with the belt: x(t) = x0_mm + speed * t."""

    id: int
    size_mm: tuple[float, float, float]
    size_class: str
    colour: str
    family: str
    yaw_deg: float
    rotation: np.ndarray  # parcel frame -> belt frame
    x0_mm: float
    y_mm: float
    marked_faces: tuple[str, ...]
    bulge_mm: float = 0.0  # the top face's middle stands this far out (< 0: sags in)
    cable: tuple[float, float, float] | None = None  # across the top: (u, v) offset from its centre (mm), angle (deg)
    base_mm: float = 0.0  # the height it rests on: 0 on the belt, the top of the parcel below in a stack
    flaps_deg: tuple[float, float] | None = None  # its two outer top flaps stand open this far (0 flat out, 90 up)
    _faces: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        half = np.asarray(self.size_mm) / 2
        faces = {}
        for name, (n, up) in FACES.items():
            right = np.cross(up, n)
            faces[name] = (self.rotation @ n, self.rotation @ right, self.rotation @ up,
                           float(np.abs(right) @ half), float(np.abs(up) @ half), self.rotation @ (n * half))
        object.__setattr__(self, "_faces", faces)

    @property
    def half_extents_belt(self) -> np.ndarray:
        """Half sizes of the parcel's axis-aligned bounding box in the belt frame."""
        return np.abs(self.rotation) @ np.asarray(self.size_mm) / 2

    @property
    def z_mm(self) -> float:
        return self.base_mm + float(self.half_extents_belt[2])

    @property
    def top_mm(self) -> float:
        """The height of its highest point above the belt."""
        return self.base_mm + 2.0 * float(self.half_extents_belt[2])

    def centre_at(self, t_s: float, speed_mm_s: float) -> np.ndarray:
        return np.array([self.x0_mm + speed_mm_s * t_s, self.y_mm, self.z_mm])

    def face_in_belt(self, face: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
        """(normal, right, up, half width, half height) of a face in the belt frame."""
        return self._faces[face][:5]

    def face_centre(self, face: str, centre: np.ndarray) -> np.ndarray:
        return centre + self._faces[face][5]

    def under_cable(self, face: str, mark_uv_frac: tuple[float, float]) -> bool:
        """Whether the cable lying across the top (if any) covers this place of `face` (fractions
        of its texture, as a mark's place is given)."""
        if self.cable is None or face != self.top_face:
            return False
        _, _, _, hw, hh = self.face_in_belt(face)
        u, v, angle = self.cable
        a, b = (2 * mark_uv_frac[0] - 1) * hw - u, (1 - 2 * mark_uv_frac[1]) * hh - v
        c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        return abs(b * c - a * s) < CABLE_WIDTH_MM / 2

    def corners(self, centre: np.ndarray) -> np.ndarray:
        """The 8 corners (8 x 3) in the belt frame for a given centre."""
        half = np.asarray(self.size_mm) / 2
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
        return centre + (signs * half) @ self.rotation.T

    @property
    def top_face(self) -> str:
        """The face that looks up (parcels rest flat on the belt)."""
        return max(FACE_NAMES, key=lambda f: (self.rotation @ FACES[f][0])[2])

    @property
    def up_axis_belt(self) -> np.ndarray:
        """Where the "this way up" arrows point, in the belt frame."""
        return self.rotation[:, 2]


def make_cameras(scenario: Scenario) -> dict[View, CameraModel]:
    """Both cameras of the rig: the top one straight down at x = 0, the side one across the belt
    from its right side, both with image +u pointing downstream."""
    rig = scenario.cameras
    k = Intrinsics.from_hfov(rig.width, rig.height, rig.hfov_deg)
    top = CameraModel.look_at(k, (0.0, 0.0, rig.top_height_mm), (0.0, 0.0, 0.0), right_hint=(1.0, 0.0, 0.0))
    side = CameraModel.look_at(k, (rig.side_offset_x_mm, -rig.side_distance_mm, rig.side_height_mm),
                               (rig.side_offset_x_mm, 0.0, rig.side_target_height_mm), right_hint=(1.0, 0.0, 0.0))
    return {View.TOP: top, View.SIDE: side}


def view_span_x_mm(scenario: Scenario) -> float:
    """How far along the belt (either side of x = 0) the wider of the two views reaches at belt level."""
    rig = scenario.cameras
    half_fov = np.tan(np.radians(rig.hfov_deg) / 2)
    top = rig.top_height_mm * half_fov
    side = abs(rig.side_offset_x_mm) + np.hypot(rig.side_distance_mm, rig.side_height_mm) * half_fov
    return float(max(top, side))


class ParcelStream:
    """The endless, seeded sequence of parcels, in groups of `count_in_view` that travel together.

    Generated lazily but always in the same order from the same seed, so any two processes that
    ask for the parcels near time t get the very same ones.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self._rng = np.random.default_rng([scenario.seed, 1])
        self._carton_rng = np.random.default_rng([scenario.seed, 19])  # its own: the older suites stay as they were
        self._parcels: list[Parcel] = []
        self._span = view_span_x_mm(scenario)
        self._next_front_x = -self._span + 50.0  # leading edge of the next group at t = 0
        self._next_id = 1

    def parcels_near(self, t_s: float, margin_mm: float = 800.0) -> list[Parcel]:
        """Parcels whose extent along the belt lies within the views (plus a margin) at time t."""
        speed = self.scenario.belt.speed_mm_s
        lo, hi = -self._span - margin_mm, self._span + margin_mm
        while self._next_front_x + speed * t_s > lo:
            self._add_group()
        out = []
        for p in self._parcels:
            x = p.x0_mm + speed * t_s
            ext = p.half_extents_belt[0]
            if x - ext < hi and x + ext > lo:
                out.append(p)
        cutoff = lo - speed * t_s - 4000.0  # forget parcels long gone
        self._parcels = [p for p in self._parcels if p.x0_mm + p.half_extents_belt[0] > cutoff - 2 * self._span]
        return out

    def _draw_parcel(self, pid: int) -> Parcel:
        spec, rng = self.scenario.parcels, self._rng
        size_class = str(rng.choice(spec.sizes))
        colour = str(rng.choice(spec.colours))
        family = str(rng.choice(spec.orientations))
        flip = bool(rng.random() < 0.5)
        yaw = float(rng.uniform(*spec.yaw_deg))
        if spec.spacing == "attached":
            yaw = float(np.round(yaw / 90.0) * 90.0 + rng.uniform(-3, 3))
        rot = rot_z(yaw) @ base_rotation(family, flip)
        marked = MARKED_FACES[spec.marks] if rng.random() >= spec.unmarked_fraction else ()
        dims = SIZE_CLASSES_MM[size_class]
        jitter = rng.uniform(0.97, 1.03, 3)
        dx, dy, dz = (float(d * j) for d, j in zip(dims, jitter, strict=True))
        cartons, crng = self.scenario.cartons, self._carton_rng
        bulge, cable = 0.0, None
        if cartons.tilt_deg > 0:
            rot = tilt(float(crng.uniform(0.0, 180.0)), float(crng.uniform(0.0, cartons.tilt_deg))) @ rot
        if cartons.bulge_mm != (0.0, 0.0):
            bulge = float(crng.uniform(*cartons.bulge_mm))
        if cartons.cable_fraction > 0 and crng.random() < cartons.cable_fraction:
            cable = (float(crng.uniform(-40.0, 40.0)), float(crng.uniform(-40.0, 40.0)), float(crng.uniform(0, 180)))
        flaps = None
        if cartons.open_flaps > 0 and crng.random() < cartons.open_flaps:
            flaps = (float(crng.uniform(20.0, 90.0)), float(crng.uniform(20.0, 90.0)))
        return Parcel(pid, (dx, dy, dz), size_class, colour, family, yaw % 360.0, rot, 0.0, 0.0, tuple(marked),
                      bulge, cable, flaps_deg=flaps)

    def groups(self, n: int) -> list[list[Parcel]]:
        """The first `n` groups of the stream, each placed as at t = 0 (for judging passages)."""
        fresh = ParcelStream(self.scenario)
        return [fresh._add_group() for _ in range(n)]

    def _add_group(self) -> list[Parcel]:
        spec, rng = self.scenario.parcels, self._rng
        gaps = self.scenario.cartons.gap_mm
        gap = SPACING_MM[spec.spacing] if gaps is None else float(np.mean(gaps))  # rows: the mean, for the fit
        half_belt = self.scenario.belt.width_mm / 2 - 10.0
        group = [self._draw_parcel(self._next_id + i) for i in range(spec.count_in_view)]
        self._next_id += len(group)
        front = self._next_front_x
        row: list[Parcel] = []
        placed: list[Parcel] = []

        def close_row(front_x: float) -> float:
            """Place the parcels of `row` side by side across the belt, fronts aligned at front_x."""
            width = sum(p.half_extents_belt[1] * 2 for p in row) + gap * (len(row) - 1)
            jitter = min(spec.lateral_jitter_mm, max(0.0, half_belt - width / 2))
            y = width / 2 + float(rng.uniform(-jitter, jitter))
            for p in row:
                ey = p.half_extents_belt[1]
                placed.append(_moved(p, front_x - p.half_extents_belt[0], y - ey))
                y -= 2 * ey + self._gap(gap)
            return front_x - max(p.half_extents_belt[0] for p in row) * 2 - self._gap(gap)

        width_used = 0.0
        for p in group:
            w = p.half_extents_belt[1] * 2
            if row and width_used + gap + w > 2 * half_belt:
                front = close_row(front)
                row, width_used = [], 0.0
            row.append(p)
            width_used += (gap if len(row) > 1 else 0.0) + w
        front = close_row(front)
        if self.scenario.cartons.stacked_fraction > 0:
            placed = self._stacked(placed)
        self._parcels.extend(placed)
        self._next_front_x = front - (2 * self._span + 200.0)
        return placed

    def _stacked(self, ground: list[Parcel]) -> list[Parcel]:
        """The group with parcels put on some of its parcels (`cartons.stacked_fraction`), up to
        `cartons.stack_max` high: each a parcel drawn as any other, lying square on the one below
        (turned by 0 or 90 degrees, give or take 4) and wholly on its top, at least 5 mm in from
        its edges, placed at random there, the stack's top at most STACK_TOP_MM high (and at most
        0.55 of the top camera's height). A parcel that carries another lies level and flat (it
        loses its tilt, bulge, cable and open flaps); one that does not fit on the one below is not
        stacked."""
        cartons, crng = self.scenario.cartons, self._carton_rng
        out: list[Parcel] = []
        for below in ground:
            level = 1
            while level < cartons.stack_max and crng.random() < cartons.stacked_fraction:
                level_below = replace(below, rotation=rot_z(below.yaw_deg) @ base_rotation(below.family,
                                                                                           _flipped(below)),
                                      bulge_mm=0.0, cable=None, flaps_deg=None)
                upper = self._on_top_of(level_below, self._draw_parcel(self._next_id))
                if upper is None:
                    break
                self._next_id += 1
                out.append(level_below)
                below, level = upper, level + 1
            out.append(below)
        return out

    def _on_top_of(self, below: Parcel, upper: Parcel) -> Parcel | None:
        """`upper` lying square on `below`'s top (see _stacked), or None where it does not fit."""
        crng = self._carton_rng
        half_below = _footprint_half(below)
        reach = min(STACK_TOP_MM, 0.55 * self.scenario.cameras.top_height_mm)
        if below.top_mm + 2.0 * float(upper.half_extents_belt[2]) > reach:
            return None
        for turn in (0.0, 90.0):
            half = _footprint_half(upper)[::-1] if turn else _footprint_half(upper)
            slack = half_below - half - 5.0
            if (slack < 0).any():
                continue
            yaw = below.yaw_deg + turn + float(crng.uniform(-4.0, 4.0))
            along, across = (float(crng.uniform(-m, m)) for m in slack)
            c, s = np.cos(np.radians(below.yaw_deg)), np.sin(np.radians(below.yaw_deg))
            return replace(upper, rotation=rot_z(yaw) @ base_rotation(upper.family, _flipped(upper)),
                           yaw_deg=yaw % 360.0, x0_mm=below.x0_mm + c * along - s * across,
                           y_mm=below.y_mm + s * along + c * across, bulge_mm=0.0, base_mm=below.top_mm)
        return None

    def _gap(self, spacing_mm: float) -> float:
        """The gap to the next parcel of a group: the spacing's, or one drawn from `cartons.gap_mm`."""
        gaps = self.scenario.cartons.gap_mm
        return spacing_mm if gaps is None else float(self._carton_rng.uniform(*gaps))


def make_parcel(pid: int, size_class: str = "medium", family: str = "z-horizontal", flip: bool = False,
                yaw_deg: float = 0.0, x0_mm: float = 0.0, y_mm: float = 0.0, colour: str = "kraft",
                marks: str = "two") -> Parcel:
    """One parcel in a chosen pose (for tests and figures)."""
    rot = rot_z(yaw_deg) @ base_rotation(family, flip)
    return Parcel(pid, SIZE_CLASSES_MM[size_class], size_class, colour, family, yaw_deg % 360.0, rot, x0_mm, y_mm,
                  MARKED_FACES[marks])


def _flipped(p: Parcel) -> bool:
    """Whether the parcel was drawn upside down: the axis of its own that stands up points down."""
    up = p.rotation[2]
    return bool(up[int(np.argmax(np.abs(up)))] < 0)


def _footprint_half(p: Parcel) -> np.ndarray:
    """Half its length and width on the belt when it lies level and square (yaw 0), mm."""
    return (np.abs(base_rotation(p.family, False)) @ np.asarray(p.size_mm) / 2)[:2]


def _moved(p: Parcel, x0: float, y: float) -> Parcel:
    return replace(p, x0_mm=float(x0), y_mm=float(y))
