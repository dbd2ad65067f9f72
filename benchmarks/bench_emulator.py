"""Emulator benchmark: loop period error at 100 Hz and 1 kHz against the virtual rig, serial round trips, CPU, and
the start-up of the e-stop CLI (``windcontrol estop --help`` and an e-stop to an unreachable dashboard, which
exits 2 after its start-up and one refused connection).

Run: .venv/bin/python benchmarks/bench_emulator.py   (prints a markdown table)
"""

from __future__ import annotations

import resource
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from windcontrol.emulator.devices import MentorDrive
from windcontrol.emulator.loop import EmulatorConfig, LoopProcessSpec, build_emulator
from windcontrol.emulator.rig import RigControl
from windcontrol.emulator.session import start_virtual_rig, stop_process


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _proc_cpu(pid: int) -> float:
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / 100.0


def _cli_startup(runs: int = 5) -> dict[str, list[float]]:
    exe = shutil.which("windcontrol", path=str(Path(sys.executable).parent)) or "windcontrol"
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    cases = {"estop --help": [exe, "estop", "--help"],
             "estop, unreachable dashboard": [exe, "estop", "--http", f"127.0.0.1:{port}"]}
    out = {}
    for name, cmd in cases.items():
        walls = []
        for _ in range(runs):
            t0 = time.perf_counter()
            subprocess.run(cmd, capture_output=True, check=False)
            walls.append(time.perf_counter() - t0)
        out[name] = walls
    return out


def main() -> None:
    tmp = Path(tempfile.mkdtemp())
    proc, ports = start_virtual_rig(tmp / "ports.json", seed=1)
    ctl = RigControl(ports["control"])
    try:
        rows = []
        for rate, seconds in ((100, 5.0), (1000, 3.0)):
            ctl.reset()
            emu = build_emulator(LoopProcessSpec("small300w", ports, EmulatorConfig(period=1.0 / rate, wind=9.0)))
            emu.setup()
            ctl.set("omega", 56.5)
            c0, r0, t0 = _cpu(), _proc_cpu(proc.pid), time.monotonic()
            emu.run(seconds)
            wall = time.monotonic() - t0
            s = emu.stats.summary()
            rows.append((rate, s, (_cpu() - c0) / wall, (_proc_cpu(proc.pid) - r0) / wall))
            emu.shutdown()
        ctl.reset()
        d = MentorDrive(ports["drive"], timeout=0.05, framing="8N1")
        d.setup()
        rt = []
        for _ in range(1000):
            t = time.perf_counter()
            d.read_speed()
            rt.append(time.perf_counter() - t)
        d.close()
    finally:
        ctl.close()
        stop_process(proc)
    print("| rate | ticks | overruns | period err mean / p50 / p99 / max [ms] | late p99 [ms] | loop CPU | rig CPU |")
    print("|---|---|---|---|---|---|---|")
    for rate, s, cl, cr in rows:
        print(f"| {rate} Hz | {s['ticks']} | {s['overruns']} | {s['period_err_mean'] * 1e3:.3f} / "
              f"{s['period_err_p50'] * 1e3:.3f} / {s['period_err_p99'] * 1e3:.3f} / {s['period_err_max'] * 1e3:.3f}"
              f" | {s['late_p99'] * 1e3:.3f} | {cl:.0%} | {cr:.0%} |")
    rt = np.array(rt) * 1e3
    print(f"\nMentor 03.03 read round trip over a pty (1000 reads): p50 {np.percentile(rt, 50):.3f} ms, "
          f"p99 {np.percentile(rt, 99):.3f} ms, max {rt.max():.3f} ms")
    print("\n| CLI start-up (5 runs) | wall min / median [s] |\n|---|---|")
    for name, walls in _cli_startup().items():
        print(f"| `windcontrol {name}` | {min(walls):.3f} / {float(np.median(walls)):.3f} |")


if __name__ == "__main__":
    main()
