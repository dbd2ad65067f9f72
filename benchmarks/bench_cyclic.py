"""Benchmark: the cyclic-pitch comparison (issue 13) — design times and the study figures of
:func:`windcontrol.tuning.cyclic.compare_cyclic` for each feed-forward variant and plant.

    .venv/bin/python benchmarks/bench_cyclic.py [--quick]

NREL 5-MW at 16 m/s, α = 0.2, κ = 0.05, tower shadow 0.1 / 0.25 rad, 5° up-tilt (the default plant), 30 s
non-linear run with metrics over its second half, plus the closed-loop periodic orbit (:func:`cyclic.orbit_metrics`).
Rows: feedback only (``feedforward="none"``) and the default closed-loop feed-forward; the latter also without tilt
and at half the shear and shadow (``--quick`` skips these two). Deterministic (seeded initial deviations).

Then the designs in turbulent sheared wind (:func:`cyclic.turbulent_loads`: Kaimal classes C and A at 16 m/s, 4 seeded
200 s records, the last 180 s) for both variants and the three plants (``--quick``: the default plant, class C).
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
from windcontrol.linear.periodic import periodic_trim
from windcontrol.models.rotor import ipc_plant
from windcontrol.models.turbine import load_turbine
from windcontrol.tuning import cyclic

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


def _turbulent_rows(tag: str, designs: dict, plant, tb, classes: tuple[str, ...]) -> None:
    for tc in classes:
        t0 = time.perf_counter()
        m = cyclic.turbulent_loads(designs, plant, tb, turbulence_class=tc)["metrics"]
        wall = time.perf_counter() - t0
        a = m["periodic"]
        cells = []
        for q, name in (("rms_moment", "RMS M"), ("del_moment", "DEL10 M"), ("cost", "cost"), ("pitch_duty", "duty")):
            rel = [f"{100 * (m[k][q].mean() / a[q].mean() - 1):+.3f} % ({int(np.sum(m[k][q] > a[q]))}/4)"
                   for k in ("sampled", "averaged")]
            cells.append(f"{name} {rel[0]} / {rel[1]}")
        col = m["collective"]
        print(f"| {tag}, turbulence {tc}: (b) / (c) vs (a), mean of 4 records (records above (a)) | "
              f"{'; '.join(cells)} |")
        print(f"| {tag}, turbulence {tc}: (a) RMS / DEL10 root moment [MN m], collective over (a) | "
              f"{a['rms_moment'].mean() / 1e6:.4f} / {a['del_moment'].mean() / 1e6:.4f}; "
              f"×{col['rms_moment'].mean() / a['rms_moment'].mean():.2f} / "
              f"×{col['del_moment'].mean() / a['del_moment'].mean():.2f} (turbulent_loads {wall:.1f} s) |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the no-tilt and half-shear variants")
    args = ap.parse_args()
    print(f"# {time.strftime('%Y-%m-%d')} {platform.node()} {platform.processor() or platform.machine()} "
          f"cpus={os.cpu_count()}")
    tb = load_turbine("nrel5mw")
    plant = ipc_plant(tb)
    periodic_trim(plant, tb, 16.0)  # trim + compile outside the timings
    print("| design (default plant) | wall time [s] |\n|---|---|")
    for ff in ("none", "closed-loop"):
        for k in _METHODS:
            t0 = time.perf_counter()
            getattr(ipc, f"{k}_lqr")(plant, tb, 16.0, feedforward=ff)
            print(f"| {k}, feedforward={ff} | {time.perf_counter() - t0:.2f} |")
    print("\n| comparison | figure |\n|---|---|")
    fb = cyclic.compare_cyclic(tb, 16.0, duration=30.0, feedforward="none", plant=plant)
    _row("feedback only, tilt 5°", fb)
    t0 = time.perf_counter()
    out = cyclic.compare_cyclic(tb, 16.0, duration=30.0, plant=plant)
    wall = time.perf_counter() - t0
    _row("closed-loop ff, tilt 5°", out)
    print(f"| closed-loop ff: compare_cyclic wall time | {wall:.1f} s |")
    vs, vc = out["shear_true"]
    es, ec = out["shear_estimate"]
    print(f"| rotor as sensor V_s / V_c [m/s] (true {vs:.3f} / {vc:.3f}) | {es:.3f} / {ec:.3f} |")
    variants = {}
    if not args.quick:
        for tag, pl in (("tilt 0", ipc_plant(tb, tilt=0.0)),
                        ("half shear/shadow", ipc_plant(tb, shear=0.1, shear_h=0.025, shadow=0.05))):
            o = cyclic.compare_cyclic(tb, 16.0, duration=30.0, plant=pl)
            _row(f"closed-loop ff, {tag}", o)
            variants[tag] = (pl, o["designs"])
    classes = ("C",) if args.quick else ("C", "A")
    _turbulent_rows("feedback only, tilt 5°", fb["designs"], plant, tb, classes)
    _turbulent_rows("closed-loop ff, tilt 5°", out["designs"], plant, tb, classes)
    for tag, (pl, ds) in variants.items():
        none = {k: getattr(ipc, f"{k}_lqr")(pl, tb, 16.0, feedforward="none") for k in _METHODS}
        _turbulent_rows(f"feedback only, {tag}", none, pl, tb, classes)
        _turbulent_rows(f"closed-loop ff, {tag}", ds, pl, tb, classes)


if __name__ == "__main__":
    main()
