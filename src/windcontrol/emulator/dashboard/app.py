"""The dashboard server. It only *listens* to the loop (UDP datagrams) and *sends* it commands (UDP): the loop
never waits for it, and when the datagrams stop for :data:`DEAD_AFTER` seconds the page shows the loop as dead.

Commands (``POST /api/command`` with a JSON body, or a websocket text message): ``wind`` (value [m/s]), ``estop``
(source 'dashboard' or 'cli'), ``reset``, ``start``, ``halt`` (torque reference 0, loop keeps running),
``log_start``, ``log_stop`` — all forwarded to the loop after validation — and ``load`` (value [Ω], one of the
virtual rig's load bank), which goes to the virtual rig's control port. ``GET /api/log?format=csv|parquet``
downloads the operator's latest log (what was flushed so far). With a token, every /api route and /ws need
``?token=…``: 403, or websocket close code 1008, otherwise.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import os
import re
import secrets
import socket
import threading
import time
from collections import deque
from pathlib import Path

import plotly
from fastapi import FastAPI, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, JSONResponse, Response

from windcontrol.errors import ConfigError, DeviceError

__all__ = ["RigLoad", "TelemetryHub", "create_app", "DEAD_AFTER", "LOOP_COMMANDS"]

log = logging.getLogger(__name__)
STATIC = Path(__file__).parent / "static"
PLOTLY_JS = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
#: seconds without a datagram after which the loop is reported dead
DEAD_AFTER = 0.5
#: commands forwarded to the loop (``load`` goes to the virtual rig instead)
LOOP_COMMANDS = ("wind", "estop", "reset", "start", "halt", "log_start", "log_stop")
ESTOP_SOURCES = ("dashboard", "cli")
_RUN_NAME = re.compile(r"^run-[0-9]{8}-[0-9]{6}-[0-9]{3}\.parquet$")


class RigLoad:
    """Load selection (and a hand spin) on the virtual rig through its control port (one exchange at a time).

    Parameters
    ----------
    port : the rig's control pseudo-terminal;  loads : the load bank [Ω]
    spin_speed : (wind [m/s], load [Ω]) → the shaft speed a hand spin sets [rad/s] (the turbine's steady
        state); None: no 'spin' command
    """

    def __init__(self, port: str, loads: tuple[float, ...], spin_speed=None) -> None:
        self.port = port
        self.loads = tuple(float(x) for x in loads)
        self.spin_speed = spin_speed
        self.lock = threading.Lock()
        self.load: float | None = None

    def spin(self, wind: float) -> float:
        """Spin the shaft by hand to the turbine's steady state at ``wind`` [m/s] (the turbine has almost no
        starting torque); returns the speed set [rad/s]."""
        from windcontrol.emulator.rig import RigControl

        if self.spin_speed is None:
            raise ConfigError("spin: expected the session to know the turbine's steady state, found none")
        with self.lock:
            ctl = RigControl(self.port)
            try:
                self.load = float(ctl.state()["load"])
                omega = round(float(self.spin_speed(wind, self.load)), 3)
                ctl.set("omega", omega)
            finally:
                ctl.close()
        return omega

    def validate(self, value: object) -> float:
        """``value`` if it is one of the bank's resistances [Ω], else ConfigError naming the field."""
        if isinstance(value, bool) or not isinstance(value, int | float) or float(value) not in self.loads:
            raise ConfigError(f"load: expected one of the load bank {list(self.loads)} Ω, found {value!r}")
        return float(value)

    def set(self, value: float) -> float:
        """Select ``value`` [Ω] on the rig (blocking, ≤ 2 s); returns the load the rig then reports [Ω]."""
        from windcontrol.emulator.rig import RigControl

        with self.lock:
            ctl = RigControl(self.port)
            try:
                ctl.set("load", value)
                self.load = float(ctl.state()["load"])
            finally:
                ctl.close()
        return self.load


