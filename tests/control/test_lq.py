"""LQ family: agreement with python-control and scipy, cross terms, LQI, LQG, LTR, bad input."""

from __future__ import annotations

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

from windcontrol.control import (
    LQIController,
    bryson,
    dlqe,
    dlqr,
    lq_loop_gain,
    lqe,
    lqg,
    lqg_loop_gain,
    lqi,
    lqr,
    ltr_noise,
)
from windcontrol.errors import DesignError
from windcontrol.linear import StateSpace, c2d, quadratic_criterion

RTOL = 1e-8

# NWP400 identified data (SPEC §1.5) and an operating point
JT, JG, KS, BS = 1.4e5, 6.1e4, 1.2e7, 6.0e4
OMEGA0, Q0, ETA, TW = 4.0, 7.5e4, -1.0, 40.0 / 10.5


def novak_normalised() -> StateSpace:
    """Novak's 4-state normalised model (SPEC §4.2): x = [ω̄T, ω̄G, Q̄s, w̄], u = Q̄E, y = ω̄G, d = wind noise.

    Q̄s = Ks Δθ / Q0 is the elastic shaft torque; the shaft torque is Q̄ = Q̄s + Bs ω0 (ω̄T − ω̄G)/Q0 and the
    aero torque Q̄A = η ω̄T + (2 − η) w̄.
    """
    a, b = Q0 / (JT * OMEGA0), Q0 / (JG * OMEGA0)
    bs, ks = BS * OMEGA0 / Q0, KS * OMEGA0 / Q0
    A = np.array([[a * (ETA - bs), a * bs, -a, a * (2 - ETA)],
                  [b * bs, -b * bs, b, 0.0],
                  [ks, -ks, 0.0, 0.0],
                  [0.0, 0.0, 0.0, -1.0 / TW]])
    B = np.array([[0.0], [-b], [0.0], [0.0]])
    C = np.array([[0.0, 1.0, 0.0, 0.0]])
    G = np.array([[0.0], [0.0], [0.0], [1.0]])
    return StateSpace(A, B, C, np.zeros((1, 1)), None, G, np.zeros((1, 1)),
                      state_names=("omega_r", "omega_g", "torque_shaft", "wind"), input_names=("torque_gen",),
                      output_names=("omega_g",), disturbance_names=("wind_noise",))


def novak_weights():
    bs = BS * OMEGA0 / Q0
    # criterion outputs z = [ω̄T − w̄ (power loss), Q̄ (shaft torque)], J = α z1² + z2² + Q̄E²
    Cz = np.array([[1.0, 0.0, 0.0, -1.0], [bs, -bs, 1.0, 0.0]])
    Q = Cz.T @ np.diag([10.0, 1.0]) @ Cz
    return Q, np.eye(1)


def rel(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(np.asarray(b)), 1e-300)


def random_system(n: int, m: int, p: int, seed: int, discrete: bool):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) / np.sqrt(n)
    A = 1.1 * A if discrete else A  # some modes unstable in either domain
    B = rng.normal(size=(n, m))
    C = rng.normal(size=(p, n))
    M = rng.normal(size=(n, n))
    Q = M @ M.T / n + 0.1 * np.eye(n)
    R = np.diag(rng.uniform(0.5, 2.0, m))
    return A, B, C, Q, R


# ------------------------------------------------------------------------------------------------------
# agreement with python-control and scipy
# ------------------------------------------------------------------------------------------------------
def test_novak_model_is_as_specified():
    sys = novak_normalised()
    p = np.sort_complex(sys.poles())
    # with μ = 0 the drive train resonance is near √(Ks(JT+JG)/(JT JG)) ≈ 16.2 rad/s, wind pole at −1/Tw
    assert np.any(np.isclose(np.abs(p), np.sqrt(KS * (JT + JG) / (JT * JG)), rtol=0.05))
    assert np.any(np.isclose(p, -1 / TW))
    assert np.all(p.real < 0)


