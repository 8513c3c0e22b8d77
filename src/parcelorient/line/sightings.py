"""What tracking hands out: every sighting of a parcel, and the parcel once it has left the views."""

from __future__ import annotations

from dataclasses import dataclass

from parcelorient.types import ParcelObservation, Point3, View


@dataclass(frozen=True, slots=True)
class Sighting:
    """One observation of a tracked parcel. `usable`: it shows that parcel alone and whole enough
    to measure (not cut by the image edge, not merged with a touching parcel). `coverage`: the
    share of the parcel's extent along the belt times its height that the view spans, worked out
    when the track is handed out, against the box a whole top face placed (None where none ever
    did): a parcel mostly hidden behind another is seen in part even where no image edge cuts it,
    and so is one the side camera saw before the top camera placed it."""

    view: View
    frame_index: int
    timestamp_s: float
    observation: ParcelObservation
    usable: bool
    coverage: float | None = None


@dataclass(frozen=True, slots=True)
class FinishedTrack:
    """A parcel that has left the views, with everything the cameras saw of it.
    `cameras_mm`: each camera's centre in the belt frame (where the fusion needs to know which way
    the side camera looks)."""

    parcel_id: int
    sightings: tuple[Sighting, ...]
    cameras_mm: dict[View, Point3]
    reason: str  # "left the views" or "lost"

    @property
    def first_seen_s(self) -> float:
        return min(s.timestamp_s for s in self.sightings)

    @property
    def last_seen_s(self) -> float:
        return max(s.timestamp_s for s in self.sightings)
