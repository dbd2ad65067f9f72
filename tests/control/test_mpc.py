"""NMPC, the reference LQR and the shared reduced-model rollout on the NREL 5-MW (issue 13); RAPC in
test_rapc.py."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

from windcontrol.control import mpc, reduced
from windcontrol.errors import ConfigError
from windcontrol.studies import predictive as pr


@pytest.fixture(scope="module")
def eog_run(nrel5mw):
    # a 4 deg/s pitch-rate bound (tighter than the actuator's 10 deg/s) so that the bound is active in the gust
    b = mpc.InputBounds.for_turbine(nrel5mw)
    b = mpc.InputBounds(b.lower, b.upper, (b.rate[0], math.radians(4.0)))
    return pr.nmpc_vs_lqr_eog(nrel5mw, v_hub=15.0, duration=30.0, bounds=b)


def test_reduced_model_trim_is_steady(nrel5mw):
    """The schedule's reduced trims are equilibria of the reduced model (residual ≪ the scale of each state rate)."""
    lqr = mpc.reference_lqr(nrel5mw, 0.1)
    plant = mpc.reduced_plant(nrel5mw)
    for v in (8.0, 15.0, 22.0):
        x, u = lqr.trim(v)
        dx = np.asarray(plant.derivatives(jnp.asarray(x), jnp.asarray(u), jnp.array([v])))
        assert np.max(np.abs(dx[[0, 1, 2, 5]])) < 1e-6
        assert abs(dx[3]) < 1e-6 * nrel5mw.rated_torque


def test_rollout_and_cost_match_independent_computation(nrel5mw):
    """The prediction both controllers share: an open-loop plan (seeded random moves about the 15 m/s trim, inside
    the pitch-rate limit so the dynamics are smooth) rolled out by ``reduced.rollout`` against scipy's adaptive
    RK45 (rtol 1e-10) on the plant's derivatives with the same zero-order-hold inputs. With 20 RK4 sub-steps
    (h = 5 ms) every state agrees within 1e-5 of its scale (seen 2e-6). With the controllers' default 2 sub-steps
    (h = 50 ms, longer than the 20 ms converter lag, which RK4 then integrates coarsely: torque off by ~0.6 of
    1e5 N m) the rotor speed the cost acts on is still within 1e-3 of 0.1 rad/s (seen 3e-4). The stage cost from
    ``stage_residuals`` equals the plain numpy sum dt Σ (qx (x − x*)² + ru (u − u*)²) on the same trajectory."""
    lqr = mpc.reference_lqr(nrel5mw, 0.1)
    plant = mpc.reduced_plant(nrel5mw)
    xs, us = lqr.trim(15.0)
    U = us + np.random.default_rng(3).normal(size=(20, 2)) * np.array([5e4, 0.005])
    p = nrel5mw.params
    f = jax.jit(lambda y, u: plant.derivatives(y, u, jnp.array([15.0])))
    x, ref = xs.copy(), []
    for u in U:
        x = scipy.integrate.solve_ivp(lambda t, y, u=u: np.asarray(f(y, u)), (0.0, 0.1), x, rtol=1e-10,
                                      atol=1e-12).y[:, -1]
        ref.append(x)
    ref = np.array(ref)
    scale = np.array([0.1, 0.05, 0.05, 1e5, 0.1, 0.1])
    for n_sub, tol, idx in ((20, 1e-5, slice(None)), (2, 1e-3, 0)):
        _, X, Ur = reduced.rollout(lambda x, u, s, n=n_sub: reduced.rk4(p, x, u, 15.0, 0.1 / n, n),
                                   lambda x, up, s: s, jnp.asarray(xs), jnp.asarray(us), jnp.asarray(U))
        assert np.max(np.abs((np.asarray(X) - ref) / scale)[:, idx]) < tol
    np.testing.assert_array_equal(np.asarray(Ur), U)
    qx, ru = lqr.weights.arrays()
    r = reduced.stage_residuals(lqr.params, jnp.asarray(qx), jnp.asarray(ru), jnp.asarray(ref), jnp.asarray(U),
                                jnp.full(20, 15.0), 0.1)
    direct = 0.1 * np.sum(qx * (ref - xs) ** 2) + 0.1 * np.sum(ru * (U - us) ** 2)
    assert float(jnp.sum(r * r)) == pytest.approx(direct, rel=1e-10)


