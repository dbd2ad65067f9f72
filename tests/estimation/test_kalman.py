"""Kalman filter: stationary gain vs python-control, convergence of the time-varying gain, exact Gaussian
conditioning (filter and RTS smoother, with R12), NEES/NIS Monte-Carlo consistency, and bad input."""

from __future__ import annotations

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats
from numpy.testing import assert_allclose

import windcontrol  # noqa: F401  (float64)
from windcontrol.errors import DataError, DesignError
from windcontrol.estimation import kalman as kf
from windcontrol.linear import StateSpace, c2d


def novak_like_4state(dt: float = 0.05):
    """4-state drive train + first-order wind (SPEC §1.4, NWP400 identified values), discretised by ZOH."""
    J_t, J_g, K_s, B_s, gamma, c, T_w = 1.4e5, 6.1e4, 1.2e7, 6.0e4, -7.1e4, 3.0e4, 5.0
    A = np.array([[(gamma - B_s) / J_t, B_s / J_t, -K_s / J_t, c / J_t],
                  [B_s / J_g, -B_s / J_g, K_s / J_g, 0.0],
                  [1.0, -1.0, 0.0, 0.0],
                  [0.0, 0.0, 0.0, -1.0 / T_w]])
    B = np.array([[0.0], [-1.0 / J_g], [0.0], [0.0]])
    C = np.array([[0.0, 1.0, 0.0, 0.0]])
    sysd = c2d(StateSpace(A, B, C, np.zeros((1, 1))), dt)
    R1 = np.diag([1e-6, 1e-6, 1e-9, 0.05 * dt])
    R2 = np.array([[1e-4]])
    return np.asarray(sysd.A), np.asarray(sysd.B), C, R1, R2


def small_system():
    Phi = np.array([[0.98, 0.10], [-0.2, 0.90]])
    Gamma = np.array([[0.0], [0.1]])
    C = np.array([[1.0, 0.5]])
    R1 = np.array([[0.04, 0.01], [0.01, 0.02]])
    R2 = np.array([[0.09]])
    R12 = np.array([[0.02], [-0.01]])
    return Phi, Gamma, C, R1, R2, R12


# --------------------------------------------------------------------------------------------------------
def test_stationary_gain_equals_python_control_dlqe():
    Phi, Gamma, C, R1, R2 = novak_like_4state()
    st = kf.stationary_gain(Phi, C, R1, R2)
    L, P, E = control.dlqe(Phi, np.eye(4), C, R1, R2)
    # both come from the same Riccati equation solved by different codes: agree to ~1e-10 relative
    assert_allclose(st.K, L, rtol=1e-8, atol=1e-12 * np.abs(L).max())
    assert_allclose(st.P, P, rtol=1e-8, atol=1e-12 * np.abs(P).max())
    assert_allclose(np.sort_complex(st.poles), np.sort_complex(E), rtol=1e-8)
    assert np.all(np.abs(st.poles) < 1)


def test_stationary_gain_with_cross_covariance_matches_decorrelated_dlqe():
    # independent route: decorrelate (Phi~ = Phi - R12 R2^-1 C, R1~ = R1 - R12 R2^-1 R12^T), then K = K~ + R12 R2^-1
    Phi, _, C, R1, R2, R12 = small_system()
    st = kf.stationary_gain(Phi, C, R1, R2, R12)
    M = R12 @ np.linalg.inv(R2)
    L, P, _ = control.dlqe(Phi - M @ C, np.eye(2), C, R1 - M @ R12.T, R2)
    assert_allclose(st.P, P, rtol=1e-9)
    assert_allclose(st.K, L + M, rtol=1e-9)
    assert_allclose(st.K, Phi @ st.Kf + R12 @ np.linalg.inv(st.S), rtol=1e-12)


@pytest.mark.parametrize("with_r12", [False, True])
def test_time_varying_gain_converges_to_stationary(with_r12):
    Phi, Gamma, C, R1, R2, R12 = small_system()
    R12 = R12 if with_r12 else None
    st = kf.stationary_gain(Phi, C, R1, R2, R12)
    p = kf.kalman_params(Phi, Gamma, C, R1, R2, R12=R12, P0=100 * np.eye(2))
    rng = np.random.default_rng(1)
    rec = kf.filter(p, rng.normal(size=(200, 1)), rng.normal(size=(200, 1)))
    Kf_last = np.asarray(rec.P_prior[-1] @ C.T @ np.linalg.inv(rec.S[-1]))
    assert_allclose(np.asarray(rec.P_prior[-1]), st.P, rtol=1e-10)   # Riccati iteration converges geometrically
    assert_allclose(Kf_last, st.Kf, rtol=1e-10)
    # early steps differ (P0 = 100 I), so convergence is real
    assert np.abs(np.asarray(rec.P_prior[1]) - st.P).max() > 1e-2


