"""Grey box with a coloured-disturbance model (issue 23): the nwp400 two-mass train in closed loop (PI +
PRBS) with a first-order wind torque at the rotor and tachometer noise, 20 seeded records."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from windcontrol.errors import ConfigError, DataError
from windcontrol.ident import GreyBox
from windcontrol.ident.disturbance import (
    TwoMassLinearParams,
    expm_fixed,
    sda_filter_dare,
    two_mass_linear_plant,
)

FREE = ("J_t", "J_g", "K_s", "B_s", "gamma")
N_SEEDS = 20
N = 8000  # 400 s at 50 ms (≈ 18 disturbance time constants); one compilation serves every seed
# a-priori-like initial guesses (SPEC §1.5 a-priori J_t, K_s; J_g, B_s, γ off by −25 %, −50 %, ×2)
GUESS = TwoMassLinearParams(J_t=1.8e5, J_g=4.6e4, K_s=1.5e7, B_s=3e4, gamma=-3e4)


def _resonance(p):
    return np.sqrt(p["K_s"] * (p["J_t"] + p["J_g"]) / (p["J_t"] * p["J_g"]))


def _fit(data, noise_model, **kw):
    return GreyBox(plant=two_mass_linear_plant(GUESS), free=FREE, input="torque_gen", output="omega_g",
                   noise_model=noise_model, **kw).fit(data)


@pytest.fixture(scope="module")
def fits(helpers):
    out = []
    for seed in range(N_SEEDS):
        data = helpers.coloured_closed_loop(seed, n=N)
        out.append((_fit(data, "disturbance", disturbances={"torque_wind": "first_order"}, burn_in=10.0), data))
    return out


def test_disturbance_model_recovers_the_physical_parameters(fits, helpers):
    truth = helpers.NWP400_TRUTH
    for gb, _ in fits:
        for k in ("J_t", "J_g", "K_s"):
            # issue 23: within 5 % on every seed (the reported relative std is ≈ 0.3 %)
            assert abs(gb.estimates_[k] / truth[k] - 1) < 0.05, (k, gb.estimates_)
        # the drive-train mode within 1 %
        assert abs(_resonance(gb.estimates_) / _resonance(truth) - 1) < 0.01
        assert gb.uncertainty_.names == FREE and gb.uncertainty_.corr.shape == (5, 5)
        # the tachometer noise std (5e-4 rad/s) is recovered from the innovation variance: ±5 %
        assert abs(gb.noise_["measurement"]["std"] / 5e-4 - 1) < 0.05


def test_reported_intervals_cover_the_truth(fits, helpers):
    truth = helpers.NWP400_TRUTH
    inside = np.array([[r["truth_inside_ci95"] for r in gb.uncertainty_.records(truth)] for gb, _ in fits])
    # nominal 95 %; with 20 seeds P(≤ 16 of 20 inside | 95 %) ≈ 1.6 %, so ≥ 85 % is the bar and a
    # std too small by a factor 2 (nominal 68 %) fails it
    assert np.all(inside.mean(axis=0) >= 0.85), dict(zip(FREE, inside.mean(axis=0), strict=True))
    # and the intervals are not uselessly wide: the relative std of J_t, J_g, K_s stay below 2 %
    for gb, _ in fits:
        assert all(gb.std_[k] / abs(gb.estimates_[k]) < 0.02 for k in ("J_t", "J_g", "K_s"))


def test_disturbance_time_constant_and_intensity(fits):
    # truth τ = 21.6 s, σ_d = 9 kN m; 400 s records see few correlation times, so only the interval claim
    gbs = [gb for gb, _ in fits]
    taus = np.array([gb.noise_["torque_wind"]["tau"] for gb in gbs])
    tau_std = np.array([gb.noise_["torque_wind"]["tau_std"] for gb in gbs])
    sig = np.array([gb.noise_["torque_wind"]["sigma"] for gb in gbs])
    sig_std = np.array([gb.noise_["torque_wind"]["sigma_std"] for gb in gbs])
    assert np.mean(np.abs(taus - 21.6) < 1.96 * tau_std) >= 0.8, (taus, tau_std)
    assert np.mean(np.abs(sig - 9e3) < 1.96 * sig_std) >= 0.8, (sig, sig_std)


def test_kalman_innovations_model_is_biased_on_the_same_data(fits, helpers):
    """The innovations model on the plant's own three states cannot represent a coloured disturbance at
    the rotor: the physical parameters absorb it (why the disturbance model exists)."""
    truth = helpers.NWP400_TRUTH
    for gb_d, data in fits[:1]:
        # the innovations model creeps along a flat valley: stop at a 1e-7 relative decrement (the bias found is
        # tens of std, far beyond what the remaining decrement could move)
        gb = _fit(data, "kalman", max_iter=200, tol=1e-7, burn_in=10.0)
        z = [abs(gb.estimates_[k] - truth[k]) / gb.std_[k] for k in ("J_t", "J_g", "K_s")]
        z_d = [abs(gb_d.estimates_[k] - truth[k]) / gb_d.std_[k] for k in ("J_t", "J_g", "K_s")]
        # at least one of J_t, J_g, K_s more than 3 reported std off, where the disturbance model is within 3
        assert max(z) > 3.0 and max(z_d) < 3.0, (z, z_d, gb.estimates_)


def test_bad_input(helpers):
    data = helpers.coloured_closed_loop(0, n=N)
    with pytest.raises(DataError, match=r"'wind' is not a disturbance input .*expected one of \['torque_wind'\]"):
        _fit(data, "disturbance", disturbances={"wind": "first_order"})
    with pytest.raises(DataError, match="expected a kind"):
        _fit(data, "disturbance", disturbances={"torque_wind": "arma"})
    with pytest.raises(DataError, match="at least one"):
        _fit(data, "disturbance")
    with pytest.raises(DataError, match="only used with noise_model='disturbance'"):
        _fit(data, "kalman", disturbances={"torque_wind": "first_order"})
    short = helpers.coloured_closed_loop(0, n=60)
    with pytest.raises(DataError, match=r"at least 10 samples per estimated parameter \(70 for 7"):
        _fit(short, "disturbance", disturbances={"torque_wind": "first_order"})
    # a torque in an unknown scale: all five parameters scale with it, only ratios are identifiable
    with pytest.raises(DataError, match=r"fixed only by the record's normalisation"):
        _fit(data, "disturbance", disturbances={"torque_wind": "first_order"}, input_scale_known=False)
    with pytest.raises(ConfigError, match="input name"):
        GreyBox(plant=two_mass_linear_plant(), free=("J_t",), input="pitch", output="omega_g",
                noise_model="disturbance", disturbances={"torque_wind": "random_walk"}).fit(data)


def test_riccati_and_exponential_against_scipy():
    rng = np.random.default_rng(3)
    A = 0.6 * rng.standard_normal((4, 4))
    C = rng.standard_normal((1, 4))
    Q = np.diag([0.0, 0.0, 0.0, 2.0])
    P = np.asarray(sda_filter_dare(jnp.asarray(A), jnp.asarray(C), jnp.asarray(Q), jnp.eye(1)))
    ref = scipy.linalg.solve_discrete_are(A.T, C.T, Q, np.eye(1))
    np.testing.assert_allclose(P, ref, rtol=1e-9, atol=1e-12)  # doubling converges to machine precision
    M = dataclasses.replace(GUESS)  # noqa: F841 (frozen dataclass stays untouched)
    X = 3.0 * rng.standard_normal((5, 5))
    # fixed Taylor + 12 squarings: 1e-11 relative for a norm-15 matrix (error grows with 2^12 eps)
    np.testing.assert_allclose(np.asarray(expm_fixed(jnp.asarray(X))), scipy.linalg.expm(X), rtol=1e-10,
                               atol=1e-10 * np.abs(scipy.linalg.expm(X)).max())


@pytest.fixture(scope="module")
def record_csv(helpers, tmp_path_factory):
    import pandas as pd

    data = helpers.coloured_closed_loop(0, n=N)
    path = tmp_path_factory.mktemp("greybox") / "rec.csv"
    pd.DataFrame({"time": data.time, "QE": data.u[:, 0] + 6e4, "omega_g": data.y[:, 0] + 4.9}).to_csv(path,
                                                                                                     index=False)
    return path


def test_cli_support_greybox_from_file(record_csv, fits, helpers):
    from windcontrol.ident.cli_greybox import greybox_from_file

    out = greybox_from_file(record_csv, "QE", "omega_g", turbine="nwp400", variant="a-priori", time="time",
                            free="J_t,J_g,K_s,B_s,gamma", noise="disturbance")
    import json

    json.dumps(out)
    rows = {r["parameter"]: r for r in out["estimates"]}
    ref = fits[0][0]
    for k in ("J_t", "J_g", "K_s"):
        # the same record as the first fixture fit (means added and removed again), another initial guess
        # (nwp400 a-priori): the same minimum to 0.1 %
        assert rows[k]["estimate"] == pytest.approx(ref.estimates_[k], rel=1e-3)
        assert rows[k]["ci95_low"] < helpers.NWP400_TRUTH[k] < rows[k]["ci95_high"] or rows[k]["flag"]
    assert len(out["correlation"]["matrix"]) == 5 and "torque_wind" in out["noise_parameters"]


@pytest.mark.parametrize("args, match", [
    (["--disturbance", "wind:first_order"], "'wind' is not a disturbance input"),
    (["--free", "J_t,J_x"], "free: expected names from"),
    (["--noise", "arma"], "noise: expected 'disturbance', 'kalman' or 'none'"),
])
def test_cli_greybox_bad_input_one_line(record_csv, args, match):
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "windcontrol.cli", "identify", str(record_csv), "--model", "greybox",
           "--turbine", "nwp400", "--input", "QE", "--output", "omega_g", "--time", "time",
           "--free", "J_t,J_g,K_s,B_s,gamma", *args]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and match in lines[0], r.stderr
