"""RLS: convergence to true ARX parameters (and to batch least squares), variable vs constant forgetting when
excitation stops, dead zone / excitation monitor, explicit-state step, bad input."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

import windcontrol  # noqa: F401
from windcontrol.errors import DataError, DesignError
from windcontrol.estimation import rls as R

# third-order ARX: A(q) = (1 − 0.9 q⁻¹)(1 − 1.4 q⁻¹ + 0.53 q⁻²), B(q) = 0.5 q⁻¹ + 0.3 q⁻² − 0.1 q⁻³
A_TRUE = np.array([-2.3, 1.79, -0.477])
B_TRUE = np.array([0.5, 0.3, -0.1])
THETA = np.concatenate([A_TRUE, B_TRUE])
SIGMA_E = 0.05


def arx_data(u, seed):
    e = np.random.default_rng(seed).normal(scale=SIGMA_E, size=u.shape)
    b = np.concatenate([[0.0], B_TRUE])
    a = np.concatenate([[1.0], A_TRUE])
    return scipy.signal.lfilter(b, a, u) + scipy.signal.lfilter([1.0], a, e)


def test_rls_converges_to_true_arx_parameters_and_to_least_squares():
    u = np.random.default_rng(0).choice([-1.0, 1.0], size=4000)
    y_eq = arx_data(u, seed=1)   # A y = B u + e: ARX equation error, white e
    Phi, target = R.arx_regressors(y_eq, u, 3, 3, 1)
    est = R.RecursiveLeastSquares(n_params=6, P0=1e6).fit(Phi, target)
    # estimation error std ≈ σ_e / √N × (regressor scale)⁻¹ ≈ 1e-3 here; 0.01 is ~10 standard deviations
    assert_allclose(est.theta_, THETA, atol=0.01)
    # with P0 = 1e6 I, RLS (λ = 1) equals batch least squares up to the 1e-6 regularisation
    ls = np.linalg.lstsq(Phi, target, rcond=None)[0]
    assert_allclose(est.theta_, ls, atol=1e-6)
    # partial_fit in two halves gives the same result as one fit
    half = Phi.shape[0] // 2
    est2 = R.RecursiveLeastSquares(n_params=6, P0=1e6).partial_fit(Phi[:half], target[:half])
    est2.partial_fit(Phi[half:], target[half:])
    assert_allclose(est2.theta_, est.theta_, rtol=1e-10)
    assert est2.n_samples_seen_ == Phi.shape[0]
    assert_allclose(est.predict(Phi[:5]), Phi[:5] @ est.theta_)


def _stop_excitation_run(gamma):
    """Excitation for 2000 samples, then the input stops (u = 0) for 3000 samples; λ0 = 0.98."""
    u = np.concatenate([np.random.default_rng(2).choice([-1.0, 1.0], size=2000), np.zeros(3000)])
    y = arx_data(u, seed=3)
    Phi, target = R.arx_regressors(y, u, 3, 3, 1)
    est = R.RecursiveLeastSquares(n_params=6, forgetting=0.98, gamma=gamma, P0=1.0).fit(Phi, target)
    return est, Phi.shape[0]


def test_variable_forgetting_freezes_while_constant_forgetting_winds_up():
    gamma = 10.0   # tr P bound [θ units²]; tr P0 = 6
    var, n = _stop_excitation_run(gamma)
    const, _ = _stop_excitation_run(None)
    k_stop = 2000 - 3
    # constant λ = 0.98: the unexcited input directions of P grow as 0.98^-t → tr P ≈ 3 × 0.98^-3000 ≈ 1e26
    assert const.trace_P_path_[-1] > 1e20
    assert const.trace_P_path_[-1] > 1e18 * const.trace_P_path_[k_stop]
    # variable forgetting: λ → 1 as tr P → γ, so tr P never exceeds γ …
    assert var.trace_P_path_.max() <= gamma * (1 + 1e-9)
    assert var.lambda_path_[-1] > 0.9999
    assert var.lambda_path_[:k_stop].min() < 0.985       # … while it forgets (λ ≈ λ0) under excitation
    # … and the estimate stays put after the excitation stops (λ0 = 0.98 keeps ~50 samples of memory, so the
    # pre-stop estimate scatters by ~0.02 around the truth; drift over the 3000 unexcited samples < 0.03)
    assert np.abs(var.theta_path_[-1] - var.theta_path_[k_stop]).max() < 0.03
    assert_allclose(var.theta_path_[k_stop], THETA, atol=0.1)


def test_dead_zone_and_excitation_monitor_stop_updates():
    u = np.random.default_rng(4).choice([-1.0, 1.0], size=3000)
    y = arx_data(u, seed=5)
    Phi, target = R.arx_regressors(y, u, 3, 3, 1)
    # dead zone of 4σ_e: after convergence almost no sample updates (P(|e| > 4σ) ≈ 6e-5)
    dz = R.RecursiveLeastSquares(n_params=6, dead_zone=4 * SIGMA_E, P0=1e3).fit(Phi, target)
    assert dz.updated_path_[1000:].mean() < 0.01
    # the dead zone freezes the estimate once |ε| < 4σ_e: it trades accuracy for robustness, so check the fit
    # (one-step prediction-error std below 1.5 σ_e) rather than the parameters
    assert np.std(target - Phi @ dz.theta_) < 1.5 * SIGMA_E
    # excitation monitor: zero regressors never update, so even λ < 1 cannot wind P up
    mon = R.RecursiveLeastSquares(n_params=6, forgetting=0.9, min_excitation=1e-6, P0=1.0)
    mon.fit(np.zeros((500, 6)), np.zeros(500))
    assert not mon.updated_path_.any()
    assert_allclose(mon.cov_, np.eye(6))


def test_explicit_state_step_jit_and_vmap():
    u = np.random.default_rng(6).normal(size=500)
    y = arx_data(u, seed=7)
    Phi, target = R.arx_regressors(y, u, 3, 3, 1)
    p = R.rls_params(6, forgetting=0.99, gamma=100.0, P0=10.0)
    step = jax.jit(R.rls_step)
    s = R.rls_init(p)
    for k in range(Phi.shape[0]):
        s, out = step(p, s, (jnp.asarray(Phi[k]), jnp.asarray(target[k])), float(k))
    s_scan, _ = R.rls_scan(p, R.rls_init(p), jnp.asarray(Phi), jnp.asarray(target))
    assert_allclose(s.theta, s_scan.theta, rtol=1e-12)
    batch = jax.vmap(R.rls_scan, in_axes=(None, None, 0, 0))(p, R.rls_init(p), jnp.stack([Phi, 2 * Phi]),
                                                             jnp.stack([target, 2 * target]))
    assert_allclose(batch[0].theta[0], s_scan.theta, rtol=1e-12)


def test_rls_bad_input():
    with pytest.raises(DesignError, match=r"forgetting: expected lambda0 in \(0, 1\], found 1.5"):
        R.rls_params(3, forgetting=1.5)
    with pytest.raises(DesignError, match="gamma: expected a positive trace bound"):
        R.rls_params(3, gamma=-1.0)
    with pytest.raises(DesignError, match="P0: expected tr P0 <= gamma"):
        R.rls_params(3, gamma=1.0, P0=1.0)
    with pytest.raises(DesignError, match="P0: expected a positive definite"):
        R.rls_params(2, P0=np.array([[1.0, 2.0], [2.0, 1.0]]))
    est = R.RecursiveLeastSquares(n_params=3)
    with pytest.raises(DataError, match="call fit or partial_fit first"):
        est.predict(np.zeros((2, 3)))
    with pytest.raises(DataError, match=r"Phi: expected shape \(N, 3\), found \(10, 4\)"):
        est.fit(np.zeros((10, 4)), np.zeros(10))
    with pytest.raises(DataError, match=r"y: expected 10 samples"):
        est.fit(np.zeros((10, 3)), np.zeros(9))
    Phi = np.ones((10, 3))
    Phi[4, 1] = np.inf
    with pytest.raises(DataError, match="Phi: expected finite samples, found NaN/inf at sample 4"):
        est.fit(Phi, np.zeros(10))
    with pytest.raises(DataError, match="u: expected the same length"):
        R.arx_regressors(np.zeros(10), np.zeros(9), 2, 2)


def test_rls_going_nonfinite_reports_sample_and_matrix():
    # λ = 0.5 with φ = 0 (and no excitation monitor): P = 2^(k+1) I, tr P = 6·2^(k+1) overflows at k = 1021
    est = R.RecursiveLeastSquares(n_params=6, forgetting=0.5, P0=1.0)
    with pytest.raises(DataError, match="RLS went non-finite at sample 1021: trace_P"):
        est.fit(np.zeros((1100, 6)), np.ones(1100))
