"""The dashboard in a real browser: Debian's chromium, driven by Playwright, on `parcelorient run`
on the simulated conveyor, bound to all addresses with an access token. The page must show both
cameras' pictures as they change, with parcels drawn on them, fill both tables, take a region of
interest drawn with the mouse (applied by the camera, saved to the config file), and give the CSV
history as a download; a request without the token is refused. A screenshot is kept in
test-artifacts/ (or $PARCELORIENT_ARTIFACTS). And a dashboard fed by hand shows a stalled camera
in red."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import httpx
import pytest

from parcelorient.config import load_config
from parcelorient.sinks.csv import COLUMNS
from parcelorient.types import View

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (make system-deps installs it)")
ARTIFACTS = Path(os.environ.get("PARCELORIENT_ARTIFACTS", Path(__file__).resolve().parents[2] / "test-artifacts"))
TOKEN = "browser-test-token"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def line(tmp_path_factory):
    """`parcelorient run` on the simulator with its dashboard on all addresses; stopped with SIGINT."""
    d = tmp_path_factory.mktemp("line")
    config = d / "line.toml"
    config.write_text("# the line's own settings\n[queue]\nsize = 64\n")
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "parcelorient", "run", "--config", str(config), "--duration", "120", "--quiet",
         "--history", str(d / "history.csv"), "--parcels", str(d / "parcels.csv"), "--dashboard-host", "0.0.0.0",
         "--dashboard-port", str(port), "--dashboard-token", TOKEN],
        cwd=d, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    deadline = time.monotonic() + 60
    url = None
    while url is None and time.monotonic() < deadline and proc.poll() is None:
        url = next((x.split()[1] for x in list(lines) if x.startswith("dashboard: ")), None)
        time.sleep(0.1)
    assert url is not None, "".join(lines)
    yield SimpleNamespace(url=url, port=port, dir=d, config=config)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        yield browser
        browser.close()


@pytest.fixture(scope="module")
def page(line, browser):
    context = browser.new_context(viewport={"width": 1500, "height": 1100}, accept_downloads=True)
    page = context.new_page()
    page.goto(line.url)
    yield page
    context.close()


def shown_frame(page, view: str) -> int | None:
    value = page.get_attribute(f"#canvas-{view}", "data-frame")
    return None if value is None else int(value)


def test_both_camera_views_update_with_parcels_drawn(page):
    for view in ("top", "side"):
        page.wait_for_function(f"document.getElementById('canvas-{view}').dataset.frame !== undefined", timeout=30000)
        first = shown_frame(page, view)
        page.wait_for_function(f"Number(document.getElementById('canvas-{view}').dataset.frame) > {first}",
                               timeout=15000)
    page.wait_for_function("Number(document.getElementById('canvas-top').dataset.parcels) > 0", timeout=30000)
    assert page.text_content("#state") == "running"
    assert page.text_content("#source") == "sim (default)"


def test_decisions_fill_both_tables_and_the_cameras_are_fresh(page):
    page.wait_for_selector("#rows tbody tr", timeout=30000)
    page.wait_for_selector("#records tbody tr", timeout=60000)  # a parcel's record: once it has left the views
    record = page.text_content("#records tbody tr td")
    assert record.startswith("#") and int(record[1:]) >= 1
    for view in ("top", "side"):
        assert page.get_attribute(f"#health tr[data-camera={view}] td:last-child", "class") == "fresh"
    frames = int(page.text_content("#health tr[data-camera=top] td:nth-child(5)"))
    page.wait_for_function(f"Number(document.querySelector('#health tr[data-camera=top] td:nth-child(5)')"
                           f".textContent) > {frames}", timeout=15000)  # the frame count goes on


def test_a_region_drawn_on_the_top_view_is_applied_by_the_camera_and_saved(page, line):
    page.click("figure[data-view=top] button[data-roi=rect]")
    box = page.locator("#canvas-top").bounding_box()
    page.mouse.move(box["x"] + 0.1 * box["width"], box["y"] + 0.1 * box["height"])
    page.mouse.down()
    page.mouse.move(box["x"] + 0.9 * box["width"], box["y"] + 0.9 * box["height"], steps=8)
    page.mouse.up()
    # the roi the camera worker reports with its pictures, not the one the page sent
    page.wait_for_function("JSON.parse(document.getElementById('canvas-top').dataset.roi || '[]').length === 4",
                           timeout=15000)
    roi = load_config(line.config).cameras[View.TOP].roi
    assert len(roi) == 4
    assert abs(roi[0][0] - 128) < 3 and abs(roi[0][1] - 72) < 3
    assert abs(roi[2][0] - 1152) < 3 and abs(roi[2][1] - 648) < 3
    assert "[queue]" in line.config.read_text()  # the rest of the file is kept
    assert "saved to" in page.text_content("#help-top")
    before = shown_frame(page, "top")
    page.wait_for_function(f"Number(document.getElementById('canvas-top').dataset.frame) > {before}", timeout=15000)


def test_a_polygon_drawn_on_the_side_view_is_applied_and_saved(page, line):
    page.click("figure[data-view=side] button[data-roi=polygon]")
    box = page.locator("#canvas-side").bounding_box()
    corners = [(0.05, 0.2), (0.95, 0.2), (0.95, 0.95), (0.5, 0.99), (0.05, 0.95)]
    for fx, fy in corners:
        page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
    page.mouse.dblclick(box["x"] + corners[-1][0] * box["width"], box["y"] + corners[-1][1] * box["height"])
    page.wait_for_function("JSON.parse(document.getElementById('canvas-side').dataset.roi || '[]').length === 5",
                           timeout=15000)
    config = load_config(line.config)
    side, top = config.cameras[View.SIDE].roi, config.cameras[View.TOP].roi
    assert [(round(u / 1280, 2), round(v / 720, 2)) for u, v in side] == corners
    assert len(top) == 4  # the top camera's region is still there


def test_the_history_downloads_as_csv(page):
    with page.expect_download() as info:
        page.click("#download-history")
    path = info.value.path()
    rows = Path(path).read_text(encoding="utf-8").splitlines()
    assert rows[0] == ",".join(COLUMNS) and len(rows) > 1
    assert info.value.suggested_filename == "history.csv"


def test_a_request_without_the_token_is_refused_off_loopback(line):
    base = f"http://127.0.0.1:{line.port}"
    assert httpx.get(f"{base}/api/state").status_code == 401
    assert httpx.get(f"{base}/").status_code == 401
    assert httpx.get(f"{base}/api/state", params={"token": TOKEN}).status_code == 200
    assert httpx.post(f"{base}/api/roi/top", json={"points": []}).status_code == 401


def test_a_screenshot_is_kept(page):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / "dashboard.png"
    page.screenshot(path=str(path), full_page=True)
    assert path.stat().st_size > 20000


def test_a_stalled_camera_shows_red(browser, tmp_path):
    """A dashboard fed by hand: the side camera's last frame came 3 s ago, the top camera's just now."""
    from parcelorient.config import Config
    from parcelorient.dashboard.access import Access
    from parcelorient.dashboard.live import LiveState
    from parcelorient.dashboard.server import DashboardServer
    from parcelorient.messages import CameraHealth, Status
    from parcelorient.types import View

    live = LiveState(Config(config_path=tmp_path / "line.toml"))
    live.on_status(Status({View.TOP: CameraHealth(frames=90, fps=30.0, frame_age_s=0.03),
                           View.SIDE: CameraHealth(frames=40, fps=0.0, frame_age_s=3.0)}), queue_depth=0)
    server = DashboardServer(live, "127.0.0.1", 0, Access.for_server("127.0.0.1"), tmp_path / "h.csv",
                             tmp_path / "p.csv")
    server.start()
    page = browser.new_page()
    try:
        page.goto(server.url)
        page.wait_for_selector("#health tr[data-camera=side] td.stalled", timeout=15000)
        assert page.get_attribute("#health tr[data-camera=top] td:last-child", "class") == "fresh"
        assert page.text_content("#health tr[data-camera=side] td:last-child") == "3.0 s ago"
    finally:
        page.close()
        server.stop()