def test_lqr_dlqr_agree_with_python_control_and_scipy_on_novak():
    sys = novak_normalised()
    Q, R = novak_weights()
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    res = lqr(A, B, Q, R)
    Kc, Sc, Ec = control.lqr(A, B, Q, R)
    S_sp = scipy.linalg.solve_continuous_are(A, B, Q, R)
    assert rel(res.K, Kc) < RTOL and rel(res.S, Sc) < RTOL and rel(res.S, S_sp) < RTOL
    assert rel(np.sort_complex(res.poles), np.sort_complex(Ec)) < RTOL
    K, S, E = res  # unpacks like python-control
    assert K is res.K
    d = c2d(sys, 0.05)
    Ad, Bd = np.asarray(d.A), np.asarray(d.B)
    dres = dlqr(Ad, Bd, Q * 0.05, R * 0.05)
    Kd, Sd, Ed = control.dlqr(Ad, Bd, Q * 0.05, R * 0.05)
    assert rel(dres.K, Kd) < RTOL and rel(dres.S, Sd) < RTOL
    assert rel(dres.S, scipy.linalg.solve_discrete_are(Ad, Bd, Q * 0.05, R * 0.05)) < RTOL
    assert np.all(np.abs(dres.poles) < 1)


def test_lqe_dlqe_agree_with_python_control_on_novak():
    sys = novak_normalised()
    A, C, G = np.asarray(sys.A), np.asarray(sys.C), np.asarray(sys.Bd)
    QN, RN = np.array([[2 * 0.15**2 / TW]]), np.array([[1e-6]])
    est = lqe(A, G, C, QN, RN)
    Lc, Pc, Ec = control.lqe(A, G, C, QN, RN)
    assert rel(est.L, Lc) < RTOL and rel(est.P, Pc) < RTOL
    assert rel(np.sort_complex(est.poles), np.sort_complex(Ec)) < RTOL
    d = c2d(sys, 0.05)
    Ad, Cd, Gd = np.asarray(d.A), np.asarray(d.C), np.asarray(d.Bd)
    dest = dlqe(Ad, Gd, Cd, QN / 0.05, RN / 0.05)
    Ld, Pd, Ed = control.dlqe(Ad, Gd, Cd, QN / 0.05, RN / 0.05)
    assert rel(dest.L, Ld) < RTOL and rel(dest.P, Pd) < RTOL
    # filter gain M and a-posteriori covariance: L = A M, Z = P − M C P
    assert_allclose(Ad @ dest.M, dest.L, rtol=1e-10, atol=1e-14)
    assert_allclose(dest.Z, dest.P - dest.M @ Cd @ dest.P, rtol=1e-9, atol=1e-16)


