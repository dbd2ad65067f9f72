"""Benchmark: µs per step of the estimators, jitted, single run and a 1000-scenario batch under vmap.

    .venv/bin/python benchmarks/bench_estimation.py [--steps 20000] [--batch 1000] [--batch-steps 2000]

Each estimator runs inside ``lax.scan`` (single: one long record; batch: ``vmap`` over scenarios of a shorter
record). Timings are the best of 3 after a warm-up (compilation excluded). Cases:

* KF, 4 states (Novak drive train + wind state, 1 output): time-varying gain (P propagated) and stationary gain;
* EKF wind observer (Bottasso, nrel5mw cp table, with pitch, 10 s moving-average mean wind at dt = 0.01 s);
* RLS, 6 parameters (variable forgetting).

Targets (issue 6): EKF wind observer ≤ 10 µs/step single, ≤ 1 µs per scenario-step in a batch of 1000.
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

import windcontrol
from windcontrol.estimation import kalman as kf
from windcontrol.estimation import rls
from windcontrol.estimation import wind_observer as wo

DT = 0.01


def _best(fn: Callable[[], object], reps: int = 3) -> float:
    jax.block_until_ready(fn())
    best = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best


def _kf_case(stationary: bool):
    J_t, J_g, K_s, B_s, gamma, c, T_w = 1.4e5, 6.1e4, 1.2e7, 6.0e4, -7.1e4, 3.0e4, 5.0
    A = np.array([[(gamma - B_s) / J_t, B_s / J_t, -K_s / J_t, c / J_t], [B_s / J_g, -B_s / J_g, K_s / J_g, 0.0],
                  [1.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, -1.0 / T_w]])
    from windcontrol.linear import StateSpace, c2d

    sysd = c2d(StateSpace(A, np.array([[0.0], [-1.0 / J_g], [0.0], [0.0]]), np.array([[0.0, 1.0, 0.0, 0.0]]),
                          np.zeros((1, 1))), DT)
    p = kf.kalman_params(sysd.A, sysd.B, sysd.C, np.diag([1e-6, 1e-6, 1e-9, 0.05 * DT]), [[1e-4]],
                         stationary=stationary)

    def run(y, u):
        return jax.lax.scan(lambda s, m: kf.kalman_step(p, s, m), kf.kalman_init(p), (y, u))[1].x[-1]

    def data(shape, key):
        return (jax.random.normal(key, shape + (1,)), jax.random.normal(jax.random.fold_in(key, 1), shape + (1,)))

    return run, data


def _wind_case():
    t = windcontrol.load_turbine("nrel5mw")
    p = t.params
    obs = wo.bottasso_wind_ekf(p.cp_model, p.radius, p.rho, p.J_t + p.J_g, DT, use_pitch=True)

    def run(m):
        return jax.lax.scan(lambda s, mm: wo.bottasso_step(obs, s, mm), wo.bottasso_init(obs), m)[1].wind_eff[-1]

    def data(shape, key):
        n = jax.random.normal(key, shape + (3,))
        base = jnp.array([1.0, 3.0e6, 0.05])
        return (base * (1.0 + 0.01 * n),)

    return run, data


def _rls_case():
    p = rls.rls_params(6, forgetting=0.99, gamma=100.0, P0=10.0)

    def run(phi, y):
        return jax.lax.scan(lambda s, m: rls.rls_step(p, s, m), rls.rls_init(p), (phi, y))[1].theta[-1]

    def data(shape, key):
        phi = jax.random.normal(key, shape + (6,))
        return (phi, phi @ jnp.arange(1.0, 7.0) + 0.01 * jax.random.normal(jax.random.fold_in(key, 1), shape))

    return run, data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="steps of the single run")
    ap.add_argument("--batch", type=int, default=1000, help="scenarios in the batch")
    ap.add_argument("--batch-steps", type=int, default=2000, help="steps per scenario in the batch")
    args = ap.parse_args()
    key = jax.random.PRNGKey(0)
    cases = {"KF 4 states, time-varying gain": _kf_case(False), "KF 4 states, stationary gain": _kf_case(True),
             "EKF wind observer (Bottasso, nrel5mw)": _wind_case(), "RLS 6 parameters, variable forgetting":
             _rls_case()}
    print(f"# bench_estimation — {platform.machine()}, Python {platform.python_version()}, JAX {jax.__version__}, "
          f"{jax.devices()[0].platform.upper()}")
    print(f"single: {args.steps} steps; batch: {args.batch} scenarios × {args.batch_steps} steps; best of 3\n")
    print(f"| estimator | single [µs/step] | batch of {args.batch} [µs/scenario-step] |")
    print("|---|---:|---:|")
    for name, (run, data) in cases.items():
        d1 = data((args.steps,), key)
        single = jax.jit(run)
        t1 = _best(lambda single=single, d1=d1: single(*d1)) / args.steps
        db = data((args.batch, args.batch_steps), key)
        batched = jax.jit(jax.vmap(run))
        tb = _best(lambda batched=batched, db=db: batched(*db)) / (args.batch * args.batch_steps)
        print(f"| {name} | {t1 * 1e6:.2f} | {tb * 1e6:.3f} |")


if __name__ == "__main__":
    main()
