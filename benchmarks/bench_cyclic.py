"""Benchmark: the cyclic-pitch comparison (issue 13) — design times and the study figures of
:func:`windcontrol.control.ipc.compare_cyclic` for each feed-forward variant and plant.

    .venv/bin/python benchmarks/bench_cyclic.py [--quick]

NREL 5-MW at 16 m/s, α = 0.2, κ = 0.05, tower shadow 0.1 / 0.25 rad, 5° up-tilt (the default plant), 30 s
non-linear run with metrics over its second half, plus the closed-loop periodic orbit (:func:`ipc.orbit_metrics`).
Rows: feedback only (``feedforward="none"``) and the default closed-loop feed-forward; the latter also without tilt
and at half the shear and shadow (``--quick`` skips these two). Deterministic (seeded initial deviations).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np

import windcontrol  # noqa: F401  (float64)
from windcontrol.control import ipc
from windcontrol.models.turbine import load_turbine

_METHODS = ("periodic", "sampled", "averaged", "collective")


def _row(tag: str, out: dict) -> None:
    m = out["metrics"]

    def four(get, fmt):
        return " / ".join(format(get(m[k]), fmt) for k in _METHODS)

    print(f"| {tag}: 1P p2p run [MN m] (a / b / c / collective) | {four(lambda v: v['p2p_1p'] / 1e6, '.4f')} |")
    print(f"| {tag}: pitch duty run [°/s] | {four(lambda v: math.degrees(v['pitch_duty']), '.3f')} |")
    print(f"| {tag}: 1P p2p orbit [MN m] | {four(lambda v: v['orbit']['p2p_1p'] / 1e6, '.4f')} |")
    print(f"| {tag}: orbit cost [1/s] | {four(lambda v: v['orbit']['cost'], '.4f')} |")
    print(f"| {tag}: forced_lq_cost [1/s] | {four(lambda v: v['forced_cost'], '.4f')} |")
    print(f"| {tag}: transient LQ cost, 8 x₀ | {four(lambda v: float(np.sum(v['linear_cost'])), '.2f')} |")
    ex = " / ".join(f"{100 * m[k]['excess_1p_at_equal_duty']:+.2f} %" for k in ("sampled", "averaged"))
    print(f"| {tag}: 1P p2p at (a)'s duty, (b) / (c) vs (a) | {ex} |")
    it = " / ".join(str(out["designs"][k].ff_iterations) for k in _METHODS)
    print(f"| {tag}: closed-loop iterations | {it} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the no-tilt and half-shear variants")
    args = ap.parse_args()
    print(f"# {time.strftime('%Y-%m-%d')} {platform.node()} {platform.processor() or platform.machine()} "
          f"cpus={os.cpu_count()}")
    tb = load_turbine("nrel5mw")
    plant = ipc.ipc_plant(tb)
    ipc.periodic_trim(plant, tb, 16.0)  # trim + compile outside the timings
    print("| design (default plant) | wall time [s] |\n|---|---|")
    for ff in ("none", "closed-loop"):
        for k in _METHODS:
            t0 = time.perf_counter()
            getattr(ipc, f"{k}_lqr")(plant, tb, 16.0, feedforward=ff)
            print(f"| {k}, feedforward={ff} | {time.perf_counter() - t0:.2f} |")
    print("\n| comparison | figure |\n|---|---|")
    _row("feedback only, tilt 5°", ipc.compare_cyclic(tb, 16.0, duration=30.0, feedforward="none", plant=plant))
    t0 = time.perf_counter()
    out = ipc.compare_cyclic(tb, 16.0, duration=30.0, plant=plant)
    wall = time.perf_counter() - t0
    _row("closed-loop ff, tilt 5°", out)
    print(f"| closed-loop ff: compare_cyclic wall time | {wall:.1f} s |")
    vs, vc = out["shear_true"]
    es, ec = out["shear_estimate"]
    print(f"| rotor as sensor V_s / V_c [m/s] (true {vs:.3f} / {vc:.3f}) | {es:.3f} / {ec:.3f} |")
    if not args.quick:
        _row("closed-loop ff, tilt 0", ipc.compare_cyclic(tb, 16.0, duration=30.0, plant=ipc.ipc_plant(tb, tilt=0.0)))
        _row("closed-loop ff, half shear/shadow", ipc.compare_cyclic(
            tb, 16.0, duration=30.0, plant=ipc.ipc_plant(tb, shear=0.1, shear_h=0.025, shadow=0.05)))


if __name__ == "__main__":
    main()
