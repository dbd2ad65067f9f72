"""Cyclic-pitch LQR (periodic, sampled, averaged) and the rotor as a wind sensor (issue 13)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from windcontrol.control import ipc
from windcontrol.errors import ConfigError, DesignError


@pytest.fixture(scope="module")
def cyclic(nrel5mw):
    return ipc.compare_cyclic(nrel5mw, 16.0, duration=30.0)


def _lifted_periodic_riccati(plant, turbine, wind, n_steps):
    """Independent reference for P(ψ = 0): zero-order-hold discretisation of A(ψ), B(ψ) over one revolution in
    ``n_steps`` steps, lifted to a time-invariant system x_{k+1} = Φ x_k + Γ U_k (U_k all inputs of the revolution)
    with the revolution's quadratic cost (incl. the x–U cross term), solved by scipy's DARE."""
    A, B, _, _, w = ipc.linear_periodic(plant, turbine, wind, n_steps)
    Q, R = ipc._weights(plant, None)
    n, m, h = 10, 3, 2 * math.pi / w / n_steps
    Phi, Gam = np.eye(n), np.zeros((n, n_steps * m))
    qq, ss, rr = np.zeros((n, n)), np.zeros((n, n_steps * m)), np.kron(np.eye(n_steps), R) * h
    for j in range(n_steps):
        qq += h * Phi.T @ Q @ Phi
        ss += h * Phi.T @ Q @ Gam
        rr += h * Gam.T @ Q @ Gam
        M = np.zeros((n + m, n + m))
        M[:n, :n], M[:n, n:] = A[j] * h, B[j] * h
        E = scipy.linalg.expm(M)
        Gam = E[:n, :n] @ Gam
        Gam[:, j * m:(j + 1) * m] += E[:n, n:]
        Phi = E[:n, :n] @ Phi
    return scipy.linalg.solve_discrete_are(Phi, Gam, qq, rr, s=ss)


def test_periodic_riccati_is_the_lifted_dare_solution(cyclic, nrel5mw):
    """(a) really is the periodic LQ solution: P(0) from the backward Riccati integration equals the DARE solution
    of the lifted one-revolution problem (scipy). The lifting's ZOH/rectangle discretisation is O(h): seen 0.23 %,
    0.11 %, 0.06 % at 144, 288, 576 steps, so 0.5 % at 144 steps; and the check discriminates: the averaged design's
    P is ~0.9 % away, at least 3x further than the periodic one."""
    plant = ipc.ipc_plant(nrel5mw)
    P_lift = _lifted_periodic_riccati(plant, nrel5mw, 16.0, 144)
    d = cyclic["designs"]
    scale = np.abs(P_lift).max()
    err_a = np.abs(d["periodic"].P[0] - P_lift).max() / scale
    err_c = np.abs(d["averaged"].P[0] - P_lift).max() / scale
    assert err_a < 5e-3
    assert err_c > 3.0 * err_a


def test_lq_cost_periodic_optimal_sampled_near_averaged_slightly_worse(cyclic):
    """On the criterion the designs minimise (LQ cost of the linear periodic model from 8 seeded initial
    deviations): (a)'s simulated cost is x₀ᵀP(0)x₀ (RK4 + gain-table interpolation: 0.1 % tolerance); no other
    feedback law can do better (per sample, up to that 0.1 %); (b) is within 0.5 % of (a) in total (seen 0.10 %),
    (c) is worse by more than 0.5 % and less than 10 % (seen 2.1 %), collective by more than 20 % (seen 46 %)."""
    m, X0 = cyclic["metrics"], cyclic["initial_deviations"]
    P0 = cyclic["designs"]["periodic"].P[0]
    exact = np.einsum("ni,ij,nj->n", X0, P0, X0)
    ja = m["periodic"]["linear_cost"]
    np.testing.assert_allclose(ja, exact, rtol=1e-3)
    for k in ("sampled", "averaged", "collective"):
        assert np.all(m[k]["linear_cost"] >= ja * (1 - 1e-3))
    tot = {k: float(np.sum(m[k]["linear_cost"])) for k in m}
    assert tot["sampled"] / tot["periodic"] - 1 < 5e-3
    assert 5e-3 < tot["averaged"] / tot["periodic"] - 1 < 0.1
    assert tot["collective"] / tot["periodic"] - 1 > 0.2


def test_periodic_and_sampled_give_near_identical_loads(cyclic):
    """Non-linear run in sheared wind with tower shadow: (a) and (b) within 1 % in 1P p2p (seen 0.05 %) and in the
    forced-run LQ cost."""
    m = cyclic["metrics"]
    a, b = m["periodic"]["p2p_1p"], m["sampled"]["p2p_1p"]
    assert abs(a - b) / a < 0.01
    assert abs(m["periodic"]["lq_cost"] - m["sampled"]["lq_cost"]) / m["periodic"]["lq_cost"] < 0.01


def test_cyclic_reduces_1p_peak_to_peak_at_higher_duty(cyclic):
    """All three cyclic designs more than halve the 1P root-moment p2p of the collective LQR (seen 0.40x) at more
    than twice its pitch duty (seen 2.9x)."""
    m = cyclic["metrics"]
    col = m["collective"]
    for k in ("periodic", "sampled", "averaged"):
        assert m[k]["p2p_1p"] < 0.5 * col["p2p_1p"]
        assert m[k]["p2p"] < 0.6 * col["p2p"]
        assert m[k]["pitch_duty"] > 2.0 * col["pitch_duty"]


def test_averaged_is_close_to_periodic_on_forced_loads(cyclic):
    """The source found (c) slightly worse in loads. Here the 1P forcing (shear, shadow) is not in the design model,
    so no design is optimal for the forced 1P response and theory gives no ordering; (c) comes out 2.0 % *lower*
    1P p2p than (a) (and 3.1 % lower LQ cost along the forced run) at 0.9 % more pitch duty (reported in the
    issue). Pinned: within 5 % of (a), while the gains do differ (> 5 % of the largest gain; seen 7.9 %)."""
    m = cyclic["metrics"]
    a, c = m["periodic"]["p2p_1p"], m["averaged"]["p2p_1p"]
    assert abs(c - a) / a < 0.05
    K = cyclic["designs"]
    assert np.abs(K["periodic"].K - K["averaged"].K).max() > 0.05 * np.abs(K["averaged"].K).max()


def test_rotor_as_sensor_recovers_shear(cyclic):
    """V_s (horizontal) and V_c (vertical) from the blade-root moments of the collective run, against the 1P
    Fourier coefficients of the model's blade-local wind (shear + tower shadow); 10 % tolerance: the estimator uses
    the linearised single-blade flap response, the plant is non-linear and sees 2P/3P from the shadow."""
    vs, vc = cyclic["shear_true"]
    es, ec = cyclic["shear_estimate"]
    assert vs > 0.2 and vc > 1.0
    assert es == pytest.approx(vs, rel=0.1)
    assert ec == pytest.approx(vc, rel=0.1)


def test_uniform_wind_periodic_equals_averaged(nrel5mw):
    """Without shear and shadow the model is azimuth-invariant: the periodic Riccati solution is the steady one."""
    plant = ipc.ipc_plant(nrel5mw, shear=0.0, shear_h=0.0, shadow=0.0)
    a = ipc.periodic_lqr(plant, nrel5mw, 16.0, n_psi=8)
    c = ipc.averaged_lqr(plant, nrel5mw, 16.0, n_psi=8)
    np.testing.assert_allclose(a.K, c.K, rtol=1e-5, atol=1e-8 * np.abs(c.K).max())


def test_ipc_errors(nrel5mw):
    with pytest.raises(ConfigError, match="shear"):
        ipc.ipc_plant(nrel5mw, shear=float("nan"))
    with pytest.raises(ConfigError, match="flap_mass"):
        ipc.ipc_plant(nrel5mw, flap_mass=0.0)
    plant = ipc.ipc_plant(nrel5mw)
    with pytest.raises(ConfigError, match="n_psi"):
        ipc.averaged_lqr(plant, nrel5mw, 16.0, n_psi=2)
    with pytest.raises(ConfigError, match="weights"):
        ipc.averaged_lqr(plant, nrel5mw, 16.0, weights={"torque": 1.0})
    with pytest.raises(ConfigError, match=r"weights\['moment'\]"):
        ipc.averaged_lqr(plant, nrel5mw, 16.0, weights={"moment": math.inf})
    with pytest.raises(DesignError, match="wind"):
        ipc.averaged_lqr(plant, nrel5mw, 8.0)
    d = ipc.averaged_lqr(plant, nrel5mw, 16.0, n_psi=8)
    with pytest.raises(ConfigError, match="x0"):
        ipc.linear_lq_cost(d, plant, nrel5mw, np.zeros((2, 9)))
    with pytest.raises(ConfigError, match="n_fine"):
        ipc.linear_lq_cost(d, plant, nrel5mw, np.zeros((2, 10)), n_fine=7)
