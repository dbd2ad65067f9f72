"""N4SID / MOESP on Novak's ARMAX data and on a two-output system."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from windcontrol.errors import DataError
from windcontrol.ident import N4SID, IdData, NotFittedError, prbs, select_order
from windcontrol.linear import modes


@pytest.mark.parametrize("weighting", ["n4sid", "moesp"])
@pytest.mark.parametrize("loop", ["open", "closed"])
def test_resonance_recovered(weighting, loop, novak_open_data, novak_closed_data, helpers):
    data = novak_open_data if loop == "open" else novak_closed_data
    est = N4SID(max_order=8, weighting=weighting).fit(data)
    assert est.order_ == 3  # order picked from the singular-value gap (σ3/σ4 ≈ 180 here)
    m = modes(est.to_ss()).oscillatory()
    wn0, z0 = helpers.novak_true_mode()
    # Issue's acceptance as for ARMAX: ωn within 0.5 %, ζ within 10 % (measured: 0.03 % / 0.5 %). In closed
    # loop the SNR is high enough (noise std 0.05 vs output std 0.64) for the subspace bias to stay small.
    assert abs(m.wn[0] / wn0 - 1) < 0.005
    assert abs(m.zeta[0] / z0 - 1) < 0.10


def test_kalman_gain_and_noise_variance(novak_open_data, helpers):
    est = N4SID(order=3).fit(novak_open_data)
    # innovation variance ≈ e variance 0.05² (one-step predictor nearly optimal); 5 % covers the estimate
    assert_allclose(est.noise_variance_, 0.05**2, rtol=0.05)
    assert np.max(np.abs(np.linalg.eigvals(est.A_ - est.K_ @ est.C_))) < 1
    # the predictor's zeros equal C(z): eig(A − K C) ≈ roots of Novak's C = 1 − 1.46 q⁻¹ + 0.78 q⁻² plus
    # one near the cancelled pole
    ev = np.sort_complex(np.linalg.eigvals(est.A_ - est.K_ @ est.C_))
    cz = np.roots(helpers.C)
    for r in cz:
        assert np.min(np.abs(ev - r)) < 0.03
    y = novak_open_data.y[:, 0]
    e1 = y - est.predict(novak_open_data, k=1)[:, 0]
    e5 = y - est.predict(novak_open_data, k=5)[:, 0]
    assert np.std(e1[50:]) < np.std(e5[50:])
    assert_allclose(np.std(e1[50:]), 0.05, rtol=0.05)


def test_mimo_two_outputs():
    rng = np.random.default_rng(11)
    n = 4000
    A = np.array([[0.9, 0.2], [-0.2, 0.9]])
    B = np.array([[1.0], [0.5]])
    C = np.array([[1.0, 0.0], [0.3, 1.0]])
    u = prbs(n, n_bits=9, seed=2)
    x = np.zeros(2)
    y = np.empty((n, 2))
    for t in range(n):
        y[t] = C @ x
        x = A @ x + B[:, 0] * u[t]
    y += 0.01 * rng.standard_normal(y.shape)
    est = N4SID(max_order=4).fit(IdData(y=y, u=u, dt=0.1))
    assert est.order_ == 2
    assert_allclose(np.sort_complex(np.linalg.eigvals(est.A_)), np.sort_complex(np.linalg.eigvals(A)),
                    atol=2e-3)  # noise 1 % of the output: pole error ≈ 1e-4 measured
    # input-output behaviour: Markov parameters C A^k B agree (similarity-invariant)
    for k in range(4):
        assert_allclose(est.C_ @ np.linalg.matrix_power(est.A_, k) @ est.B_,
                        C @ np.linalg.matrix_power(A, k) @ B, atol=5e-3)
    assert est.simulate(u).shape == (n, 2)


def test_select_order_gap():
    assert select_order(np.array([10.0, 9.0, 8.0, 0.01, 0.009]), 4) == 3
    assert select_order(np.array([5.0, 1e-3, 9e-4]), 2) == 1


def test_simulate_matches_scipy_dlsim(novak_open_data):
    est = N4SID(order=3).fit(novak_open_data)
    u = novak_open_data.u[:500, 0]
    _, ref, _ = scipy.signal.dlsim((est.A_, est.B_, est.C_, est.D_, 0.05), u)
    assert_allclose(est.simulate(u)[:, 0], ref[:, 0], rtol=1e-10, atol=1e-12)


def test_errors(novak_open_data):
    with pytest.raises(NotFittedError):
        N4SID().predict(novak_open_data)
    with pytest.raises(DataError, match="weighting: expected 'n4sid' or 'moesp'"):
        N4SID(weighting="cva").fit(novak_open_data)
    with pytest.raises(DataError, match="order: expected an integer in"):
        N4SID(order=0).fit(novak_open_data)
    with pytest.raises(DataError, match="order: expected an integer in"):
        N4SID(order=50, horizon=10).fit(novak_open_data)
    with pytest.raises(DataError, match="samples for horizon"):
        N4SID().fit(novak_open_data[:60])
    const = IdData(y=np.random.default_rng(0).standard_normal(2000), u=np.zeros(2000), dt=0.05)
    with pytest.raises(DataError, match="no excitation"):
        N4SID(order=2).fit(const)
