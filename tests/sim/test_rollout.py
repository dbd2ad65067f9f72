"""The pure core ``windcontrol.sim.rollout`` (issue 20): exact gradients through a whole turbulent closed-loop run,
vmap over initial states and winds, and every driver (simulate, simulate_batch, simulate_stepping) gives its
trajectories.

Sizes are small on purpose (compile time dominates): a 60 s run at a 0.02 s step for the gradient, 4 s runs for the
driver comparisons in one configuration, so that one compiled rollout serves them (jax.jit caches by the function).
"""

from __future__ import annotations

from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from windcontrol.control.baseline import baseline_controller
from windcontrol.models import wind as W
from windcontrol.sim import Sensor, rollout, simulate, simulate_batch, simulate_stepping

DT = 0.02
SENS = {"omega_g": Sensor(noise_std=0.003, resolution=1e-4, delay=1)}
NOISY = {"omega_g": Sensor(noise_std=0.003, delay=1)}  # no quantisation: a staircase has no useful derivative


@pytest.fixture(scope="module")
def setup(nrel5mw):
    plant = nrel5mw.plant("full")
    ctrl = baseline_controller(nrel5mw, dt=DT)
    return plant, ctrl


def _cost(out, omega_rated):
    """Speed-tracking plus tower-motion cost of one run [-] (both terms O(1e-3..1))."""
    e = out["omega_r"] / omega_rated - 1.0
    return jnp.mean(e**2) + 1e-2 * jnp.mean(out["tower_x"] ** 2)


def test_grad_through_a_60s_turbulent_run_equals_central_differences(setup, nrel5mw, nrel_act):
    plant, ctrl = setup
    w = W.kaimal(15.0, 60.0, DT, 7, hub_height=nrel5mw.hub_height).values  # seeded turbulence, 15 m/s (pitching)
    wind = jnp.asarray(np.concatenate([w, w[-1:]]))
    x0, u0 = (jnp.asarray(a) for a in ctrl.initial_plant_state(plant, float(w[0])))
    wr = float(ctrl.params.omega_rated)

    def cost(theta):
        # theta = (scale of the drive-train stiffness K_s, scale of the pitch PI's proportional gains)
        pp = replace(plant.params, K_s=theta[0] * plant.params.K_s)
        cp = ctrl.params._replace(kp=theta[1] * ctrl.params.kp)
        out = rollout(plant, ctrl, wind, duration=60.0, dt_plant=DT, x0=x0, u0=u0, plant_params=pp,
                      controller_params=cp, actuators=nrel_act, sensors=NOISY, noise_key=jax.random.PRNGKey(3),
                      log=("omega_r", "tower_x"), checkpoint=True)
        return _cost(out, wr)

    theta = jnp.asarray([1.0, 1.0])
    g = np.asarray(jax.jit(jax.grad(cost))(theta))
    f = jax.jit(cost)
    h = 1e-5  # central difference: truncation O(h²)·f''' ~ 1e-10 relative, rounding ~ 1e-16/h ~ 1e-11 relative
    fd = np.array([(float(f(theta + h * e)) - float(f(theta - h * e))) / (2 * h) for e in np.eye(2)])
    assert np.all(np.abs(g) > 0)
    # the criterion: 1e-4 relative (both are the derivative of the same floating-point function)
    np.testing.assert_allclose(g, fd, rtol=1e-4)


T = 4.0  # the driver comparisons: 4 s runs, one configuration, so one compiled rollout serves every test


@pytest.fixture(scope="module")
def roll(setup, nrel_act):
    plant, ctrl = setup

    def run(w, x0, u0, key):
        return rollout(plant, ctrl, w, duration=T, dt_plant=DT, x0=x0, u0=u0, sensors=SENS, actuators=nrel_act,
                       noise_key=key)

    return run


def _record(nrel5mw, seed=4, v=14.0):
    n = round(T / DT) + 1
    return W.kaimal(v, T + DT, DT, seed, hub_height=nrel5mw.hub_height).values[:n]


def _assert_same(res, out, names, rtol):
    for k in names:
        ref = np.asarray(out[k])
        scale = float(np.max(np.abs(ref))) + 1e-300
        assert np.max(np.abs(np.asarray(res[k]) - ref)) <= rtol * scale, k


