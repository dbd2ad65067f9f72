"""Design-maths benchmark: dlqr (4, 20, 50 states), Lyapunov covariance, 2-vertex LPV synthesis.

Each windcontrol call is timed beside python-control's call for the same problem (best and median of
repeats, after one warm-up). Run: ``.venv/bin/python benchmarks/bench_design.py``.
"""

from __future__ import annotations

import platform
import time

import control
import numpy as np

import windcontrol
from windcontrol.control import dlqr, lpv
from windcontrol.linear import StateSpace, c2d, state_covariance

JT, JG, KS, BS, OMEGA0, Q0, TW = 1.4e5, 6.1e4, 1.2e7, 6.0e4, 4.0, 7.5e4, 40.0 / 10.5


def novak_d(dt: float = 0.05):
    a, b = Q0 / (JT * OMEGA0), Q0 / (JG * OMEGA0)
    bs, ks = BS * OMEGA0 / Q0, KS * OMEGA0 / Q0
    A = np.array([[a * (-1 - bs), a * bs, -a, 3 * a], [b * bs, -b * bs, b, 0.0], [ks, -ks, 0.0, 0.0],
                  [0.0, 0.0, 0.0, -1.0 / TW]])
    s = c2d(StateSpace(A, [[0.0], [-b], [0.0], [0.0]], [[0.0, 1.0, 0.0, 0.0]], [[0.0]], None,
                       [[0.0], [0.0], [0.0], [1.0]], [[0.0]]), dt)
    return np.asarray(s.A), np.asarray(s.B), np.asarray(s.Bd), np.eye(4), np.eye(1)


def random_d(n: int, seed: int):
    rng = np.random.default_rng(seed)
    m = 1 + n // 5
    A = 1.1 * rng.normal(size=(n, n)) / np.sqrt(n)
    B = rng.normal(size=(n, m))
    M = rng.normal(size=(n, n))
    return A, B, np.eye(n), M @ M.T / n + 0.1 * np.eye(n), np.eye(m)


def timeit(fn, repeat: int) -> tuple[float, float]:
    """(best, median) wall time of ``fn()`` [s] over ``repeat`` calls after one warm-up; the best is the
    figure least disturbed by other load on the machine."""
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.min(ts)), float(np.median(ts))


def main() -> None:
    rows = []
    problems = {4: novak_d(), 20: random_d(20, 1), 50: random_d(50, 2)}
    for n, (A, B, _G, Q, R) in problems.items():
        rep = 200 if n < 50 else 50
        rows.append((f"dlqr, {n} states", timeit(lambda A=A, B=B, Q=Q, R=R: dlqr(A, B, Q, R), rep),
                     timeit(lambda A=A, B=B, Q=Q, R=R: control.dlqr(A, B, Q, R), rep)))
    for n, (A, B, G, Q, R) in problems.items():
        K = dlqr(A, B, Q, R).K
        Acl = A - B @ K
        W = np.eye(G.shape[1])
        rep = 200 if n < 50 else 50
        rows.append((f"discrete Lyapunov covariance, {n} states",
                     timeit(lambda Acl=Acl, G=G, W=W: state_covariance(Acl, G, W, dt=0.05), rep),
                     timeit(lambda Acl=Acl, G=G, W=W: control.dlyap(Acl, G @ W @ G.T), rep)))
    A0 = np.array([[1.0, 0.1], [0.0, 1.01]])
    A1 = np.array([[0.0, 0.0], [0.1, 0.0]])
    B = np.array([[0.0], [0.1]])
    sys = lpv.AffineLPV([A0, A1], B, [0.5], [2.0], 0.1)
    sysp = lpv.AffineLPV([A0, A1], B, [0.5], [2.0], 0.1, Br=B, Cz=np.array([[1.0, 0.0]]), Dz=np.array([[0.1]]))
    rows.append(("LPV synthesis, 2 states, 2 vertices (stability)", timeit(lambda: lpv.synthesize(sys), 10),
                 None))
    rows.append(("LPV synthesis, 2 states, 2 vertices (min γ)", timeit(lambda: lpv.synthesize(sysp), 10), None))
    print(f"windcontrol {windcontrol.__version__}, python-control {control.__version__}, "
          f"Python {platform.python_version()}, {platform.machine()}")
    print("| call | windcontrol best / median | python-control best / median |")
    print("|---|---|---|")
    for name, ours, theirs in rows:
        t2 = "n/a (no LMI synthesis)" if theirs is None else f"{theirs[0] * 1e3:.3f} / {theirs[1] * 1e3:.3f} ms"
        print(f"| {name} | {ours[0] * 1e3:.3f} / {ours[1] * 1e3:.3f} ms | {t2} |")


if __name__ == "__main__":
    main()
