"""Wind synthesis timings: a 600 s, 100 Hz Kaimal series, and a batch of 1000 seeds.

Run: ``.venv/bin/python benchmarks/bench_wind.py``. Prints wall and CPU time (best of several repeats).
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import windcontrol  # noqa: F401  (float64)
from windcontrol.models import wind

MEAN, DURATION, DT, HUB = 11.4, 600.0, 0.01, 90.0


def best(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Best wall and CPU time of ``repeat`` calls [s]."""
    walls, cpus = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus)


def main() -> None:
    n = int(round(DURATION / DT)) + 1
    cpu_name = platform.processor() or platform.machine()
    print(f"machine: {cpu_name}, {os.cpu_count()} CPUs, Python {platform.python_version()}")
    wall, cpu = best(lambda: wind.kaimal(MEAN, DURATION, DT, 1, hub_height=HUB), 20)
    print(f"kaimal 600 s @ 100 Hz ({n} samples): wall {wall * 1e3:.1f} ms, CPU {cpu * 1e3:.1f} ms")
    seeds = list(range(1000))
    wall, cpu = best(lambda: wind.kaimal_batch(MEAN, DURATION, DT, seeds, hub_height=HUB), 3)
    print(f"kaimal_batch 1000 seeds x {n} samples: wall {wall:.2f} s, CPU {cpu:.2f} s "
          f"({1000 * n / wall:.3g} samples/s, {1000 * n * 8 / 2**20:.0f} MiB of values)")
    wall, cpu = best(lambda: [wind.kaimal(MEAN, DURATION, DT, s, hub_height=HUB) for s in seeds], 1)
    print(f"1000 separate kaimal calls: wall {wall:.2f} s, CPU {cpu:.2f} s")
    wall, cpu = best(lambda: wind.first_order_turbulence(MEAN, 1.981, 29.8, DURATION, DT, 1), 20)
    print(f"first_order_turbulence 600 s @ 100 Hz: wall {wall * 1e3:.1f} ms, CPU {cpu * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
