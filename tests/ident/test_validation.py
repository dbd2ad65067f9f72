"""fit %, residual tests, AIC/FPE order selection."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
import scipy.stats
from numpy.testing import assert_allclose

from windcontrol.errors import DataError
from windcontrol.ident import (
    ARMAX,
    ARX,
    OE,
    IdData,
    aic,
    compare,
    fit_percent,
    fpe,
    prbs,
    residual_test,
    select_order_by,
)


def test_fit_percent_formula():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 2.5)) == pytest.approx(0.0)
    yh = y + np.array([0.1, -0.1, 0.2, 0.0])
    assert fit_percent(y, yh) == pytest.approx(100 * (1 - np.sqrt(0.06) / np.sqrt(5.0)))
    with pytest.raises(DataError, match="constant one"):
        fit_percent(np.ones(3), np.ones(3))
    with pytest.raises(DataError, match="equal lengths"):
        fit_percent(y, y[:2])


def test_compare_simulation_and_prediction(novak_open_data):
    est, val = novak_open_data.split(0.5)
    m = ARMAX(na=3, nb=3, nc=2).fit(est)
    sim, one = compare(m, val), compare(m, val, k=1)
    # noise-free response vs output with coloured noise: simulation fit ≈ 90 %, 1-step fit higher
    assert 80 < sim < one <= 100


def test_residual_tests_true_model_passes_arx_fails(novak_open_data):
    good = ARMAX(na=3, nb=3, nc=2).fit(novak_open_data)
    rt = residual_test(good.residuals_, novak_open_data.u[:, 0], max_lag=25, confidence=0.99)
    assert rt.white and rt.independent
    assert rt.bound == pytest.approx(scipy.stats.norm.ppf(0.995) / np.sqrt(novak_open_data.n_samples))
    assert rt.autocorr[0] == pytest.approx(1.0)
    # ARX cannot model the MA noise: residuals are coloured (whiteness test fails decisively)
    bad = ARX(na=3, nb=3).fit(novak_open_data)
    rb = residual_test(bad.residuals_, novak_open_data.u[-bad.residuals_.size:, 0])
    assert not rb.white and rb.whiteness_statistic > 5 * rb.whiteness_threshold
    # an OE model of too low order leaves input-correlated residuals
    low = OE(nb=1, nf=1).fit(novak_open_data)
    rl = residual_test(low.residuals_, novak_open_data.u[:, 0])
    assert not rl.independent


def test_residual_correlations_against_numpy():
    rng = np.random.default_rng(9)
    e, u = rng.standard_normal(500), rng.standard_normal(500)
    rt = residual_test(e, u, max_lag=5)
    ec = e - e.mean()
    uc = u - u.mean()
    ref = [np.sum(ec[: 500 - k] * ec[k:]) / (500 * ec.std() ** 2) for k in range(6)]
    assert_allclose(rt.autocorr, ref, rtol=1e-10)
    ref_x = [np.sum(uc[: 500 - k] * ec[k:]) / (500 * uc.std() * ec.std()) for k in range(6)]
    assert_allclose(rt.xcorr[5:], ref_x, rtol=1e-10)  # lag ≥ 0: input leads the residual
    with pytest.raises(DataError, match="max_lag"):
        residual_test(e, u, max_lag=400)
    with pytest.raises(DataError, match="confidence"):
        residual_test(e, u, confidence=1.5)


def test_aic_fpe_select_true_order():
    rng = np.random.default_rng(21)
    n = 4000
    u = prbs(n, n_bits=10, seed=4)
    a, b = [1.0, -1.5, 0.7], [0.0, 1.0, 0.5]
    y = scipy.signal.lfilter(b, a, u) + scipy.signal.lfilter([1.0], a, 0.3 * rng.standard_normal(n))
    data = IdData(y=y, u=u, dt=1.0)
    best, table = select_order_by(lambda k: ARX(na=k, nb=k), range(1, 6), data, "aic")
    # AIC is not consistent (P(choose 4 over 2) = P(χ²₄ > 8) ≈ 9 %, and this seed does so by 8e-6): check
    # the knee instead — a drop of > 3 nats/sample from order 1 to the true order 2, then flat (< 2e-3)
    assert best >= 2
    assert table[1] - table[2] > 3
    assert all(abs(table[k] - table[2]) < 2e-3 for k in (3, 4, 5)), table
    best_f, table_f = select_order_by(lambda k: ARX(na=k, nb=k), range(1, 6), data, "fpe")
    assert best_f >= 2 and table_f[1] > 10 * table_f[2]
    m = ARX(na=2, nb=2).fit(data)
    V, d, N = np.mean(m.residuals_**2), 4, m.residuals_.size
    assert aic(m) == pytest.approx(N * np.log(V) + 2 * d + N * (np.log(2 * np.pi) + 1))
    assert fpe(m) == pytest.approx(V * (1 + d / N) / (1 - d / N))
    with pytest.raises(DataError, match="criterion"):
        select_order_by(lambda k: ARX(na=k, nb=k), [1], data, "bic")
