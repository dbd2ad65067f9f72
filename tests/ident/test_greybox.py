"""Grey-box estimation of the two-mass drive train (SPEC §1.4) from closed-loop data."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from windcontrol.errors import ConfigError, DataError, IdentificationError
from windcontrol.ident import GreyBox, NotFittedError, compare

FREE = ("J_t", "J_g", "K_s", "B_s", "gamma")


def _guess(helpers):
    # SPEC §1.5 a-priori values (JT 1.8e5, JG 2.3e4, Ks 1.5e7) and rough guesses for Bs and γ
    return dataclasses.replace(helpers.TwoMassParams(), J_t=1.8e5, J_g=2.3e4, K_s=1.5e7, B_s=3e4, gamma=-3e4)


@pytest.fixture(scope="module")
def fitted(helpers):
    data = helpers.two_mass_closed_loop(7)
    gb = GreyBox(plant=helpers.two_mass_plant(_guess(helpers)), free=FREE, input="torque_gen",
                 output="omega_g", n_starts=3, start_spread=0.3, seed=4)
    return gb.fit(data), data


def test_recovers_inertias_and_stiffness(fitted, helpers):
    gb, data = fitted
    truth = helpers.TwoMassParams()
    for k in ("J_t", "J_g", "K_s"):
        # issue: within 5 %; relative std here ≈ 0.5–2 %
        assert abs(gb.estimates_[k] / getattr(truth, k) - 1) < 0.05, k
        assert gb.std_[k] > 0
    assert gb.params_.J_t == pytest.approx(gb.estimates_["J_t"])
    assert gb.params_.c_w == truth.c_w  # fixed parameters untouched
    assert gb.cov_.shape == (5, 5)
    # one-step prediction is far better than simulation in closed loop with process noise
    assert compare(gb, data, k=1) > compare(gb, data, k=3) > compare(gb, data, k=None)
    # the k=1 predictor reproduces the fitted prediction errors (JAX scan vs transfer-function filtering)
    np.testing.assert_allclose(data.y[:, 0] - gb.predict(data, k=1), gb.residuals_, atol=1e-9)


def test_multi_start_report(fitted):
    gb, _ = fitted
    assert len(gb.starts_) == 3
    assert all({"initial", "estimate", "cost", "iterations", "converged"} <= set(s) for s in gb.starts_)
    assert gb.starts_[1]["initial"] != gb.starts_[0]["initial"]
    conv = [s for s in gb.starts_ if s["converged"]]
    assert conv
    # all converged starts reach the same minimum: sensitivity to the initial guess is negligible
    assert max(gb.sensitivity_.values()) < 1e-3
    assert gb.cost_ == pytest.approx(min(s["cost"] for s in conv))


def test_standard_deviations_cover_truth(helpers):
    truth = helpers.TwoMassParams()
    gb = GreyBox(plant=helpers.two_mass_plant(_guess(helpers)), free=FREE, input="torque_gen",
                 output="omega_g")
    z = []
    for seed in range(100, 116):
        gb.fit(helpers.two_mass_closed_loop(seed))
        z.append([(gb.estimates_[k] - getattr(truth, k)) / gb.std_[k] for k in ("J_t", "J_g", "K_s")])
    z = np.abs(np.array(z))
    # nominal: 95 % of |z| < 1.96 and 68 % < 1; with 48 (correlated) values, accept ≥ 80 % and 45–90 %
    # (a covariance off by a factor 2 in std fails one of the two)
    assert np.mean(z < 1.96) >= 0.80, z
    assert 0.45 <= np.mean(z < 1.0) <= 0.90, z


def test_output_error_variant_and_ss(helpers):
    data = helpers.two_mass_closed_loop(3)
    gb = GreyBox(plant=helpers.two_mass_plant(), free=("J_t", "J_g", "K_s"), input="torque_gen",
                 output="omega_g", noise_model="none")
    with pytest.warns(UserWarning, match="biased on closed-loop data"):
        gb.fit(data)
    assert np.all(gb.K_ == 0)
    ss = gb.to_ss()
    assert ss.dt == pytest.approx(0.05) and ss.n_states == 3
    assert gb.simulate(data).shape == (data.n_samples,)


def test_errors(helpers):
    plant = helpers.two_mass_plant()
    data = helpers.two_mass_closed_loop(0, n=400)
    with pytest.raises(NotFittedError):
        GreyBox(plant=plant, free=("J_t",), input="torque_gen", output="omega_g").to_ss()
    with pytest.raises(DataError, match="'J_x' is not a field"):
        GreyBox(plant=plant, free=("J_x",), input="torque_gen", output="omega_g").fit(data)
    with pytest.raises(DataError, match="at least one parameter"):
        GreyBox(plant=plant, free=(), input="torque_gen", output="omega_g").fit(data)
    with pytest.raises(ConfigError, match="input name"):
        GreyBox(plant=plant, free=("J_t",), input="pitch", output="omega_g").fit(data)
    with pytest.raises(DataError, match="noise_model"):
        GreyBox(plant=plant, free=("J_t",), input="torque_gen", output="omega_g", noise_model="arma").fit(data)
    zero = helpers.two_mass_plant(dataclasses.replace(helpers.TwoMassParams(), B_s=0.0))
    with pytest.raises(DataError, match="non-zero"):
        GreyBox(plant=zero, free=("B_s",), input="torque_gen", output="omega_g").fit(data)
    with pytest.raises(IdentificationError, match=r"no start converged \(1 starts; last: 1 iterations"):
        GreyBox(plant=plant, free=("J_t", "K_s"), input="torque_gen", output="omega_g", max_iter=1,
                tol=1e-30).fit(data)