def test_vmap_over_x0_and_winds_equals_single_runs(setup, nrel5mw, roll):
    plant, ctrl = setup
    winds = np.stack([_record(nrel5mw, s, v) for v, s in ((9.0, 1), (13.0, 2), (18.0, 3))])
    pairs = [ctrl.initial_plant_state(plant, float(wr[0])) for wr in winds]
    X0 = jnp.asarray(np.stack([p[0] for p in pairs]))
    U0 = jnp.asarray(np.stack([p[1] for p in pairs]))
    keys = jnp.stack([jax.random.PRNGKey(i) for i in range(3)])
    batched = jax.jit(jax.vmap(roll))(jnp.asarray(winds), X0, U0, keys)
    one = jax.jit(roll)
    for i in range(3):
        single = one(jnp.asarray(winds[i]), X0[i], U0[i], keys[i])
        for k, v in single.items():
            # same operations per scenario; vmap may only reorder floating-point reductions (1e-12 relative)
            np.testing.assert_allclose(np.asarray(batched[k][i]), np.asarray(v), rtol=1e-12,
                                       atol=1e-12 * float(np.max(np.abs(v)) + 1e-300), err_msg=k)


def test_simulate_equals_rollout(setup, nrel5mw, nrel_act, roll):
    plant, ctrl = setup
    w = _record(nrel5mw)
    x0, u0 = ctrl.initial_plant_state(plant, float(w[0]))
    res = simulate(plant, ctrl, w, duration=T, dt_plant=DT, x0=x0, u0=u0, sensors=SENS, actuators=nrel_act, seed=9)
    out = jax.jit(roll)(jnp.asarray(w), jnp.asarray(x0), jnp.asarray(u0), jax.random.PRNGKey(9))
    assert set(out) == set(res.names)
    # simulate compiles the parameters in as constants: XLA folds them, round-off differs (engine_baked: 1e-14)
    _assert_same(res, out, res.names, 1e-11)


def test_simulate_batch_equals_rollout(setup, nrel5mw, nrel_act, roll):
    plant, ctrl = setup
    winds = [_record(nrel5mw, seed=s) for s in (5, 6)]
    x0, u0 = ctrl.initial_plant_state(plant, float(winds[0][0]))
    res = simulate_batch(plant, ctrl, winds, duration=T, dt_plant=DT, x0=x0, u0=u0, seeds=[1, 2], sensors=SENS,
                         actuators=nrel_act)
    one = jax.jit(roll)
    for i in range(2):
        out = one(jnp.asarray(winds[i]), jnp.asarray(x0), jnp.asarray(u0), jax.random.PRNGKey(i + 1))
        _assert_same(res.scenario(i), out, res.names, 1e-11)  # baked constants and vmap: round-off only


class _NumpyBaseline:
    """The baseline controller stepped from Python with numpy inputs (as a DISCON or user controller would be)."""

    def __init__(self, ctrl):
        self.c = ctrl
        self.dt, self.params = ctrl.dt, ctrl.params
        self.measurement_names, self.command_names = ctrl.measurement_names, ctrl.command_names
        self._step = jax.jit(ctrl.step)

    def init(self, params):
        return self.c.init(params)

    def step(self, params, state, m, t):
        state, cmd = self._step(params, state, jnp.asarray(m), t)
        return state, np.asarray(cmd)


def test_simulate_stepping_equals_rollout(setup, nrel5mw, nrel_act, roll):
    plant, ctrl = setup
    w = _record(nrel5mw, seed=8, v=16.0)
    x0, u0 = ctrl.initial_plant_state(plant, float(w[0]))
    res = simulate_stepping(plant, _NumpyBaseline(ctrl), w, duration=T, dt_plant=DT, x0=x0, u0=u0, sensors=SENS,
                            actuators=nrel_act, seed=2)
    out = jax.jit(roll)(jnp.asarray(w), jnp.asarray(x0), jnp.asarray(u0), jax.random.PRNGKey(2))
    assert set(out) == set(res.names)
    # the controller runs as its own jitted call (no fusion with the plant): round-off only
    _assert_same(res, out, res.names, 1e-10)
    assert float(np.max(res["pitch"])) > 0.05  # the pitch loop was active