class TelemetryHub(asyncio.DatagramProtocol):
    """Receives the loop's datagrams; keeps the latest sample, a short history and the loop's address."""

    def __init__(self) -> None:
        self.latest: dict | None = None
        self.last_rx = 0.0
        self.loop_addr: tuple[str, int] | None = None
        self.history: deque[dict] = deque(maxlen=600)
        self.answers: deque[dict] = deque(maxlen=20)
        self.n_answers = 0  # answers received so far (each answer carries its number 'n')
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
            self.n_answers += 1
            self.answers.append(dict(msg, n=self.n_answers))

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
               loop_pid: int | None = None, send_period: float = 0.1, rig_load: RigLoad | None = None,
               log_dir: Path | None = None) -> FastAPI:
    """Build the app.

    Parameters
    ----------
    sock : a bound UDP socket on 127.0.0.1 the loop sends its telemetry to
    curve : {'tsr', 'cq', 'cp'} of the emulated turbine (lists)
    wind_max : largest accepted wind [m/s]
    token : if given, every /api and /ws request needs ``?token=…`` (required when not bound to 127.0.0.1)
    loop_pid : the loop process id (shown on the page)
    send_period : websocket push interval [s]
    rig_load : load selection of a virtual rig (None: a hardware rig, no load control on the page)
    log_dir : the loop's log folder (``GET /api/log`` serves the logs in it)
    """
    hub = TelemetryHub()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        transport, _ = await asyncio.get_running_loop().create_datagram_endpoint(lambda: hub, sock=sock)
        try:
            yield
        finally:
            transport.close()

    app = FastAPI(title="windcontrol emulator", lifespan=lifespan)
    app.state.hub = hub
    app.state.rig_load = rig_load

    def _token_ok(given: str | None) -> bool:
        return token is None or (given is not None and secrets.compare_digest(given.encode(), token.encode()))

    def _check_token(given: str | None) -> None:
        if not _token_ok(given):
            raise HTTPException(403, "token: expected the dashboard token as ?token=…, found none or a wrong one")

    def _validate(cmd: object) -> dict:
        names = (*LOOP_COMMANDS, "load", "spin")
        if not isinstance(cmd, dict) or cmd.get("cmd") not in names:
            found = cmd.get("cmd") if isinstance(cmd, dict) else cmd
            raise HTTPException(400, f"command: expected cmd in {list(names)}, found {found!r}")
        name = cmd["cmd"]
        if name == "wind":
            v = cmd.get("value")
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= wind_max:
                raise HTTPException(400, f"wind: expected a number in 0–{wind_max:g} m/s, found {v!r}")
            return {"cmd": "wind", "value": float(v)}
        if name == "load":
            if rig_load is None:
                raise HTTPException(400, "load: expected a virtual rig (its control port selects the load), "
                                         "found a hardware rig")
            try:
                return {"cmd": "load", "value": rig_load.validate(cmd.get("value"))}
            except ConfigError as exc:
                raise HTTPException(400, str(exc)) from None
        if name == "spin":
            if rig_load is None or rig_load.spin_speed is None:
                raise HTTPException(400, "spin: expected a virtual rig, found a hardware rig")
            return {"cmd": "spin"}
        if name == "estop":
            source = cmd.get("source", "dashboard")
            if source not in ESTOP_SOURCES:
                raise HTTPException(400, f"source: expected one of {list(ESTOP_SOURCES)}, found {source!r}")
            return {"cmd": "estop", "source": source}
        if name in ("log_start", "log_stop") and log_dir is None:
            raise HTTPException(400, f"{name}: expected the session to have a log folder, found none")
        return {"cmd": name}

    async def _apply(cmd: dict) -> dict:
        """Send a validated command: to the rig ('load', in a thread) or to the loop."""
        if cmd["cmd"] == "load":
            try:
                load = await asyncio.to_thread(rig_load.set, cmd["value"])
            except (ConfigError, DeviceError) as exc:
                raise HTTPException(502, f"load: expected the virtual rig to take it, found: {exc}") from None
            return {"sent": cmd, "load": load}
        if cmd["cmd"] == "spin":
            wind = (hub.latest or {}).get("wind")
            if wind is None:
                raise HTTPException(503, "spin: expected a running loop (its wind), found none yet")
            try:
                omega = await asyncio.to_thread(rig_load.spin, float(wind))
            except (ConfigError, DeviceError) as exc:
                raise HTTPException(502, f"spin: expected the virtual rig to take it, found: {exc}") from None
            return {"sent": cmd, "omega": omega}
        hub.send(cmd)
        return {"sent": cmd}

    def _status() -> dict:
        age = hub.age
        rig = None if rig_load is None else {"loads": list(rig_load.loads), "load": rig_load.load}
        return {"type": "status", "alive": age < DEAD_AFTER, "age": None if math.isinf(age) else age,
                "sample": hub.latest, "loop_pid": loop_pid, "answers": list(hub.answers)[-3:], "rig": rig,
                "log_dir": None if log_dir is None else str(log_dir)}

    def _log_folder(run: str | None) -> Path:
        if log_dir is None:
            raise HTTPException(404, "log: expected the session to have a log folder, found none")
        if run is not None:
            if not _RUN_NAME.match(run) or not (log_dir / run).is_dir():
                raise HTTPException(404, f"run: expected the name of a log in {log_dir}, found {run!r}")
            return log_dir / run
        sample = hub.latest or {}
        name = (sample.get("logging") or {}).get("name")
        if name and _RUN_NAME.match(name) and (log_dir / name).is_dir():
            return log_dir / name
        runs = sorted(p for p in log_dir.glob("run-*.parquet") if p.is_dir()) if log_dir.is_dir() else []
        if not runs:
            raise HTTPException(404, f"log: expected a log started from the page in {log_dir}, found none")
        return runs[-1]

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
        return JSONResponse(dict(curve, wind_max=wind_max, loads=None if rig_load is None else list(rig_load.loads),
                                 logging=log_dir is not None))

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
        return JSONResponse(await _apply(_validate(body)))

    @app.get("/api/log")
    async def api_log(request: Request) -> Response:
        from windcontrol.emulator.parquet_log import export_log

        _check_token(request.query_params.get("token"))
        fmt = request.query_params.get("format", "csv")
        if fmt not in ("csv", "parquet"):
            raise HTTPException(400, f"format: expected 'csv' or 'parquet', found {fmt!r}")
        folder = _log_folder(request.query_params.get("run"))
        try:
            data = await asyncio.to_thread(export_log, folder, fmt)
        except ConfigError as exc:  # no part flushed yet (logging started less than a second ago)
            raise HTTPException(404, str(exc)) from None
        media = "text/csv" if fmt == "csv" else "application/vnd.apache.parquet"
        return Response(data, media_type=media, headers={
            "Content-Disposition": f'attachment; filename="{folder.stem}.{fmt}"'})

    @app.websocket("/ws")
    async def ws(websocket: WebSocket) -> None:
        if not _token_ok(websocket.query_params.get("token")):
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
                    answer = await _apply(_validate(json.loads(text)))
                    if "load" in answer or "omega" in answer:
                        text = f"load {answer['load']:g} Ω" if "load" in answer else \
                            f"spun to {answer['omega']:g} rad/s"
                        await websocket.send_text(json.dumps({"type": "info", "message": text}))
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
