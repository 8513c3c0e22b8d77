"""Training data: simulator frames with YOLO labels, and other label formats converted to YOLO's."""

from dataclasses import dataclass
from pathlib import Path

FORMATS = ("yolo", "yolo-obb")  # the label formats of `dataset export` (see datasets/export.py)


@dataclass(frozen=True, slots=True)
class DatasetSummary:
    """What was written: images and labelled parcels per split, and what could not be used."""

    images: dict[str, int]
    labels: dict[str, int]
    out: Path
    skipped: int = 0  # images not found, or shapes that are not polygons


class DatasetError(ValueError):
    """A dataset cannot be written or read as asked; the message says why."""
