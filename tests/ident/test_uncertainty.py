"""Uncertainty of identified physical parameters: intervals, correlations, flags and the delta method
through Novak's indirect two-mass mapping, checked by a seeded Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from windcontrol.ident import BJ, IdData, prbs, to_continuous, two_mass_from_tf, two_mass_tf
from windcontrol.ident.uncertainty import (
    c2d_tf3,
    indirect_uncertainty,
    summarize,
    two_mass_from_tf_jax,
)

TRUTH = (1.4e5, 6.1e4, 1.2e7, 6.0e4, -7.1e4)  # SPEC §1.5 identified values, γ of Novak's eq. 20
DT = 0.05


def test_summarize_intervals_correlation_and_flags():
    cov = np.array([[1.0, 0.99 * 2.0, 0.0], [0.99 * 2.0, 4.0, 0.0], [0.0, 0.0, 400.0]])
    u = summarize(("a", "b", "c"), [10.0, 20.0, 30.0], cov)
    np.testing.assert_allclose(u.std, [1.0, 2.0, 20.0])
    np.testing.assert_allclose(u.lower, [10 - 1.96, 20 - 3.92, 30 - 39.2], atol=1e-3)  # z(0.975) = 1.95996
    assert u.corr[0, 1] == pytest.approx(0.99)
    assert "corr" in u.flags["a"] and "corr" in u.flags["b"]  # |ρ| = 0.99 > 0.95
    assert "relative std" in u.flags["c"]  # 20/30 = 0.67 > 0.25
    rows = u.records({"a": 10.5, "b": 30.0})
    assert rows[0]["truth_inside_ci95"] and not rows[1]["truth_inside_ci95"]
    assert rows[1]["z"] == pytest.approx(-5.0)


def test_jax_mapping_equals_numpy_on_novak_published_tf():
    # Novak's published continuous model (5.39 s² + 5.46 s + 464)/(s³ + 1.91 s² + 281 s + 98.9)
    num, den = [5.39, 5.46, 464.0], [1.0, 1.91, 281.0, 98.9]
    ref = two_mass_from_tf(num, den, inertia_sum=1.8e5 + 2.3e4)
    out = np.asarray(two_mass_from_tf_jax(np.r_[num, den[1:]], 1.8e5 + 2.3e4))
    # same algorithm, fixed 60 fixed-point steps against a 1e-14 stop: identical to 1e-9
    np.testing.assert_allclose(out, [ref.JT, ref.JG, ref.Ks, ref.Bs, ref.gamma], rtol=1e-9)


def test_c2d_matches_scipy():
    num, den = two_mass_tf(*TRUTH)
    bd, ad, _ = scipy.signal.cont2discrete((num, den), DT, method="zoh")
    bd = np.squeeze(bd) / ad[0]
    out = np.asarray(c2d_tf3(np.r_[num, den[1:]], DT))
    np.testing.assert_allclose(out[3:], ad[1:] / ad[0], atol=1e-12)  # denominators: exact to rounding
    np.testing.assert_allclose(out[:3], bd[1:], rtol=1e-9, atol=1e-15)


def _record(u, seed, noise):
    num, den = two_mass_tf(*TRUTH)
    bd, ad, _ = scipy.signal.cont2discrete((num, den), DT, method="zoh")
    y = scipy.signal.lfilter(np.squeeze(bd), ad, u)
    y = y + noise * np.random.default_rng(seed).standard_normal(u.size)
    return IdData(y=y, u=u, dt=DT, input_names=("minus_torque_gen",), output_names=("omega_g",))


def _indirect(data):
    bj = BJ(nb=3, nc=0, nd=0, nf=3, nk=1).fit(data)
    import control

    tf = control.ss2tf(to_continuous(bj, "zoh").ss.to_control())
    num = np.atleast_1d(np.squeeze(tf.num[0][0]))
    den = np.atleast_1d(np.squeeze(tf.den[0][0]))
    num, den = num / den[0], den / den[0]
    return indirect_uncertainty(bj, np.r_[num[-3:], den[1:]], DT)


def test_delta_method_std_matches_monte_carlo():
    """24 seeded noise realisations on one PRBS input: the spread of the indirect physical estimates
    against the delta-method std each fit reports."""
    u = prbs(2000, n_bits=10, clock_period=2, amplitude=2e4, seed=5)
    ests, stds = [], []
    for seed in range(24):
        unc = _indirect(_record(u, 100 + seed, noise=2e-3))
        ests.append(unc.estimate)
        stds.append(unc.std)
    ests, stds = np.array(ests), np.array(stds)
    mc = ests.std(axis=0, ddof=1)
    ratio = np.median(stds, axis=0) / mc
    # a sample std from 24 draws has relative sampling error ≈ 1/√46 ≈ 15 %; 0.6–1.6 is about 3σ either
    # way and fails for a covariance off by a factor 2 (or a missing Jacobian factor)
    assert np.all((ratio > 0.6) & (ratio < 1.6)), ratio
    # and the estimator is unbiased to well within its spread (mean of 24 within 3 std/√24 + 1 %)
    assert np.all(np.abs(ests.mean(axis=0) - TRUTH) < 3 * mc / np.sqrt(24) + 0.01 * np.abs(TRUTH))
