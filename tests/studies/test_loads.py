"""Load sweep: DELs equal the cycle-list formula, damage-consistent lifetime weighting, AEP by direct integration."""

import math

import numpy as np
import pytest
import scipy.integrate
from numpy.testing import assert_allclose

from windcontrol.analysis import aep, lifetime_del, power_curve, rainflow_cycles
from windcontrol.control.baseline import baseline_controller
from windcontrol.errors import ConfigError
from windcontrol.studies.loads import LoadSweepSettings, load_sweep, wind_bin_weights


@pytest.fixture(scope="module")
def sweep(nrel5mw):
    s = LoadSweepSettings(winds=(8.0, 16.0), seeds=2, duration=60.0, lead_in=20.0, decimation=5)
    return load_sweep(nrel5mw, baseline_controller(nrel5mw, dt=0.01), s)


def test_dels_lifetime_and_extremes(sweep):
    runs, pw = sweep.runs, sweep.per_wind
    assert len(runs) == 4 and list(pw["wind"]) == [8.0, 16.0]
    assert np.all(runs["DEL_tower_base_m4"] > 0) and np.all(runs["DEL_blade_root_m10"] > 0)
    # per-wind DEL: damage-consistent mean over seeds
    for m in (3, 4, 10):
        c = f"DEL_tower_base_m{m}"
        for v in (8.0, 16.0):
            d = runs.loc[runs["wind"] == v, c].to_numpy()
            assert_allclose(pw.loc[pw["wind"] == v, c].item(), np.mean(d**m) ** (1 / m), rtol=1e-12)
        w = sweep.weights
        assert_allclose(sweep.lifetime[c], (np.sum(w * pw[c] ** m) / np.sum(w)) ** (1 / m), rtol=1e-12)
        assert_allclose(sweep.lifetime[c], lifetime_del(pw[c], w, m), rtol=1e-12)
    assert sweep.extremes["tower_base"][0] == runs["tower_base_max"].max()
    assert pw["power_mean"].iloc[1] > pw["power_mean"].iloc[0]


def test_del_equals_cycle_list():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.standard_normal(3000))
    c = rainflow_cycles(x)
    from windcontrol.analysis import del_

    for m in (3.0, 4.0, 10.0):
        assert_allclose(del_(x, m, duration=600.0), (np.sum(c.counts * c.ranges**m) / 600.0) ** (1 / m), rtol=1e-12)


def test_bin_weights():
    w = wind_bin_weights([4.0, 6.0, 8.0], 8.5, 2.0)
    c = 8.5 / math.gamma(1.5)
    F = lambda v: 1 - math.exp(-((v / c) ** 2))  # noqa: E731
    assert_allclose(w, [F(5) - F(3), F(7) - F(5), F(9) - F(7)], rtol=1e-12)


def test_aep_rayleigh_equals_direct_integration(nrel5mw):
    v = np.arange(3.0, 25.01, 0.5)
    p = power_curve(nrel5mw, v, "constant_tsr")
    vm = 8.5
    f = lambda x: math.pi * x / (2 * vm**2) * math.exp(-math.pi * x**2 / (4 * vm**2))  # noqa: E731 (Rayleigh)
    direct = 8766 * 3600 * scipy.integrate.quad(lambda x: np.interp(x, v, p) * f(x), 3.0, 25.0, points=v[1:-1],
                                                limit=200)[0]
    # trapezoid on 4001 points of a piecewise-linear curve: error ~(Δ²/12)·max|(P f)''| ≈ 1e-6 relative
    assert_allclose(aep(v, p, vm, 2.0), direct, rtol=1e-5)
    p_cs = power_curve(nrel5mw, v, "constant_speed")
    assert aep(v, p_cs, vm, 2.0) < aep(v, p, vm, 2.0)  # constant speed wastes energy below rated
    assert_allclose(p_cs[v >= 13.0], 5e6)


def test_bad_winds(nrel5mw):
    with pytest.raises(ConfigError, match=r"found 26 m/s \(above cut-out\)"):
        load_sweep(nrel5mw, baseline_controller(nrel5mw), LoadSweepSettings(winds=(8.0, 26.0), seeds=1))
    with pytest.raises(ConfigError, match=r"strategy: expected 'constant_tsr' or 'constant_speed'"):
        power_curve(nrel5mw, [8.0], "stall")
