"""The page refuses what is not its own (issue 19, point 2), on the default page without --token: foreign Host
(DNS rebinding), cross-origin commands and websockets, commands without the page's CSRF token or JSON content
type, oversized / deeply nested bodies and binary / oversized / nested websocket frames. The app runs in
FastAPI's TestClient with a stand-in loop on the other end of a real socket pair; a refused command must never
reach that loop, and the app must answer normally afterwards (no traceback, no stuck state).

The end-to-end versions (real emulate, real Chromium on a foreign origin) are in test_security.py.
"""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from windcontrol.emulator.dashboard import create_app
from windcontrol.emulator.dashboard.guard import MAX_BODY, parse_command
from windcontrol.emulator.supervision import HEARTBEAT, channel_pair

CURVE = {"tsr": [0.0, 1.0], "cq": [0.0, 0.01], "cp": [0.0, 0.01]}
BASE, WS = "http://127.0.0.1:8050", "ws://127.0.0.1:8050"
OWN = {"Origin": BASE, "Content-Type": "application/json"}


@pytest.fixture
def app():
    """(client, loop end, csrf) of a no-token app whose stand-in loop has sent one sample."""
    mine, loop = channel_pair()
    loop.settimeout(0.3)
    with TestClient(create_app(mine, CURVE, 20.0, loop_pid=1, heartbeat=False), base_url=BASE) as client:
        loop.send(json.dumps({"type": "sample", "wind": 9.0, "tripped": 0}).encode())
        for _ in range(100):
            if client.get("/api/status").json()["sample"] is not None:
                break
        csrf = client.get("/api/session").json()["csrf"]
        yield client, loop, csrf
    loop.close()
    mine.close()


def _received(loop) -> list[dict]:
    out = []
    while True:
        try:
            data = loop.recv(65536)
        except TimeoutError:
            return out
        if data != HEARTBEAT:
            out.append(json.loads(data))


def test_foreign_host_is_421_everywhere(app):
    client, loop, csrf = app
    for path in ("/", "/api/status", "/api/session", "/static/app.js"):
        r = client.get(path, headers={"Host": "evil.example"})
        assert r.status_code == 421 and "host: expected one of" in r.json()["detail"], (path, r.status_code)
    r = client.post("/api/command", json={"cmd": "estop"}, headers={"Host": "evil.example:8050",
                                                                   "X-CSRF-Token": csrf})
    assert r.status_code == 421
    with pytest.raises(WebSocketDisconnect):
        with client.websocket_connect(WS + f"/ws?csrf={csrf}", headers={"Host": "evil.example"}) as ws:
            ws.receive_text()
    assert _received(loop) == []
    for host in ("127.0.0.1:8050", "localhost:8050", "LOCALHOST", "[::1]:8050"):  # the server's own names
        assert client.get("/api/status", headers={"Host": host}).status_code == 200, host


def test_page_carries_its_csrf_token(app):
    client, _, csrf = app
    page = client.get("/").text
    assert f'<meta name="csrf-token" content="{csrf}">' in page and len(csrf) >= 32
    r = client.get("/")
    assert r.headers["x-frame-options"] == "DENY"  # not framed by another site (click-jacking the E-STOP)


@pytest.mark.parametrize("headers, status, message", [
    # the reproduction: a text/plain POST from another origin (a browser's "simple" request, no preflight)
    ({"Origin": "http://evil.example", "Content-Type": "text/plain"}, 403, "origin: expected the page's own"),
    ({"Origin": "http://evil.example", "Content-Type": "application/json", "csrf": True}, 403, "origin:"),
    ({"Origin": "null", "Content-Type": "application/json", "csrf": True}, 403, "origin:"),
    ({"Sec-Fetch-Site": "cross-site", "Content-Type": "application/json", "csrf": True}, 403, "Sec-Fetch-Site"),
    ({"Origin": BASE, "Content-Type": "application/json"}, 403, "csrf: expected the page's X-CSRF-Token"),
    ({"Origin": BASE, "Content-Type": "application/json", "X-CSRF-Token": "guess"}, 403, "csrf:"),
    ({"Origin": BASE, "Content-Type": "text/plain", "csrf": True}, 415, "content-type: expected application/json"),
    ({"Content-Type": "application/x-www-form-urlencoded", "csrf": True}, 415, "content-type:"),
])
def test_cross_origin_or_tokenless_commands_are_refused(app, headers, status, message):
    client, loop, csrf = app
    headers = dict(headers)
    if headers.pop("csrf", False):
        headers["X-CSRF-Token"] = csrf
    r = client.post("/api/command", content=json.dumps({"cmd": "wind", "value": 3.0}), headers=headers)
    assert r.status_code == status and message in r.json()["detail"], r.text
    assert _received(loop) == []
    # the page's own request still goes through
    r = client.post("/api/command", json={"cmd": "wind", "value": 3.0}, headers=dict(OWN, **{"X-CSRF-Token": csrf}))
    assert r.status_code == 200 and _received(loop) == [{"cmd": "wind", "value": 3.0}]


