"""Design of the wind-scheduled PID by simulation: the differentiable rollout, the smooth DEL proxy and the
optimisation (moved from tests/control/test_pitch.py with the code, issue 25; only the imports changed)."""

import jax
import jax.numpy as jnp
import numpy as np
from numpy.testing import assert_allclose

from windcontrol.analysis import damage_equivalent_load
from windcontrol.control.pitch import wind_scheduled_pid
from windcontrol.models import wind as W
from windcontrol.sim import ActuatorLimits, simulate
from windcontrol.tuning.pid import LOAD_SIGNALS, evaluate_pid, optimize_pid, rollout, smooth_del, turbine_limits


def test_rollout_equals_simulator(nrel5mw):
    plant = nrel5mw.plant("full")
    ctrl = wind_scheduled_pid(nrel5mw)
    w = W.kaimal(16.0, 20.0, 0.01, 3, hub_height=nrel5mw.hub_height)
    res = simulate(plant, ctrl, w, duration=20.0, dt_plant=0.01, actuators=ActuatorLimits.for_turbine(nrel5mw),
                   log=list(LOAD_SIGNALS))
    x0, u0 = ctrl.initial_plant_state(plant, float(w.values[0]))
    ys = rollout(plant, ctrl, ctrl.params, jnp.asarray(x0), jnp.asarray(u0), jnp.asarray(w.values), 0.01,
                 turbine_limits(nrel5mw))
    for i, n in enumerate(LOAD_SIGNALS):
        assert_allclose(np.asarray(ys[:, i]), res[n], rtol=1e-10, atol=1e-9 * np.ptp(res[n]))


def test_smooth_del_matches_rainflow_for_narrow_band():
    """Gaussian narrow-band process (0.3 Hz resonance, ζ = 2 %): the Rice/Rayleigh estimate is within 10 % of the
    rainflow DEL for m = 4 and 10 (narrow-band theory is slightly conservative)."""
    rng = np.random.default_rng(5)
    dt, n = 0.05, 60000
    f0, z = 0.3, 0.02
    wn = 2 * np.pi * f0
    x = np.zeros(n)
    v = 0.0
    e = rng.standard_normal(n)
    for k in range(1, n):
        a = -2 * z * wn * v - wn**2 * x[k - 1] + e[k] * 3.0
        v += a * dt
        x[k] = x[k - 1] + v * dt
    for m in (4.0, 10.0):
        ref = damage_equivalent_load(x, m, duration=n * dt)
        est = float(smooth_del(jnp.asarray(x), m, dt))
        assert 0.9 < est / ref < 1.15, (m, est / ref)
    g = jax.grad(lambda s: smooth_del(s * jnp.asarray(x), 4.0, dt))(1.0)
    assert_allclose(float(g), float(smooth_del(jnp.asarray(x), 4.0, dt)), rtol=1e-9)  # DEL is 1-homogeneous


def test_optimised_pid_beats_pole_placement(nrel5mw):
    """One mean wind, 2 seeds × 60 s: the optimised gains lower the rainflow-evaluated cost on the same seeds."""
    seeds = [11, 12]
    opt = optimize_pid(nrel5mw, [16.0], seeds=seeds, duration=60.0, discard=10.0, de_popsize=3, de_maxiter=2,
                       local_maxiter=3)
    st = opt.stages[0]
    assert st["gradient"]["cost"] <= st["global"]["cost"] + 1e-12
    assert opt.cost[0] < 0.9 * opt.cost_reference[0]  # smooth cost; the PI scores Σw = 3.7 by construction
    assert set(st) >= {"global", "gradient", "derivative_free", "gradient_compile_seconds"}
    ev = evaluate_pid(nrel5mw, {"pi": opt.reference, "opt": opt.gains}, 16.0, seeds=seeds, duration=60.0,
                      discard=10.0)
    c_pi, c_opt = np.array(ev["cost"]["pi"]), np.array(ev["cost"]["opt"])
    assert_allclose(c_pi.mean(), 3.7, rtol=1e-12)  # normalised by the reference's own means
    assert np.all(c_opt < c_pi)
    d = ev["difference"]["opt"]
    assert d["mean"] < 0 and d["n"] == 2 and np.isfinite(d["ci95"])
