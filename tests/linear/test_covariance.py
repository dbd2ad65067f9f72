"""Stationary covariances (Lyapunov) and the quadratic-criterion optimiser."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from windcontrol.control import dlqr, lqr
from windcontrol.errors import DesignError
from windcontrol.linear import (
    StateSpace,
    optimize_quadratic_criterion,
    quadratic_criterion,
    stability_margin,
    state_covariance,
    stationary_covariance,
)


def test_continuous_first_order_analytic():
    # x' = −a x + w, E{w w} = W δ  ->  var x = W / (2 a)
    X = state_covariance([[-2.0]], [[1.0]], [[3.0]])
    assert_allclose(X, [[0.75]], rtol=1e-14)
    # second-order oscillator x'' + 2ζω x' + ω² x = w: var x = W/(4ζω³), var x' = W/(4ζω)
    w, z, W = 3.0, 0.2, 0.5
    A = np.array([[0.0, 1.0], [-(w**2), -2 * z * w]])
    X = state_covariance(A, [[0.0], [1.0]], [[W]])
    assert_allclose(np.diag(X), [W / (4 * z * w**3), W / (4 * z * w)], rtol=1e-12)
    assert abs(X[0, 1]) < 1e-14


def test_discrete_lyapunov_matches_sample_covariance_of_long_simulation():
    rng = np.random.default_rng(2026)
    A = np.array([[0.9, 0.2, 0.0], [-0.1, 0.8, 0.1], [0.0, 0.05, 0.7]])
    G = np.array([[1.0, 0.0], [0.3, 0.5], [0.0, 1.0]])
    W = np.array([[1.0, 0.2], [0.2, 0.5]])
    X = state_covariance(A, G, W, dt=0.1)
    n_steps, n_batches = 200_000, 40
    w = rng.multivariate_normal(np.zeros(2), W, size=n_steps)
    x = np.zeros(3)
    xs = np.empty((n_steps, 3))
    Gw = w @ G.T
    for k in range(n_steps):
        x = A @ x + Gw[k]
        xs[k] = x
    xs = xs[1000:]  # drop the start-up transient
    S = np.cov(xs.T)
    # statistical tolerance from batch means: 4 standard errors of the covariance estimate
    batches = np.array([np.cov(b.T) for b in np.array_split(xs, n_batches)])
    se = batches.std(axis=0, ddof=1) / np.sqrt(n_batches)
    assert np.all(np.abs(S - X) < 4 * se + 1e-12), (S - X) / se
    assert np.all(se < 0.05 * np.sqrt(np.outer(np.diag(X), np.diag(X))))  # the test is sharp enough


def test_stationary_output_covariance_and_criterion():
    A = np.array([[0.5, 0.1], [0.0, 0.3]])
    B = np.array([[1.0], [0.5]])
    C = np.array([[1.0, 0.0], [0.0, 2.0]])
    D = np.array([[0.1], [0.0]])
    sys = StateSpace(A, B, C, D, 0.1, output_names=("a", "b"))
    res = stationary_covariance(sys, [2.0])
    X = state_covariance(A, B, [[2.0]], dt=0.1)
    assert_allclose(res.Y, C @ X @ C.T + D @ (2 * D.T), rtol=1e-12)
    assert set(res.std()) == {"a", "b"}
    J = quadratic_criterion(sys, [2.0], [3.0, 0.5])
    assert_allclose(J, 3 * res.Y[0, 0] + 0.5 * res.Y[1, 1], rtol=1e-12)
    # continuous with direct feed-through of white noise: infinite variance
    with pytest.raises(DesignError, match="D: expected no direct feed-through"):
        stationary_covariance(StateSpace(-np.eye(1), np.eye(1), np.eye(1), np.eye(1)), [1.0])
    # disturbance inputs are included when asked
    sd = StateSpace(A, B, C, np.zeros((2, 1)), 0.1, Bd=np.array([[0.0], [1.0]]), Dd=np.zeros((2, 1)))
    r2 = stationary_covariance(sd, [1.0, 1.0], include_disturbances=True)
    assert_allclose(r2.X, state_covariance(A, np.hstack([B, [[0.0], [1.0]]]), np.eye(2), 0.1), rtol=1e-12)


def test_unstable_and_bad_inputs():
    with pytest.raises(DesignError, match=r"A: expected an asymptotically stable system .* pole at 0.5\+0j"):
        state_covariance(np.diag([0.5, -1.0]), np.eye(2), np.eye(2))
    with pytest.raises(DesignError, match=r"pole at 1.2\+0j"):
        state_covariance(np.diag([1.2, 0.5]), np.eye(2), np.eye(2), dt=0.1)
    with pytest.raises(DesignError, match="W: expected a positive semidefinite"):
        state_covariance(-np.eye(2), np.eye(2), -np.eye(2))
    with pytest.raises(DesignError, match=r"G: expected shape \(2, \*\)"):
        state_covariance(-np.eye(2), np.eye(3), np.eye(3))
    with pytest.raises(DesignError, match="A: expected a square matrix"):
        state_covariance(np.ones((2, 3)), np.eye(2), np.eye(2))
    assert stability_margin(np.diag([-1.0, -3.0])) == pytest.approx(1.0)
    assert stability_margin(np.diag([0.5, 0.9]), dt=0.1) == pytest.approx(0.1)


def _closed_loop(A, B, k, Wz_sqrt_R):
    """Static state feedback u = −k x; outputs [x; √R u] so J = E{xᵀx + R u²}."""
    K = np.atleast_2d(k)
    Acl = A - B @ K
    C = np.vstack([np.eye(A.shape[0]), -Wz_sqrt_R * K])
    return Acl, C


@pytest.mark.parametrize("discrete", [False, True])
def test_optimiser_recovers_lq_gain_for_static_state_feedback(discrete):
    # minimising E{xᵀ Q x + uᵀ R u} over a static gain, for full-rank noise, gives the LQ gain
    A = np.array([[0.2, 1.0], [0.5, -0.3]]) if not discrete else np.array([[1.05, 0.1], [0.05, 0.95]])
    B = np.array([[0.0], [1.0]])
    R = 0.5
    dt = 0.1 if discrete else None

    def build(theta):
        Acl, C = _closed_loop(A, B, theta, np.sqrt(R))
        return StateSpace(Acl, np.eye(2), C, np.zeros((3, 2)), dt)

    k_lq = (dlqr if discrete else lqr)(A, B, np.eye(2), [[R]]).K[0]
    x0 = k_lq * np.array([1.3, 0.7]) + np.array([0.1, 0.1])
    assert stability_margin(build(x0).A, dt) > 0
    box = 2.0 if discrete else 20.0
    res = optimize_quadratic_criterion(build, x0, np.eye(2), bounds=[(-box, box)] * 2, n_starts=3, seed=1)
    assert_allclose(res.x, k_lq, rtol=1e-4, atol=1e-5)
    assert res.value <= min(v for v in res.values if np.isfinite(v)) + 1e-15
    assert res.starts.shape == (3, 2) and res.n_evaluations > 10
    assert stability_margin(build(res.x).A, dt) > 0


def test_optimiser_log_scale_and_stability_constraint():
    # plant x' = x + u + w (unstable), u = −k x: stable only for k > 1; J = E{x² + u²}
    def build(theta):
        k = theta[0]
        return StateSpace([[1.0 - k]], [[1.0]], [[1.0], [-k]], np.zeros((2, 1)))

    k_opt = 1.0 + np.sqrt(2.0)  # = LQ gain
    res = optimize_quadratic_criterion(build, [3.0], [[1.0]], scale="log", n_starts=3, seed=4)
    assert_allclose(res.x, [k_opt], rtol=1e-5)
    # a required stability margin beyond the optimum's is active at the constraint
    res2 = optimize_quadratic_criterion(build, [5.0], [[1.0]], min_margin=2.0, n_starts=1)
    assert res2.x[0] > 3.0 and res2.x[0] < 3.05
    with pytest.raises(DesignError, match="x0: expected stabilising starting parameters"):
        optimize_quadratic_criterion(build, [0.5], [[1.0]], n_starts=1)
    with pytest.raises(DesignError, match="scale='log' needs positive parameters"):
        optimize_quadratic_criterion(build, [-1.0], [[1.0]], scale="log")
    with pytest.raises(DesignError, match="bounds: expected 1"):
        optimize_quadratic_criterion(build, [3.0], [[1.0]], bounds=[(0, 1), (0, 2)])
