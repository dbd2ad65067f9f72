"""Benchmark: time per NMPC activation and per RAPC step (issue 13), jitted, compilation excluded.

    .venv/bin/python benchmarks/bench_mpc.py [--calls 200]

NMPC: 6-state reduced NREL 5-MW model, dt = Ts = 0.1 s (10 Hz activation), Tp = 2 s (20 prediction steps, 2 RK4
sub-steps each), 3 projected Gauss–Newton iterations (40 decision variables, Jacobian by ``jax.jacfwd``). RAPC: the
same model + 6-neuron defect network identified by the EKF (50 weights) + one Adam step on the 58 control-network
weights through a 20-step rollout. Each call is one jitted ``controller.step`` from Python (dispatch included), the
median of ``--calls`` calls after a warm-up, on a trimmed 15 m/s state with a moving wind.

Target (issue 13): ≤ 5 ms per NMPC activation at 10 Hz.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import windcontrol
from windcontrol.control import mpc, rapc, reduced
from windcontrol.models.turbine import load_turbine


def _time_steps(ctrl, calls: int) -> tuple[float, float]:
    step = jax.jit(ctrl.step)
    state = ctrl.init(ctrl.params)
    x, _ = ctrl.reference.trim(15.0)
    t0 = time.perf_counter()
    state, u = step(ctrl.params, state, jnp.concatenate([jnp.asarray(x), jnp.array([15.0])]), 0.0)
    jax.block_until_ready(u)
    compile_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    times = []
    for k in range(calls):
        m = jnp.asarray(np.concatenate([x, [15.0 + rng.normal(0, 1.0)]]))
        t0 = time.perf_counter()
        state, u = step(ctrl.params, state, m, 0.1 * k)
        jax.block_until_ready(u)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e3, compile_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=200)
    args = ap.parse_args()
    tb = load_turbine("nrel5mw")
    print(f"windcontrol {windcontrol.__version__}, JAX {jax.__version__} ({jax.default_backend()}), "
          f"Python {platform.python_version()}, {platform.machine()}, load average {os.getloadavg()[0]:.1f}")
    rows = []
    for it in (1, 3, 5):
        c = mpc.nmpc(tb, mpc.NMPCSettings(n_iter=it))
        ms, comp = _time_steps(c, args.calls)
        rows.append((f"NMPC activation, 6 states, Tp = 2 s, {it} GN iteration(s)", ms, comp))
    c = mpc.nmpc(tb, mpc.NMPCSettings(Tp=4.0))
    rows.append(("NMPC activation, 6 states, Tp = 4 s, 3 GN iterations", *_time_steps(c, args.calls)))
    r = rapc.rapc(tb)
    rows.append(("RAPC step (EKF on 50 weights + Adam on 58, Tp = 2 s)", *_time_steps(r, args.calls)))
    lq = reduced.reference_lqr(tb, 0.1)

    class _Wrap:  # the LQR has no .reference; time it through the same helper
        def __init__(self, ctrl):
            self.step, self.init, self.params, self.reference = ctrl.step, ctrl.init, ctrl.params, ctrl

    rows.append(("reference LQR step (schedule lookup)", *_time_steps(_Wrap(lq), args.calls)))
    print(f"load average after: {os.getloadavg()[0]:.1f}")
    print(f"{'case':<62} {'ms/call (median)':>17} {'compile s':>10}")
    for name, ms, comp in rows:
        print(f"{name:<62} {ms:>17.3f} {comp:>10.1f}")


if __name__ == "__main__":
    main()
