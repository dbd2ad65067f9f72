"""Baseline controller near and above rated: the gain cap at fine pitch, the peak-shaving table, the I&I wind-speed
estimator, and the over-speed peak at 25 m/s class-B NTM turbulence (NREL 5-MW), against the uncapped controller
of the first session (which peaked at 140–150 % of rated)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from numpy.testing import assert_allclose

from windcontrol.control.baseline import BaselineSettings, baseline_controller
from windcontrol.errors import ConfigError
from windcontrol.models import aero
from windcontrol.models import wind as W
from windcontrol.sim import ActuatorLimits, simulate, simulate_batch

# the controller as it was before the fix: no gain cap, no peak shaving, no non-linear gain
OLD = BaselineSettings(gain_pitch_floor=0.0, ps_percent=1.0, nl_gain_speed=math.inf)


@pytest.fixture(scope="module")
def ctrl(nrel5mw):
    return baseline_controller(nrel5mw, dt=0.01)


@pytest.fixture(scope="module")
def old_ctrl(nrel5mw):
    return baseline_controller(nrel5mw, dt=0.01, settings=OLD)


def _dqa(t, w, beta, v, which, h=1e-6):
    """Central finite difference of the aerodynamic torque (independent of the design's jacfwd)."""
    def q(x):
        args = {"w": w, "beta": beta, "v": v}
        args[which] = x
        return float(aero.torque_aero(t.params.cp_model, args["w"], args["v"], args["beta"], t.radius, t.params.rho))
    x0 = {"w": w, "beta": beta, "v": v}[which]
    return (q(x0 + h) - q(x0 - h)) / (2 * h)


def test_settings_validation():
    with pytest.raises(ConfigError, match=r"baseline.ps_percent: expected a positive finite number, found 0"):
        BaselineSettings(ps_percent=0)
    with pytest.raises(ConfigError, match=r"baseline.gain_pitch_floor: expected a non-negative finite pitch"):
        BaselineSettings(gain_pitch_floor=-0.1)
    with pytest.raises(ConfigError, match=r"baseline.nl_gain_speed: expected a relative speed > 1 \(inf: off\)"):
        BaselineSettings(nl_gain_speed=1.0)


def test_gain_cap_at_fine_pitch(nrel5mw, ctrl, old_ctrl):
    """Uncapped, K_p at the rated point is ≈ 14 s because ∂Q_A/∂β ≈ 0 at the cp optimum (checked here by finite
    differences, not the design's jacfwd); capped, no gain exceeds the pole-placement gain at the 4° floor."""
    J = nrel5mw.params.J_t + nrel5mw.params.J_g
    w_r = nrel5mw.operation.rated_rotor_speed
    so, s = old_ctrl.schedule, ctrl.schedule
    v0, b0 = float(so["wind"][0]), float(so["pitch"][0])
    a_fd = (_dqa(nrel5mw, w_r, b0, v0, "w") + float(old_ctrl.params.power_mech) / w_r**2) / J
    b_fd = _dqa(nrel5mw, w_r, b0, v0, "beta") / J
    kp_fd = -(2 * 0.7 * 0.6 + a_fd) / b_fd
    assert_allclose(so["kp"][0], kp_fd, rtol=1e-4)   # FD step 1e-6 on a C¹ table: ~1e-6 relative
    assert kp_fd > 10.0                              # the defect: 14 s at fine pitch
    floor = ctrl.settings.gain_pitch_floor
    a_f, b_f = np.interp(floor, so["pitch"], so["a"]), np.interp(floor, so["pitch"], so["b"])
    kp_floor = float(-(0.84 + a_f) / b_f)            # pole placement on the linearisation at the floor
    assert np.max(s["kp"]) <= kp_floor * (1 + 1e-12) and np.max(s["kp"]) < 3.0
    up = s["pitch"] >= floor
    assert_allclose(s["kp"][up], so["kp"][up], rtol=1e-12)                      # unchanged above the floor
    # the tabulated gains the loop interpolates are bounded the same way
    assert float(jnp.max(ctrl.params.kp)) <= kp_floor * (1 + 1e-12)


def test_peak_shaving_table(nrel5mw, ctrl):
    """The minimum pitch is where the steady thrust at the unshaved operating speed equals ps_percent × the peak
    unshaved thrust: solved here again by brentq on aero.thrust; fine pitch where no shaving is needed."""
    s, t = ctrl.schedule, nrel5mw
    cp, R, rho = t.params.cp_model, t.radius, t.params.rho
    th = jax.jit(lambda w, v, b: aero.thrust(cp, w, v, b, R, rho))
    ops = [ctrl.operating_point(float(v), peak_shaving=False) for v in s["ps_wind"]]
    thrust = np.array([float(th(w, v, b)) for (w, b, _), v in zip(ops, s["ps_wind"], strict=True)])
    assert_allclose(s["ps_thrust"], thrust, rtol=1e-9)
    limit = 0.95 * thrust.max()
    assert_allclose(float(s["ps_thrust_limit"]), limit, rtol=1e-12)
    active = 0
    for (w, _, _), v, ps in zip(ops, s["ps_wind"], s["ps_pitch"], strict=True):
        f = lambda b, w=w, v=v: float(th(w, v, b)) - limit  # noqa: E731
        if f(0.0) <= 0:
            assert ps == 0.0
        else:
            active += 1
            assert_allclose(ps, scipy.optimize.brentq(f, 0.0, math.radians(45), xtol=1e-12), atol=1e-9)
    assert 30 < active < len(s["ps_wind"])                      # shaves from near rated to cut-out
    assert s["ps_pitch"][np.argmin(np.abs(s["ps_wind"] - 8.0))] == 0.0   # region 2 untouched
    off = baseline_controller(t, dt=0.01, settings=BaselineSettings(ps_percent=1.0))
    assert np.all(off.schedule["ps_pitch"] == 0.0)
    # the steady operating point honours the floor: just below the model's rated wind the pitch sits on it
    w_b, b_b, _ = ctrl.operating_point(11.2)
    assert_allclose(b_b, np.interp(11.2, s["ps_wind"], s["ps_pitch"]), rtol=1e-12)
    assert b_b > math.radians(0.2) and w_b < t.operation.rated_rotor_speed
    assert ctrl.operating_point(11.2, peak_shaving=False)[1] == 0.0


def _replay(c, res):
    """Run the controller again on the logged measurements (one per plant step = controller step), returning the
    commands and the wind estimate v̂ = v_I + γ ω_f."""
    m = jnp.stack([jnp.asarray(res["omega_g_meas"]), jnp.asarray(res["pitch_meas"])], axis=1)

    def f(st, mk):
        st, u = c.step(c.params, st, mk, 0.0)
        return st, (u, st.wind_i + c.params.wse_gamma * st.omega_f)

    _, (u, v_hat) = jax.lax.scan(f, c.init(c.params), m)
    return np.asarray(u), np.asarray(v_hat)


def test_wind_estimator(nrel5mw, ctrl):
    """Steady 8 m/s: the estimate starts (from the optimal tip-speed ratio) and stays at the true wind; steady
    18 m/s: it starts low (never high, so the minimum pitch never starts too high) and is within 1e-4 relative
    after 20 s (in steady state Q_E = Q_A). A 14 → 17 m/s step: within 0.3 m/s after 5 s (design rate 1 rad/s at
    the fastest point, ~0.8 rad/s here) and 0.02 m/s after 40 s."""
    plant, act = nrel5mw.plant("full"), ActuatorLimits.for_turbine(nrel5mw)
    for wind in (8.0, 18.0, W.step(14.0, 17.0, 20.0, 60.0, 0.01)):
        res = simulate(plant, ctrl, wind, duration=60.0, dt_plant=0.01, actuators=act, decimation=1)
        u, v_hat = _replay(ctrl, res)
        # the replay is the controller the simulator ran (same commands to rounding)
        assert_allclose(u[:, 0], res["torque_gen_cmd"], rtol=1e-12, atol=1e-6)
        assert_allclose(u[:, 1], res["pitch_cmd"], rtol=1e-12, atol=1e-12)
        err = v_hat - res["wind"]
        if isinstance(wind, float) and wind < 10.0:
            assert np.max(np.abs(err)) < 1e-6 * wind
        elif isinstance(wind, float):
            assert np.all(err <= 1e-9) and np.max(np.abs(err[res.time >= 20.0])) < 1e-4 * wind
        else:
            k = int(np.argmax(res.time >= 25.0))
            assert np.max(np.abs(err[k:])) < 0.3 and abs(err[-1]) < 0.02


@pytest.fixture(scope="module")
def ntm25(nrel5mw, ctrl, old_ctrl):
    """25 m/s class-B NTM (Kaimal), seeds 1–6 × 200 s, for the new and the old controller, hub-point wind and the
    rotor-effective wind (first-order spatial filter): one batch of 24 runs, one compilation."""
    seeds, T = [1, 2, 3, 4, 5, 6], 200.0
    hub = W.kaimal_batch(25.0, T, 0.01, seeds, hub_height=nrel5mw.hub_height, turbulence_class="B")
    eff = W.rotor_effective(hub, nrel5mw.radius, mean=25.0)
    winds = [*hub.values, *eff.values] * 2
    params = [ctrl.params] * 12 + [old_ctrl.params] * 12
    res = simulate_batch(nrel5mw.plant("full"), ctrl, winds, duration=T, dt_plant=0.01, controller_params=params,
                         actuators=ActuatorLimits.for_turbine(nrel5mw), log=["omega_r", "power"], decimation=10)
    w_r = nrel5mw.operation.rated_rotor_speed
    keep = res.time >= 30.0
    om = np.asarray(res["omega_r"]) / w_r
    p = np.asarray(res["power"]) / nrel5mw.operation.rated_power
    out = {}
    for i, key in enumerate(["new_hub", "new_eff", "old_hub", "old_eff"]):
        sl = slice(6 * i, 6 * i + 6)
        out[key] = {"max": om[sl].max(axis=1), "mean": om[sl][:, keep].mean(), "power": p[sl][:, keep].mean()}
    return out


def test_overspeed_at_25_ms_ntm_hub_wind(ntm25):
    """Hub-point wind (no rotor averaging: 6 m/s rises within 1 s reach the rotor unfiltered, the harshest input):
    the old controller's pitch fell to fine pitch in lulls and its over-gained loop limit-cycled, peaking at
    142–146 % of rated on 3 of 6 seeds. Now every seed stays ≤ 125 % (measured 117.5–122.9 %; the worst, seed 4,
    is a 25.6 → 31.6 m/s rise within 1 s at 21° pitch, beyond what a 0.6 rad/s PI can hold to 120 %)."""
    new, old = ntm25["new_hub"], ntm25["old_hub"]
    assert np.sum(old["max"] > 1.35) >= 2          # the defect is there in this scenario
    assert np.all(new["max"] <= 1.25)
    assert np.all(new["max"] <= old["max"] + 0.01)  # not worse on any seed
    assert abs(new["mean"] - 1.0) < 0.01           # mean speed regulated (measured 1.002)
    assert new["power"] > 0.97                     # mean power: −1 % against the old controller (peak-shaving cost)


def test_overspeed_at_25_ms_ntm_rotor_effective(ntm25):
    """Rotor-effective wind (what a 126 m rotor feels): peak ≤ 120 % of rated — the issue-#3 bound for an EOG at
    rated wind, and the usual over-speed margin of pitch-regulated turbines (measured max 110.6 %; the old
    controller 111.3 %), mean speed and power regulated within 0.5 % and 1 %."""
    new = ntm25["new_eff"]
    assert np.all(new["max"] <= 1.20)
    assert np.all(new["max"] <= ntm25["old_eff"]["max"] + 0.005)
    assert abs(new["mean"] - 1.0) < 0.005
    assert abs(new["power"] - 1.0) < 0.01
