"""The operator page in Debian's Chromium (Playwright) against one real ``windcontrol emulate`` (virtual rig,
loop and dashboard processes, token-protected on 127.0.0.1) shared by the whole module: wind slider dragged
with the mouse, load selection, start/stop, e-stop from the page and from the CLI, logging with download, and a
dead loop shown within a second. Reply deadlines are 8 ms (default 4 ms at 100 Hz) so that Chromium and other
jobs on a loaded 2-core machine do not latch communication trips mid-test. The tests run in file order; each
first brings the emulator back to a running, untripped, spinning state through the page, so one test's failure
does not cascade.

Waits are polls with deadlines of several seconds (a loaded 2-core machine); no test asserts loop timing.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

import numpy as np
import pandas as pd
import pytest

from windcontrol.emulator.loop import LOG_SIGNALS

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
TOKEN = "tok-3141"
pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="needs Debian's chromium (make test installs it)")


def _get(url: str, path: str, token: str | None = TOKEN) -> dict:
    q = "" if token is None else ("&" if "?" in path else "?") + "token=" + token
    with urllib.request.urlopen(url + path + q, timeout=10) as r:  # 10 s: a 2-core machine at load average 20
        return json.loads(r.read())


def _post(url: str, body: dict, token: str | None = TOKEN) -> tuple[int, dict]:
    """POST a command as a program does: the page's CSRF token from /api/session (with the real token)."""
    q = "" if token is None else "?token=" + token
    csrf = _get(url, "api/session")["csrf"]
    req = urllib.request.Request(url + "api/command" + q, data=json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json", "X-CSRF-Token": csrf}, method="POST")
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def _sample(url: str) -> dict:
    return _get(url, "api/status")["sample"]


def _wait(pred, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, f"{what} did not happen within {timeout:g} s"
        time.sleep(0.05)


@pytest.fixture(scope="module")
def emulate(tmp_path_factory, free_port, drain):
    tmp = tmp_path_factory.mktemp("emulate")
    port = free_port()
    url = f"http://127.0.0.1:{port}/"
    proc = subprocess.Popen([sys.executable, "-m", "windcontrol.cli", "emulate", "--turbine", "small300w",
                             "--rig", "virtual", "--http", f"127.0.0.1:{port}", "--wind", "9", "--token", TOKEN,
                             "--io-timeout", "0.008",
                             "--log", str(tmp / "log.csv"), "--log-dir", str(tmp / "logs")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    loop_pid = rig_pid = None
    stderr = drain(proc.stderr)  # never let the children block on a full stderr pipe
    try:
        ready = proc.stdout.readline().decode()  # "dashboard: URL  loop pid N  drive … rig pid M control …"
        assert "rig pid" in ready, ready + stderr()[-2000:]
        rig_pid = int(ready.split("rig pid")[1].split()[0])
        deadline = time.monotonic() + 60
        while True:
            assert proc.poll() is None, stderr()[-2000:]
            try:
                st = _get(url, "api/status")
                if st["alive"]:
                    loop_pid = st["loop_pid"]
                    break
            except OSError:
                pass
            assert time.monotonic() < deadline, "emulate did not come up within 60 s"
            time.sleep(0.2)
        yield {"url": url, "loop_pid": loop_pid, "rig_pid": rig_pid, "port": port, "proc": proc, "tmp": tmp}
    finally:
        proc.send_signal(signal.SIGINT)  # Ctrl-C: the clean shutdown sequence
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        for pid in (loop_pid, rig_pid):
            if pid is not None:
                try:
                    os.kill(pid, 0)
                    os.kill(pid, signal.SIGKILL)  # our own grandchild, only if it outlived emulate
                except ProcessLookupError:
                    pass


@pytest.fixture(scope="module")
def page(emulate):
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="chromium-")
    pw = sync_playwright().start()
    browser = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, args=ARGS,
                                                    viewport={"width": 1400, "height": 900}, accept_downloads=True)
    try:
        pg = browser.new_page()
        pg.goto(emulate["url"] + f"?token={TOKEN}")
        pg.wait_for_function("document.getElementById('loop-status').textContent === 'LOOP ALIVE'", timeout=15000)
        yield pg
    finally:
        browser.close()
        pw.stop()
        shutil.rmtree(profile, ignore_errors=True)


def _text(page, sel: str) -> str:
    return page.text_content(sel) or ""


def _marker(page) -> tuple[float, float]:
    return tuple(page.evaluate("() => { const d = document.getElementById('curve').data[1];"
                               " return [d.x[0], d.y[0]]; }"))


def _ready(page, url: str, wind: float = 9.0, attempt: int = 0) -> None:
    """Through the page: clear a trip, start, set the wind, spin the rig up if it stands; then wait until the
    loop reports it running untripped at speed. (Known limitation: with 4 ms reply deadlines a start-up beside
    Chromium and other jobs on this 2-core machine can latch a communication trip; the operator's reset clears
    it.) Deadlines 15 s: polls that return as soon as the state is reached, sized for load average 20."""
    end = time.monotonic() + 10
    while (s := _sample(url))["tripped"]:  # a reset is refused while the drive misses replies: press it again
        assert time.monotonic() < end, f"trip {s['trip_cause']!r} ({s['trip_message']}) not reset within 10 s"
        page.click("#reset")
        time.sleep(0.5)
    if not _sample(url)["running"]:
        page.click("#start")
        _wait(lambda: _sample(url)["running"], 15, "start")
    if abs(_sample(url)["wind"] - wind) > 1e-9:
        page.fill("#wind-number", str(wind))
        page.click("#wind-set")
        _wait(lambda: abs(_sample(url)["wind"] - wind) < 1e-9, 15, f"wind {wind}")
    if _sample(url)["omega"] < 5.0:
        page.click("#spin")
    try:
        _wait(lambda: _sample(url)["omega"] > 5.0, 15, "rotor at speed")
    except AssertionError as exc:  # say what the loop and the page reported
        raise AssertionError(f"{exc}; sample {_sample(url)}; page message {_text(page, '#message')!r}") from None
    time.sleep(0.3)
    if _sample(url)["tripped"] and attempt < 2:
        # a hand spin that lands between the loop's speed and meter readings makes the measured generator torque
        # P/ω of the old ω: an overtorque trip that is no part of what the tests check; reset and go again
        _ready(page, url, wind, attempt + 1)
        return
    page.wait_for_function("document.getElementById('trip-status').textContent === 'OK'", timeout=15000)


def test_token_is_required_on_the_running_emulator(emulate):
    url = emulate["url"]
    for path in ("api/status", "api/curve", "api/log"):
        for token in (None, "wrong"):
            with pytest.raises(urllib.error.HTTPError) as exc:
                _get(url, path, token=token)
            assert exc.value.code == 403, (path, token)
    assert _post(url, {"cmd": "estop"}, token=None)[0] == 403
    assert not _sample(url)["tripped"] or _sample(url)["trip_cause"] != "e-stop"  # the refused e-stop did nothing
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    ws_url = f"ws://127.0.0.1:{emulate['port']}/ws"
    with pytest.raises(InvalidStatus) as exc:  # closed before accept: the handshake is refused with 403
        with connect(ws_url, open_timeout=5) as ws:
            ws.recv(5)
    assert exc.value.response.status_code == 403
    csrf = _get(url, "api/session")["csrf"]
    with pytest.raises(InvalidStatus):  # the token alone is not enough: the page's CSRF token too
        with connect(ws_url + f"?token={TOKEN}", open_timeout=5) as ws:
            ws.recv(5)
    with connect(ws_url + f"?token={TOKEN}&csrf={csrf}", open_timeout=5) as ws:
        assert json.loads(ws.recv(5))["type"] == "status"


def test_slider_drag_moves_operating_point_and_speed_then_estop(page, emulate):
    url = emulate["url"]
    _ready(page, url, 9.0)
    page.wait_for_function("document.getElementById('wind-value').textContent === '9.00'", timeout=5000)
    # a freshly (re)loaded page first has to collect a speed trace (redrawn ≤ 4 times a second): poll, not sleep
    page.wait_for_function("(document.getElementById('speed').data || [{x: []}])[0].x.length > 10", timeout=10000)
    # plots are redrawn at most every 0.25–1 s (less often when a redraw is slow): wait for the marker at speed
    page.wait_for_function("document.getElementById('curve').data[1].x[0] > 1.0", timeout=15000)
    x0, _ = _marker(page)
    w0 = float(_text(page, "#omega-value"))
    t0, y0 = page.evaluate("() => { const d = document.getElementById('speed').data[0]; return [d.x, d.y]; }")
    assert x0 > 1.0 and len(t0) > 5, (x0, len(t0))
    # drag the slider's thumb with the mouse from 9 m/s to about 13 m/s (a real user input, no scripting)
    box = page.locator("#wind-slider").bounding_box()
    vmax = float(page.get_attribute("#wind-slider", "max"))
    y = box["y"] + box["height"] / 2
    thumb = 16.0  # Chromium's range thumb is about 16 px wide; the value maps onto the track between its halves
    px = lambda v: box["x"] + thumb / 2 + v / vmax * (box["width"] - thumb)  # noqa: E731
    page.mouse.move(px(9.0), y)
    page.mouse.down()
    for v in np.linspace(9.0, 13.0, 8):
        page.mouse.move(px(v), y)
    page.mouse.up()
    page.wait_for_function("Number(document.getElementById('wind-value').textContent) > 11", timeout=5000)
    wind = _sample(url)["wind"]
    assert abs(wind - float(page.input_value("#wind-slider"))) < 1e-9  # the loop took the slider's value
    # the loop follows: λ jumps down at once (marker moves left), the rotor accelerates (speed trace rises)
    page.wait_for_function(f"document.getElementById('curve').data[1].x[0] < {x0 - 0.3}", timeout=15000)
    page.wait_for_function(f"Number(document.getElementById('omega-value').textContent) > {w0 + 0.5}",
                           timeout=8000)
    t1, y1 = page.evaluate("() => { const d = document.getElementById('speed').data[0]; return [d.x, d.y]; }")
    assert t1[-1] > t0[-1] and y1[-1] > w0 + 0.5 and max(y0[-10:]) < w0 + 0.5  # the trace moved on and up
    page.screenshot(path=os.path.join(tempfile.gettempdir(), "windcontrol_dashboard.png"))
    page.click("#estop")
    page.wait_for_function("document.getElementById('trip-status').textContent === 'TRIPPED: e-stop'",
                           timeout=5000)
    s = _sample(url)
    assert s["trip_cause"] == "e-stop" and "dashboard" in s["trip_message"] and s["torque_cmd"] == 0.0


def test_load_selection_and_start_stop_from_the_page(page, emulate):
    url = emulate["url"]
    _ready(page, url, 9.0)
    assert page.is_visible("#load-select")
    page.select_option("#load-select", "4")
    page.click("#load-set")
    page.wait_for_function("document.getElementById('load-value').textContent === '4'", timeout=5000)
    assert _get(url, "api/status")["rig"]["load"] == 4.0  # what the rig itself reports after the change
    # out of the bank: refused with the field, the expected and the found value; loop unaffected
    before = _sample(url)
    code, body = _post(url, {"cmd": "load", "value": 2.5})
    assert code == 400 and "load: expected one of the load bank" in body["detail"] and "found 2.5" in body["detail"]
    code, body = _post(url, {"cmd": "wind", "value": 35})
    assert code == 400 and "wind: expected a number in 0–20 m/s, found 35" in body["detail"]
    _wait(lambda: _sample(url)["t"] > before["t"] + 0.1, 3, "loop running on")
    after = _sample(url)
    assert after["wind"] == before["wind"] and not after["tripped"]
    assert _get(url, "api/status")["rig"]["load"] == 4.0
    # stop: torque reference 0 while the loop keeps reporting; start resumes
    page.click("#halt")
    page.wait_for_function("document.getElementById('run-status').textContent === 'STOPPED'", timeout=5000)
    _wait(lambda: _sample(url)["torque_cmd"] == 0.0, 3, "torque reference 0 after stop")
    t_stop = _sample(url)["t"]
    _wait(lambda: _sample(url)["t"] > t_stop + 0.2, 3, "loop still running while stopped")
    assert _sample(url)["torque_cmd"] == 0.0
    page.click("#start")
    page.wait_for_function("document.getElementById('run-status').textContent === 'RUNNING'", timeout=5000)
    _wait(lambda: abs(_sample(url)["torque_cmd"]) > 0.1, 3, "torque reference back after start")
    page.select_option("#load-select", "2")
    page.click("#load-set")
    page.wait_for_function("document.getElementById('load-value').textContent === '2'", timeout=5000)


def test_logging_start_stop_and_download_from_the_page(page, emulate):
    url = emulate["url"]
    _ready(page, url, 9.0)
    page.click("#log-start")
    page.wait_for_function("document.getElementById('log-status').textContent.startsWith('on:')", timeout=5000)
    _wait(lambda: _sample(url)["logging"]["rows"] > 150, 8, "150 rows logged")  # > 1 s: at least one part flushed
    # while logging: the download already holds what was flushed so far
    _wait(lambda: _download_rows(url) > 0, 5, "a first flushed part")
    page.click("#log-stop")
    page.wait_for_function("document.getElementById('log-status').textContent.startsWith('off')", timeout=5000)
    rows = _sample(url)["logging"]["rows"]
    _wait(lambda: _download_rows(url) == rows, 5, f"all {rows} logged rows in the download")
    with page.expect_download(timeout=10000) as info:
        page.click("#log-download")
    path = emulate["tmp"] / "download.csv"
    info.value.save_as(path)
    df = pd.read_csv(path)
    assert list(df.columns) == list(LOG_SIGNALS) and len(df) == rows
    assert np.all(np.diff(df["t"].to_numpy()) > 0) and df["wind"].between(0, 20).all()
    assert (df["omega"] > 1.0).mean() > 0.9  # it logged the running rotor
    with urllib.request.urlopen(url + f"api/log?format=parquet&token={TOKEN}", timeout=10) as r:
        pq = pd.read_parquet(io.BytesIO(r.read()))
    np.testing.assert_allclose(pq["t"].to_numpy(), df["t"].to_numpy(), rtol=1e-5)  # CSV keeps ~16 digits


def _download_rows(url: str) -> int:
    try:
        with urllib.request.urlopen(url + f"api/log?format=csv&token={TOKEN}", timeout=10) as r:
            return len(pd.read_csv(io.BytesIO(r.read())))
    except urllib.error.HTTPError as exc:
        if exc.code == 404:  # nothing flushed yet
            return 0
        raise


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "windcontrol.cli", *args], capture_output=True, text=True,
                          timeout=60)


