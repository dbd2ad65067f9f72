"""Benchmark of windcontrol.ident on 12,000 samples of Novak's 3rd-order ARMAX model (SPEC §2).

Fits ARX(3,3,1), ARMAX(3,3,2,1), OE(3,3,1), BJ(3,2,3,3,1) and N4SID(order 3) and reports the wall time of
the first call and the best of five repeats, plus the identified resonance (ωn, ζ) against the truth.
SIPPY (``sippy_unipi``) and ``nfoursid`` are timed on the same data when they are importable (they are
not dependencies of windcontrol; install them into a separate environment for the comparison).

Also (issue 23) the grey box with a disturbance model on 12,000 samples of the nwp400 two-mass train in
closed loop with a coloured wind torque (``--greybox-only`` for that row alone).

Run: ``.venv/bin/python benchmarks/bench_ident.py [--samples 12000] [--repeats 5] [--greybox-only]``
"""

from __future__ import annotations

import os

# One BLAS thread unless the caller says otherwise: on this 2-core machine, shared with other jobs,
# multi-threaded OpenBLAS made the small tall least-squares problems 5–10× slower (thread contention).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402

import windcontrol  # noqa: E402
from windcontrol.ident import ARMAX, ARX, BJ, N4SID, OE, IdData, prbs  # noqa: E402
from windcontrol.linear import modes  # noqa: E402

A = np.array([1.0, -2.27, 2.19, -0.91])
B = np.array([0.0, 0.26, -0.45, 0.24])
C = np.array([1.0, -1.46, 0.78])
DT = 0.05


def novak_data(n: int, seed: int = 0) -> IdData:
    rng = np.random.default_rng(seed)
    u = prbs(n, n_bits=10, clock_period=2, seed=3)
    e = 0.05 * rng.standard_normal(n)
    y = scipy.signal.lfilter(B, A, u) + scipy.signal.lfilter(C, A, e)
    return IdData(y=y, u=u, dt=DT)


def resonance(ss) -> tuple[float, float]:
    m = modes(ss).oscillatory()
    return (float(m.wn[0]), float(m.zeta[0])) if m.wn.size else (float("nan"), float("nan"))


def timed(fn, repeats: int) -> tuple[float, float, object]:
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    best = first
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return first, best, out


def sippy_rows(data: IdData, repeats: int) -> list[tuple[str, float, float, tuple[float, float]]]:
    if importlib.util.find_spec("sippy_unipi") is None:
        return []
    from sippy_unipi import system_identification

    y, u = data.y[:, 0], data.u[:, 0]
    rows = []
    cases = [("ARX", dict(ARX_orders=[3, 3, 1])), ("ARMAX", dict(ARMAX_orders=[3, 3, 2, 1])),
             ("N4SID", dict(SS_fixed_order=3))]
    if importlib.util.find_spec("casadi") is not None:
        cases += [("OE", dict(OE_orders=[3, 3, 1])), ("BJ", dict(BJ_orders=[3, 2, 3, 3, 1]))]
    for name, kw in cases:
        def fit(name=name, kw=kw):
            return system_identification(y, u, name, tsample=DT, **kw)
        first, best, m = timed(fit, 0)  # one call: these take seconds to minutes
        from windcontrol.linear import StateSpace

        if name == "N4SID":
            ss = StateSpace(m.A, m.B, m.C, m.D, DT)
        else:
            ss = StateSpace.from_control(m.G)
        rows.append((f"SIPPY {name}", first, best, resonance(ss)))
    return rows


def nfoursid_rows(data: IdData, repeats: int) -> list[tuple[str, float, float, tuple[float, float]]]:
    if importlib.util.find_spec("nfoursid") is None:
        return []
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    df = pd.DataFrame({"u": data.u[:, 0], "y": data.y[:, 0]})

    def fit():
        nf = NFourSID(df, output_columns=["y"], input_columns=["u"], num_block_rows=20)
        nf.subspace_identification()
        ss, _ = nf.system_identification(rank=3)
        return ss

    first, best, ss = timed(fit, 0)
    from windcontrol.linear import StateSpace

    return [("nfoursid N4SID", first, best, resonance(StateSpace(ss.a, ss.b, ss.c, ss.d, DT)))]


