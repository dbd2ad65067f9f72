"""Operator commands without a browser: the dashboard app's validation and token checks (FastAPI TestClient, a
stand-in "loop" on the other end of a real socket pair), and the loop's halt/start/logging commands against the
virtual rig over real ptys."""

from __future__ import annotations

import io
import json
import time

import numpy as np
import pandas as pd
import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from windcontrol.emulator.dashboard import RigLoad, create_app
from windcontrol.emulator.loop import LOG_SIGNALS, EmulatorConfig, LoopProcessSpec, build_emulator
from windcontrol.emulator.parquet_log import export_log, read_parquet_log
from windcontrol.emulator.reference import steady_state
from windcontrol.emulator.rig import LOAD_BANK
from windcontrol.emulator.supervision import HEARTBEAT, channel_pair

TOKEN = "s3cret-token"
CURVE = {"tsr": [0.0, 1.0], "cq": [0.0, 0.01], "cp": [0.0, 0.01]}
BASE = "http://127.0.0.1:8050"  # the Host the app answers to (its guard refuses TestClient's 'testserver')
WS = "ws://127.0.0.1:8050"


class FakeLoop:
    """The loop's end of a real socket pair: sends one sample, then receives the forwarded commands (the
    dashboard's heartbeats are skipped)."""

    def __init__(self, sock) -> None:
        self.sock = sock
        self.sock.settimeout(2.0)

    def hello(self, client: TestClient, url: str) -> None:
        self.sock.send(json.dumps({"type": "sample", "wind": 9.0, "tripped": 0}).encode())
        end = time.monotonic() + 5.0
        while client.get(url).json()["sample"] is None:
            assert time.monotonic() < end, "the dashboard did not receive the stand-in loop's sample"
            time.sleep(0.02)

    def receive(self) -> dict:
        while (data := self.sock.recv(65536)) == HEARTBEAT:
            pass
        return json.loads(data)


def csrf_of(client: TestClient, token: str | None = TOKEN) -> dict[str, str]:
    """Headers of a command from a program: the page's CSRF token (from GET /api/session)."""
    q = "" if token is None else f"?token={token}"
    return {"X-CSRF-Token": client.get("/api/session" + q).json()["csrf"]}


@pytest.fixture
def app_with_loop(tmp_path):
    mine, theirs = channel_pair()
    # a load selection whose rig port does not exist: validation happens before any rig exchange
    rig = RigLoad("/nonexistent/rig-control", LOAD_BANK)
    app = create_app(mine, CURVE, 20.0, token=TOKEN, loop_pid=1234, rig_load=rig, log_dir=tmp_path,
                     heartbeat=False)
    loop = FakeLoop(theirs)
    with TestClient(app, base_url=BASE) as client:
        loop.hello(client, f"/api/status?token={TOKEN}")
        yield client, loop
    theirs.close()
    mine.close()


def test_token_protects_api_and_websocket(app_with_loop):
    client, loop = app_with_loop
    for path in ("/api/status", "/api/curve", "/api/log"):
        for q in ("", "?token=wrong"):
            r = client.get(path + q)
            assert r.status_code == 403, (path, q, r.status_code)
            assert "token: expected the dashboard token" in r.json()["detail"]
    assert client.post("/api/command", json={"cmd": "estop"}, headers=csrf_of(client)).status_code == 403
    with pytest.raises(WebSocketDisconnect) as exc:
        with client.websocket_connect(WS + "/ws") as ws:
            ws.receive_text()
    assert exc.value.code == 1008
    # with the token: status works, the websocket pushes status, a command reaches the loop
    assert client.get(f"/api/status?token={TOKEN}").json()["loop_pid"] == 1234
    csrf = csrf_of(client)["X-CSRF-Token"]
    with client.websocket_connect(WS + f"/ws?token={TOKEN}&csrf={csrf}") as ws:
        assert json.loads(ws.receive_text())["type"] == "status"
        ws.send_text(json.dumps({"cmd": "halt"}))
        assert loop.receive() == {"cmd": "halt"}
    r = client.post(f"/api/command?token={TOKEN}", json={"cmd": "estop", "source": "cli"}, headers=csrf_of(client))
    assert r.status_code == 200
    assert loop.receive() == {"cmd": "estop", "source": "cli"}


@pytest.mark.parametrize("body, message", [
    ({"cmd": "wind", "value": 25.0}, "wind: expected a number in 0–20 m/s, found 25.0"),
    ({"cmd": "wind", "value": "9"}, "wind: expected a number in 0–20 m/s, found '9'"),
    ({"cmd": "load", "value": 2.5}, "load: expected one of the load bank [0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, "
                                    "12.0] Ω, found 2.5"),
    ({"cmd": "load", "value": True}, "load: expected one of the load bank"),
    ({"cmd": "estop", "source": "page"}, "source: expected one of ['dashboard', 'cli'], found 'page'"),
    ({"cmd": "quit"}, "command: expected cmd in ['wind', 'estop', 'reset', 'start', 'halt', 'log_start', "
                      "'log_stop', 'load', 'spin'], found 'quit'"),
])
def test_bad_commands_are_400_and_never_reach_the_loop(app_with_loop, body, message):
    client, loop = app_with_loop
    r = client.post(f"/api/command?token={TOKEN}", json=body, headers=csrf_of(client))
    assert r.status_code == 400 and message in r.json()["detail"], r.text
    loop.sock.settimeout(0.2)
    with pytest.raises(TimeoutError):
        loop.receive()


