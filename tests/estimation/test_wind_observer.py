"""Wind observers on the shipped turbines.

Bottasso's EKF: truth from the closed-loop simulator (`windcontrol.sim.simulate_batch`, nrel5mw full plant, the
baseline controller) driven by seeded IEC NTM (Kaimal, class A) hub wind through the rotor-effective-wind filter;
the observer is scored against that rotor-effective wind. Novak's 4-state filter: the region-2 two-mass loop of
windsim.py with first-order turbulence (the model the filter is designed on)."""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy.testing import assert_allclose

import windcontrol
from windcontrol.errors import DesignError
from windcontrol.estimation import wind_observer as W

sys.path.insert(0, str(Path(__file__).parent))
import windsim  # noqa: E402

DT = 0.01
N = 36000            # 360 s; the first 60 s (filter start-up, trim transients) are not scored
SCORE = slice(6000, None)


def _rms(e):
    return float(np.sqrt(np.mean(np.asarray(e)[..., SCORE] ** 2, axis=-1).max()))


@pytest.fixture(scope="module")
def nrel_closed_loop():
    t, winds, xs, sensors = windsim.simulate_ntm("nrel5mw", (8.0, 16.0), N, DT, seeds=(11, 12), noise_seed=13)
    assert np.all(np.isfinite(xs))
    return t, winds, xs, sensors


def _run_bottasso(obs, sensors):
    def run(s):
        return jax.lax.scan(lambda st, m: W.bottasso_step(obs, st, m), W.bottasso_init(obs), s)[1]

    return jax.jit(jax.vmap(run))(jnp.asarray(sensors))


def test_bottasso_ekf_wind_rms_below_bound_at_8_and_16_mps(nrel_closed_loop):
    """Bound 0.5 m/s RMS (rotor-effective wind, 300 s scored) at 8 and 16 m/s in NTM class A turbulence.

    Measured here: 0.21 m/s at 8 m/s and 0.20 m/s at 16 m/s (simulator truth, rotor-effective wind). Most of the
    error is the lag of the τ = 0.2 s derivative filter on the torque balance; the bound leaves 2.4× margin for
    other seeds and sensor noise.
    """
    t, winds, xs, sensors = nrel_closed_loop
    p = t.params
    obs = W.bottasso_wind_ekf(p.cp_model, p.radius, p.rho, p.J_t + p.J_g, DT, use_pitch=True, q_wind=0.5,
                              tau=0.2)
    out = _run_bottasso(obs, sensors)
    err = np.asarray(out.wind_eff) - winds
    rms = np.sqrt(np.mean(err[:, SCORE] ** 2, axis=1))
    assert rms[0] < 0.5 and rms[1] < 0.5
    assert abs(float(np.mean(err[0, SCORE]))) < 0.1 and abs(float(np.mean(err[1, SCORE]))) < 0.1
    # the 10 s moving-average mean wind tracks the 10 s moving average of the truth (same window ⇒ only the
    # estimation error, averaged: < 0.2 m/s RMS)
    k = int(10.0 / DT)
    kernel = np.ones(k) / k
    truth_mean = np.stack([np.convolve(w, kernel)[: w.size] for w in winds])
    mean_err = np.asarray(out.wind_mean)[:, k + 6000:] - truth_mean[:, k + 6000:]
    assert np.sqrt(np.mean(mean_err**2)) < 0.2
    # the 16 m/s case really runs pitched (region 3) and the 8 m/s case mostly at fine pitch
    assert np.mean(xs[1, SCORE, 3]) > 0.08 and np.mean(xs[0, SCORE, 3]) < 0.02


def test_bottasso_without_pitch_good_in_region_2_only(nrel_closed_loop):
    t, winds, xs, sensors = nrel_closed_loop
    p = t.params
    obs = W.bottasso_from_turbine(t, DT, use_pitch=False, q_wind=0.5)
    assert float(obs.pitch_fixed) == p.pitch_fine and float(obs.inertia) == p.J_t + p.J_g
    err = np.asarray(_run_bottasso(obs, sensors).wind_eff) - winds
    rms = np.sqrt(np.mean(err[:, SCORE] ** 2, axis=1))
    # 8 m/s: measured 0.21 m/s (stays at fine pitch); 16 m/s: ignoring the pitch reads the pitched rotor's low
    # torque as a low wind — measured 5.2 m/s off
    assert rms[0] < 0.5
    assert rms[1] > 2.0