def greybox_rows(n: int, repeats: int) -> list[tuple[str, float, float, tuple[float, float]]]:
    """Issue 23: GreyBox(noise_model="disturbance") on n samples of the nwp400 two-mass train in closed loop
    with a first-order wind torque (the test generator of tests/ident/conftest.py), 5 physical + 2 noise
    parameters; target ≤ 2 s after compilation."""
    import importlib.util as iu
    from pathlib import Path

    spec = iu.spec_from_file_location("ident_conftest", Path(__file__).parents[1] / "tests/ident/conftest.py")
    mod = iu.module_from_spec(spec)
    import sys

    sys.modules["ident_conftest"] = mod  # dataclasses look their module up while the file executes
    spec.loader.exec_module(mod)
    from windcontrol.ident import GreyBox
    from windcontrol.ident.disturbance import TwoMassLinearParams, two_mass_linear_plant

    data = mod.coloured_closed_loop(0, n=n)
    guess = TwoMassLinearParams(J_t=1.8e5, J_g=4.6e4, K_s=1.5e7, B_s=3e4, gamma=-3e4)

    def fit():
        return GreyBox(plant=two_mass_linear_plant(guess), free=("J_t", "J_g", "K_s", "B_s", "gamma"),
                       input="torque_gen", output="omega_g", noise_model="disturbance",
                       disturbances={"torque_wind": "first_order"}, burn_in=10.0).fit(data)

    first, best, gb = timed(fit, repeats)
    p = gb.estimates_
    wn = float(np.sqrt(p["K_s"] * (p["J_t"] + p["J_g"]) / (p["J_t"] * p["J_g"])))
    return [(f"windcontrol GreyBox disturbance model ({gb.n_iter_} LM iterations)", first, best, (wn, float("nan")))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=12000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--greybox-only", action="store_true", help="only the issue-23 grey-box timing")
    args = ap.parse_args()
    if args.greybox_only:
        print("| method | first call (with compilation) [s] | best of repeats [s] | ωn [rad/s] (truth 16.806) |")
        print("|---|---:|---:|---:|")
        for name, first, best, (wn, _) in greybox_rows(args.samples, args.repeats):
            print(f"| {name} | {first:.3f} | {best:.3f} | {wn:.4f} |")
        return
    data = novak_data(args.samples)
    z = np.roots(A)  # truth from the roots of A(z)
    s = np.log(z[z.imag > 0][0]) / DT
    wn0, z0 = abs(s), -s.real / abs(s)
    cases = {
        "ARX(3,3,1)": lambda: ARX(na=3, nb=3, nk=1),
        "ARMAX(3,3,2,1)": lambda: ARMAX(na=3, nb=3, nc=2, nk=1),
        "OE(3,3,1)": lambda: OE(nb=3, nf=3, nk=1),
        "BJ(3,2,3,3,1)": lambda: BJ(nb=3, nc=2, nd=3, nf=3, nk=1),
        "N4SID(3), n4sid weighting": lambda: N4SID(order=3),
        "N4SID(3), moesp weighting": lambda: N4SID(order=3, weighting="moesp"),
    }
    rows = []
    for name, make in cases.items():
        first, best, est = timed(lambda make=make: make().fit(data), args.repeats)
        rows.append((f"windcontrol {name}", first, best, resonance(est.to_ss())))
    rows += greybox_rows(args.samples, min(args.repeats, 3))
    rows += sippy_rows(data, args.repeats)
    rows += nfoursid_rows(data, args.repeats)
    print(f"# bench_ident: {args.samples} samples of Novak's ARMAX model, dt = {DT} s; "
          f"Python {platform.python_version()}, windcontrol {windcontrol.__version__}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print(f"# truth: wn = {wn0:.4f} rad/s, zeta = {z0:.5f}")
    print("| method | first call [s] | best of repeats [s] | ωn [rad/s] | ζ [-] |")
    print("|---|---:|---:|---:|---:|")
    for name, first, best, (wn, zeta) in rows:
        print(f"| {name} | {first:.4f} | {best:.4f} | {wn:.4f} | {zeta:.5f} |")


if __name__ == "__main__":
    main()
