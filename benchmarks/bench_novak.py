"""Wall time of each stage of the Novak 1995 study at its default (demo) size.

Prints one line per stage and the total. Run: ``.venv/bin/python benchmarks/bench_novak.py``.
"""

from __future__ import annotations

import os
import platform
import tempfile
import time

import jax

from windcontrol.studies import novak1995 as nv


def main() -> None:
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
          f"JAX {jax.__version__} ({jax.default_backend()})")
    last = [time.perf_counter()]
    t0 = last[0]

    def stage(name: str) -> None:
        now = time.perf_counter()
        print(f"{name:>20s}: {now - last[0]:7.2f} s")
        last[0] = now

    with tempfile.TemporaryDirectory() as out:
        nv.run(nv.NovakSettings(), out, progress=stage)
    print(f"{'total':>20s}: {time.perf_counter() - t0:7.2f} s (after imports)")


if __name__ == "__main__":
    main()