def test_log_download_errors(app_with_loop, tmp_path):
    client, _ = app_with_loop
    r = client.get(f"/api/log?token={TOKEN}")
    assert r.status_code == 404 and "expected a log started from the page" in r.json()["detail"]
    r = client.get(f"/api/log?token={TOKEN}&format=xlsx")
    assert r.status_code == 400 and "format: expected 'csv' or 'parquet', found 'xlsx'" in r.json()["detail"]
    r = client.get(f"/api/log?token={TOKEN}&run=../../etc")
    assert r.status_code == 404 and "run: expected the name of a log" in r.json()["detail"]


def test_load_needs_a_virtual_rig():
    mine, theirs = channel_pair()
    with TestClient(create_app(mine, CURVE, 20.0, heartbeat=False), base_url=BASE) as client:
        assert client.get("/api/curve").json()["loads"] is None
        r = client.post("/api/command", json={"cmd": "load", "value": 2.0}, headers=csrf_of(client, None))
        assert r.status_code == 400 and "load: expected a virtual rig" in r.json()["detail"]
        r = client.post("/api/command", json={"cmd": "log_start"}, headers=csrf_of(client, None))
        assert r.status_code == 400 and "log_start: expected the session to have a log folder" in r.json()["detail"]
    mine.close()
    theirs.close()


def test_loop_halt_start_and_logging(rig, small300w, tmp_path):
    """Scripted commands during a 2 s run against the virtual rig: 'halt' zeroes the torque reference from the
    next tick on (the rig's own record confirms the drive was told 0), 'start' is refused while an e-stop is
    latched and resumes after the reset; 'log_start'/'log_stop' write a Parquet log of exactly the ticks between
    them, and its CSV export reads back the same rows."""
    ports, ctl = rig
    ctl.reset()
    ctl.set("load", 2.0)
    emu = build_emulator(LoopProcessSpec("small300w", ports, EmulatorConfig(wind=9.0), log_dir=str(tmp_path)))
    answers, ticks = {}, []
    script = {10: {"cmd": "log_start"}, 40: {"cmd": "halt"}, 80: {"cmd": "estop"}, 81: {"cmd": "start"},
              82: {"cmd": "reset"}, 83: {"cmd": "start"}, 150: {"cmd": "log_stop"}}

    def on_tick(e, s):
        k = len(ticks)
        ticks.append((dict(s), e.running))
        if k in script:
            answers[k] = e.handle_command(script[k])

    try:
        emu.setup()
        ctl.set("omega", round(steady_state(small300w, 9.0, 2.0)["omega"], 3))
        emu.run(2.0, on_tick=on_tick)
    finally:
        emu.close()
        for dev in (emu.drive, emu.current_meter, emu.voltage_meter):
            dev.close()
    assert len(ticks) > 160, len(ticks)
    assert answers[10]["type"] == "ack" and answers[10]["logging"]["active"]
    assert answers[40]["running"] is False
    assert answers[81]["type"] == "error" and "start: expected no latched trip" in answers[81]["message"]
    assert answers[83]["type"] == "ack" and answers[83]["running"] is True
    cmd = np.array([s["torque_cmd"] for s, _ in ticks])
    assert np.all(np.abs(cmd[15:40]) > 0.1)  # spinning at the 9 m/s steady state: a real torque reference before
    assert np.all(cmd[41:84] == 0.0)  # halted (and then tripped): exactly zero
    assert np.any(np.abs(cmd[90:150]) > 0.1)  # resumed after start
    assert all(not running for _, running in ticks[41:84]) and ticks[84][1]
    # the log holds ticks 11..150 (log_start handled after tick 10's record, log_stop after tick 150's)
    folder = tmp_path / answers[10]["logging"]["name"]
    df = read_parquet_log(folder)
    assert list(df.columns) == list(LOG_SIGNALS)
    t_ticks = np.array([s["t"] for s, _ in ticks])
    np.testing.assert_allclose(df["t"].to_numpy(), t_ticks[11:151], rtol=0, atol=0)
    assert (df["trip_cause"].iloc[70:72] == "e-stop").all()  # ticks 81, 82 carry the latched e-stop
    csv = pd.read_csv(io.BytesIO(export_log(folder, "csv")))
    np.testing.assert_allclose(csv["t"].to_numpy(), df["t"].to_numpy(), rtol=1e-12)
    pq = pd.read_parquet(io.BytesIO(export_log(folder, "parquet")))
    assert len(pq) == len(df)
