"""Drive-train damper: discretisation against the continuous band-pass, the wrapper controller, manual tuning."""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from windcontrol.control.damper import (
    DampedController,
    DamperDesign,
    bandpass_coefficients,
    bandpass_tf,
    continuous_closed_loop,
    discrete_response,
    manual_tuning,
    mode_damping,
)
from windcontrol.errors import ConfigError, DesignError
from windcontrol.linear import linearize

G, Z, W0, DT = 1.2e7, 0.5, 13.97, 0.01


def test_discrete_response_is_the_prewarped_continuous_one():
    p = bandpass_coefficients(G, Z, W0, DT)
    hc = bandpass_tf(G, Z, W0)
    w = np.linspace(0.1, 0.95 * math.pi / DT, 400)
    hd = discrete_response(p, w, DT)
    c = W0 / math.tan(W0 * DT / 2)
    # exact frequency mapping of the prewarped bilinear transform
    assert_allclose(hd, hc(1j * c * np.tan(w * DT / 2)), rtol=1e-10)
    # python-control's own Tustin with prewarping gives the same coefficients
    ref = control.sample_system(hc, DT, method="tustin", prewarp_frequency=W0)
    num, den = np.ravel(ref.num[0][0]), np.ravel(ref.den[0][0])
    assert_allclose(np.asarray(p.b), num / den[0], rtol=1e-10, atol=1e-6)
    assert_allclose(np.asarray(p.a), den[1:] / den[0], rtol=1e-10)
    # at the centre: gain G, phase 0 exactly; below it the warping error is under 1 % (ω dt ≤ 0.14)
    h0 = discrete_response(p, np.array([W0]), DT)[0]
    assert_allclose(h0, G, rtol=1e-12)
    lo = np.linspace(0.2, W0, 50)
    assert_allclose(discrete_response(p, lo, DT), hc(1j * lo), rtol=1e-2)
    # scipy freqz agrees with our evaluation; zero DC gain
    _, hz = scipy.signal.freqz(np.asarray(p.b), np.r_[1.0, np.asarray(p.a)], worN=w * DT)
    assert_allclose(hz, hd, rtol=1e-12)
    assert abs(float(np.sum(p.b))) < 1e-9 * G


def test_bad_damper_input():
    with pytest.raises(ConfigError, match=r"omega: expected a centre frequency below the Nyquist"):
        bandpass_coefficients(G, Z, 400.0, DT)
    with pytest.raises(ConfigError, match=r"gain: expected a finite non-negative"):
        DamperDesign(-1.0, Z, W0)
    with pytest.raises(ConfigError, match=r"zeta: expected a positive"):
        DamperDesign(G, 0.0, W0)


@dataclass(frozen=True, eq=False)
class _Zero:
    """Inner controller commanding zero torque and pitch."""

    dt: float = DT
    measurement_names: tuple[str, ...] = ("omega_g", "pitch")
    command_names: tuple[str, ...] = ("torque_gen_cmd", "pitch_cmd")
    params: float = 0.0

    def init(self, params):
        return jnp.zeros(())

    def step(self, params, state, measurement, t):
        return state, jnp.zeros(2)


def test_wrapper_filters_speed_and_adds_the_excitation():
    rng = np.random.default_rng(3)
    w = 1.2 + np.cumsum(rng.normal(0, 1e-3, 300))
    ex = rng.normal(0, 1e4, 100)
    ctrl = DampedController.wrap(_Zero(), DamperDesign(G, Z, W0), ex)
    st = ctrl.init(ctrl.params)
    out = []
    for k, wk in enumerate(w):
        st, cmd = ctrl.step(ctrl.params, st, jnp.array([wk, 0.0]), jnp.float64(k * DT))
        out.append(np.asarray(cmd))
    out = np.array(out)
    p = ctrl.params.damper
    b, a = np.asarray(p.b), np.r_[1.0, np.asarray(p.a)]
    ref = scipy.signal.lfilter(b, a, w, zi=scipy.signal.lfilter_zi(b, a) * w[0])[0]
    exk = np.r_[ex, np.full(w.size - ex.size, ex[-1])]
    assert_allclose(out[:, 0], ref + exk, rtol=1e-9, atol=1e-6)
    assert np.all(out[:, 1] == 0.0)

    @dataclass(frozen=True, eq=False)
    class _NoSpeed(_Zero):
        measurement_names: tuple[str, ...] = ("omega_r", "pitch")

    with pytest.raises(ConfigError, match=r"expected 'omega_g' among them"):
        DampedController.wrap(_NoSpeed())
    with pytest.raises(ConfigError, match=r"excitation: expected a non-empty finite"):
        ctrl.make_params(excitation=np.array([np.nan]))


@pytest.fixture(scope="module")
def point(nrel5mw):
    from windcontrol.control.baseline import baseline_controller

    c = baseline_controller(nrel5mw, dt=DT)
    plant = nrel5mw.plant("full")
    x0, u0 = c.initial_plant_state(plant, 16.0)
    return plant, c, x0, u0


def test_manual_tuning_reaches_target_damping(point):
    plant, _, x0, u0 = point
    m = manual_tuning(plant, x0, u0, [16.0], DT, zeta_target=0.15)
    # NREL 5-MW drive train: ω = √(K_s (1/J_t + 1/J_g)) ≈ 13.97 rad/s, 5 % structural damping
    assert_allclose(m.omega_res, 13.967, rtol=1e-3)
    assert 0.045 < m.zeta_open < 0.055
    assert_allclose(m.zeta_closed, 0.15, atol=1e-6)
    # the continuous closed loop (continuous plant + continuous band-pass) agrees within 0.01 (discretisation)
    ss = linearize(plant, x0, u0, [16.0])
    zc = mode_damping(continuous_closed_loop(ss, m.design), m.band)
    assert abs(zc - 0.15) < 0.01
    with pytest.raises(DesignError, match=r"expected the target damping ratio 0.15 to be reachable"):
        manual_tuning(plant, x0, u0, [16.0], DT, zeta_target=0.15, gain_max=1e5)


def test_damper_lowers_the_shaft_torque_resonance_peak(point, nrel5mw):
    from windcontrol.models import wind as W
    from windcontrol.sim import ActuatorLimits, simulate_batch

    plant, c, x0, u0 = point
    m = manual_tuning(plant, x0, u0, [16.0], DT, zeta_target=0.15)
    dc = DampedController.wrap(c, limit=0.1 * nrel5mw.rated_torque)
    winds = list(W.kaimal_batch(16.0, 300.0, DT, [5, 6], hub_height=nrel5mw.hub_height).values)
    res = simulate_batch(plant, dc, winds, duration=300.0, dt_plant=DT, x0=x0, u0=u0,
                         actuators=ActuatorLimits.for_turbine(nrel5mw), log=["torque_shaft"],
                         controller_params=[dc.make_params(None), dc.make_params(m.design)],
                         common_random_numbers=True)
    q = res["torque_shaft"][:, 2000:]
    f, P = scipy.signal.welch(q, fs=1 / DT, nperseg=2048, axis=1)
    band = (2 * np.pi * f > 0.8 * m.omega_res) & (2 * np.pi * f < 1.2 * m.omega_res)
    peak = P[:, band].max(axis=1).reshape(2, 2)  # (damper off/on, seed)
    # ζ 0.05 → 0.15 lowers a resonant PSD peak by about (0.15/0.05)² = 9; require at least 3 on every seed
    assert np.all(peak[1] < peak[0] / 3.0), peak
