"""The operator page in Debian's Chromium (Playwright): live curve, wind control followed by the loop, e-stop,
and a dead loop shown within a second. Runs ``windcontrol emulate`` (rig, loop and dashboard processes)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

import pytest

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="needs Debian's chromium (make test installs it)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _status(url: str) -> dict:
    with urllib.request.urlopen(url + "api/status", timeout=2) as r:
        return json.loads(r.read())


@pytest.fixture
def emulate(tmp_path):
    port = _free_port()
    url = f"http://127.0.0.1:{port}/"
    proc = subprocess.Popen([sys.executable, "-m", "windcontrol.cli", "emulate", "--turbine", "small300w",
                             "--rig", "virtual", "--http", f"127.0.0.1:{port}", "--wind", "9",
                             "--log", str(tmp_path / "log.csv")], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    loop_pid = None
    try:
        deadline = time.monotonic() + 40
        while True:
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            try:
                st = _status(url)
                if st["alive"]:
                    loop_pid = st["loop_pid"]
                    break
            except OSError:
                pass
            assert time.monotonic() < deadline, "emulate did not come up within 40 s"
            time.sleep(0.2)
        yield url, loop_pid
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        if loop_pid is not None:
            try:
                os.kill(loop_pid, 0)
                os.kill(loop_pid, signal.SIGKILL)  # our own child, only if it outlived emulate
            except ProcessLookupError:
                pass


def _marker(page) -> tuple[float, float]:
    return tuple(page.evaluate("() => { const d = document.getElementById('curve').data[1];"
                               " return [d.x[0], d.y[0]]; }"))


def test_page_wind_estop_and_dead_loop(emulate, tmp_path):
    from playwright.sync_api import sync_playwright

    url, loop_pid = emulate
    profile = tempfile.mkdtemp(prefix="chromium-")
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, args=ARGS,
                                                            viewport={"width": 1280, "height": 800})
            try:
                page = browser.new_page()
                page.goto(url)
                page.wait_for_function("document.getElementById('loop-status').textContent === 'LOOP ALIVE'",
                                       timeout=10000)
                page.wait_for_function("document.getElementById('curve').data[1].x[0] > 1", timeout=5000)
                # Known limitation: with 4 ms reply deadlines a start-up beside Chromium and other jobs on this
                # 2-core machine can latch a communication trip; the operator's reset clears it.
                if page.text_content("#trip-status") != "OK":
                    page.click("#reset")
                    page.wait_for_function("document.getElementById('trip-status').textContent === 'OK'",
                                           timeout=3000)
                time.sleep(0.5)
                x0, _ = _marker(page)
                w0 = float(page.text_content("#omega-value"))
                assert page.text_content("#wind-value") == "9.00"
                # out of range: refused on the page, loop unchanged
                page.fill("#wind-number", "35")
                page.click("#wind-set")
                assert "expected 0–20 m/s" in page.text_content("#message")
                # a new wind from the page: the loop follows, λ jumps down, the rotor accelerates
                page.fill("#wind-number", "12")
                page.click("#wind-set")
                page.wait_for_function("document.getElementById('wind-value').textContent === '12.00'",
                                       timeout=3000)
                time.sleep(1.5)
                x1, _ = _marker(page)
                w1 = float(page.text_content("#omega-value"))
                assert x1 < x0 - 0.3, (x0, x1)
                assert w1 > w0 + 0.5, (w0, w1)
                n = page.evaluate("() => document.getElementById('speed').data[0].x.length")
                assert n > 10
                page.screenshot(path=str(tmp_path / "dashboard.png"))
                shutil.copy(tmp_path / "dashboard.png", os.path.join(tempfile.gettempdir(),
                                                                      "windcontrol_dashboard.png"))
                page.click("#estop")
                page.wait_for_function("document.getElementById('trip-status').textContent.includes('e-stop')",
                                       timeout=3000)
                # kill -9 the loop: the page shows it dead within 1 s
                os.kill(loop_pid, signal.SIGKILL)
                t = time.monotonic()
                page.wait_for_function("document.getElementById('loop-status').textContent === 'LOOP DEAD'",
                                       timeout=3000, polling=20)
                assert time.monotonic() - t < 1.0
            finally:
                browser.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
