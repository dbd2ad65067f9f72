"""Shared seeded data sets for the identification tests.

* Novak's 3rd-order ARMAX model (SPEC §2, T = 0.05 s) in open loop and in closed loop with a PI speed
  controller plus an external PRBS added to the controller output.
* A linear two-mass drive train (SPEC §1.4, with γ) at Novak's identified NWP400 values (SPEC §1.5),
  built here so the tests do not depend on windcontrol.models.turbine.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

import windcontrol  # noqa: F401  (float64)
from windcontrol.ident import IdData, prbs
from windcontrol.linear import c2d, linearize
from windcontrol.models.plant import Plant

DT = 0.05
A_NOVAK = np.array([1.0, -2.27, 2.19, -0.91])
B_NOVAK = np.array([0.0, 0.26, -0.45, 0.24])
C_NOVAK = np.array([1.0, -1.46, 0.78])


def novak_true_mode() -> tuple[float, float]:
    """(ωn [rad/s], ζ) of the resonance of Novak's ARMAX model, from the roots of A(z) by s = ln(z)/T
    (numpy only, independent of the package's conversion code)."""
    z = np.roots(A_NOVAK)
    s = np.log(z[z.imag > 0][0]) / DT
    return float(abs(s)), float(-s.real / abs(s))


def novak_open(seed: int, n: int = 8000, noise_std: float = 0.05) -> IdData:
    rng = np.random.default_rng(seed)
    u = prbs(n, n_bits=10, clock_period=2, seed=seed + 3)
    e = noise_std * rng.standard_normal(n)
    y = scipy.signal.lfilter(B_NOVAK, A_NOVAK, u) + scipy.signal.lfilter(C_NOVAK, A_NOVAK, e)
    return IdData(y=y, u=u, dt=DT, input_names=("torque_gen",), output_names=("omega_g",))


def novak_closed(seed: int, n: int = 8000, noise_std: float = 0.05, kp: float = 0.3,
                 ki: float = 0.05) -> IdData:
    """PI speed controller u = −(kp y + ki Σy) + r with external PRBS r (stable loop)."""
    rng = np.random.default_rng(seed)
    r = prbs(n, n_bits=10, clock_period=2, seed=seed + 3)
    e = noise_std * rng.standard_normal(n)
    y = np.zeros(n)
    u = np.zeros(n)
    integ = 0.0
    a, b, c = A_NOVAK[1:], B_NOVAK[1:], C_NOVAK
    for t in range(n):
        if t >= 3:
            y[t] = -a @ y[t - 3:t][::-1] + b @ u[t - 3:t][::-1] + c @ e[t - 2:t + 1][::-1]
        integ += y[t]
        u[t] = -(kp * y[t] + ki * integ) + r[t]
    return IdData(y=y, u=u, dt=DT, ux=r, closed_loop=True, input_names=("torque_gen",),
                  output_names=("omega_g",))


@pytest.fixture(scope="session")
def novak_open_data() -> IdData:
    return novak_open(0)


@pytest.fixture(scope="session")
def novak_closed_data() -> IdData:
    return novak_closed(1)


# -- two-mass plant ---------------------------------------------------------------------------------
@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class TwoMassParams:
    J_t: float = 1.4e5
    J_g: float = 6.1e4
    K_s: float = 1.2e7
    B_s: float = 6.0e4
    gamma: float = -7.1e4
    c_w: float = 2.0e4  # ∂QA/∂w [N m s/m]


def _f(x, u, d, p):
    q = p.K_s * x[2] + p.B_s * (x[0] - x[1])
    return jnp.stack([(p.gamma * x[0] + p.c_w * d[0] - q) / p.J_t, (q - u[0]) / p.J_g, x[0] - x[1]])


def _h(x, u, d, p):
    return x[1:2]


def two_mass_plant(params: TwoMassParams | None = None) -> Plant:
    return Plant("test/two_mass", params or TwoMassParams(), _f, _h, ("omega_r", "omega_g", "theta_s"),
                 ("torque_gen",), ("wind",), ("omega_g",))


def two_mass_closed_loop(seed: int, n: int = 4000, kp: float = 2e5, ki: float = 5e4, r_amp: float = 2e4,
                         wind_std: float = 0.5, noise_std: float = 2e-3,
                         params: TwoMassParams | None = None) -> IdData:
    """Exact ZOH simulation: PI generator-torque speed controller + external PRBS, white wind-torque
    process noise and white speed-measurement noise."""
    ss = c2d(linearize(two_mass_plant(params), np.zeros(3), np.zeros(1), np.zeros(1)), DT)
    A, B, Bd, C = (np.asarray(ss.A), np.asarray(ss.B)[:, 0], np.asarray(ss.Bd)[:, 0], np.asarray(ss.C)[0])
    rng = np.random.default_rng(seed)
    r = prbs(n, n_bits=10, clock_period=3, amplitude=r_amp, seed=seed + 1)
    w = wind_std * rng.standard_normal(n)
    v = noise_std * rng.standard_normal(n)
    x = np.zeros(3)
    integ = 0.0
    y = np.empty(n)
    u = np.empty(n)
    for t in range(n):
        y[t] = C @ x + v[t]
        integ += DT * y[t]
        u[t] = kp * y[t] + ki * integ + r[t]
        x = A @ x + B * u[t] + Bd * w[t]
    return IdData(y=y, u=u, dt=DT, ux=r, closed_loop=True, input_names=("torque_gen",),
                  output_names=("omega_g",))


@pytest.fixture(scope="session")
def helpers():
    """Access to the generators from test modules (no package imports with --import-mode=importlib)."""
    import types

    return types.SimpleNamespace(novak_open=novak_open, novak_closed=novak_closed,
                                 novak_true_mode=novak_true_mode, TwoMassParams=TwoMassParams,
                                 two_mass_plant=two_mass_plant, two_mass_closed_loop=two_mass_closed_loop,
                                 A=A_NOVAK, B=B_NOVAK, C=C_NOVAK, DT=DT)