@pytest.mark.parametrize("n", [3, 10, 25, 50])
def test_random_systems_agree_with_python_control_and_scipy(n):
    for discrete, f_ours, f_ctrl in ((False, lqr, control.lqr), (True, dlqr, control.dlqr)):
        A, B, C, Q, R = random_system(n, 1 + n // 5, 1 + n // 5, seed=100 + n, discrete=discrete)
        unstable = np.abs(np.linalg.eigvals(A)) > 1 if discrete else np.linalg.eigvals(A).real > 0
        assert unstable.any()
        res = f_ours(A, B, Q, R)
        K, S, _ = f_ctrl(A, B, Q, R)
        assert rel(res.K, K) < RTOL and rel(res.S, S) < RTOL
        sp = scipy.linalg.solve_discrete_are if discrete else scipy.linalg.solve_continuous_are
        assert rel(res.S, sp(A, B, Q, R)) < RTOL
        # estimators (dual)
        G = np.eye(n)
        QN, RN = Q, R
        fe, fe_ctrl = (dlqe, control.dlqe) if discrete else (lqe, control.lqe)
        est = fe(A, G, C, QN, RN)
        L, P, _ = fe_ctrl(A, G, C, QN, RN)
        assert rel(est.L, L) < RTOL and rel(est.P, P) < RTOL


@pytest.mark.parametrize("discrete", [False, True])
def test_cross_term_equals_transformed_problem(discrete):
    n, m = 6, 2
    A, B, _, _, _ = random_system(n, m, 1, seed=7, discrete=discrete)
    rng = np.random.default_rng(8)
    M = rng.normal(size=(n + m, n + m))
    W = M @ M.T + 0.5 * np.eye(n + m)
    Q, N, R = W[:n, :n], W[:n, n:], W[n:, n:]
    f = dlqr if discrete else lqr
    res = f(A, B, Q, R, N)
    # equivalent problem without cross term: Ã = A − B R⁻¹ Nᵀ, Q̃ = Q − N R⁻¹ Nᵀ, K = K̃ + R⁻¹ Nᵀ
    RiNt = np.linalg.solve(R, N.T)
    t = f(A - B @ RiNt, B, Q - N @ RiNt, R)
    assert rel(res.S, t.S) < RTOL
    assert rel(res.K, t.K + RiNt) < RTOL
    if discrete:  # SPEC §4.3 formula L = (ΓᵀSΓ + Q2)⁻¹(ΓᵀSΦ + Q12ᵀ)
        assert rel(res.K, np.linalg.solve(B.T @ res.S @ B + R, B.T @ res.S @ A + N.T)) < 1e-12
    Kc, Sc, _ = (control.dlqr if discrete else control.lqr)(A, B, Q, R, N)
    assert rel(res.K, Kc) < RTOL


@pytest.mark.parametrize("discrete", [False, True])
def test_estimator_cross_covariance_equals_transformed_problem(discrete):
    n, q, p = 5, 3, 2
    A, _, C, _, _ = random_system(n, 1, p, seed=11, discrete=discrete)
    rng = np.random.default_rng(12)
    G = rng.normal(size=(n, q))
    M = rng.normal(size=(q + p, q + p))
    W = M @ M.T + 0.5 * np.eye(q + p)
    QN, NN, RN = W[:q, :q], W[:q, q:], W[q:, q:]
    f = dlqe if discrete else lqe
    est = f(A, G, C, QN, RN, NN)
    S = G @ NN
    At = A - S @ np.linalg.solve(RN, C)
    Qt = G @ QN @ G.T - S @ np.linalg.solve(RN, S.T)
    # transformed problem without cross covariance (full-rank noise input so Qt is representable)
    t = f(At, np.eye(n), C, Qt, RN)
    assert rel(est.P, t.P) < RTOL
    if discrete:
        assert rel(est.L, (A @ est.P @ C.T + S) @ np.linalg.inv(C @ est.P @ C.T + RN)) < 1e-10
    else:
        assert rel(est.L, (est.P @ C.T + S) @ np.linalg.inv(RN)) < 1e-10
        assert rel(est.L, t.L + S @ np.linalg.inv(RN)) < RTOL


def test_novak_lq_cost_from_lyapunov_equals_riccati_value():
    """Covariance analysis and Riccati agree: E{xᵀQx + uᵀRu} under wind noise = trace(S G W Gᵀ) at the LQ
    gain, and any other stabilising gain costs more (the criterion is evaluated without simulation)."""
    sys = novak_normalised()
    Q, R = novak_weights()
    A, B, G = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.Bd)
    W = np.array([[2 * 0.15**2 / TW]])
    res = lqr(A, B, Q, R)

    def cost(K):
        Cz = np.vstack([scipy.linalg.sqrtm(Q).real, -scipy.linalg.sqrtm(R).real @ K])
        cl = StateSpace(A - B @ K, G, Cz, np.zeros((Cz.shape[0], 1)))
        return quadratic_criterion(cl, W, np.eye(Cz.shape[0]))

    J = cost(res.K)
    assert_allclose(J, np.trace(res.S @ G @ W @ G.T), rtol=1e-8)
    rng = np.random.default_rng(0)
    for _ in range(5):
        K = res.K * (1 + 0.2 * rng.normal(size=res.K.shape))
        if np.linalg.eigvals(A - B @ K).real.max() < 0:
            assert cost(K) > J


def test_bryson_rule():
    Q, R = bryson([0.1, 2.0, np.inf], [5.0])
    assert_allclose(np.diag(Q), [100.0, 0.25, 0.0])
    assert_allclose(R, [[0.04]])
    with pytest.raises(DesignError, match="x_max: expected a 1-D array of positive"):
        bryson([0.1, -1.0], [1.0])


