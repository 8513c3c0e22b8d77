"""The dashboard's state and web server, without a browser: pictures shown with their own frame's
parcels, rows and records, regions of interest checked, saved and passed on, and who may do what."""

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

import parcelorient.dashboard.live as live_mod
from parcelorient.config import Config, load_config
from parcelorient.dashboard.access import Access
from parcelorient.messages import Decided, Picture, Tracked
from parcelorient.sinks.dashboard import PicturePublisher
from parcelorient.dashboard.live import LiveState
from parcelorient.dashboard.server import create_app
from parcelorient.sinks.csv import COLUMNS
from parcelorient.types import (AngleType, ArrowDirection, ArrowPosition, Decision, Frame, OrientationType,
                                ParcelRecord, UpDirection, View)

SIZE = (1280, 720)
PARCEL = {"id": 7, "box": [100, 100, 300, 260], "outline": [[110, 110], [290, 110], [290, 250], [110, 250]],
          "confidence": 0.9, "angle": 12.5, "angle_type": "None", "arrow": None}


def picture(index: int, view: View = View.TOP, roi=()) -> Picture:
    ok, jpeg = cv2.imencode(".jpg", np.full((360, 640, 3), 90, np.uint8))
    return Picture(view, index, index / 30.0, jpeg.tobytes(), SIZE, roi)


def record(pid: int, kind: OrientationType) -> ParcelRecord:
    return ParcelRecord(pid, 1.0, 2.0, 20, 15, 12.5, 0.4, AngleType.NONE, ArrowPosition.TOP, ArrowDirection.UP, kind,
                        UpDirection.UP, True, (400.0, 300.0, 250.0), 0.9, 0.8, 0.95)


@pytest.fixture
def live(tmp_path):
    return LiveState(Config(config_path=tmp_path / "line.toml"), line="line 3")


def test_a_picture_is_shown_with_the_parcels_of_its_own_frame(live):
    live.on_picture(picture(5))
    assert live.snapshot()["views"]["top"]["frame_index"] is None  # its parcels have not come yet
    live.on_tracked(Tracked(View.TOP, 4, 4 / 30.0, ({**PARCEL, "id": 6},)))  # an earlier frame's: not these
    assert live.snapshot()["views"]["top"]["frame_index"] is None
    live.on_tracked(Tracked(View.TOP, 5, 5 / 30.0, (PARCEL,)))
    top = live.snapshot()["views"]["top"]
    assert (top["frame_index"], top["size"], [p["id"] for p in top["parcels"]]) == (5, list(SIZE), [7])
    assert live.picture(View.TOP, 5).frame_index == 5 and live.picture(View.SIDE, None) is None


def test_a_picture_whose_parcels_never_come_is_shown_without_them(live, monkeypatch):
    monkeypatch.setattr(live_mod, "PAIR_WAIT_S", 0.0)
    live.on_picture(picture(9, View.SIDE))
    live.on_tracked(Tracked(View.SIDE, 3, 0.1, (PARCEL,)))  # any message lets it go
    side = live.snapshot()["views"]["side"]
    assert side["frame_index"] == 9 and side["parcels"] == []
    live.on_tracked(Tracked(View.SIDE, 9, 0.3, (PARCEL,)))  # late: drawn on the picture shown
    assert [p["id"] for p in live.snapshot()["views"]["side"]["parcels"]] == [7]


def test_rows_records_and_counts(live):
    d = Decision(7, 12.5, ArrowPosition.TOP, ArrowDirection.UP, OrientationType.VERTICAL_UP, 0.9, None, 1,
                 AngleType.NONE, 1.0)
    live.on_decided(Decided((d, d), (record(7, OrientationType.VERTICAL_UP),)))
    live.on_decided(Decided((), (record(8, OrientationType.VERTICAL_UP), record(9, OrientationType.NONE))))
    s = live.snapshot()
    assert len(s["rows"]) == 2 and set(s["rows"][0]) == set(COLUMNS) and s["rows"][0]["box_number"] == "7"
    assert [r["parcel_id"] for r in s["records"]] == ["7", "8", "9"]
    assert s["health"]["types"] == {"Vertical-Up": 2, "None": 1}
    assert s["health"]["parcels_per_min"] == 3  # records in the last minute
    assert s["header"]["line"] == "line 3" and s["header"]["source"] == "sim (default)"


def test_a_region_of_interest_is_checked_saved_and_passed_on(live, tmp_path):
    live.on_picture(picture(1, roi=()))
    live.on_tracked(Tracked(View.TOP, 1, 0.0, ()))
    answer = live.set_roi(View.TOP, [[100, 80], [1200, 80], [1200, 700], [100, 700]])
    assert answer["saved_to"] == str(tmp_path / "line.toml")
    assert load_config(tmp_path / "line.toml").cameras[View.TOP].roi == ((100, 80), (1200, 80), (1200, 700), (100, 700))
    change = live.roi_changes.popleft()
    assert change.view is View.TOP and len(change.roi_uv) == 4
    for bad in ([[1, 1], [2, 2]], [[0, 0], [1300, 0], [1300, 700]], [[0, 0], [50, 0], [0, 50]], "x",
                [[0, "a"], [1, 1], [2, 2]]):
        with pytest.raises(ValueError):
            live.set_roi(View.TOP, bad)
    assert not live.roi_changes  # nothing bad was passed on
    live.set_roi(View.TOP, [])  # cleared
    assert load_config(tmp_path / "line.toml").cameras[View.TOP].roi == ()


