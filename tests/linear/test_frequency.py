"""Frequency analysis wrappers: Bode data, margins, sensitivities (checked against analytic values)."""

from __future__ import annotations

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from windcontrol.errors import DesignError
from windcontrol.linear import StateSpace, bode_data, c2d, loop_sensitivities, margins


def integrator_lag() -> StateSpace:
    """L(s) = 1 / (s (s + 1))."""
    return StateSpace([[0.0, 1.0], [0.0, -1.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]])


def test_bode_data_matches_analytic_first_order():
    sys = StateSpace([[-2.0]], [[2.0]], [[1.0]], [[0.0]])  # 2/(s+2)
    w = np.logspace(-2, 2, 50)
    bd = bode_data(sys, w)
    G = 2.0 / (1j * w + 2.0)
    assert_allclose(bd.response[0, 0], G, rtol=1e-12)
    assert_allclose(bd.magnitude[0, 0], np.abs(G), rtol=1e-12)
    assert_allclose(bd.phase[0, 0], np.angle(G), atol=1e-12)
    assert_allclose(bd.magnitude_db()[0, 0], 20 * np.log10(np.abs(G)), rtol=1e-12)
    assert_allclose(bd.response[0, 0], sys.freqresp(w)[:, 0, 0], rtol=1e-12)
    auto = bode_data(control.tf([1], [1, 1]), n_points=77)  # python-control objects work too
    assert auto.omega.size == 77
    with pytest.raises(DesignError, match="omega: expected a 1-D array"):
        bode_data(sys, -w)
    with pytest.raises(DesignError, match="sys: expected a windcontrol StateSpace"):
        bode_data("not a system")


def test_margins_analytic_integrator_lag():
    m = margins(integrator_lag())
    wc = np.sqrt((np.sqrt(5.0) - 1.0) / 2.0)  # |L(jω)| = 1
    assert_allclose(m.w_phase_margin, wc, rtol=1e-6)
    assert_allclose(m.phase_margin, np.pi / 2 - np.arctan(wc), rtol=1e-6)
    assert np.isinf(m.gain_margin)
    # three-lag loop K/(s+1)³: phase crossover at √3 rad/s, gain margin 8/K
    K = 2.0
    m3 = margins(control.tf([K], [1, 3, 3, 1]))
    assert_allclose(m3.w_gain_margin, np.sqrt(3.0), rtol=1e-6)
    assert_allclose(m3.gain_margin, 8.0 / K, rtol=1e-6)
    assert_allclose(m3.gain_margin_db, 20 * np.log10(4.0), rtol=1e-6)
    with pytest.raises(DesignError, match="loop: expected a SISO loop gain"):
        margins(StateSpace(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))))


def test_sensitivities_sum_to_identity_and_match_definitions():
    P = StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.0]])  # 1/(s+1)
    C = StateSpace([[0.0]], [[1.0]], [[2.0]], [[3.0]])  # PI: 3 + 2/s
    w = np.logspace(-2, 2, 40)
    ls = loop_sensitivities(P, C)
    Lw = (3 + 2 / (1j * w)) / (1j * w + 1)
    S = bode_data(ls.S, w).response[0, 0]
    T = bode_data(ls.T, w).response[0, 0]
    assert_allclose(bode_data(ls.L, w).response[0, 0], Lw, rtol=1e-10)
    assert_allclose(S, 1 / (1 + Lw), rtol=1e-10)
    assert_allclose(S + T, 1.0, atol=1e-10)
    assert ls.peak_sensitivity() > 0.99  # S -> 1 at high frequency
    l3 = loop_sensitivities(control.tf([2.0], [1, 3, 3, 1]), control.tf([1.0], [1.0]))
    assert l3.peak_sensitivity() > 1.2
    assert_allclose(l3.peak_sensitivity(), 1 / margins(l3.L).stability_margin, rtol=1e-3)
    # MIMO at the input, discrete
    Pd = c2d(StateSpace(-np.eye(2), np.eye(2), np.array([[1.0, 0.5], [0.0, 1.0]]), np.zeros((2, 2))), 0.1)
    Kd = StateSpace(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), 0.5 * np.eye(2), 0.1)
    li = loop_sensitivities(Pd, Kd, at="input")
    wd = w[w < np.pi / 0.1]  # below the Nyquist frequency
    Si = bode_data(li.S, wd).response
    Ti = bode_data(li.T, wd).response
    assert_allclose(Si + Ti, np.broadcast_to(np.eye(2)[:, :, None], Si.shape), atol=1e-10)
    with pytest.raises(DesignError, match="at: expected 'output' or 'input'"):
        loop_sensitivities(P, C, at="middle")
    with pytest.raises(DesignError, match="controller: expected 1 outputs and 1 inputs"):
        loop_sensitivities(P, Kd)