# ------------------------------------------------------------------------------------------------------
# LQI on the linear drive train: zero steady-state error for a step reference and a constant load
# ------------------------------------------------------------------------------------------------------
def drive_train_discrete(dt: float = 0.02) -> StateSpace:
    gamma = -7.1e4
    A = np.array([[(gamma - BS) / JT, BS / JT, -KS / JT], [BS / JG, -BS / JG, KS / JG], [1.0, -1.0, 0.0]])
    B = np.array([[0.0], [-1.0 / JG], [0.0]])
    Bd = np.array([[1.0 / JT], [0.0], [0.0]])
    C = np.array([[0.0, 1.0, 0.0]])
    return c2d(StateSpace(A, B, C, np.zeros((1, 1)), None, Bd, np.zeros((1, 1))), dt)


def _simulate_lqi(ctrl, sys, r, load, n_steps, active=None):
    Ad, Bu, Bw = (jnp.asarray(np.asarray(M)) for M in (sys.A, sys.B, sys.Bd))
    params = ctrl.params

    def body(carry, k):
        x, cs = carry
        meas = jnp.concatenate([x, jnp.atleast_1d(r[k])] + ([] if active is None else [active[k][None]]))
        cs, u = ctrl.step(params, cs, meas, k * 0.02)
        x = Ad @ x + Bu @ u + Bw @ jnp.atleast_1d(load[k])
        return (x, cs), (x, u, cs)

    _, (xs, us, xis) = jax.lax.scan(body, (jnp.zeros(3), ctrl.init(params)), jnp.arange(n_steps))
    return np.asarray(xs), np.asarray(us), np.asarray(xis)


def test_lqi_removes_steady_state_error_for_step_reference_and_constant_load():
    dt = 0.02
    sys = drive_train_discrete(dt)
    Q, R = bryson([0.05, 0.05, 1e-3, 0.02], [2e4])
    des = lqi(sys.A, sys.B, sys.C, Q, R, dt=dt)
    assert des.K.shape == (1, 4) and np.all(np.abs(des.poles) < 1)
    ctrl = LQIController.from_design(des)
    n = 3000
    k = np.arange(n)
    r = jnp.asarray(np.where(k * dt >= 1.0, 0.2, 0.0))         # step in generator speed [rad/s]
    load = jnp.asarray(np.where(k * dt >= 20.0, 1.5e4, 0.0))   # constant load torque [N m]
    xs, us, _ = _simulate_lqi(ctrl, sys, r, load, n)
    err = xs[-1, 1] - 0.2
    assert abs(err) < 1e-6 * 0.2
    assert abs(xs[int(19.5 / dt), 1] - 0.2) < 1e-4  # settled before the load step
    # plain LQ (no integrator) keeps an offset under the load: the test can tell the two apart
    Kp = dlqr(sys.A, sys.B, Q[:3, :3], R)
    ctrl0 = LQIController.from_design(Kp, x0=np.array([0.2, 0.2, 0.0]), dt=dt)
    xs0, _, _ = _simulate_lqi(ctrl0, sys, jnp.zeros(n), load, n)
    assert abs(xs0[-1, 1] - 0.2) > 1e-3


def test_lqi_integrator_reset_and_freeze():
    dt = 0.02
    sys = drive_train_discrete(dt)
    Q, R = bryson([0.05, 0.05, 1e-3, 0.02], [2e4])
    des = lqi(sys.A, sys.B, sys.C, Q, R, dt=dt)
    n = 400
    r = jnp.full(n, 0.2)
    load = jnp.zeros(n)
    active = jnp.asarray(np.where(np.arange(n) < 200, 1.0, 0.0))  # lever released at step 200
    for mode in ("reset", "freeze"):
        ctrl = LQIController.from_design(des, integrator_off=mode)
        assert ctrl.n_measurements == 5
        _, _, xis = _simulate_lqi(ctrl, sys, r, load, n, active)
        assert abs(xis[199, 0]) > 1e-4
        if mode == "reset":
            assert_allclose(xis[200:, 0], 0.0, atol=0)
        else:
            assert_allclose(xis[200:, 0], xis[199, 0], rtol=0, atol=0)
    with pytest.raises(DesignError, match="integrator_off"):
        LQIController.from_design(des, integrator_off="sometimes")