def test_pictures_are_offered_at_the_rate_asked_for_and_scaled_to_the_width():
    import queue

    q = queue.Queue()
    publisher = PicturePublisher(q, per_s=5.0, width=320)
    frame = Frame(View.TOP, 0, 0.0, np.zeros((720, 1280, 3), np.uint8))
    sent = [publisher.offer(frame, (), now=k / 30.0) for k in range(30)]  # one second of a 30 fps camera
    assert sum(sent) == 5
    p = q.get_nowait()
    assert p.size == (1280, 720)
    assert cv2.imdecode(np.frombuffer(p.jpeg, np.uint8), cv2.IMREAD_COLOR).shape == (180, 320, 3)


def client(live, tmp_path, loopback: bool = True):
    history, parcels = tmp_path / "history.csv", tmp_path / "parcels.csv"
    history.write_text(",".join(COLUMNS) + "\n7,12.5\n")
    app = create_app(live, Access("token-1234", loopback=loopback), history, parcels)
    return TestClient(app, base_url="http://127.0.0.1:8000")


def test_the_server_serves_state_pictures_and_the_csv(live, tmp_path):
    c = client(live, tmp_path)
    assert c.get("/").status_code == 200 and "parcelorient" in c.get("/").text
    assert c.get("/static/app.js").status_code == 200
    assert c.get("/api/frame/top").status_code == 404  # no picture yet
    assert c.get("/api/frame/front").status_code == 404
    live.on_picture(picture(3))
    live.on_tracked(Tracked(View.TOP, 3, 0.1, (PARCEL,)))
    r = c.get("/api/frame/top", params={"i": 3})
    assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg" and r.headers["x-frame-index"] == "3"
    assert c.get("/api/state").json()["views"]["top"]["parcels"][0]["id"] == 7
    r = c.get("/api/history.csv")
    assert r.status_code == 200 and r.text.splitlines()[0] == ",".join(COLUMNS)
    assert 'filename="history.csv"' in r.headers["content-disposition"]
    assert c.get("/api/parcels.csv").status_code == 404  # not written yet
    with c.websocket_connect("ws://127.0.0.1:8000/ws") as ws:
        assert ws.receive_json()["views"]["top"]["frame_index"] == 3


def test_changing_the_region_needs_the_token_even_on_loopback(live, tmp_path):
    c = client(live, tmp_path)
    live.on_picture(picture(1))
    live.on_tracked(Tracked(View.TOP, 1, 0.0, ()))
    points = {"points": [[100, 80], [1200, 80], [1200, 700], [100, 700]]}
    assert c.post("/api/roi/top", json=points).status_code == 401
    assert c.post("/api/roi/top", json=points, headers={"Origin": "http://evil.example"},
                  params={"token": "token-1234"}).status_code == 403
    assert c.post("/api/roi/top", json={"points": [[1, 1]]}, params={"token": "token-1234"}).status_code == 422
    r = c.post("/api/roi/top", json=points, headers={"Authorization": "Bearer token-1234"})
    assert r.status_code == 200 and r.json()["roi"][1] == [1200.0, 80.0]
    assert len(live.roi_changes) == 1


def test_off_loopback_every_request_needs_the_token(live, tmp_path):
    c = client(live, tmp_path, loopback=False)
    for path in ("/", "/api/state", "/api/history.csv", "/static/app.js"):
        assert c.get(path).status_code == 401, path
        assert c.get(path, params={"token": "token-1234"}).status_code == 200, path
        c.cookies.clear()  # the token's cookie, set by the request that gave it
    with pytest.raises(WebSocketDisconnect):
        with c.websocket_connect("ws://127.0.0.1:8000/ws") as ws:
            ws.receive_json()
    with pytest.raises(WebSocketDisconnect):  # a page elsewhere, even with the token
        with c.websocket_connect("ws://127.0.0.1:8000/ws?token=token-1234",
                                 headers={"Origin": "http://evil.example"}) as ws:
            ws.receive_json()
    with c.websocket_connect("ws://127.0.0.1:8000/ws?token=token-1234") as ws:
        assert "header" in ws.receive_json()
    assert c.get("/api/state", params={"token": "token-1234"}, headers={"Host": "evil.example"}).status_code == 400


def test_the_token_given_once_is_kept_in_a_strict_cookie(live, tmp_path):
    c = client(live, tmp_path, loopback=False)
    r = c.get("/", params={"token": "token-1234"})
    assert r.status_code == 200
    cookie = r.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=strict" in cookie
    assert c.get("/static/app.js").status_code == 200  # the cookie carries it
    c.cookies.clear()
    assert c.get("/static/app.js").status_code == 401


def test_the_run_prints_the_dashboard_address_and_runs_on_when_its_port_is_taken(tmp_path, capsys):
    import socket

    from parcelorient.cli import main

    history, parcels = str(tmp_path / "h.csv"), str(tmp_path / "p.csv")
    assert main(["run", "--duration", "0.5", "--no-realtime", "--quiet", "--history", history, "--parcels", parcels,
                 "--dashboard-port", "0"]) == 0
    assert "dashboard: http://127.0.0.1:" in capsys.readouterr().err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["run", "--duration", "0.5", "--no-realtime", "--quiet", "--history", history, "--parcels", parcels,
                     "--dashboard-port", str(port)]) == 0
    err = capsys.readouterr().err
    assert "running without the dashboard" in err and f"{port}" in err and "rows written" in err