def test_stationary_mode_matches_time_varying_after_transient():
    Phi, Gamma, C, R1, R2, R12 = small_system()
    st = kf.stationary_gain(Phi, C, R1, R2, R12)
    p_tv = kf.kalman_params(Phi, Gamma, C, R1, R2, R12=R12, P0=st.P)
    p_ss = kf.kalman_params(Phi, Gamma, C, R1, R2, R12=R12, stationary=True)
    rng = np.random.default_rng(2)
    y, u = rng.normal(size=(100, 1)), rng.normal(size=(100, 1))
    # started at the stationary P, the time-varying filter stays there: identical estimates
    assert_allclose(kf.filter(p_tv, y, u).x, kf.filter(p_ss, y, u).x, rtol=1e-9, atol=1e-12)


def _batch_posterior(Phi, Gamma, C, R1, R2, R12, x0, P0, u, y):
    """E[x_k | y_0..y_j] by direct Gaussian conditioning of the stacked linear model (independent of the KF)."""
    n, p, N = Phi.shape[0], C.shape[0], y.shape[0]
    nz = n + N * (n + p)
    # z = [x0, (v_0, e_0), ..., (v_{N-1}, e_{N-1})]
    Sz = np.zeros((nz, nz))
    Sz[:n, :n] = P0
    joint = np.block([[R1, R12], [R12.T, R2]])
    for k in range(N):
        i = n + k * (n + p)
        Sz[i:i + n + p, i:i + n + p] = joint
    X = np.zeros((N, n, nz))
    mx = np.zeros((N, n))
    X[0, :, :n] = np.eye(n)
    mx[0] = x0
    for k in range(N - 1):
        i = n + k * (n + p)
        X[k + 1] = Phi @ X[k]
        X[k + 1][:, i:i + n] += np.eye(n)
        mx[k + 1] = Phi @ mx[k] + Gamma @ u[k]
    Y = np.zeros((N, p, nz))
    for k in range(N):
        i = n + k * (n + p)
        Y[k] = C @ X[k]
        Y[k][:, i + n:i + n + p] += np.eye(p)
    Xf, Yf = X.reshape(N * n, nz), Y.reshape(N * p, nz)
    Sxy, Syy = Xf @ Sz @ Yf.T, Yf @ Sz @ Yf.T
    resid = (y - mx @ C.T).ravel()

    def cond(k_last):
        m = (k_last + 1) * p
        return (mx.ravel() + Sxy[:, :m] @ np.linalg.solve(Syy[:m, :m], resid[:m])).reshape(N, n)

    return cond


def test_filter_and_rts_smoother_equal_exact_gaussian_conditioning_with_r12():
    Phi, Gamma, C, R1, R2, R12 = small_system()
    x0, P0 = np.array([0.5, -0.3]), np.diag([0.5, 0.2])
    rng = np.random.default_rng(3)
    N = 15
    u, y = rng.normal(size=(N, 1)), rng.normal(size=(N, 1))
    cond = _batch_posterior(Phi, Gamma, C, R1, R2, R12, x0, P0, u, y)
    p = kf.kalman_params(Phi, Gamma, C, R1, R2, R12=R12, x0=x0, P0=P0)
    rec = kf.filter(p, y, u)
    for k in (0, 4, N - 1):
        assert_allclose(rec.x_post[k], cond(k)[k], rtol=1e-9, atol=1e-11)
    sm = kf.rts_smooth(p, y, u, record=rec)
    assert_allclose(sm.x, cond(N - 1), rtol=1e-9, atol=1e-11)
    # the predictor form outputs the priors x(k|k-1) = E[x_k | y_0..y_{k-1}]
    pp = kf.kalman_params(Phi, Gamma, C, R1, R2, R12=R12, x0=x0, P0=P0, form="predictor")
    assert_allclose(kf.filter(pp, y, u).x[5], cond(4)[5], rtol=1e-9, atol=1e-11)