def test_lqi_anti_windup_with_limits():
    dt = 0.02
    sys = drive_train_discrete(dt)
    Q, R = bryson([0.05, 0.05, 1e-3, 0.02], [2e4])
    des = lqi(sys.A, sys.B, sys.C, Q, R, dt=dt)
    ctrl = LQIController.from_design(des, u_min=-2e4, u_max=2e4)
    n = 2000
    xs, us, _ = _simulate_lqi(ctrl, sys, jnp.full(n, 0.2), jnp.zeros(n), n)
    assert us.max() <= 2e4 and us.min() >= -2e4
    assert abs(xs[-1, 1] - 0.2) < 1e-5


# ------------------------------------------------------------------------------------------------------
# LQG controller object, separation principle, LTR
# ------------------------------------------------------------------------------------------------------
def test_lqg_controller_runs_under_scan_vmap_and_step_by_step():
    d = c2d(novak_normalised(), 0.05)
    Q, R = novak_weights()
    QN, RN = np.array([[2 * 0.15**2 / TW * 0.05]]), np.array([[1e-5]])
    for form in ("current", "predictor"):
        ctrl, lq, est = lqg(d, Q * 0.05, R * 0.05, QN, RN, form=form)
        # separation principle: closed-loop poles = LQ poles ∪ estimator poles
        K = ctrl.controller_ss()
        A, B, C = (np.asarray(M) for M in (d.A, d.B, d.C))
        Acl = np.block([[A + B @ np.asarray(K.D) @ C, B @ np.asarray(K.C)],
                        [np.asarray(K.B) @ C, np.asarray(K.A)]])
        p = np.sort_complex(np.linalg.eigvals(Acl))
        assert_allclose(p, np.sort_complex(np.concatenate([lq.poles, est.poles])), atol=1e-8)
        ys = jnp.asarray(np.random.default_rng(3).normal(size=(50, 1)) * 1e-2)

        def body(s, y, ctrl=ctrl):
            return ctrl.step(ctrl.params, s, y, 0.0)

        _, u_scan = jax.lax.scan(body, ctrl.init(ctrl.params), ys)
        s = ctrl.init(ctrl.params)
        u_loop = []
        for y in ys:
            s, u = ctrl.step(ctrl.params, s, y, 0.0)
            u_loop.append(u)
        assert_allclose(np.asarray(u_scan), np.asarray(u_loop), rtol=1e-12, atol=1e-15)
        # the unsaturated linear controller gives the same commands
        xc, u_lin = np.zeros(4), []
        for y in np.asarray(ys):
            u_lin.append(np.asarray(K.C) @ xc + np.asarray(K.D) @ y)
            xc = np.asarray(K.A) @ xc + np.asarray(K.B) @ y
        assert_allclose(np.asarray(u_scan), np.array(u_lin), rtol=1e-9, atol=1e-14)
        def run(y0, ctrl=ctrl, ys=ys, body=body):
            return jax.lax.scan(body, ctrl.init(ctrl.params), ys + y0)[1]

        batched = jax.vmap(run)(jnp.array([0.0, 1e-3, 2e-3]))
        assert batched.shape == (3, 50, 1)
        assert_allclose(np.asarray(batched[0]), np.asarray(u_scan), rtol=1e-12, atol=1e-15)


def test_ltr_loop_gain_approaches_lq_loop_gain_monotonically():
    sys = novak_normalised()
    Q, R = novak_weights()
    A, B, C, G = (np.asarray(M) for M in (sys.A, sys.B, sys.C, sys.Bd))
    K = lqr(A, B, Q, R).K
    omega = np.logspace(-2, 2.5, 600)
    Llq = lq_loop_gain(sys, K, omega)[:, 0, 0]
    QN, RN = np.array([[2 * 0.15**2 / TW]]), np.array([[1e-4]])
    errs = []
    for q in [0.0, 1e-2, 1e-1, 1.0, 10.0, 100.0]:
        Ga, QNa = ltr_noise(G, QN, B, q)
        est = lqe(A, Ga, C, QNa, RN)
        Llqg = lqg_loop_gain(sys, K, est, omega)[:, 0, 0]
        errs.append(np.max(np.abs(Llqg - Llq) / np.abs(1 + Llq)))
    errs = np.array(errs)
    assert np.all(np.diff(errs) < 0), errs
    assert errs[0] > 0.5 and errs[-1] < 0.02, errs


