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
        assert isinstance(m["fps_per_camera"], float) and set(m["latency_ms"]) >= {"p50", "p99"}
        assert set(m["per_view"]) == {"top", "side"}
    assert isinstance(r["render_fps"], float) and set(r["render_ms"]) >= {"p50", "p99"}
    thesis = r["detectors"]["yolov3_416"]
    assert thesis["input_wh"] == [416, 416] and thesis["frames"] == 2  # one frame of each camera
    assert "YOLOv3-416" in capsys.readouterr().out