def test_step_by_step_equals_scan_and_vmaps():
    Phi, Gamma, C, R1, R2, R12 = small_system()
    p = kf.kalman_params(Phi, Gamma, C, R1, R2, R12=R12, P0=np.eye(2))
    rng = np.random.default_rng(4)
    y, u = rng.normal(size=(30, 1)), rng.normal(size=(30, 1))
    rec = kf.filter(p, y, u)
    step = jax.jit(kf.kalman_step)
    s = kf.kalman_init(p)
    u_prev = np.vstack([np.zeros((1, 1)), u[:-1]])
    for k in range(30):
        s, out = step(p, s, (y[k], u_prev[k]), 0.05 * k)
    assert_allclose(out.x, rec.x[-1], rtol=1e-12)
    yb, ub = rng.normal(size=(8, 30, 1)), rng.normal(size=(8, 30, 1))
    batch = jax.vmap(kf.filter_scan, in_axes=(None, 0, 0))(p, jnp.asarray(yb), jnp.asarray(ub))
    assert_allclose(batch.x[3], kf.filter(p, yb[3], ub[3]).x, rtol=1e-12)


def _simulate_lgs(Phi, Gamma, C, R1, R2, R12, x0, P0, u, n_runs, seed):
    rng = np.random.default_rng(seed)
    n, p = Phi.shape[0], C.shape[0]
    N = u.shape[0]
    L = np.linalg.cholesky(np.block([[R1, R12], [R12.T, R2]]) + 1e-15 * np.eye(n + p))
    x = x0 + rng.normal(size=(n_runs, n)) @ np.linalg.cholesky(P0).T
    xs, ys = np.zeros((n_runs, N, n)), np.zeros((n_runs, N, p))
    for k in range(N):
        ve = rng.normal(size=(n_runs, n + p)) @ L.T
        xs[:, k] = x
        ys[:, k] = x @ C.T + ve[:, n:]
        x = x @ Phi.T + u[k] @ Gamma.T + ve[:, :n]
    return xs, ys


@pytest.mark.parametrize("form", ["filter", "predictor"])
def test_nees_and_nis_inside_95pct_chi_square_bounds(form):
    """Bar-Shalom consistency test. M = 100 seeded runs × 120 steps on a 2-state system with R12 ≠ 0.

    At each step the run-averaged NEES is χ²(M n)/M distributed, so about 95% of the steps must fall in the
    two-sided 95% band; we require ≥ 90% (the binomial 1st percentile for 120 steps at p = 0.95 is ≈ 0.90),
    and the grand mean over all runs and steps must lie in its own 95% band (χ²(M N n)/(M N)).
    """
    Phi, Gamma, C, R1, R2, R12 = small_system()
    x0, P0 = np.zeros(2), np.eye(2)
    M, N = 100, 120
    u = np.sin(0.1 * np.arange(N))[:, None]
    xs, ys = _simulate_lgs(Phi, Gamma, C, R1, R2, R12, x0, P0, u, M, seed=5)
    p = kf.kalman_params(Phi, Gamma, C, R1, R2, R12=R12, x0=x0, P0=P0, form=form)
    rec = jax.vmap(kf.filter_scan, in_axes=(None, 0, None))(p, jnp.asarray(ys), jnp.asarray(u))
    for stat, dof in ((np.asarray(kf.nees(xs, rec.x, rec.P)), 2), (np.asarray(kf.nis(rec.innovation, rec.S)), 1)):
        per_step = stat.mean(axis=0)
        lo, hi = scipy.stats.chi2.ppf([0.025, 0.975], M * dof) / M
        assert np.mean((per_step > lo) & (per_step < hi)) >= 0.90
        glo, ghi = scipy.stats.chi2.ppf([0.025, 0.975], M * N * dof) / (M * N)
        assert glo < stat.mean() < ghi
    # a mis-tuned filter (R1 ten times too small) must fail the same test: the test can fail
    bad = kf.kalman_params(Phi, Gamma, C, R1 / 10, R2, R12=R12 / np.sqrt(10), x0=x0, P0=P0, form=form)
    rb = jax.vmap(kf.filter_scan, in_axes=(None, 0, None))(bad, jnp.asarray(ys), jnp.asarray(u))
    assert np.asarray(kf.nees(xs, rb.x, rb.P)).mean() > ghi * dof * 1.5