def test_nmpc_respects_bounds_every_step(eog_run, nrel5mw):
    r, ctrl = eog_run["nmpc"], eog_run["controller"]
    b = ctrl.reference.bounds
    m = round(ctrl.dt / 0.01)
    u = np.stack([r["torque_gen_cmd"][::m], r["pitch_cmd"][::m]], axis=1)  # one sample per controller step
    lo, hi, rate = (np.asarray(a) for a in (b.lower, b.upper, b.rate))
    assert np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9)
    du = np.abs(np.diff(u, axis=0))
    assert np.all(du <= rate * ctrl.dt * (1 + 1e-9) + 1e-12)
    # the pitch-rate bound is active during the gust (the constraint matters)
    assert du[:, 1].max() > 0.95 * rate[1] * ctrl.dt


def test_nmpc_lowers_tracking_cost_vs_lqr_on_eog(eog_run):
    """Deterministic run (no noise, EOG class I B at 15 m/s, pitch rate bounded to 4 °/s for both controllers):
    the NMPC optimises the same stage cost as the LQR with the LQR's DARE as terminal weight and handles the rate
    bound in its plan. Seen: total cost −0.85 %, speed term −2.2 % (3 and 6 GN iterations agree to 4 digits, so
    the optimisation has converged; the LQR is near-optimal for this cost wherever the bound is inactive, and
    without wind preview a longer window cannot see the gust). Margins: 0.5 % on the total, 1 % on the speed term
    — above the run-to-run numerical noise of a deterministic simulation (≪ 0.01 %), below the gains seen."""
    c_n, c_l = eog_run["cost_nmpc"], eog_run["cost_lqr"]
    assert c_n["total"] < (1 - 5e-3) * c_l["total"]
    assert c_n["speed"] < (1 - 1e-2) * c_l["speed"]
    assert np.isfinite(eog_run["nmpc"]["omega_r"]).all()


@pytest.mark.parametrize("kw, field", [
    ({"Tp": 2.05}, "settings.Tp"), ({"Ts": 0.15}, "settings.Ts"), ({"dt": float("nan")}, "settings.dt"),
    ({"n_iter": 0}, "settings.n_iter"), ({"damping": -1.0}, "settings.damping"),
])
def test_nmpc_settings_errors(kw, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        mpc.NMPCSettings(**kw)


def test_bounds_weights_rapc_errors():
    with pytest.raises(ConfigError, match="bounds: expected lower < upper"):
        mpc.InputBounds((0.0, 0.5), (4e6, 0.1), (1e6, 0.1))
    with pytest.raises(ConfigError, match=r"bounds\.rate"):
        mpc.InputBounds((0.0, 0.0), (4e6, 1.0), (1e6, 0.0))
    with pytest.raises(ConfigError, match=r"bounds\.upper"):
        mpc.InputBounds((0.0, 0.0), (math.inf, 1.0), (1e6, 0.1))
    with pytest.raises(ConfigError, match=r"weights\.omega"):
        mpc.TrackingWeights(omega=float("nan"))
    with pytest.raises(ConfigError, match=r"weights\.pitch"):
        mpc.TrackingWeights(pitch=0.0)


def test_reference_lqr_errors(nrel5mw):
    with pytest.raises(ConfigError, match="winds"):
        mpc.reference_lqr(nrel5mw, 0.1, winds=[10.0, 11.0, 13.0])
    with pytest.raises(ConfigError, match="dt"):
        mpc.reference_lqr(nrel5mw, -0.1)
