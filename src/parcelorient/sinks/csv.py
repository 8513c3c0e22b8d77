"""The CSV files: the history of thesis Table 4.3 / Figure 4.9 (one row per parcel per merged pair
of frames, box_number = the parcel's id) and parcels.csv (one row per parcel, when it has left).

Exactly these columns, in this order. A file is created with its header when missing (or
empty) and appended to otherwise; every row is flushed as it is written, so a crash or a power cut
loses at most the row being written. A file whose header differs is refused, never overwritten.

Formats: rotate_angle in degrees with one decimal ("81.0"); arrow_position Top/Side/None;
arrow_direction Left/Right/Up/Down/None; orientation_type e.g. "Vertical-Right" or "None";
confidences as percentages with two decimals ("93.12%"), empty when that camera did not see the
box; angle_type Acute/Right/Obtuse/Straight/None; data_write_time local ISO 8601 date and time
with microseconds. A value that could not be measured is left empty.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import os
from pathlib import Path

from parcelorient.line.line import Step
from parcelorient.types import Decision, ParcelRecord

COLUMNS = ("box_number", "rotate_angle", "arrow_position", "arrow_direction", "orientation_type",
           "box_detect_confidence_top_cam", "box_detect_confidence_side_cam", "total_boxes", "angle_type",
           "data_write_time")


# parcels.csv: times are the source's clock (seconds); sizes mm; confidences 0-1; empty = unknown
PARCEL_COLUMNS = ("parcel_id", "first_seen_s", "last_seen_s", "sightings_top", "sightings_side", "rotate_angle",
                  "angle_spread", "angle_type", "arrow_position", "arrow_direction", "orientation_type", "up",
                  "upright", "length_mm", "width_mm", "height_mm", "resting_on_mm", "confidence_top", "confidence_side",
                  "arrow_confidence", "arrow_views", "arrow_agreed", "unknown_reason", "ended", "data_write_time")


class HistoryError(RuntimeError):
    """A CSV file cannot be used; the message says what to do."""


def _pct(x: float | None) -> str:
    return "" if x is None else f"{x * 100:.2f}%"


def decision_row(d: Decision, now: dt.datetime | None = None) -> list[str]:
    stamp = d.write_time or (now or dt.datetime.now()).isoformat(timespec="microseconds")
    return [str(d.box_number), "" if d.rotate_angle_deg is None else f"{d.rotate_angle_deg:.1f}",
            d.arrow_position.value, d.arrow_direction.value, d.orientation_type.value,
            _pct(d.confidence_top), _pct(d.confidence_side), str(d.total_boxes), d.angle_type.value, stamp]


def _num(x: float | None, digits: int) -> str:
    return "" if x is None else f"{x:.{digits}f}"


def record_row(r: ParcelRecord, now: dt.datetime | None = None) -> list[str]:
    size = r.size_mm or (None, None, None)
    return [str(r.parcel_id), f"{r.first_seen_s:.3f}", f"{r.last_seen_s:.3f}", str(r.sightings_top),
            str(r.sightings_side), _num(r.rotate_angle_deg, 1), _num(r.angle_spread_deg, 1), r.angle_type.value,
            r.arrow_position.value, r.arrow_direction.value, r.orientation_type.value, r.up.value,
            "" if r.upright is None else str(r.upright).lower(), *(_num(v, 0) for v in size),
            _num(r.resting_on_mm, 0), _num(r.confidence_top, 3), _num(r.confidence_side, 3),
            _num(r.arrow_confidence, 3), "" if r.arrow_views is None else str(r.arrow_views),
            "" if r.arrow_agreed is None else str(r.arrow_agreed), r.unknown_reason,
            r.ended, (now or dt.datetime.now()).isoformat(timespec="microseconds")]


class CsvFile:
    """A CSV file of ours, created with its header or appended to (see module docstring);
    `columns` its header, `option` the command-line option that names it."""

    columns: tuple[str, ...] = ()
    option = ""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.rows = 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fresh = not self.path.exists() or self.path.stat().st_size == 0
            if not fresh:
                self._check_header()
            self._file = open(self.path, "a", newline="", encoding="utf-8")
        except OSError as e:
            raise HistoryError(f"cannot open {self.path}: {e.strerror or e}; "
                               f"choose another with {self.option}") from None
        self._writer = csv.writer(self._file)
        if fresh:
            self._writer.writerow(self.columns)
            self._flush()

    def _check_header(self) -> None:
        with open(self.path, "rb") as f:
            first = f.readline().decode("utf-8", errors="replace")
            f.seek(-1, os.SEEK_END)
            last = f.read(1)
        header = next(csv.reader(io.StringIO(first)), [])
        if tuple(header) != self.columns:
            raise HistoryError(f"{self.path} is not a parcelorient {self.option[2:]} file (its header is "
                               f"{','.join(header)[:80]!r}); move it away or choose another file with {self.option}")
        if last not in (b"\n", b"\r"):
            raise HistoryError(f"{self.path} ends in the middle of a row; repair or move it before appending")

    def _flush(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if not self._file.closed:
            self._flush()
            self._file.close()


class HistoryCsv(CsvFile):
    """The history sink: each step's decisions, one row each, flushed as written."""

    columns = COLUMNS
    option = "--history"

    def write(self, step: Step) -> None:
        if not step.decisions:
            return
        now = dt.datetime.now()
        for d in step.decisions:
            self._writer.writerow(decision_row(d, now))
        self.rows += len(step.decisions)
        self._file.flush()


class ParcelsCsv(CsvFile):
    """The parcels sink: each step's records, fsync'd per record, since a record is what a sorter
    acts on and there are few of them."""

    columns = PARCEL_COLUMNS
    option = "--parcels"

    def write(self, step: Step) -> None:
        for record in step.records:
            self._writer.writerow(record_row(record))
            self.rows += 1
            self._flush()
