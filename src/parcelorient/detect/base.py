"""The detector interface: one frame in, the parcels found in it out."""

from __future__ import annotations

from typing import Protocol

from parcelorient.types import Detection, Frame


class Detector(Protocol):
    def detect(self, frame: Frame) -> list[Detection]:
        """Every parcel found in the frame (inside the detector's region of interest)."""
        ...
