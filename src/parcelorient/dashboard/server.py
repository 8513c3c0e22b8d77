"""The dashboard's web server: FastAPI on uvicorn, in a thread of the main process.

    GET  /                      the page (static/index.html, app.js, style.css)
    GET  /api/state             everything the page shows (LiveState.snapshot), JSON
    WS   /ws                    the same, pushed UPDATE_S apart
    GET  /api/frame/{view}      the camera's picture as JPEG (?i=frame index: that one, if still kept)
    GET  /api/history.csv       the history file, and /api/parcels.csv the parcel records, as downloads
    POST /api/roi/{view}        {"points": [[u, v], ...]} sets that camera's region of interest ([] clears it)

Every request passes parcelorient.dashboard.access first. The page asks for a camera's next
picture only when it has drawn the last one, so a slow browser gets fewer pictures, and the
server only ever reads LiveState: nothing here waits on the pipeline.
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from importlib import resources
from pathlib import Path

import uvicorn
from fastapi import APIRouter, FastAPI, Request, WebSocket
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.middleware.base import BaseHTTPMiddleware
from starlette.websockets import WebSocketDisconnect

from parcelorient.dashboard.access import COOKIE, Access
from parcelorient.dashboard.live import LiveState
from parcelorient.types import View

UPDATE_S = 0.25


def create_app(live: LiveState, access: Access, history: Path | None, parcels: Path | None) -> FastAPI:
    """The app: every request through the access guard, then the page, the reads, the changes
    and the live socket (module docstring)."""
    app = FastAPI(title="parcelorient dashboard", docs_url=None, redoc_url=None, openapi_url=None)
    static = resources.files("parcelorient.dashboard") / "static"
    app.add_middleware(_guard(access))

    @app.get("/")
    def page():
        return FileResponse(str(static / "index.html"), headers={"Cache-Control": "no-store"})

    app.mount("/static", StaticFiles(directory=str(static)), name="static")
    for router in (_reads(live, history, parcels), _changes(live), _socket(live, access)):
        app.include_router(router)
    return app


def _guard(access: Access) -> type[BaseHTTPMiddleware]:
    """The middleware that refuses what parcelorient.dashboard.access refuses, and sets the cookie
    and the safety headers."""

    class Guard(BaseHTTPMiddleware):
        async def dispatch(self, request: Request, call_next):
            given = request.query_params.get("token")
            refused = access.refusal(request.headers, given, changes=request.method not in ("GET", "HEAD"),
                                     cookie_token=request.cookies.get(COOKIE))
            if refused is not None:
                return JSONResponse({"error": refused[1]}, status_code=refused[0])
            response = await call_next(request)
            if given and access.token_ok(None, given):  # the page's own requests carry it from here on
                response.set_cookie(COOKIE, access.token, httponly=True, samesite="strict")
            response.headers["X-Content-Type-Options"] = "nosniff"
            response.headers["X-Frame-Options"] = "DENY"
            response.headers["Referrer-Policy"] = "no-referrer"
            return response

    return Guard


def _view_of(name: str) -> View | None:
    try:
        return View(name)
    except ValueError:
        return None


def _reads(live: LiveState, history: Path | None, parcels: Path | None) -> APIRouter:
    """The state, the cameras' pictures and the CSV files."""
    router = APIRouter()

    @router.get("/api/state")
    def state(rows: int = 100, records: int = 100):
        return live.snapshot(min(max(rows, 0), 300), min(max(records, 0), 300))

    @router.get("/api/frame/{name}")
    def frame(name: str, i: int | None = None):
        view = _view_of(name)
        picture = None if view is None else live.picture(view, i)
        if picture is None:
            return JSONResponse({"error": f"no picture from camera {name!r} yet"}, status_code=404)
        return Response(picture.jpeg, media_type="image/jpeg",
                        headers={"Cache-Control": "no-store", "X-Frame-Index": str(picture.frame_index)})

    def download(path: Path | None, what: str):
        if path is None:
            return JSONResponse({"error": f"this run writes no {what} file"}, status_code=404)
        if not path.exists():
            return JSONResponse({"error": f"{path} does not exist yet"}, status_code=404)
        # a snapshot of the file as it is now: it is appended to while the line runs
        return Response(path.read_bytes(), media_type="text/csv",
                        headers={"Content-Disposition": f'attachment; filename="{path.name}"',
                                 "Cache-Control": "no-store"})

    @router.get("/api/history.csv")
    def history_csv():
        return download(history, "history")

    @router.get("/api/parcels.csv")
    def parcels_csv():
        return download(parcels, "parcels")

    return router


def _changes(live: LiveState) -> APIRouter:
    """A camera's region of interest, drawn on the page."""
    router = APIRouter()

    @router.post("/api/roi/{name}")
    async def roi(name: str, request: Request):
        view = _view_of(name)
        if view is None:
            return JSONResponse({"error": f"no camera {name!r}: top or side"}, status_code=404)
        try:
            body = await request.json()
        except ValueError:
            return JSONResponse({"error": 'send JSON: {"points": [[u, v], ...]}'}, status_code=400)
        try:
            return live.set_roi(view, body.get("points") if isinstance(body, dict) else None)
        except ValueError as e:
            return JSONResponse({"error": str(e)}, status_code=422)

    return router


def _socket(live: LiveState, access: Access) -> APIRouter:
    """The state pushed to the page UPDATE_S apart (a WebSocket, guarded like the rest)."""
    router = APIRouter()

    @router.websocket("/ws")
    async def ws(socket: WebSocket):
        refused = access.refusal(socket.headers, socket.query_params.get("token"),
                                 cookie_token=socket.cookies.get(COOKIE))
        if refused is not None:
            await socket.close(code=1008, reason=refused[1][:120])
            return
        await socket.accept()
        try:
            while True:
                await socket.send_json(live.snapshot())
                await asyncio.sleep(UPDATE_S)
        except (WebSocketDisconnect, RuntimeError):
            return

    return router


class DashboardServer:
    """uvicorn serving the app in a daemon thread; `url` is the address to open (with the token).
    The listening socket is bound here, in the caller's thread, so that a port in use is a clear
    error before anything starts."""

    def __init__(self, live: LiveState, host: str, port: int, access: Access, history: Path | None,
                 parcels: Path | None) -> None:
        self.access = access
        self.host, self._port = host, port
        config = uvicorn.Config(create_app(live, access, history, parcels), log_level="warning", access_log=False,
                                ws_ping_interval=20)
        self._server = uvicorn.Server(config)
        self._socket: socket.socket | None = None
        self._thread: threading.Thread | None = None

    def start(self, timeout_s: float = 10.0) -> None:
        """Listen and serve; RuntimeError with the reason when it cannot (e.g. the port is taken)."""
        sock = socket.socket(socket.AF_INET6 if ":" in self.host else socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.host, self._port))
            sock.listen(64)
        except OSError as e:
            sock.close()
            raise RuntimeError(f"the dashboard cannot listen on {self.host}:{self._port}: {e.strerror or e} "
                               "(choose another port with --dashboard-port, or --no-dashboard)") from None
        self._socket = sock
        self._thread = threading.Thread(target=self._server.run, kwargs={"sockets": [sock]}, name="dashboard",
                                        daemon=True)
        self._thread.start()
        deadline = time.monotonic() + timeout_s
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the dashboard's server did not start")
            time.sleep(0.02)

    @property
    def port(self) -> int:
        return int(self._socket.getsockname()[1]) if self._socket is not None else self._port

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/?token={self.access.token}"

    def stop(self) -> None:
        self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self._socket is not None:
            self._socket.close()
