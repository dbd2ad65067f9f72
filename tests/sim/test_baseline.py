"""Closed loop with the baseline controller (SPEC §4.1) on the full 8-state plants."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from windcontrol.control.baseline import BaselineSettings, baseline_controller, torque_law
from windcontrol.errors import ConfigError
from windcontrol.models import wind as W
from windcontrol.sim import ActuatorLimits, simulate

T, DT, DEC = 60.0, 0.01, 10


def _run(plant, ctrl, act, wind, x0=None, u0=None):
    return simulate(plant, ctrl, wind, duration=T, dt_plant=DT, x0=x0, u0=u0, actuators=act, decimation=DEC)


def test_design_schedule(nrel5mw, nrel_ctrl):
    p, s = nrel_ctrl.params, nrel_ctrl.schedule
    assert 11.0 < nrel_ctrl.wind_rated_model < 12.0  # NREL report: 11.4 m/s
    assert np.all(np.diff(s["pitch"]) > 0) and np.all(s["b"] < 0)
    # pole placement on the design linearisation: s² − (a + b kp) s − b ki = s² + 2ζωn s + ωn²
    assert_allclose(-(s["a_design"] + s["b_design"] * s["kp"]), 2 * 0.7 * 0.6, rtol=1e-12)
    assert_allclose(-s["b_design"] * s["ki"], 0.36, rtol=1e-12)
    # the design is the rotor's own linearisation from the gain-cap pitch (4°) up; below it, the one at 4°, so the
    # gains stay finite where ∂QA/∂β → 0 at fine pitch (uncapped K_p there was 14 s; see tests/control/test_baseline_*)
    floor = nrel_ctrl.settings.gain_pitch_floor
    up = s["pitch"] >= floor
    assert 0 < np.sum(~up) < 10
    assert_allclose(s["a_design"][up], s["a"][up], rtol=0) and assert_allclose(s["b_design"][up], s["b"][up], rtol=0)
    assert_allclose(s["b_design"][~up], np.interp(floor, s["pitch"], s["b"]), rtol=1e-12)
    assert np.all(np.abs(s["b"][~up]) < np.abs(s["b_design"][~up]))
    # torque law: K ω² in region 2, constant power above the minimum pitch, continuous across regions
    w2 = 0.5 * (float(p.omega_15) + float(p.omega_25))
    assert_allclose(float(torque_law(p, w2, 0.0)), nrel5mw.k_opt * w2**2, rtol=1e-12)
    assert_allclose(float(torque_law(p, 1.2, 0.2)), float(p.power_mech) / 1.2, rtol=1e-12)
    ws = np.linspace(0.5, 1.4, 2001)
    q = np.array([float(torque_law(p, w, 0.0)) for w in ws])
    assert np.max(np.abs(np.diff(q))) < 0.01 * nrel5mw.rated_torque
    with pytest.raises(ConfigError, match=r"baseline.omega_n: expected a positive finite number, found -1"):
        BaselineSettings(omega_n=-1)


def test_steady_8_settles_at_optimal_tsr(nrel5mw, nrel_plant, nrel_ctrl, nrel_act):
    x0, u0 = nrel_ctrl.initial_plant_state(nrel_plant, 8.0)
    x0 = x0.copy()
    x0[:2] *= 0.95  # start 5 % slow
    res = _run(nrel_plant, nrel_ctrl, nrel_act, 8.0, x0, u0)
    tail = res["tsr"][-100:]
    assert_allclose(tail, nrel5mw.tsr_opt, rtol=2e-3)
    assert np.max(res["pitch"]) == 0.0


def test_steady_18_holds_rated_speed_and_power(nrel5mw, nrel_plant, nrel_ctrl, nrel_act):
    x0, u0 = nrel_ctrl.initial_plant_state(nrel_plant, 18.0)
    x0 = x0.copy()
    x0[:2] *= 1.03
    res = _run(nrel_plant, nrel_ctrl, nrel_act, 18.0, x0, u0)
    op = nrel5mw.operation
    tail = slice(-200, None)
    assert_allclose(res["omega_r"][tail], op.rated_rotor_speed, rtol=0.01)
    assert_allclose(res["power"][tail], op.rated_power, rtol=0.01)
    assert math.radians(12) < res["pitch"][-1] < math.radians(17)


def test_eog_at_rated_wind_stays_under_120_percent(nrel5mw, nrel_plant, nrel_ctrl, nrel_act):
    v = nrel5mw.operation.wind_rated
    gust = W.eog(v, "B", "I", 2 * nrel5mw.radius, nrel5mw.hub_height, 10.0, T, DT)
    res = _run(nrel_plant, nrel_ctrl, nrel_act, gust)
    assert res["wind"].max() > v + 3.0  # the gust is there (+3.7 m/s)
    ratio = res["omega_r"].max() / nrel5mw.operation.rated_rotor_speed
    assert 1.0 < ratio < 1.2
    assert res["pitch"].max() > math.radians(5)


@pytest.mark.parametrize("name", ["nrel5mw", "nwp400"])
def test_runs_across_3_to_25(name, nrel5mw, nrel_plant, nrel_ctrl, nrel_act):
    """Both turbines, turbulent (NTM class B) winds from 3 to 25 m/s: finite, speeds bounded, power <= ~rated.
    Peak speed ≤ 125 % of rated (was a loose 160 % before the near-rated fix; measured worst now 118.6 %,
    nrel5mw at 25 m/s; the same bound as the 25 m/s hub-wind test in tests/control/test_baseline_near_rated.py);
    above-rated mean speed within 3 % (measured ≤ 0.3 %; was 10 %)."""
    from windcontrol.models.turbine import load_turbine

    if name == "nrel5mw":
        t, plant, ctrl, act = nrel5mw, nrel_plant, nrel_ctrl, nrel_act
    else:
        t = load_turbine(name)
        plant, ctrl, act = t.plant("full"), baseline_controller(t, dt=0.01), ActuatorLimits.for_turbine(t)
    w_r = t.operation.rated_rotor_speed
    for i, v in enumerate((3.0, 8.0, 12.0, 18.0, 25.0)):
        wind = W.kaimal(v, T, DT, 10 + i, hub_height=t.hub_height)
        res = _run(plant, ctrl, act, wind)
        s = res.summary()
        assert all(np.all(np.isfinite(x)) for x in res.signals.values())
        assert 0.0 < s["rotor_speed_mean"] < 1.1 * w_r and s["rotor_speed_max"] < 1.25 * w_r
        assert 0.0 < s["power_mean"] < 1.05 * t.operation.rated_power
        if v >= 18.0:
            assert s["pitch_mean"] > math.radians(5)
            assert abs(s["rotor_speed_mean"] / w_r - 1) < 0.03
