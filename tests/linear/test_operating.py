"""Trim across winds and linearisation (SPEC §4.1, §4.3), checked against an independent calculation from the cp
table's interpolant (finite differences, scipy root finding)."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.optimize
from numpy.testing import assert_allclose

from windcontrol.control.pitch import pole_placement_pi
from windcontrol.errors import ConfigError, DesignError
from windcontrol.linear import linearize
from windcontrol.linear.operating import operating_schedule

WINDS = np.array([3.0, 5.0, 8.0, 10.0, 11.0, 12.0, 14.0, 18.0, 22.0, 25.0])


@pytest.fixture(scope="module")
def sched(nrel5mw):
    return operating_schedule(nrel5mw, WINDS)


def _qa(t, w, v, b):
    """Aerodynamic torque from the table's interpolant, as plain floats (independent of the trim code)."""
    lam = max(w * t.radius / v, t.cp_model.tsr_min)
    return 0.5 * t.rho * math.pi * t.radius**3 * float(t.cp_model.cp(lam, b)) / lam * v**2


def test_region2_gain_and_rated_torque(nrel5mw, sched):
    lam = np.linspace(3.0, 12.0, 9001)
    cps = np.array([float(nrel5mw.cp_model.cp(x, 0.0)) for x in lam[::10]])
    i = int(np.argmax(cps)) * 10
    res = scipy.optimize.minimize_scalar(lambda x: -float(nrel5mw.cp_model.cp(x, 0.0)),
                                         bounds=(lam[i] - 0.05, lam[i] + 0.05), method="bounded",
                                         options={"xatol": 1e-9})
    # the optimum is flat: cp to 1e-10, λ to ~1e-4 (√ of the cp tolerance)
    assert_allclose(sched.cp_max, -res.fun, rtol=1e-9)
    assert_allclose(sched.tsr_opt, res.x, atol=1e-4)
    assert 0.46 < sched.cp_max < 0.48 and 7.4 < sched.tsr_opt < 7.8  # ROSCO: cp_max 0.4817 at λ 7.5 on its grid
    K = 0.5 * 1.225 * math.pi * 63.0**5 * sched.cp_max / sched.tsr_opt**3
    assert_allclose(sched.k_opt, K, rtol=1e-12)
    assert_allclose(sched.k_opt_hss, K / 97.0**3, rtol=1e-12)
    q_r = 5e6 / (0.944 * 12.1 * 2 * math.pi / 60)
    assert_allclose(sched.rated_torque, q_r, rtol=1e-12)
    assert_allclose(sched.rated_torque_hss, q_r / 97.0, rtol=1e-12)
    assert 11.0 < sched.wind_rated < 12.0


def test_pitch_schedule_and_trim(nrel5mw, sched):
    assert sched.region == ("1.5", "1.5", "2", "2", "2.5", "3", "3", "3", "3", "3")
    assert np.max(sched.residual) < 1e-6
    w_r = nrel5mw.operation.rated_rotor_speed
    for i in np.flatnonzero(sched.above_rated()):
        v = sched.wind[i]
        beta = scipy.optimize.brentq(lambda b, v=v: _qa(nrel5mw, w_r, v, b) - sched.rated_torque, 0.0, 0.7,
                                     xtol=1e-14)
        assert_allclose(sched.pitch[i], beta, atol=1e-9)
    assert np.all(np.diff(sched.pitch[sched.above_rated()]) > 0)
    assert_allclose(sched.power[sched.above_rated()], 5e6, rtol=1e-9)
    i2 = sched.region.index("2")
    assert_allclose(sched.tsr[i2], sched.tsr_opt, rtol=1e-12)
    # the stacked Jacobians are those of linearize()
    ss = linearize(nrel5mw.plant("full"), sched.x[6], sched.u[6], [sched.wind[6]])
    assert_allclose(sched.A[6], ss.A, rtol=1e-12, atol=1e-12)
    assert_allclose(sched.linear(6).B, ss.B, rtol=1e-12, atol=1e-12)


def test_pole_placement_gains_vs_finite_differences(nrel5mw, sched):
    g = pole_placement_pi(sched, omega_n=0.6, zeta=0.7)
    w_r, J = nrel5mw.operation.rated_rotor_speed, nrel5mw.params.J_t + nrel5mw.params.J_g
    p_mech = 5e6 / 0.944
    for v, beta, kp, ki in zip(g.wind, g.pitch, g.kp, g.ki, strict=True):
        hw, hb = 1e-5, 1e-6
        dw = (_qa(nrel5mw, w_r + hw, v, beta) - _qa(nrel5mw, w_r - hw, v, beta)) / (2 * hw)
        db = (_qa(nrel5mw, w_r, v, beta + hb) - _qa(nrel5mw, w_r, v, beta - hb)) / (2 * hb)
        a, b = (dw + p_mech / w_r**2) / J, db / J
        # central differences of a C¹ cubic interpolant: truncation ~h², rounding ~1e-16/h → rtol 1e-5
        assert_allclose(kp, -(2 * 0.7 * 0.6 + a) / b, rtol=1e-5)
        assert_allclose(ki, -0.36 / b, rtol=1e-5)
    assert np.all(g.kp > 0) and np.all(np.diff(g.kp) < 0)  # gains fall as the pitch sensitivity grows


def test_bad_inputs(nrel5mw):
    with pytest.raises(ConfigError, match=r"found 2 m/s \(below cut-in\)"):
        operating_schedule(nrel5mw, [2.0, 8.0])
    with pytest.raises(ConfigError, match=r"found 26 m/s \(above cut-out\)"):
        operating_schedule(nrel5mw, [8.0, 26.0])
    with pytest.raises(ConfigError, match=r"strictly increasing wind speeds \[m/s\], found 8 m/s after 10 m/s"):
        operating_schedule(nrel5mw, [10.0, 8.0])
    op = nrel5mw.spec.operation.model_copy(update={"rated_power": 40e6})
    big = dataclasses.replace(nrel5mw, spec=nrel5mw.spec.model_copy(update={"operation": op}))
    with pytest.raises(DesignError, match=r"trim at 25 m/s \(cut-out\): rated torque .* cannot be reached"):
        operating_schedule(big, [8.0, 20.0])