def test_smoother_beats_filter_on_monte_carlo():
    Phi, Gamma, C, R1, R2, R12 = small_system()
    u = np.zeros((200, 1))
    xs, ys = _simulate_lgs(Phi, Gamma, C, R1, R2, R12, np.zeros(2), np.eye(2), u, 1, seed=6)
    p = kf.kalman_params(Phi, Gamma, C, R1, R2, R12=R12, P0=np.eye(2))
    rec = kf.filter(p, ys[0], u)
    sm = kf.rts_smooth(p, ys[0], u, record=rec)
    e_f = np.mean((np.asarray(rec.x) - xs[0]) ** 2)
    e_s = np.mean((np.asarray(sm.x) - xs[0]) ** 2)
    # theory (stationary): tr P_smooth / tr P_filter ≈ 0.6 for this system; allow sampling noise
    assert e_s < 0.85 * e_f
    assert np.all(np.trace(np.asarray(sm.P), axis1=1, axis2=2) <= np.trace(np.asarray(rec.P), axis1=1, axis2=2) + 1e-12)


# ---------------------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------------------
def test_bad_covariances_raise_design_error():
    Phi, Gamma, C, R1, R2, R12 = small_system()
    with pytest.raises(DesignError, match="R1: expected a symmetric covariance"):
        kf.kalman_params(Phi, Gamma, C, R1 + np.array([[0, 1e-3], [0, 0]]), R2)
    with pytest.raises(DesignError, match="R1: expected a positive semi-definite.*smallest eigenvalue"):
        kf.kalman_params(Phi, Gamma, C, np.diag([1.0, -0.1]), R2)
    with pytest.raises(DesignError, match="R2: expected a positive definite"):
        kf.kalman_params(Phi, Gamma, C, R1, np.zeros((1, 1)))
    with pytest.raises(DesignError, match=r"\[\[R1, R12\], \[R12\^T, R2\]\]"):
        kf.kalman_params(Phi, Gamma, C, R1, R2, R12=np.array([[1.0], [0.0]]))
    with pytest.raises(DesignError, match="P0: expected a positive semi-definite"):
        kf.kalman_params(Phi, Gamma, C, R1, R2, P0=-np.eye(2))
    with pytest.raises(DesignError, match="form"):
        kf.kalman_params(Phi, Gamma, C, R1, R2, form="smoother")
    with pytest.raises(DesignError, match="no stabilising solution|not stable"):
        # unstable, unobservable mode: no stabilising Riccati solution
        kf.stationary_gain(np.diag([0.5, 1.5]), np.array([[1.0, 0.0]]), np.eye(2), np.eye(1))


def test_dimension_mismatches_raise_data_error():
    Phi, Gamma, C, R1, R2, R12 = small_system()
    with pytest.raises(DataError, match=r"C: expected shape \(p, 2\), found \(1, 3\)"):
        kf.kalman_params(Phi, Gamma, np.ones((1, 3)), R1, R2)
    with pytest.raises(DataError, match=r"R1: expected a matrix of shape \(2, 2\), found shape \(3, 3\)"):
        kf.kalman_params(Phi, Gamma, C, np.eye(3), R2)
    with pytest.raises(DataError, match=r"Gamma: expected shape \(2, m\)"):
        kf.kalman_params(Phi, np.ones((3, 1)), C, R1, R2)
    with pytest.raises(DataError, match=r"x0: expected a vector of length 2"):
        kf.kalman_params(Phi, Gamma, C, R1, R2, x0=[1.0, 2.0, 3.0])
    p = kf.kalman_params(Phi, Gamma, C, R1, R2)
    with pytest.raises(DataError, match=r"y: expected shape \(N, 1\), found \(10, 2\)"):
        kf.filter(p, np.zeros((10, 2)))
    with pytest.raises(DataError, match=r"u: expected shape \(10, 1\), found \(9, 1\)"):
        kf.filter(p, np.zeros((10, 1)), np.zeros((9, 1)))
    y = np.zeros((10, 1))
    y[5] = np.nan
    with pytest.raises(DataError, match="y: expected finite samples, found NaN/inf at step 5"):
        kf.filter(p, y)


def test_filter_going_nonfinite_reports_step_and_matrix():
    # an unobservable mode growing ×1e60 per step: its variance goes 1, 1e120, 1e240, inf (> 1.8e308) at step 3
    p = kf.kalman_params(np.diag([0.5, 1e60]), None, np.array([[1.0, 0.0]]), np.eye(2), np.eye(1), P0=np.eye(2))
    with pytest.raises(DataError, match=r"Kalman filter went non-finite at step 3: P_prior = "):
        kf.filter(p, np.zeros((10, 1)))
    s = kf.kalman_init(p)
    with pytest.raises(DataError, match="estimator went non-finite at step 2: P = "):
        for k in range(10):
            s, _ = kf.kalman_step(p, s, (jnp.zeros(1), jnp.zeros(0)))
            kf.check_finite_state(s, step_index=k)
