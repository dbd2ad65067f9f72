"""Wall and CPU time of the full-range operation study, ``--quick`` and full size, each in a fresh process (so each
pays its own compilations, as the CLI does), with the load average before and after.

Targets (issue 24): quick ≤ 60 s, full ≤ 5 min. Run: ``.venv/bin/python benchmarks/bench_full_range.py``.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time


def _one(quick: bool) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "windcontrol.cli", "study", "full-range", "--out", out] + (["--quick"] if quick
                                                                                                 else [])
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    print(f"{os.cpu_count()} CPUs, load average before {os.getloadavg()[0]:.1f}")
    for quick, target in ((True, 60.0), (False, 300.0)):
        wall, cpu = _one(quick)
        print(f"full-range {'--quick' if quick else 'full   '}: wall {wall:6.1f} s, CPU {cpu:6.1f} s "
              f"(target {target:g} s wall) — load average now {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