def test_discrete_ltr_recovers_with_current_estimator_only():
    d = c2d(novak_normalised(), 0.05)
    Q, R = novak_weights()
    A, B, C, G = (np.asarray(M) for M in (d.A, d.B, d.C, d.Bd))
    K = dlqr(A, B, Q * 0.05, R * 0.05).K
    omega = np.logspace(-2, np.log10(np.pi / 0.05) - 0.01, 400)
    Llq = lq_loop_gain(d, K, omega)[:, 0, 0]
    errs = {"current": [], "predictor": []}
    for q in [0.0, 1e-1, 1.0, 10.0, 100.0]:
        Ga, QNa = ltr_noise(G, np.array([[1e-3]]), B, q)
        est = dlqe(A, Ga, C, QNa, np.array([[1e-5]]))
        for form, e in errs.items():
            L = lqg_loop_gain(d, K, est, omega, form=form)[:, 0, 0]
            e.append(np.max(np.abs(L - Llq) / np.abs(1 + Llq)))
    cur, pred = np.array(errs["current"]), np.array(errs["predictor"])
    assert np.all(np.diff(cur) < 0) and cur[-1] < 1e-3, cur
    assert pred[-1] > 0.3  # the one-step predictor cannot recover the LQ loop (known limitation)


def test_lqg_with_ltr_option_and_current_form_requirements():
    d = c2d(novak_normalised(), 0.05)
    Q, R = novak_weights()
    QN, RN = np.array([[1e-3]]), np.array([[1e-5]])
    ctrl, _, est = lqg(d, Q, R, QN, RN, q_ltr=10.0)
    assert est.P.shape == (4, 4)
    with pytest.raises(DesignError, match="expected a discrete model"):
        lqg(novak_normalised(), Q, R, QN, RN)
    with pytest.raises(DesignError, match="form='current': expected D = 0"):
        lqg(d, Q, R, QN, RN, NN=np.array([[1e-4]]))
    with pytest.raises(DesignError, match="form: expected"):
        lqg(d, Q, R, QN, RN, form="future")


# ------------------------------------------------------------------------------------------------------
# bad input
# ------------------------------------------------------------------------------------------------------
def test_bad_shapes_and_weights():
    A, B = np.eye(2), np.ones((2, 1))
    with pytest.raises(DesignError, match=r"A: expected a square matrix, found shape \(2, 3\)"):
        lqr(np.ones((2, 3)), B, np.eye(2), np.eye(1))
    with pytest.raises(DesignError, match=r"B: expected shape \(2, \*\), found \(3, 1\)"):
        lqr(A, np.ones((3, 1)), np.eye(2), np.eye(1))
    with pytest.raises(DesignError, match=r"Q: expected shape \(2, 2\)"):
        dlqr(A, B, np.eye(3), np.eye(1))
    with pytest.raises(DesignError, match="Q: expected a positive semidefinite matrix"):
        lqr(-np.eye(2), B, np.diag([1.0, -1.0]), np.eye(1))
    with pytest.raises(DesignError, match="R: expected a positive definite matrix"):
        lqr(-np.eye(2), B, np.eye(2), np.zeros((1, 1)))
    with pytest.raises(DesignError, match="Q: expected a symmetric matrix"):
        lqr(-np.eye(2), B, np.array([[1.0, 0.5], [0.0, 1.0]]), np.eye(1))
    with pytest.raises(DesignError, match=r"\[\[Q, N\], \[Nᵀ, R\]\]: expected a positive semidefinite joint"):
        lqr(-np.eye(2), B, np.eye(2), np.eye(1), N=np.array([[3.0], [0.0]]))
    with pytest.raises(DesignError, match="A: expected finite entries"):
        dlqr(np.array([[np.nan, 0], [0, 1]]), B, np.eye(2), np.eye(1))
    with pytest.raises(DesignError, match="RN: expected a positive definite"):
        lqe(-np.eye(2), np.eye(2), np.ones((1, 2)), np.eye(2), np.zeros((1, 1)))
    with pytest.raises(DesignError, match=r"C: expected shape \(\*, 2\)"):
        dlqe(0.5 * np.eye(2), np.eye(2), np.ones((1, 3)), np.eye(2), np.eye(1))


