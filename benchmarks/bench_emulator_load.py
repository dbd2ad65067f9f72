"""Emulator load test (issue 19): 4 clients send 2,000 requests to the operator page's API of a running
``windcontrol emulate`` (virtual rig, 100 Hz loop, bound to 127.0.0.1 only) while the loop runs.

Each client is its own process with one keep-alive HTTP connection; 4 of every 5 requests are ``GET /api/status``
(the page's poll), 1 a ``POST /api/command`` wind command with the page's CSRF token. Reported: API latency
p50 / p99 / max, and the loop's period error |Δt − 10 ms| p50 / p99 / max from its own Parquet log (float64 tick
times) during the load and in an idle window of the same run before it (the ratio is what the load costs).
Targets: API p99 ≤ 20 ms, loop period p99 ≤ 2 ms.

Run: .venv/bin/python benchmarks/bench_emulator_load.py [EMULATE OPTIONS]   (prints a markdown table; about
1 min; extra arguments go to ``windcontrol emulate``, e.g. ``--no-realtime`` for the A/B)
"""

from __future__ import annotations

import http.client
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CLIENTS, REQUESTS = 4, 2000


def _status(port: int) -> dict:
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    c.request("GET", "/api/status")
    out = json.loads(c.getresponse().read())
    c.close()
    return out


def _client(port: int, n: int, csrf: str, seed: int) -> list[float]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    lat = []
    for k in range(n):
        t = time.perf_counter()
        if k % 5 == 4:
            body = json.dumps({"cmd": "wind", "value": 9.0 + 0.1 * ((k + seed) % 2)})
            conn.request("POST", "/api/command", body=body,
                         headers={"Content-Type": "application/json", "X-CSRF-Token": csrf})
        else:
            conn.request("GET", "/api/status")
        r = conn.getresponse()
        r.read()
        lat.append(time.perf_counter() - t)
        assert r.status == 200, r.status
    conn.close()
    return lat


def _period_err(t: np.ndarray) -> np.ndarray:
    return np.abs(np.diff(t) - 0.01)


def main() -> None:
    from windcontrol.emulator.parquet_log import read_parquet_log

    tmp = Path(tempfile.mkdtemp())
    log = tmp / "loop.parquet"
    proc = subprocess.Popen([sys.executable, "-m", "windcontrol.cli", "emulate", "--http", "127.0.0.1:0",
                             "--wind", "9", "--log", str(log), *sys.argv[1:]],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        line = proc.stdout.readline().decode()
        port = int(line.split()[1].rstrip("/").rsplit(":", 1)[1])
        end = time.monotonic() + 120
        while True:
            try:
                st = _status(port)
                if st["alive"] and (st["sample"] or {}).get("omega", 0) > 5:
                    break
            except OSError:
                pass
            assert time.monotonic() < end, "emulate did not come up"
            time.sleep(0.2)
        csrf = json.loads(_get(port, "/api/session"))["csrf"]
        t_idle0 = _status(port)["sample"]["t"]
        time.sleep(5.0)
        t_load0 = _status(port)["sample"]["t"]
        wall = time.perf_counter()
        with multiprocessing.get_context("spawn").Pool(CLIENTS) as pool:
            lats = pool.starmap(_client, [(port, REQUESTS // CLIENTS, csrf, i) for i in range(CLIENTS)])
        wall = time.perf_counter() - wall
        t_load1 = _status(port)["sample"]["t"]
        time.sleep(2.5)  # one more Parquet flush (once a second) so the load window is on disk
        load_avg = os.getloadavg()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
    df = read_parquet_log(log)
    t = df["t"].to_numpy()
    idle = _period_err(t[(t >= t_idle0) & (t < t_load0)])
    busy = _period_err(t[(t >= t_load0) & (t <= t_load1)])
    lat = np.concatenate(lats) * 1e3
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; load average during the run "
          f"{load_avg[0]:.1f} / {load_avg[1]:.1f} / {load_avg[2]:.1f} (1 / 5 / 15 min)\n")
    print(f"{CLIENTS} clients, {len(lat)} requests in {wall:.2f} s ({len(lat) / wall:.0f} req/s): API latency "
          f"p50 {np.percentile(lat, 50):.2f} ms, p99 {np.percentile(lat, 99):.2f} ms, max {lat.max():.2f} ms "
          f"(target p99 ≤ 20 ms)\n")
    print("| loop window | ticks | period err p50 / p99 / max [ms] |\n|---|---|---|")
    for name, e in (("idle (5 s before)", idle), ("under the load", busy)):
        e = e * 1e3
        print(f"| {name} | {e.size + 1} | {np.percentile(e, 50):.3f} / {np.percentile(e, 99):.3f} / "
              f"{e.max():.3f} |")
    print(f"\nloop period p99 under load / idle: {np.percentile(busy, 99) / np.percentile(idle, 99):.2f} "
          f"(target p99 under load ≤ 2 ms)")


def _get(port: int, path: str) -> bytes:
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    c.request("GET", path)
    out = c.getresponse().read()
    c.close()
    return out


if __name__ == "__main__":
    main()
