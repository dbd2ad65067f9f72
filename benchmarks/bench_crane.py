"""Crane-swing benchmark: time of each study stage (quick size), µs per step of the EKF with the mass state, and
the study's findings (the source's results as inequalities) on that run.

Run: ``.venv/bin/python benchmarks/bench_crane.py`` (prints a markdown table).
"""

from __future__ import annotations

import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

import windcontrol  # noqa: F401  (float64)
from windcontrol.estimation.ekf import ekf_init, ekf_step
from windcontrol.models.hydraulic import load_crane, reference_pressures
from windcontrol.studies import crane
from windcontrol.studies import crane_control as cc


def bench_stages() -> tuple[list[tuple[str, float]], list[dict]]:
    marks: list[tuple[str, float]] = []
    t0 = time.perf_counter()

    def on(stage: str) -> None:
        marks.append((stage, time.perf_counter()))

    with tempfile.TemporaryDirectory() as out:
        res = crane.run(crane.CraneSettings.quick(seed=1), out, progress=on)
    rows, prev = [], t0
    for stage, t in marks:
        rows.append((stage, t - prev))
        prev = t
    rows.append(("total", prev - t0))
    return rows, res.findings


def bench_ekf(n: int = 20000) -> tuple[float, float]:
    spec = load_crane()
    p1, p2 = reference_pressures(spec.params, 0.0, 0.0, 60e5)
    ek = cc.crane_ekf(spec, 0.01, [p1, p2, 0.175, 0.0], 4e6, known_mass=False)
    rng = np.random.default_rng(0)
    y = jnp.asarray(np.column_stack([np.full(n, p1 / cc.P_SCALE), np.full(n, p2 / cc.P_SCALE),
                                     0.175 + 1e-4 * rng.standard_normal(n), np.zeros(n)]))
    u = jnp.zeros((n, 3))

    @jax.jit
    def scan(y, u):
        return jax.lax.scan(lambda s, m: ekf_step(ek, s, m), ekf_init(ek), (y, u))[1].x

    t0 = time.perf_counter()
    scan(y, u).block_until_ready()
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    scan(y, u).block_until_ready()
    return (time.perf_counter() - t0) / n * 1e6, t_first


def main() -> None:
    us, first = bench_ekf()
    print("| quantity | value |")
    print("|---|---|")
    print(f"| EKF with mass state (5 states, RK4, jacfwd Jacobians), per step under lax.scan | {us:.1f} µs |")
    print(f"| EKF scan of 20,000 steps incl. compilation | {first:.2f} s |")
    stages, found = bench_stages()
    for stage, dt in stages:
        print(f"| study (quick) stage: {stage} | {dt:.1f} s |")
    print()
    print("| finding (quick, seed 1) | value | criterion | holds |")
    print("|---|---|---|---|")
    for r in found:
        print(f"| {r['claim']} | {r['value']} | {r['criterion']} | {'yes' if r['holds'] else 'no'} |")


if __name__ == "__main__":
    main()