@pytest.mark.parametrize("body, message", [
    ("[" * 100_000, f"expected a body of at most {MAX_BODY} bytes"),  # the case: was HTTP 500 + traceback
    ("[" * 2_000 + "]" * 2_000, "expected JSON nested at most"),  # small but deeper than the parser's recursion
    ('{"cmd": "wind", "value": [[[[[1]]]]]}', "expected JSON nested at most"),
    ("\xff\xfe", "expected UTF-8 JSON text"),
    ('{"cmd": ', "expected a JSON body, found invalid JSON"),
    ("[1, 2]", "expected a JSON object, found list"),
])
def test_oversized_or_malformed_bodies_are_400(app, body, message):
    client, loop, csrf = app
    data = body.encode("latin-1") if body.startswith("\xff") else body.encode()
    r = client.post("/api/command", content=data, headers=dict(OWN, **{"X-CSRF-Token": csrf}))
    assert r.status_code == 400 and message in r.json()["detail"], r.text[:300]
    assert _received(loop) == []
    assert client.get("/api/status").status_code == 200  # the server answers on


def test_websocket_origin_and_csrf(app):
    client, loop, csrf = app
    for url, headers in ((f"/ws?csrf={csrf}", {"Origin": "http://evil.example"}),  # the reproduction
                         ("/ws", {"Origin": BASE}), ("/ws?csrf=guess", {"Origin": BASE}),
                         (f"/ws?csrf={csrf}", {"Origin": BASE, "Sec-Fetch-Site": "cross-site"})):
        with pytest.raises(WebSocketDisconnect) as exc:
            with client.websocket_connect(WS + url, headers=headers) as ws:
                ws.send_text(json.dumps({"cmd": "estop"}))
                ws.receive_text()
        assert exc.value.code == 1008, (url, headers)
    assert _received(loop) == []
    with client.websocket_connect(WS + f"/ws?csrf={csrf}", headers={"Origin": BASE}) as ws:
        assert json.loads(ws.receive_text())["type"] == "status"
        ws.send_text(json.dumps({"cmd": "estop"}))
        assert _received(loop) == [{"cmd": "estop", "source": "dashboard"}]


@pytest.mark.parametrize("frame, code", [
    (b"\x00\x01binary", 1003),  # binary: unsupported data
    ("[" * 5000, 1009),  # larger than a command can be: too big
    ("[" * 3000, 1003),  # fits, but nested far deeper than a command: unsupported data
])
def test_bad_websocket_frames_get_a_close_code(app, frame, code):
    client, loop, csrf = app
    with client.websocket_connect(WS + f"/ws?csrf={csrf}", headers={"Origin": BASE}) as ws:
        ws.receive_text()
        ws.send_bytes(frame) if isinstance(frame, bytes) else ws.send_text(frame)
        with pytest.raises(WebSocketDisconnect) as exc:
            while True:
                ws.receive_text()
    assert exc.value.code == code
    assert _received(loop) == []
    with client.websocket_connect(WS + f"/ws?csrf={csrf}", headers={"Origin": BASE}) as ws:  # a new one works
        ws.receive_text()
        ws.send_text("not json")  # merely malformed text: an error message, the socket stays open
        while (m := json.loads(ws.receive_text()))["type"] != "error":
            pass
        assert "expected a JSON body, found invalid JSON" in m["message"]
        ws.send_text(json.dumps({"cmd": "halt"}))
        assert _received(loop) == [{"cmd": "halt"}]


def test_parse_command_depth_scan_ignores_brackets_in_strings():
    assert parse_command('{"cmd": "wind", "note": "[[[[[[[[{{{{"}') == {"cmd": "wind", "note": "[[[[[[[[{{{{"}
    assert parse_command(b'{"a": "\\\\", "b": "\\"[[[[[[["}')["b"] == '"[[[[[[['
