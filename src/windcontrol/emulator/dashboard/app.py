"""The dashboard server. It only *listens* to the loop (UDP datagrams) and *sends* it commands (UDP): the loop
never waits for it, and when the datagrams stop for :data:`DEAD_AFTER` seconds the page shows the loop as dead.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import socket
import time
from collections import deque
from pathlib import Path

import plotly
from fastapi import FastAPI, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, JSONResponse

__all__ = ["TelemetryHub", "create_app", "DEAD_AFTER"]

log = logging.getLogger(__name__)
STATIC = Path(__file__).parent / "static"
PLOTLY_JS = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
#: seconds without a datagram after which the loop is reported dead
DEAD_AFTER = 0.5


class TelemetryHub(asyncio.DatagramProtocol):
    """Receives the loop's datagrams; keeps the latest sample, a short history and the loop's address."""

    def __init__(self) -> None:
        self.latest: dict | None = None
        self.last_rx = 0.0
        self.loop_addr: tuple[str, int] | None = None
        self.history: deque[dict] = deque(maxlen=600)
        self.answers: deque[dict] = deque(maxlen=20)
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            msg = json.loads(data)
        except ValueError:
            return
        self.loop_addr = addr
        if msg.get("type") == "sample":
            self.latest = msg
            self.last_rx = time.monotonic()
        else:
            self.answers.append(msg)

    @property
    def age(self) -> float:
        """Seconds since the last sample [s] (inf before the first)."""
        return time.monotonic() - self.last_rx if self.latest is not None else math.inf

    def send(self, command: dict) -> None:
        """Forward a command to the loop (dropped if the loop has never spoken)."""
        if self.transport is None or self.loop_addr is None:
            raise HTTPException(503, "loop: expected a running loop to send the command to, found none yet")
        self.transport.sendto(json.dumps(command).encode(), self.loop_addr)


def create_app(sock: socket.socket, curve: dict, wind_max: float, *, token: str | None = None,
               loop_pid: int | None = None, send_period: float = 0.1) -> FastAPI:
    """Build the app.

    Parameters
    ----------
    sock : a bound UDP socket on 127.0.0.1 the loop sends its telemetry to
    curve : {'tsr', 'cq', 'cp'} of the emulated turbine (lists)
    wind_max : largest accepted wind [m/s]
    token : if given, every /api and /ws request needs ``?token=…`` (required when not bound to 127.0.0.1)
    loop_pid : the loop process id (shown on the page)
    send_period : websocket push interval [s]
    """
    hub = TelemetryHub()
    app = FastAPI(title="windcontrol emulator")
    app.state.hub = hub

    @app.on_event("startup")
    async def _start() -> None:
        await asyncio.get_running_loop().create_datagram_endpoint(lambda: hub, sock=sock)

    def _check_token(given: str | None) -> None:
        if token is not None and given != token:
            raise HTTPException(403, "token: expected the dashboard token as ?token=…, found none or a wrong one")

    def _validate(cmd: object) -> dict:
        if not isinstance(cmd, dict) or cmd.get("cmd") not in ("wind", "estop", "reset"):
            raise HTTPException(400, f"command: expected {{'cmd': 'wind'|'estop'|'reset'}}, found {cmd!r}")
        if cmd["cmd"] == "wind":
            v = cmd.get("value")
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= wind_max:
                raise HTTPException(400, f"wind: expected a number in 0–{wind_max:g} m/s, found {v!r}")
            return {"cmd": "wind", "value": float(v)}
        return {"cmd": cmd["cmd"], "source": "dashboard"}

    def _status() -> dict:
        age = hub.age
        return {"type": "status", "alive": age < DEAD_AFTER, "age": None if math.isinf(age) else age,
                "sample": hub.latest, "loop_pid": loop_pid, "answers": list(hub.answers)[-3:]}

    @app.get("/")
    async def index() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    @app.get("/static/plotly.min.js")
    async def plotly_js() -> FileResponse:
        return FileResponse(PLOTLY_JS, media_type="application/javascript")

    @app.get("/static/{name}")
    async def static(name: str) -> FileResponse:
        path = STATIC / os.path.basename(name)
        if not path.is_file():
            raise HTTPException(404, f"static: expected one of {sorted(p.name for p in STATIC.iterdir())}, "
                                     f"found {name!r}")
        return FileResponse(path)

    @app.get("/api/curve")
    async def api_curve(request: Request) -> JSONResponse:
        _check_token(request.query_params.get("token"))
        return JSONResponse(dict(curve, wind_max=wind_max))

    @app.get("/api/status")
    async def api_status(request: Request) -> JSONResponse:
        _check_token(request.query_params.get("token"))
        return JSONResponse(_status())

    @app.post("/api/command")
    async def api_command(request: Request) -> JSONResponse:
        _check_token(request.query_params.get("token"))
        try:
            body = await request.json()
        except ValueError as exc:
            raise HTTPException(400, f"command: expected a JSON body, found invalid JSON ({exc})") from None
        cmd = _validate(body)
        hub.send(cmd)
        return JSONResponse({"sent": cmd})

    @app.websocket("/ws")
    async def ws(websocket: WebSocket) -> None:
        if token is not None and websocket.query_params.get("token") != token:
            await websocket.close(code=1008)
            return
        await websocket.accept()

        async def pusher() -> None:
            while True:
                await websocket.send_text(json.dumps(_status()))
                await asyncio.sleep(send_period)

        task = asyncio.create_task(pusher())
        try:
            while True:
                text = await websocket.receive_text()
                try:
                    hub.send(_validate(json.loads(text)))
                except HTTPException as exc:
                    await websocket.send_text(json.dumps({"type": "error", "message": exc.detail}))
                except ValueError:
                    await websocket.send_text(json.dumps({"type": "error",
                                                          "message": "command: expected JSON, found other text"}))
        except WebSocketDisconnect:
            pass
        finally:
            task.cancel()

    return app