def test_unstabilisable_and_undetectable_name_the_mode():
    A = np.diag([0.31, -1.0])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(DesignError, match=r"\(A, B\) not stabilisable: mode at 0.31\+0j"):
        lqr(A, B, np.eye(2), np.eye(1))
    with pytest.raises(DesignError, match=r"\(A, B\) not stabilisable: mode at 1.5\+0j"):
        dlqr(np.diag([1.5, 0.5]), B, np.eye(2), np.eye(1))
    with pytest.raises(DesignError, match=r"\(C, A\) not detectable: mode at 0.31\+0j"):
        lqe(A, np.eye(2), B.T, np.eye(2), np.eye(1))
    with pytest.raises(DesignError, match=r"lqi .*not stabilisable: mode at 1\+0j"):
        # integrating an output that is identically zero in steady state from u: C B-free integrator
        lqi(0.5 * np.eye(2), B, np.array([[1.0, 0.0]]), np.eye(3), np.eye(1), dt=0.1)
    # stable but uncontrollable modes are fine (the Novak wind state)
    assert lqr(np.diag([-0.31, 1.0]), B, np.eye(2), np.eye(1)).K.shape == (1, 2)


def test_riccati_without_stabilising_solution():
    # undamped oscillator not seen by Q: Hamiltonian eigenvalues on the imaginary axis
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(DesignError, match=r"\(Q, A\): mode at 0[+-]1j on the imaginary axis is not weighted, "
                       "so the Riccati equation has no stabilising solution"):
        lqr(A, B, np.zeros((2, 2)), np.eye(1))
    Ad = scipy.linalg.expm(A * 0.1)
    with pytest.raises(DesignError, match=r"\(Q, A\): mode at .* on the unit circle is not weighted"):
        dlqr(Ad, B, np.zeros((2, 2)), np.eye(1))
    with pytest.raises(DesignError, match=r"\(A, G QN Gᵀ\): mode at .* imaginary axis is not weighted"):
        lqe(A, np.zeros((2, 1)), np.array([[1.0, 0.0]]), np.eye(1), np.eye(1))
    # weighted through the cross term only is still caught: Q − N R⁻¹ Nᵀ is what counts
    with pytest.raises(DesignError, match=r"\(Q, A\): mode at"):
        lqr(A, B, np.diag([1.0, 0.0]), np.eye(1), N=np.array([[1.0], [0.0]]))


def test_controllers_follow_the_discrete_controller_protocol():
    from windcontrol.control.base import DiscreteController

    dt = 0.02
    sys = drive_train_discrete(dt)
    Q, R = bryson([0.05, 0.05, 1e-3, 0.02], [2e4])
    des = lqi(sys.A, sys.B, sys.C, Q, R, dt=dt)
    names = ("omega_r", "omega_g", "theta_s")
    c_meas = LQIController.from_design(des, state_names=names, command_names=("torque_gen",))
    c_par = LQIController.from_design(des, reference="params", r=[0.2], state_names=names,
                                      command_names=("torque_gen",), integrator_off="reset")
    d = c2d(novak_normalised(), 0.05)
    c_lqg, _, _ = lqg(d, *novak_weights(), np.array([[1e-3]]), np.array([[1e-5]]))
    for c in (c_meas, c_par, c_lqg):
        assert isinstance(c, DiscreteController)
        hash(c)  # static argument of the simulator: identity hash
    assert c_meas.measurement_names == names + ("r0",) and c_meas.dt == dt
    assert c_par.measurement_names == names + ("active",)
    assert c_lqg.measurement_names == ("omega_g",) and c_lqg.command_names == ("torque_gen",)
    x = jnp.array([0.01, 0.02, 1e-4])
    s1, u1 = c_meas.step(c_meas.params, c_meas.init(c_meas.params), jnp.concatenate([x, jnp.array([0.2])]), 0.0)
    s2, u2 = c_par.step(c_par.params, c_par.init(c_par.params), jnp.concatenate([x, jnp.array([1.0])]), 0.0)
    assert_allclose(np.asarray(u1), np.asarray(u2))
    assert_allclose(np.asarray(s1), np.asarray(s2))
    with pytest.raises(DesignError, match="reference: expected"):
        LQIController.from_design(des, reference="elsewhere")
    with pytest.raises(DesignError, match="state_names: expected 3 names"):
        LQIController.from_design(des, state_names=("a",))
