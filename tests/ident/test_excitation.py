"""PRBS, chirp and multisine: period, spectrum and crest factor."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from windcontrol.errors import DataError
from windcontrol.ident import chirp, crest_factor, multisine, prbs


@pytest.mark.parametrize("n_bits", [3, 5, 7, 9, 10, 11])
def test_prbs_is_maximum_length(n_bits):
    period = 2**n_bits - 1
    x = prbs(2 * period, n_bits=n_bits, amplitude=2.0, seed=5)
    assert set(np.unique(x)) == {-2.0, 2.0}
    assert_allclose(x[:period], x[period:])
    assert np.sum(x[:period] > 0) == 2 ** (n_bits - 1)  # m-sequence balance property
    # two-valued periodic autocorrelation: a² at lag 0, −a²/period elsewhere (white spectrum)
    X = np.fft.fft(x[:period])
    r = np.fft.ifft(np.abs(X) ** 2).real / period
    assert_allclose(r[0], 4.0)
    assert_allclose(r[1:], -4.0 / period, atol=1e-9)
    # no shorter period
    for d in range(1, period):
        if period % d == 0 and d < period:
            assert not np.allclose(x[:period], np.roll(x[:period], d))


def test_prbs_clock_period_and_seed():
    x = prbs(100, n_bits=6, clock_period=4, seed=2)
    assert np.all(x.reshape(25, 4) == x[::4][:, None])
    assert not np.array_equal(prbs(63, n_bits=6, seed=1), prbs(63, n_bits=6, seed=9))
    assert np.array_equal(prbs(63, n_bits=6, seed=1), prbs(63, n_bits=6, seed=1))
    with pytest.raises(DataError, match="n_bits"):
        prbs(10, n_bits=40)
    with pytest.raises(DataError, match="clock_period"):
        prbs(10, clock_period=0)


@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_matches_scipy(method):
    dt, n = 0.001, 20000
    x = chirp(n, dt, f0=1.0, f1=10.0, method=method, amplitude=0.5)
    t = dt * np.arange(n)
    # scipy.signal.chirp is cos(phase + phi[deg]); ours is a sine: phi = −90°
    ref = 0.5 * scipy.signal.chirp(t, f0=1.0, t1=t[-1], f1=10.0, method=method, phi=-90)
    assert_allclose(x, ref, atol=1e-9)
    with pytest.raises(DataError, match="Nyquist"):
        chirp(100, 0.01, f0=1.0, f1=80.0)
    with pytest.raises(DataError, match="method"):
        chirp(100, 0.01, f0=1.0, f1=2.0, method="quadratic")


def test_multisine_spectrum_and_crest_factor():
    n, dt = 2048, 0.05
    x = multisine(n, dt, f_min=0.1, f_max=5.0, rms=0.3, seed=2)
    assert np.sqrt(np.mean(x**2)) == pytest.approx(0.3, rel=1e-12)
    X = np.abs(np.fft.rfft(x))
    df = 1 / (n * dt)
    lines = np.arange(int(np.ceil(0.1 / df)), int(np.floor(5.0 / df)) + 1)
    others = np.setdiff1d(np.arange(X.size), lines)
    assert_allclose(X[lines], X[lines].mean(), rtol=1e-9)  # exactly flat on the excited lines
    assert np.max(X[others]) < 1e-9 * X[lines].mean()  # nothing elsewhere
    # crest factor: clipping iteration improves on Schroeder phases (≈1.7 for this band) to below 1.6
    cf = crest_factor(x)
    assert cf < 1.6
    assert crest_factor(multisine(n, dt, f_min=0.1, f_max=5.0, n_iter=0, seed=2)) > cf
    with pytest.raises(DataError, match="holds no line"):
        multisine(64, 0.05, f_min=100.0, f_max=200.0)
