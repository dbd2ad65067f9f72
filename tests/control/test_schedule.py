"""Gain scheduling: PCHIP/linear interpolation in JAX, schedule design, scheduled controller, bumpless."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.interpolate
from numpy.testing import assert_allclose

from windcontrol.control import (
    DesignPoint,
    LQIController,
    ScheduledController,
    blend,
    bryson,
    design_schedule,
    dlqr,
    interp_table,
    lqi,
    pchip_slopes,
)
from windcontrol.errors import DesignError
from windcontrol.linear import StateSpace, c2d

JT, JG, KS, BS = 1.4e5, 6.1e4, 1.2e7, 6.0e4
DT = 0.02


def drive_train(gamma: float) -> StateSpace:
    """Linear drive train (SPEC §1.4) for aero damping γ [N m s/rad] (γ varies with mean wind)."""
    A = np.array([[(gamma - BS) / JT, BS / JT, -KS / JT], [BS / JG, -BS / JG, KS / JG], [1.0, -1.0, 0.0]])
    return c2d(StateSpace(A, [[0.0], [-1.0 / JG], [0.0]], [[0.0, 1.0, 0.0]], [[0.0]]), DT)


@pytest.mark.parametrize("x", [np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0]), np.array([0.0, 0.3, 1.0, 2.5, 2.7, 4.0])])
def test_pchip_matches_scipy_and_runs_jitted(x):
    rng = np.random.default_rng(5)
    y = np.stack([np.cumsum(rng.uniform(0, 1, x.size)), rng.normal(size=x.size)], axis=1)  # monotone + wiggly
    d = pchip_slopes(x, y)
    ref = scipy.interpolate.PchipInterpolator(x, y, axis=0)
    assert_allclose(d, ref.derivative()(x), rtol=1e-12, atol=1e-12)
    xq = np.linspace(x[0] - 0.5, x[-1] + 0.5, 301)
    uniform = bool(np.allclose(np.diff(x), np.diff(x)[0]))
    f = jax.jit(jax.vmap(lambda r: interp_table(jnp.asarray(x), jnp.asarray(y), jnp.asarray(d), r, "pchip",
                                                uniform)))
    got = np.asarray(f(jnp.asarray(xq)))
    assert_allclose(got, ref(np.clip(xq, x[0], x[-1])), rtol=1e-12, atol=1e-12)
    assert np.all(np.diff(got[:, 0]) >= -1e-14)  # monotone data stay monotone
    lin = np.asarray(jax.vmap(lambda r: interp_table(jnp.asarray(x), jnp.asarray(y), jnp.asarray(d), r, "linear",
                                                     uniform))(jnp.asarray(xq)))
    assert_allclose(lin[:, 1], np.interp(xq, x, y[:, 1]), rtol=1e-12, atol=1e-14)


def test_design_schedule_interpolates_stabilising_gains():
    gammas = np.linspace(-9e4, 0.0, 5)
    Q, R = bryson([0.05, 0.05, 1e-3], [2e4])

    def design(g):
        s = drive_train(g)
        return DesignPoint(dlqr(s.A, s.B, Q, R).K, x0=np.zeros(3), u0=np.zeros(1))

    sch = design_schedule(design, gammas, method="pchip")
    assert sch.uniform and sch.table.K.shape == (5, 1, 3) and len(sch.designs) == 5
    for g, dp in zip(gammas, sch.designs, strict=True):
        assert_allclose(np.asarray(sch.gain(g)), dp.K, rtol=1e-12)
    for g in np.linspace(-9e4, 0.0, 23):  # in between: interpolated gains still stabilise
        s = drive_train(g)
        K = np.asarray(sch.gain(g))
        assert np.abs(np.linalg.eigvals(np.asarray(s.A) - np.asarray(s.B) @ K)).max() < 1
        Kd = dlqr(s.A, s.B, Q, R).K
        assert np.linalg.norm(K - Kd) / np.linalg.norm(Kd) < 0.02
    with pytest.raises(DesignError, match="grid: expected a strictly increasing"):
        design_schedule(design, [0.0, -1.0])
    with pytest.raises(DesignError, match="method: expected one of"):
        design_schedule(design, gammas, method="spline")
    with pytest.raises(DesignError, match=r"design\(0.0\): expected a DesignPoint"):
        design_schedule(lambda g: "gain", [0.0, 1.0])


def _lqi_schedule(method):
    gammas = np.linspace(-9e4, 0.0, 4)
    Q, R = bryson([0.05, 0.05, 1e-3, 0.02], [2e4])
    return design_schedule(lambda g: lqi(drive_train(g).A, drive_train(g).B, [[0.0, 1.0, 0.0]], Q, R, dt=DT),
                           gammas, method=method, n_states=3), gammas


def test_scheduled_controller_equals_fixed_lqi_at_a_grid_point_and_runs_in_scan():
    sch, gammas = _lqi_schedule("pchip")
    ctrl = ScheduledController.from_schedule(sch, DT, Ci=[[0.0, 1.0, 0.0]])
    fixed = LQIController.from_design(sch.designs[1])
    rng = np.random.default_rng(0)
    xs = jnp.asarray(rng.normal(size=(60, 3)) * 0.01)
    r = 0.1

    def run_sched(state, x):
        return ctrl.step(ctrl.params, state, jnp.concatenate([x, jnp.array([r, gammas[1]])]), 0.0)

    def run_fixed(state, x):
        return fixed.step(fixed.params, state, jnp.concatenate([x, jnp.array([r])]), 0.0)

    _, u1 = jax.lax.scan(run_sched, ctrl.init(ctrl.params), xs)
    _, u2 = jax.lax.scan(run_fixed, fixed.init(fixed.params), xs)
    assert_allclose(np.asarray(u1), np.asarray(u2), rtol=1e-10, atol=1e-9)


def test_closed_loop_tracks_with_varying_schedule_variable():
    sch, _ = _lqi_schedule("linear")
    ctrl = ScheduledController.from_schedule(sch, DT, Ci=[[0.0, 1.0, 0.0]])
    n = 2500
    gam = np.linspace(-8e4, -1e4, n)  # slowly varying aero damping
    sys_list = [drive_train(g) for g in gam[::250]]
    x = np.zeros(3)
    s = ctrl.init(ctrl.params)
    step = jax.jit(ctrl.step)
    for k in range(n):
        sd = sys_list[k // 250]
        s, u = step(ctrl.params, s, jnp.concatenate([jnp.asarray(x), jnp.array([0.2, gam[k]])]), k * DT)
        x = np.asarray(sd.A) @ x + np.asarray(sd.B) @ np.asarray(u)
    assert abs(x[1] - 0.2) < 2e-3


def test_bumpless_switching_and_engagement():
    gammas = np.linspace(-9e4, 0.0, 4)
    Q, R = bryson([0.05, 0.05, 1e-3], [2e4])
    sch = design_schedule(lambda g: dlqr(drive_train(g).A, drive_train(g).B, Q, R), gammas, method="nearest")
    tau = 0.2
    decay = np.exp(-DT / tau)
    x = jnp.array([0.02, 0.03, 1e-4])  # held constant: without switching the command is constant
    rho_switch = 0.5 * (gammas[1] + gammas[2])
    rhos = jnp.concatenate([jnp.full(10, rho_switch - 1.0), jnp.full(10, rho_switch + 1.0)])
    u_a = -float((np.asarray(sch.table.K[1]) @ np.asarray(x))[0])
    u_b = -float((np.asarray(sch.table.K[2]) @ np.asarray(x))[0])
    assert abs(u_b - u_a) > 100.0  # the raw command would jump at the switch

    def run(ctrl):
        def body(state, rho):
            return ctrl.step(ctrl.params, state, jnp.concatenate([x, jnp.array([rho])]), 0.0)

        return np.asarray(jax.lax.scan(body, ctrl.init(ctrl.params), rhos)[1])[:, 0]

    u = run(ScheduledController.from_schedule(sch, DT, tau=tau))
    assert_allclose(u[:10], u_a, rtol=1e-12)
    assert_allclose(u[10], u_a, rtol=1e-12)  # no bump at the switch
    assert_allclose(u[11:], u_b + (u_a - u_b) * decay ** np.arange(1, 10), rtol=1e-10)
    # engagement from another controller's command
    ue = run(ScheduledController.from_schedule(sch, DT, tau=tau, u_engage=[5e3]))
    assert ue[0] == pytest.approx(5e3)
    assert_allclose(ue[1:10], u_a + (5e3 - u_a) * decay ** np.arange(1, 10), rtol=1e-10)
    assert_allclose(float(blend(1.0, 0.0, tau, tau)), np.exp(-1.0))
    sch_i, _ = _lqi_schedule("pchip")
    with pytest.raises(DesignError, match="Ci: expected 1 rows"):
        ScheduledController.from_schedule(sch_i, DT)
    with pytest.raises(DesignError, match="dt, tau: expected positive"):
        ScheduledController.from_schedule(sch_i, DT, Ci=[[0.0, 1.0, 0.0]], tau=0.0)
    with pytest.raises(DesignError, match="u_engage: expected a scalar or a vector of length 1"):
        ScheduledController.from_schedule(sch, DT, u_engage=[1.0, 2.0])