def _cli_start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "windcontrol.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_estop_from_the_cli(page, emulate, free_port):
    url, port = emulate["url"], emulate["port"]
    _ready(page, url, 9.0)
    # bad input first (both at once, to save a CLI start-up): a wrong token and an unreachable dashboard are one
    # line and exit 2, nothing tripped
    bad = {"--token: expected the dashboard's token": _cli_start("estop", "--http", f"127.0.0.1:{port}", "--token",
                                                               "wrong"),
           "--http: expected a running dashboard at": _cli_start("estop", "--http", f"127.0.0.1:{free_port()}")}
    for expected, proc in bad.items():
        _, err = proc.communicate(timeout=60)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert proc.returncode == 2 and len(lines) == 1 and expected in lines[0], err
    # the refused calls sent no e-stop (two JAX start-ups beside Chromium can starve the rig into a communication
    # trip on this 2-core machine — that one is not what this checks, and the operator's reset clears it)
    s = _sample(url)
    assert s["trip_cause"] != "e-stop", s
    _ready(page, url, 9.0)
    r = _cli("estop", "--http", f"127.0.0.1:{port}", "--token", TOKEN)
    assert r.returncode == 0, r.stderr
    assert "emergency stop from the cli" in r.stdout
    s = _sample(url)
    assert s["tripped"] and s["trip_cause"] == "e-stop" and s["trip_message"] == "emergency stop from the cli"
    assert s["torque_cmd"] == 0.0
    page.wait_for_function("document.getElementById('trip-status').textContent === 'TRIPPED: e-stop'",
                           timeout=5000)