def test_novak_4state_kf_wind_rms_below_bound():
    """Novak's LQG wind estimator (4-state KF, wind as first-order state) on the two-mass plant, region 2,
    8 m/s NTM: bound 0.5 m/s RMS; measured 0.22 m/s (nwp400) and 0.27 m/s (nrel5mw), mostly from the
    linearisation (σ1 = 1.86 m/s is not a small deviation)."""
    V = 8.0
    for name, seed in (("nwp400", 21), ("nrel5mw", 21)):
        w = windsim.wind_series(V, N, DT, seed)
        t, xs, us, y = windsim.simulate_two_mass(name, w, DT, seed + 1)
        x_op = windsim.initial_state(t, V)[:3]
        obs = W.novak_wind_kf(t.plant("two_mass"), x_op, [t.k_opt * x_op[1] ** 2], V, DT, T_w=windsim.L_KAIMAL / V,
                              sigma_w=windsim.ntm_sigma(V), r_meas=1e-6)
        assert obs.kf.n_states == 4

        def run(yy, uu, obs=obs):
            up = jnp.concatenate([uu[:1], uu[:-1]])
            return jax.lax.scan(lambda s, m: W.novak_step(obs, s, m), W.novak_init(obs), (yy[:, None], up))[1]

        out = jax.jit(run)(jnp.asarray(y), jnp.asarray(us))
        assert _rms(np.asarray(out.wind_eff) - w) < 0.5
        assert _rms(np.asarray(out.x[:, 1]) - xs[:, 1]) < 2e-3     # generator speed [rad/s]


def test_wind_observer_bad_input():
    t = windsim.turbine("nrel5mw")
    p = t.params
    with pytest.raises(DesignError, match="inertia: expected a positive finite value, found -1"):
        W.bottasso_wind_ekf(p.cp_model, p.radius, p.rho, -1.0, DT)
    with pytest.raises(DesignError, match="r_torque: expected a positive variance"):
        W.bottasso_wind_ekf(p.cp_model, p.radius, p.rho, 1e7, DT, r_torque=0.0)
    x_op = windsim.initial_state(t, 8.0)[:3]
    with pytest.raises(DesignError, match="T_w, sigma_w: expected positive"):
        W.novak_wind_kf(t.plant("two_mass"), x_op, [1e6], 8.0, DT, T_w=0.0, sigma_w=1.0, r_meas=1e-6)
    with pytest.raises(windcontrol.ConfigError, match="output name"):
        W.novak_wind_kf(t.plant("two_mass"), x_op, [1e6], 8.0, DT, T_w=5.0, sigma_w=1.0, r_meas=1e-6,
                        outputs=("rpm",))


def test_bottasso_step_by_step_equals_scan(nrel_closed_loop):
    t, winds, xs, sensors = nrel_closed_loop
    p = t.params
    obs = W.bottasso_wind_ekf(p.cp_model, p.radius, p.rho, p.J_t + p.J_g, DT, mean_window=0.5)
    step = jax.jit(W.bottasso_step)
    s = W.bottasso_init(obs)
    outs = []
    for k in range(120):
        s, o = step(obs, s, jnp.asarray(sensors[0, k]), k * DT)
        outs.append(float(o.wind_mean))
    ref = jax.lax.scan(lambda st, m: W.bottasso_step(obs, st, m), W.bottasso_init(obs),
                       jnp.asarray(sensors[0, :120]))[1]
    assert_allclose(outs, ref.wind_mean, rtol=1e-12)
    # after the 50-sample window is full the mean is exactly the average of the last 50 estimates
    assert_allclose(ref.wind_mean[-1], np.mean(np.asarray(ref.wind_eff)[-50:]), rtol=1e-12)
