"""`parcelorient bench`: the JSON it writes carries every figure the docs quote (values are not
asserted: speed is never tested)."""

import json

from parcelorient.cli import main


def test_bench_writes_its_schema(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--frames", "2", "--model-frames", "1", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    for method in ("default", "thesis"):
        m = r["methods"][method]
        assert set(m).issuperset({"fps_per_camera", "latency_ms", "per_view"})  # keys only: speed is not tested
        assert set(m["latency_ms"]).issuperset({"p50", "p99"})
        assert set(m["per_view"]) == {"top", "side"}
    assert {"render_ms", "frames", "machine"} <= set(r) and {"p50", "p99"} <= set(r["render_ms"])
    thesis = r["detectors"]["yolov3_416"]
    assert thesis["input_wh"] == [416, 416] and thesis["frames"] == 2  # one frame of each camera
    t = r["tracking"]  # the Line replays one passage of both cameras
    assert t["scenario"] == "tracking/parcels_10" and t["camera_frames"] > 0 and t["parcels_per_frame_max"] >= 5
    assert {"p50", "p99", "mean"} <= set(t["ms_per_frame"]) and t["ms_by_load"]
    g = r["load"]  # the camera stage with one parcel in view and with a crowd: both were seen
    assert g["frames"]["one"] > 0 and g["frames"]["crowd"] > 0 and g["ratio"] > 0
    lens = r["lens"]  # the bench scenario has no lens: realistic/base's D455-like one is timed
    assert len(lens["distortion"]) == 5 and lens["distortion"][0] < 0 and {"p50", "p99"} <= set(lens["ms_per_frame"])
    out_text = capsys.readouterr().out
    assert "YOLOv3-416" in out_text and "line: pairing, tracking, decision, fusion" in out_text
