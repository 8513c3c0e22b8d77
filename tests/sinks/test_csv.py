import csv

import pytest

from parcelorient.line import Step
from parcelorient.sinks.csv import COLUMNS, HistoryCsv, HistoryError, decision_row
from parcelorient.types import AngleType, ArrowDirection, ArrowPosition, Decision, OrientationType

HEADER = ("box_number,rotate_angle,arrow_position,arrow_direction,orientation_type,box_detect_confidence_top_cam,"
          "box_detect_confidence_side_cam,total_boxes,angle_type,data_write_time")


def decision(n=1, angle=81.0):
    return Decision(n, angle, ArrowPosition.TOP, ArrowDirection.RIGHT, OrientationType.VERTICAL_RIGHT, 0.9312, 0.9891,
                    1, AngleType.ACUTE, 0.0)


def rows(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


def test_header_is_exactly_the_thesis_columns(tmp_path):
    h = HistoryCsv(tmp_path / "h.csv")
    h.close()
    assert (tmp_path / "h.csv").read_text().splitlines() == [HEADER]
    assert ",".join(COLUMNS) == HEADER


def test_rows_are_flushed_as_written_and_formatted_like_the_thesis(tmp_path):
    h = HistoryCsv(tmp_path / "h.csv")
    h.write(Step(decisions=(decision(),)))
    r = rows(tmp_path / "h.csv")  # read while still open: the row is already on disk
    assert r[1][:9] == ["1", "81.0", "Top", "Right", "Vertical-Right", "93.12%", "98.91%", "1", "Acute"]
    assert r[1][9].count(":") == 2 and "T" in r[1][9]
    h.close()


def test_appends_to_an_existing_history(tmp_path):
    p = tmp_path / "h.csv"
    h = HistoryCsv(p)
    h.write(Step(decisions=(decision(1),)))
    h.close()
    h = HistoryCsv(p)
    h.write(Step(decisions=(decision(2), decision(3))))
    h.close()
    r = rows(p)
    assert r[0] == list(COLUMNS) and [x[0] for x in r[1:]] == ["1", "2", "3"]


def test_missing_values_are_empty_and_none_is_spelt_out():
    d = Decision(4, None, ArrowPosition.NONE, ArrowDirection.NONE, OrientationType.NONE, None, 0.5, 2, AngleType.NONE,
                 0.0)
    assert decision_row(d)[:9] == ["4", "", "None", "None", "None", "", "50.00%", "2", "None"]


@pytest.mark.parametrize("content", ["name,age\nbob,3\n", "box_number,rotate_angle\n",
                                     HEADER + "\n1,81.0,Top,Right,Vertical-R"])
def test_a_foreign_or_torn_file_is_refused_and_left_alone(tmp_path, content):
    p = tmp_path / "h.csv"
    p.write_text(content)
    with pytest.raises(HistoryError):
        HistoryCsv(p)
    assert p.read_text() == content


def test_an_unwritable_place_is_a_clear_error(tmp_path):
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(HistoryError, match="--history"):
        HistoryCsv(tmp_path / "dir.csv")


def test_parcels_csv_has_one_documented_row_per_record_and_refuses_a_history(tmp_path):
    from parcelorient.sinks.csv import PARCEL_COLUMNS, ParcelsCsv
    from parcelorient.types import ParcelRecord, UpDirection

    record = ParcelRecord(3, 1.0, 2.5, 40, 38, 81.04, 0.31, AngleType.ACUTE, ArrowPosition.SIDE, ArrowDirection.UP,
                          OrientationType.Z_HORIZONTAL_UP, UpDirection.UP, True, (401.2, 299.6, 250.4), 0.91, 0.88, 0.7,
                          "", "left the views", resting_on_mm=248.6)
    out = ParcelsCsv(tmp_path / "p.csv")
    out.write(Step(records=(record,)))
    out.close()
    header, row = rows(tmp_path / "p.csv")
    assert tuple(header) == PARCEL_COLUMNS
    got = dict(zip(header, row, strict=True))
    assert (got["parcel_id"], got["rotate_angle"], got["orientation_type"], got["up"], got["upright"]) == \
        ("3", "81.0", "Z-Horizontal-Up", "up", "true")
    assert (got["length_mm"], got["width_mm"], got["height_mm"], got["resting_on_mm"]) == ("401", "300", "250", "249")
    HistoryCsv(tmp_path / "h.csv").close()
    with pytest.raises(HistoryError, match="not a parcelorient parcels file"):
        ParcelsCsv(tmp_path / "h.csv")
