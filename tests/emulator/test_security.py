"""Issue 19 end to end, on one real ``windcontrol emulate`` WITHOUT --token (the default page; virtual rig, loop
and dashboard processes) shared by the module, with the page in Debian's Chromium:

* the page itself still works without a token (wind, e-stop, reset from the page);
* a page on another origin (a second local web server, a real cross-origin attack in Chromium), a foreign
  ``Host`` and cross-origin requests cannot command the loop;
* foreign datagrams to every UDP port of the emulator's processes (there should be none left) change nothing: a
  latched e-stop stays latched, spoofed telemetry is not shown, a flood does not redirect the page's commands;
  only an authenticated reset (the CLI through the page's API) clears the e-stop;
* last (it ends the emulator): a hung parent (SIGSTOP) trips the loop, and ``kill -9`` of emulate leaves no
  orphan — within 1 s the rig has seen torque reference 0 and both children are gone; the log reads back whole.

Reply deadlines are 8 ms as in test_dashboard.py (Chromium and other jobs on a loaded 2-core machine). Waits are
polls with deadlines of several seconds; the only timing asserted is the issue's 1 s after kill -9.
"""

from __future__ import annotations

import csv
import http.server
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from windcontrol.emulator.rig import RigControl

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="needs Debian's chromium (make test installs it)")


def _get(url: str, path: str, headers: dict | None = None) -> dict:
    req = urllib.request.Request(url + path, headers=headers or {})
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read())


def _post(url: str, body: bytes | dict, headers: dict) -> int:
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    req = urllib.request.Request(url + "api/command", data=data, headers=headers, method="POST")
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code


def _command(url: str, body: dict) -> int:
    """A command as a program sends it: JSON with the page's CSRF token (from /api/session)."""
    csrf = _get(url, "api/session")["csrf"]
    return _post(url, body, {"Content-Type": "application/json", "X-CSRF-Token": csrf})


def _wait(pred, timeout: float, what: str) -> None:
    """Poll ``pred`` every 50 ms; fail naming ``what`` after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            pytest.fail(f"{what}: not within {timeout:g} s")
        time.sleep(0.05)


def _sample(url: str) -> dict:
    """The loop's latest sample, as the page's API reports it."""
    return _get(url, "api/status")["sample"]


def _gone(pid: int) -> bool:
    """No such process, or a zombie (re-parented to an init that has not reaped it yet)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except (FileNotFoundError, ProcessLookupError):
        return True


