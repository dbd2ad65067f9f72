"""Tower observer: accelerometer kinematics + strain-gauge curvature on the turbine's own tower mode."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import windcontrol
from windcontrol.errors import DataError, DesignError
from windcontrol.estimation import tower_observer as T

DT, N = 0.01, 30000
HEIGHT, Z_GAUGES, RADIUS = 87.6, np.array([5.0, 15.0]), 3.0    # NREL 5-MW tower height, gauges, outer radius [m]
SIG_ACC, SIG_STRAIN, BIAS = 0.01, 5e-6, 0.02   # accelerometer [m/s²], strain [–] (5 µε), accelerometer bias [m/s²]


@pytest.fixture(scope="module")
def tower_truth():
    """First fore-aft mode m ẍ + c ẋ + k x = F of nrel5mw (mass, stiffness, damping from its file) driven by a
    seeded thrust: 6e5 N mean + first-order turbulence (std 1e5 N, T = 20 s), RK4 at dt/4."""
    p = windcontrol.load_turbine("nrel5mw").params
    m, k, c = p.tower_mass, p.tower_stiffness, p.tower_damping
    rng = np.random.default_rng(31)
    a = np.exp(-DT / 20.0)
    f = np.zeros(N)
    e = rng.normal(size=N) * 1e5 * np.sqrt(1 - a * a)
    for i in range(1, N):
        f[i] = a * f[i - 1] + e[i]
    f += 6e5

    def deriv(x, F):
        return jnp.stack([x[1], (F - c * x[1] - k * x[0]) / m])

    def body(x, F):
        h = DT / 4
        for _ in range(4):
            k1 = deriv(x, F)
            k2 = deriv(x + 0.5 * h * k1, F)
            k3 = deriv(x + 0.5 * h * k2, F)
            k4 = deriv(x + h * k3, F)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x, x

    x0 = jnp.array([6e5 / k, 0.0])
    _, xs = jax.jit(lambda ff: jax.lax.scan(body, x0, ff))(jnp.asarray(f))
    xs = np.concatenate([np.asarray(x0)[None], np.asarray(xs)[:-1]])
    acc = (f - c * xs[:, 1] - k * xs[:, 0]) / m
    g = T.curvature_per_displacement(HEIGHT, Z_GAUGES)
    curv = xs[:, :1] * g[None, :] + rng.normal(size=(N, 2)) * SIG_STRAIN / RADIUS
    acc_meas = acc + BIAS + rng.normal(size=N) * SIG_ACC
    return xs, curv, acc_meas, g


def _rms(e, start=3000):
    return float(np.sqrt(np.mean(np.asarray(e)[start:] ** 2)))


def test_tower_observer_beats_integration_and_strain_alone(tower_truth):
    xs, curv, acc, g = tower_truth
    obs = T.modal_tower_kf(DT, g, sigma_acc=SIG_ACC, sigma_curv=SIG_STRAIN / RADIUS, q_bias=1e-8,
                           x0=(xs[0, 0], 0.0, 0.0))
    run = jax.jit(lambda c, a: jax.lax.scan(lambda s, m: T.tower_step(obs, s, m), T.tower_init(obs), (c, a))[1])
    out = run(jnp.asarray(curv), jnp.asarray(acc))
    ex, ev = np.asarray(out.tower_x) - xs[:, 0], np.asarray(out.tower_v) - xs[:, 1]
    # strain gauges alone: displacement from the least-squares combination of the two gauges (noise ≈ 3.4 mm),
    # velocity by differencing it (central differences at 100 Hz: ≈ 0.24 m/s)
    x_sg = curv @ g / (g @ g)
    v_sg = np.gradient(x_sg, DT)
    # accelerometer alone: double integration with the bias uncorrected drifts without bound
    v_int = xs[0, 1] + np.concatenate([[0.0], np.cumsum(acc[:-1]) * DT])
    x_int = xs[0, 0] + np.concatenate([[0.0], np.cumsum(v_int[:-1]) * DT])
    # fused: displacement error well below the gauges' noise (measured 0.86 mm vs 3.4 mm), velocity error
    # (measured 2.5 mm/s) two orders of magnitude below differentiated strain (0.24 m/s) and 1.5% of the
    # velocity spread (0.16 m/s); the uncorrected integration is off by metres
    assert _rms(ex) < 0.5 * _rms(x_sg - xs[:, 0])
    assert _rms(ev) < 0.02 * _rms(v_sg - xs[:, 1])
    assert _rms(ev) < 0.05 * np.std(xs[:, 1])
    assert _rms(x_int - xs[:, 0]) > 100 * _rms(ex)
    # the accelerometer bias is identified (0.02 m/s²) to within 10%
    assert abs(float(np.mean(np.asarray(out.acc_bias)[10000:])) / BIAS - 1) < 0.1


def test_curvature_gain_and_bad_input():
    # cantilever static shape: φ''(0) = 3/H²; at mid-height half of that
    np.testing.assert_allclose(T.curvature_per_displacement(100.0, [0.0, 50.0]), [3e-4, 1.5e-4], rtol=1e-14)
    with pytest.raises(DesignError, match="z_gauge: expected gauge heights in"):
        T.curvature_per_displacement(100.0, 120.0)
    with pytest.raises(DesignError, match="curvature_gain: expected non-zero"):
        T.modal_tower_kf(DT, [0.0], sigma_acc=0.01, sigma_curv=1e-6)
    with pytest.raises(DesignError, match="expected positive noise levels"):
        T.modal_tower_kf(DT, [3e-4], sigma_acc=0.0, sigma_curv=1e-6)
    with pytest.raises(DataError, match="dt: expected a positive sample time"):
        T.modal_tower_kf(-1.0, [3e-4], sigma_acc=0.01, sigma_curv=1e-6)
