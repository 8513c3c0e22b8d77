"""The belt detector's settings (the `[detect]` config section) and the constants its steps share."""

from __future__ import annotations

from dataclasses import dataclass

from parcelorient.config_keys import key, not_a_key
from parcelorient.types import Face

LOW_BAND_MM = 12.0  # above belt noise: parcels are grown down to this height
PLATEAU_MM = 18.0  # a parcel's top face: within this of its highest points (depth noise is a few mm) ...
PLATEAU_NOISE = 4.0  # ... or this many times the depth's measured noise, where that is more (plateau_mm)


def plateau_mm(noise_mm: float) -> float:
    """How far below a top's highest points its face reaches, for depth of RMS noise `noise_mm`."""
    return max(PLATEAU_MM, PLATEAU_NOISE * noise_mm)


@dataclass(frozen=True, slots=True)
class BeltDetectorSettings:
    """cell_mm: the segmentation grid's spacing on the belt; each camera's subsampling follows
    from its focal length and its distance to the belt's centreline (parcelorient.detect.belt.grid).
    scale: a fixed subsampling instead (1 = full resolution; 0: from cell_mm).
    min_height_mm / max_height_mm: what counts as standing on the belt.
    belt_width_mm: parcels lie within |y| <= belt_width_mm / 2.
    jump_mm: depth step between neighbouring grid pixels that separates two surfaces.
    min_area_px: smallest parcel, in full-resolution pixels.
    min_face_mm: the shortest side of a parcel's top face; touching parcels of one height are told
    apart by the shape of their top level into faces at least this wide (0: never).
    face: which face to outline (types.Face: horizontal, vertical, or any: the one most facing the camera).
    colour_threshold: without depth, distance from the belt's colour (in robust standard deviations).
    """

    cell_mm: float = key(5.5, "the segmentation grid's spacing on the belt, mm: each camera's subsampling "
                         "follows from its focal length and distance",
                         details="so a 640x480 camera at 1.7 m and a 1280x720 camera at 1.2 m both work with the "
                                 "defaults (every 2nd and every 4th pixel)")
    scale: int = key(0, "a fixed subsampling of the segmentation grid instead, 1 (full resolution) to 8; "
                        "0: from cell_mm")
    min_height_mm: float = key(50.0, "lowest that stands on the belt, mm: lower things are belt (paper, stickers)")
    max_height_mm: float = key(1000.0, "highest that counts as standing on the belt, mm")
    belt_width_mm: float = key(700.0, "the belt's width, mm: parcels lie within it")
    jump_mm: float = key(30.0, "depth step that separates two touching surfaces, mm")
    min_area_px: int = key(1500, "smallest parcel, full-resolution pixels")
    min_face_mm: float = key(80.0, "shortest side of a parcel's top face, mm: touching parcels are split by shape "
                             "into faces this wide (0: never)",
                             details="so touching parcels of one height (no depth step between them) are told apart")
    face: Face = not_a_key("set per camera: cameras.<view>.face", Face.HORIZONTAL)
    colour_threshold: float = key(4.0, "without depth: distance from the belt colour, robust standard deviations")

    def __post_init__(self) -> None:
        if not 0 <= self.scale <= 8 or isinstance(self.scale, bool):
            raise ValueError(f"detect.scale = {self.scale} must be 1 to 8, or 0 to follow detect.cell_mm")
        if not 1.0 <= self.cell_mm <= 50.0:
            raise ValueError(f"detect.cell_mm = {self.cell_mm} must be 1 to 50 mm")
        if not 0 < self.min_height_mm < self.max_height_mm:
            raise ValueError("detect.min_height_mm must be > 0 and below detect.max_height_mm")
        if self.belt_width_mm <= 0 or self.jump_mm <= 0 or self.min_area_px <= 0:
            raise ValueError("detect.belt_width_mm, jump_mm and min_area_px must be positive")
        if self.min_face_mm < 0:
            raise ValueError(f"detect.min_face_mm = {self.min_face_mm} must be >= 0 (0: never split by shape)")
        if not isinstance(self.face, Face):
            raise ValueError(f"face = {self.face!r} must be one of {', '.join(f.value for f in Face)}")