def test_status_shows_rate_jitter_and_comm_counters(page, emulate):
    _ready(page, emulate["url"], 9.0)
    page.wait_for_function("document.getElementById('rate-value').textContent !== '–'", timeout=5000)
    rate = float(_text(page, "#rate-value"))
    # a display check, not a timing test: absolute deadlines never run faster than 100 Hz (5 % allows for the
    # lateness of the window's first tick); how much slower depends on the machine's load
    assert 0.0 < rate < 105.0, rate
    jitter, jitter_max = float(_text(page, "#jitter-value")), float(_text(page, "#jitter-max-value"))
    assert 0.0 <= jitter <= jitter_max
    shown = {sel: int(_text(page, sel)) for sel in ("#overrun-value", "#meter-value")}
    timeouts, checksum = (int(x) for x in _text(page, "#comm-value").split(" / "))
    s = _sample(emulate["url"])  # counters only grow: what the page showed is at most what the loop says now
    assert shown["#overrun-value"] <= s["overruns"] and shown["#meter-value"] <= s["meter_errors"]
    assert timeouts <= s["comm_errors"]["drive_timeouts"] and checksum <= s["comm_errors"]["drive_checksum_errors"]


def test_dead_rig_is_not_shown_as_live(page, emulate):
    """Next to last (issue 19, point 8): kill -9 of the virtual rig. The loop runs on (communication trip), but
    the page must stop showing the last shaft speed as live: ω, λ and power show '–', the rig badge 'RIG
    SILENT', within 1 s (+ 1 s for the page's 0.1 s pushes and Chromium on a loaded machine)."""
    url = emulate["url"]
    _ready(page, url, 9.0)
    page.wait_for_function("document.getElementById('rig-status').textContent === 'RIG ANSWERS'", timeout=5000)
    assert float(_text(page, "#omega-value")) > 5.0
    os.kill(emulate["rig_pid"], signal.SIGKILL)
    page.wait_for_function("document.getElementById('omega-value').textContent === '–' && "
                           "document.getElementById('rig-status').textContent === 'RIG SILENT'", timeout=2000,
                           polling=20)
    assert _text(page, "#tsr-value") == "–" and _text(page, "#power-value") == "–"
    st = _get(url, "api/status")
    assert st["alive"] and not st["speed_live"] and st["sample"]["trip_cause"] == "communication"
    page.wait_for_function("document.getElementById('loop-status').textContent === 'LOOP ALIVE'", timeout=3000)


def test_dead_loop_is_shown_within_a_second(page, emulate):
    """Last in the module: kills the loop process (kill -9) — the page shows it dead within 1 s (DESIGN)."""
    os.kill(emulate["loop_pid"], signal.SIGKILL)
    t = time.monotonic()
    page.wait_for_function("document.getElementById('loop-status').textContent === 'LOOP DEAD'",
                           timeout=3000, polling=20)
    assert time.monotonic() - t < 1.0