def _inet_sockets(pid: int) -> dict[str, list[int]]:
    """{'udp': [ports], 'tcp': [ports]} of the IPv4/IPv6 sockets process ``pid`` holds (from /proc)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out: dict[str, list[int]] = {"udp": [], "tcp": []}
    for kind in ("udp", "tcp"):
        for table in (f"/proc/{pid}/net/{kind}", f"/proc/{pid}/net/{kind}6"):
            for line in Path(table).read_text().splitlines()[1:]:
                f = line.split()
                if f[9] in inodes:
                    out[kind].append(int(f[1].rsplit(":", 1)[1], 16))
    return out


@pytest.fixture(scope="module")
def emulate(tmp_path_factory, free_port, drain):
    tmp = tmp_path_factory.mktemp("emulate-open")
    port = free_port()
    url = f"http://127.0.0.1:{port}/"
    proc = subprocess.Popen([sys.executable, "-m", "windcontrol.cli", "emulate", "--turbine", "small300w",
                             "--rig", "virtual", "--http", f"127.0.0.1:{port}", "--wind", "9",
                             "--io-timeout", "0.008", "--log", str(tmp / "log.csv"), "--log-dir", str(tmp / "logs")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    info = {"url": url, "port": port, "proc": proc, "tmp": tmp, "stderr": drain(proc.stderr)}
    try:
        ready = proc.stdout.readline().decode()
        assert "rig pid" in ready, ready + info["stderr"]()[-2000:]
        info["loop_pid"] = int(ready.split("loop pid")[1].split()[0])
        info["rig_pid"] = int(ready.split("rig pid")[1].split()[0])
        info["control"] = ready.split("control")[1].split()[0]
        _wait(lambda: _get(url, "api/status")["alive"], 60, "emulate up")
        yield info
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        for pid in (info.get("loop_pid"), info.get("rig_pid")):
            if pid is not None and not _gone(pid):
                os.kill(pid, signal.SIGKILL)  # our own grandchild, only if it outlived emulate


@pytest.fixture(scope="module")
def browser(emulate):
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="chromium-")
    pw = sync_playwright().start()
    ctx = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, args=ARGS,
                                                viewport={"width": 1400, "height": 900})
    try:
        yield ctx
    finally:
        ctx.close()
        pw.stop()
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="module")
def page(browser, emulate):
    pg = browser.new_page()
    pg.goto(emulate["url"])
    pg.wait_for_function("document.getElementById('loop-status').textContent === 'LOOP ALIVE'", timeout=15000)
    return pg


def _untrip(url: str) -> None:
    end = time.monotonic() + 10
    while _sample(url)["tripped"]:  # a reset is refused while the drive misses replies: send it again
        assert time.monotonic() < end, f"trip {_sample(url)['trip_cause']!r} not reset within 10 s"
        assert _command(url, {"cmd": "reset"}) == 200
        time.sleep(0.3)


def test_page_works_without_token(page, emulate):
    url = emulate["url"]
    _untrip(url)
    page.fill("#wind-number", "10.5")
    page.click("#wind-set")
    _wait(lambda: _sample(url)["wind"] == 10.5, 5, "wind 10.5 from the page")
    page.click("#estop")
    page.wait_for_function("document.getElementById('trip-status').textContent === 'TRIPPED: e-stop'",
                           timeout=5000)
    assert _sample(url)["torque_cmd"] == 0.0
    page.click("#reset")
    page.wait_for_function("document.getElementById('trip-status').textContent === 'OK'", timeout=5000)
    page.fill("#wind-number", "9")
    page.click("#wind-set")
    _wait(lambda: _sample(url)["wind"] == 9.0, 5, "wind 9 from the page")


EVIL = """<!doctype html><html><body><script>
const target = "127.0.0.1:%d";
// a "simple" cross-origin request: no preflight, the browser sends it, the page cannot read the answer
fetch("http://" + target + "/api/command", {method: "POST", mode: "no-cors",
      headers: {"Content-Type": "text/plain"}, body: JSON.stringify({cmd: "wind", value: 3.3})})
  .finally(() => { document.title += " posted"; });
// the CSRF token is not readable from here (no CORS): this fetch fails
fetch("http://" + target + "/api/session").then(() => { document.title += " READ-CSRF"; },
                                                () => { document.title += " no-csrf"; });
const ws = new WebSocket("ws://" + target + "/ws");
ws.onopen = () => { document.title += " OPEN";
  for (const c of [{cmd: "wind", value: 4.4}, {cmd: "estop"}, {cmd: "reset"}]) { ws.send(JSON.stringify(c)); } };
