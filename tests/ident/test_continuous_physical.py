"""d2c/c2d round trip, mode table, and Novak's indirect physical parameters."""

from __future__ import annotations

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from windcontrol.errors import DataError, IdentificationError
from windcontrol.ident import ARMAX, TwoMassParameters, to_continuous, two_mass_from_tf, two_mass_tf
from windcontrol.linear import StateSpace, c2d

TRUE = dict(JT=1.4e5, JG=6.1e4, Ks=1.2e7, Bs=6.0e4, gamma=-7.1e4)  # Novak's identified NWP400 (SPEC §1.5)


def test_d2c_c2d_round_trip(novak_open_data):
    est = ARMAX(na=3, nb=3, nc=2).fit(novak_open_data)
    dss = est.to_ss()
    cm = to_continuous(est, "zoh")
    back = c2d(cm.ss, dss.dt, "zoh")
    w = np.linspace(0.1, 60, 50)
    assert_allclose(back.freqresp(w), dss.freqresp(w), rtol=1e-9)
    assert_allclose(np.sort_complex(back.poles()), np.sort_complex(dss.poles()), rtol=1e-10)


def test_mode_table_zoh_and_matched_agree_on_poles(novak_open_data, helpers):
    est = ARMAX(na=3, nb=3, nc=2).fit(novak_open_data)
    z = to_continuous(est, "zoh")
    m = to_continuous(est, "matched")
    assert_allclose(np.sort_complex(z.modes.poles), np.sort_complex(m.modes.poles), rtol=1e-9)
    # matched: gain matched at low frequency (3e-4 rad/s); at 1e-3 rad/s it agrees with the discrete model
    # to 1e-4 (the matched zeros shift the response by ≈ 0.1 % only from ≈ 0.05 rad/s up)
    g_d = est.to_ss().freqresp([1e-3])[0, 0, 0]
    assert abs(m.ss.freqresp([1e-3])[0, 0, 0] / g_d - 1) < 1e-4
    rec = z.as_dict()
    assert {"poles_continuous", "modes", "zeros_continuous"} <= set(rec)
    wn0, z0 = helpers.novak_true_mode()
    osc = [r for r in rec["modes"] if r["zeta"] < 0.5]
    assert abs(osc[0]["wn_rad_s"] / wn0 - 1) < 0.005
    # Novak's continuous model (eq. 16) has its anti-resonance at ≈ 9.2 rad/s: zeros of the ZOH model
    # lie near there (|z| 8.8–9.3 rad/s)
    assert 8.5 < np.abs(z.zeros).min() < 9.5


def test_to_continuous_errors():
    with pytest.raises(DataError, match="expected a discrete model"):
        to_continuous(StateSpace(np.eye(1), np.eye(1), np.eye(1), np.zeros((1, 1))))
    with pytest.raises(DataError, match="method"):
        to_continuous(StateSpace(0.5 * np.eye(1), np.eye(1), np.eye(1), np.zeros((1, 1)), 0.1), "foh")
    with pytest.raises(DataError, match="to_ss"):
        to_continuous(object())


def test_two_mass_from_tf_exact():
    num, den = two_mass_tf(**TRUE)
    p = two_mass_from_tf(num, den)
    # fixed-point refinement restores the γBs term: exact up to rounding (1e-6 asked by the issue)
    for k, v in TRUE.items():
        assert getattr(p, k) == pytest.approx(v, rel=1e-6), k
    # independent check of two_mass_tf against the state-space of SPEC §1.4 through python-control
    JT, JG, Ks, Bs, g = TRUE.values()
    A = [[(g - Bs) / JT, Bs / JT, -Ks / JT], [Bs / JG, -Bs / JG, Ks / JG], [1, -1, 0]]
    tf = control.ss2tf(control.ss(A, [[0], [1 / JG], [0]], [[0, 1, 0]], 0))  # input −QE
    assert_allclose(np.squeeze(tf.num[0][0])[-3:], num, rtol=1e-7)  # ss2tf rounding ≈ 7e-9
    assert_allclose(np.squeeze(tf.den[0][0]), den, rtol=1e-9)


def test_two_mass_novak_approximation_and_scaling():
    num, den = two_mass_tf(**TRUE)
    approx = two_mass_from_tf(num, den, refine=False)
    # Novak's one-shot method neglects γBs/(JT JG) in a1: error of order γBs/(Ks (JT+JG)) ≈ 0.2 %
    assert approx.Ks == pytest.approx(TRUE["Ks"], rel=5e-3)
    assert approx.Ks != pytest.approx(TRUE["Ks"], rel=1e-6)
    # unknown torque scale factor 2.5 in the record: rescaling to the a-priori inertia sum restores it
    scaled = two_mass_from_tf(num * 2.5, den, inertia_sum=TRUE["JT"] + TRUE["JG"])
    for k, v in TRUE.items():
        assert getattr(scaled, k) == pytest.approx(v, rel=1e-6), k
    assert scaled.scale == pytest.approx(2.5, rel=1e-9)
    assert isinstance(scaled, TwoMassParameters)
    assert scaled.resonance == pytest.approx(np.sqrt(1.2e7 * 2.01e5 / (1.4e5 * 6.1e4)), rel=1e-9)


def test_two_mass_novak_eq16():
    # Novak's identified continuous model (eq. 16) in normalised units gives JT/JG ≈ 2.3 (eq. 20: 1.4e5/6.1e4)
    p = two_mass_from_tf([5.39, 5.46, 464], [1, 1.91, 281, 98.9], inertia_sum=1.4e5 + 6.1e4)
    assert p.JT / p.JG == pytest.approx(1.4e5 / 6.1e4, rel=0.05)
    assert p.gamma < 0 and p.Bs > 0


def test_two_mass_errors():
    with pytest.raises(DataError, match="third-order"):
        two_mass_from_tf([1, 2, 3], [1, 2, 3])
    with pytest.raises(DataError, match="finite"):
        two_mass_from_tf([1, np.nan, 3], [1, 2, 3, 4])
    with pytest.raises(IdentificationError, match="b2 > 0"):
        two_mass_from_tf([-1, 2, 3], [1, 2, 3, 4])
    with pytest.raises(IdentificationError, match="must be positive"):
        two_mass_from_tf([1, 1, 300], [1, 2, 3, 4])
    num, den = two_mass_tf(**TRUE)
    with pytest.raises(DataError, match="inertia_sum"):
        two_mass_from_tf(num, den, inertia_sum=-1.0)
