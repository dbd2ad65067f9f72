"""Spectral estimates: cross-checks against scipy.signal and exact responses, and the closed-loop case."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from windcontrol.errors import DataError
from windcontrol.ident import (
    ClosedLoopBiasWarning,
    IdData,
    blackman_tukey,
    coherence,
    etfe,
    indirect_tf,
    multisine,
    welch_tf,
)

DT = 0.05


def _true(helpers, omega):
    return scipy.signal.freqz(helpers.B, helpers.A, worN=omega * DT)[1]


def test_etfe_exact_on_periodic_noise_free_data(helpers):
    # one period of a multisine in steady state: the ETFE is exact at the excited lines
    n = 1024
    u1 = multisine(n, DT, f_min=0.05, f_max=5.0, seed=1)
    u = np.tile(u1, 4)
    y = scipy.signal.lfilter(helpers.B, helpers.A, u)
    d = IdData(y=y[-n:], u=u[-n:], dt=DT)  # last period: transient decayed (slowest pole 0.984^3072 ≈ 1e-21)
    est = etfe(d)
    X = np.abs(np.fft.rfft(u1))[1:]
    lines = X > 1e-6 * X.max()
    assert_allclose(est.response[lines], _true(helpers, est.omega[lines]), rtol=1e-8)


def test_welch_matches_scipy_and_truth(novak_open_data, helpers):
    est = welch_tf(novak_open_data, nperseg=512)
    u, y = novak_open_data.u[:, 0], novak_open_data.y[:, 0]
    f, Puy = scipy.signal.csd(u, y, fs=1 / DT, nperseg=512)
    _, Puu = scipy.signal.welch(u, fs=1 / DT, nperseg=512)
    assert_allclose(est.omega, 2 * np.pi * f[1:], rtol=1e-14)
    assert_allclose(est.response, (Puy / Puu)[1:], rtol=1e-12)
    _, coh = scipy.signal.coherence(u, y, fs=1 / DT, nperseg=512)
    assert_allclose(est.coherence, coh[1:], rtol=1e-8)
    band = (est.omega > 2) & (est.omega < 30)
    # open loop, coherence > 0.9 in the band: median relative error a few per cent (measured 2 %)
    assert np.median(np.abs(est.response[band] / _true(helpers, est.omega[band]) - 1)) < 0.06
    w, c = coherence(novak_open_data, nperseg=512)
    assert_allclose(c[1:], coh[1:], rtol=1e-10)


def test_blackman_tukey_against_direct_sums(novak_open_data, helpers):
    d = novak_open_data[:2000]
    est = blackman_tukey(d, lag_window=60, n_freq=64)
    u, y = d.u[:, 0] - d.u.mean(), d.y[:, 0] - d.y.mean()
    n, M = u.size, 60
    lags = np.arange(-M, M + 1)
    r_uy = np.array([np.sum(u[max(0, -k):n - max(0, k)] * y[max(0, k):n - max(0, -k)]) / n for k in lags])
    r_uu = np.array([np.sum(u[max(0, -k):n - max(0, k)] * u[max(0, k):n - max(0, -k)]) / n for k in lags])
    w = 0.5 * (1 + np.cos(np.pi * lags / M))
    E = np.exp(-1j * np.outer(est.omega * DT, lags))
    assert_allclose(est.response, (E @ (w * r_uy)) / (E @ (w * r_uu)).real, rtol=1e-9)
    low = (est.omega > 1) & (est.omega < 8)  # smooth part of G: lag window M=60 resolves it (≈20 % error)
    assert np.median(np.abs(est.response[low] / _true(helpers, est.omega[low]) - 1)) < 0.2


def test_indirect_beats_direct_in_closed_loop(helpers):
    # closed loop with strong noise (std 0.5) and a stiff PI loop: the direct estimate is pulled towards
    # −1/controller near the resonance, the indirect one is not.
    d = helpers.novak_closed(1, n=12000, noise_std=0.5, kp=1.0)
    with pytest.warns(ClosedLoopBiasWarning, match="direct spectral estimate is biased"):
        direct = welch_tf(d, nperseg=256)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ClosedLoopBiasWarning)
        ind = indirect_tf(d, nperseg=256)
    band = (direct.omega > 14) & (direct.omega < 19.5)  # around ωn = 16.79 rad/s
    G = _true(helpers, direct.omega[band])
    err_direct = np.median(np.abs(direct.response[band] / G - 1))
    err_ind = np.median(np.abs(ind.response[band] / G - 1))
    peak_direct = np.abs(direct.response[band]).max() / np.abs(G).max()
    peak_ind = np.abs(ind.response[band]).max() / np.abs(G).max()
    # measured (seed 1): direct median error 0.90, resonance peak 0.34 of the true one;
    # indirect 0.19 and 1.04
    assert err_direct > 0.6 and peak_direct < 0.5
    assert err_ind < 0.35 and 0.8 < peak_ind < 1.3
    assert err_ind < err_direct / 2


def test_errors(novak_open_data, novak_closed_data):
    with pytest.raises(DataError, match="external excitation column"):
        indirect_tf(novak_open_data)
    with pytest.raises(DataError, match="nperseg: expected an integer"):
        welch_tf(novak_open_data, nperseg=4)
    with pytest.raises(DataError, match="lag_window"):
        blackman_tukey(novak_open_data, lag_window=1)
    mimo = IdData(y=np.zeros((100, 2)), u=np.arange(100.0), dt=0.1)
    with pytest.raises(DataError, match="expects 1 input and 1 output"):
        etfe(mimo)
    with pytest.raises(DataError, match="no excitation"):
        etfe(IdData(y=np.arange(100.0), u=np.ones(100), dt=0.1))
    with pytest.warns(ClosedLoopBiasWarning):
        etfe(novak_closed_data)
    with pytest.warns(ClosedLoopBiasWarning):
        blackman_tukey(novak_closed_data)