ws.onclose = (e) => { document.title += " closed"; };
</script></body></html>"""


def test_cross_origin_page_and_foreign_host_cannot_command(browser, page, emulate, free_port):
    url, port = emulate["url"], emulate["port"]
    _untrip(url)
    assert _sample(url)["wind"] == 9.0
    body = (EVIL % port).encode()

    class Evil(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802  (http.server's name)
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    evil = http.server.ThreadingHTTPServer(("127.0.0.1", free_port()), Evil)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    try:
        pg = browser.new_page()
        pg.goto(f"http://127.0.0.1:{evil.server_address[1]}/")  # another port: another origin
        pg.wait_for_function("document.title.includes('posted') && document.title.includes('csrf') && "
                             "document.title.includes('closed')", timeout=10000)
        title = pg.title()
        pg.close()
    finally:
        evil.shutdown()
        evil.server_close()
    assert "OPEN" not in title and "READ-CSRF" not in title, title  # handshake refused, token unreadable
    time.sleep(0.3)  # whatever was sent has had 30 loop periods to arrive
    s = _sample(url)
    assert s["wind"] == 9.0 and not s["tripped"], s
    # by hand: the reproductions
    assert _post(url, {"cmd": "wind", "value": 3.3}, {"Content-Type": "text/plain",
                                                      "Origin": "http://evil.example"}) == 403
    csrf = _get(url, "api/session")["csrf"]
    assert _post(url, {"cmd": "wind", "value": 3.3}, {"Content-Type": "application/json", "X-CSRF-Token": csrf,
                                                      "Origin": "http://evil.example"}) == 403
    with pytest.raises(urllib.error.HTTPError) as exc:
        _get(url, "api/status", headers={"Host": "evil.example"})  # DNS rebinding: a foreign name for our address
    assert exc.value.code == 421
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    with pytest.raises(InvalidStatus):
        with connect(f"ws://127.0.0.1:{port}/ws?csrf={csrf}", origin="http://evil.example", open_timeout=5) as ws:
            ws.send(json.dumps({"cmd": "estop"}))
    assert _post(url, b"[" * 100_000, {"Content-Type": "application/json", "X-CSRF-Token": csrf}) == 400
    time.sleep(0.2)
    s = _sample(url)
    assert s["wind"] == 9.0 and not s["tripped"], s


def test_foreign_datagrams_change_nothing_and_only_an_authenticated_reset_clears(page, emulate):
    url = emulate["url"]
    _untrip(url)
    assert _command(url, {"cmd": "estop"}) == 200
    _wait(lambda: _sample(url)["trip_cause"] == "e-stop", 5, "e-stop latched")
    pids = {"emulate": emulate["proc"].pid, "loop": emulate["loop_pid"]}
    socks = {name: _inet_sockets(pid) for name, pid in pids.items()}
    # nothing to spoof: the loop holds no IP socket at all, the dashboard only its HTTP port (and connections)
    assert socks["loop"] == {"udp": [], "tcp": []}, socks
    assert socks["emulate"]["udp"] == [] and emulate["port"] in socks["emulate"]["tcp"], socks
    import socket

    spoof = {"type": "sample", "t": 1.0, "wind": 17.7, "omega": 77.0, "tsr": 5.0, "cq": 0.1, "cp": 0.5,
             "tripped": 0, "trip_cause": "", "torque_cmd": 0.0, "speed_age": 0.0}
    ports = {p for s in socks.values() for p in s["udp"]}
    stop = threading.Event()

    def flood() -> None:  # what a hostile local process can do: every datagram to every UDP port, fast
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
            while not stop.is_set():
                for p in ports:
                    for msg in ({"cmd": "reset"}, {"cmd": "wind", "value": 4.4}, spoof):
                        u.sendto(json.dumps(msg).encode(), ("127.0.0.1", p))
                time.sleep(0.001)

    th = threading.Thread(target=flood, daemon=True)
    th.start()
    try:
        time.sleep(0.5)
        s = _sample(url)
        assert s["tripped"] and s["trip_cause"] == "e-stop" and s["wind"] == 9.0 and s["torque_cmd"] == 0.0, s
        assert page.text_content("#wind-value") == "9.00"  # no spoofed sample on the page
        for k in range(20):  # the issue: 20 of 20 page commands went to the spoofer during a flood
            wind = 8.0 + 0.05 * k
            assert _command(url, {"cmd": "wind", "value": wind}) == 200
            _wait(lambda w=wind: _sample(url)["wind"] == w, 3, f"the loop taking wind {wind}")
    finally:
        stop.set()
        th.join(5)
    assert _sample(url)["trip_cause"] == "e-stop"
    r = subprocess.run([sys.executable, "-m", "windcontrol.cli", "reset", "--http", f"127.0.0.1:{emulate['port']}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "trip cleared" in r.stdout, r.stderr
    assert not _sample(url)["tripped"]
    assert _command(url, {"cmd": "wind", "value": 9.0}) == 200


def test_hung_then_killed_parent_trips_and_leaves_no_orphan(page, emulate):
    """Last: SIGSTOP of emulate (hung parent) → the loop trips 'supervisor' after its 2 s heartbeat timeout (the
    rig sees torque reference 0; we allow 2 s + 6 s on a loaded machine) and keeps running; SIGCONT → an
    authenticated reset clears it. Then kill -9 of emulate → within 1 s (the issue's figure) the rig has seen
    torque reference 0 and the loop and the rig are gone; the CSV log reads back whole, its last row the
    zero-torque 'supervisor' tick."""
    url, proc = emulate["url"], emulate["proc"]
    _untrip(url)
    ctl = RigControl(emulate["control"])
    try:
        _wait(lambda: abs(ctl.state()["torque_ref"]) > 0.1, 10, "torque commanded on the rig")
        proc.send_signal(signal.SIGSTOP)
        try:
            _wait(lambda: ctl.state()["torque_ref"] == 0.0, 8, "torque reference 0 with the parent stopped")
            assert not _gone(emulate["loop_pid"])  # a hung parent trips the loop; it does not end it
        finally:
            proc.send_signal(signal.SIGCONT)
        # latched until reset: the first fresh sample after the stall must show it
        _wait(lambda: (st := _get(url, "api/status"))["alive"] and st["sample"]["trip_cause"] == "supervisor", 10,
              "the 'supervisor' trip shown after SIGCONT")
        _untrip(url)
        _wait(lambda: abs(ctl.state()["torque_ref"]) > 0.1, 10, "torque commanded again after the reset")
        seen: list[tuple[float, float]] = []

        def watch() -> None:  # the rig's own record, as fast as its control port answers, until it is gone
            try:
                while True:
                    seen.append((time.monotonic(), ctl.state()["torque_ref"]))
            except Exception:  # noqa: BLE001  (the rig ended: its pty is closed; any error ends the watch)
                return

        th = threading.Thread(target=watch, daemon=True)
        th.start()
        _wait(lambda: len(seen) > 3, 5, "rig polled")
        argv = Path(f"/proc/{emulate['rig_pid']}/cmdline").read_bytes().decode().split("\0")
        port_file = argv[argv.index("--port-file") + 1]
        t_kill = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        pids = (emulate["loop_pid"], emulate["rig_pid"])
        while not all(_gone(p) for p in pids) and time.monotonic() < t_kill + 5:
            time.sleep(0.01)
        t_gone = time.monotonic() - t_kill
        th.join(5)
    finally:
        ctl.close()
    proc.wait(5)
    assert all(_gone(p) for p in pids), f"orphans left: {[p for p in pids if not _gone(p)]} of {pids}; stderr: " \
        f"{emulate['stderr']()[-1500:]}"
    assert t_gone < 1.0, f"children gone only {t_gone:.2f} s after kill -9"
    assert [q for t, q in seen if t <= t_kill][-1] != 0.0  # it was driving until the kill
    # the rig's own last word (its control port may close before a poll lands: the rig stops 0.1 s after its
    # drive falls silent): torque reference 0, set within 1 s of the kill (CLOCK_MONOTONIC is system-wide)
    final = json.loads(Path(port_file + ".final").read_text())
    assert final["torque_ref"] == 0.0, (str(final), t_kill)
    assert 0.0 < final["torque_ref_since"] - t_kill < 1.0, (final, t_kill)
    after = [(t - t_kill, q) for t, q in seen if t > t_kill]
    assert all(q == 0.0 for dt, q in after if dt > final["torque_ref_since"] - t_kill), after[-5:]
    with open(emulate["tmp"] / "log.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert all(len(r) == len(rows[0]) for r in rows), "a torn line"
    last = dict(zip(rows[0], rows[-1], strict=True))
    assert last["tripped"] == "1" and last["trip_cause"] == "supervisor" and float(last["torque_cmd"]) == 0.0
