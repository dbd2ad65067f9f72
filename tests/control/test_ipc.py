"""Cyclic-pitch LQR (periodic, sampled, averaged) and the rotor as a wind sensor (issue 13)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from windcontrol.control import ipc
from windcontrol.errors import ConfigError, DesignError


@pytest.fixture(scope="module")
def cyclic(nrel5mw):
    return ipc.compare_cyclic(nrel5mw, 16.0, duration=30.0)


def test_periodic_and_sampled_give_near_identical_loads(cyclic):
    m = cyclic["metrics"]
    a, b = m["periodic"]["p2p_1p"], m["sampled"]["p2p_1p"]
    assert abs(a - b) / a < 0.01
    assert abs(m["periodic"]["lq_cost"] - m["sampled"]["lq_cost"]) / m["periodic"]["lq_cost"] < 0.01


def test_cyclic_reduces_1p_peak_to_peak_at_higher_duty(cyclic):
    m = cyclic["metrics"]
    col = m["collective"]
    for k in ("periodic", "sampled", "averaged"):
        assert m[k]["p2p_1p"] < 0.5 * col["p2p_1p"]
        assert m[k]["p2p"] < 0.6 * col["p2p"]
        assert m[k]["pitch_duty"] > 2.0 * col["pitch_duty"]


def test_averaged_is_close_to_periodic(cyclic):
    """The source found (c) slightly worse; in this model it comes out within a few per cent of (a) (here ~2 %
    *lower* 1P loads) — pinned as closeness, see the issue report."""
    m = cyclic["metrics"]
    a, c = m["periodic"]["p2p_1p"], m["averaged"]["p2p_1p"]
    assert abs(c - a) / a < 0.05
    K = cyclic["designs"]
    assert np.abs(K["periodic"].K - K["averaged"].K).max() > 0.05 * np.abs(K["averaged"].K).max()


def test_rotor_as_sensor_recovers_shear(cyclic):
    """V_s (horizontal) and V_c (vertical) from the blade-root moments of the collective run, against the 1P
    Fourier coefficients of the model's blade-local wind (shear + tower shadow); 10 % tolerance: the estimator uses
    the linearised single-blade flap response, the plant is non-linear and sees 2P/3P from the shadow."""
    vs, vc = cyclic["shear_true"]
    es, ec = cyclic["shear_estimate"]
    assert vs > 0.2 and vc > 1.0
    assert es == pytest.approx(vs, rel=0.1)
    assert ec == pytest.approx(vc, rel=0.1)


def test_uniform_wind_periodic_equals_averaged(nrel5mw):
    """Without shear and shadow the model is azimuth-invariant: the periodic Riccati solution is the steady one."""
    plant = ipc.ipc_plant(nrel5mw, shear=0.0, shear_h=0.0, shadow=0.0)
    a = ipc.periodic_lqr(plant, nrel5mw, 16.0, n_psi=8)
    c = ipc.averaged_lqr(plant, nrel5mw, 16.0, n_psi=8)
    np.testing.assert_allclose(a.K, c.K, rtol=1e-5, atol=1e-8 * np.abs(c.K).max())


def test_ipc_errors(nrel5mw):
    with pytest.raises(ConfigError, match="shear"):
        ipc.ipc_plant(nrel5mw, shear=float("nan"))
    with pytest.raises(ConfigError, match="flap_mass"):
        ipc.ipc_plant(nrel5mw, flap_mass=0.0)
    plant = ipc.ipc_plant(nrel5mw)
    with pytest.raises(ConfigError, match="n_psi"):
        ipc.averaged_lqr(plant, nrel5mw, 16.0, n_psi=2)
    with pytest.raises(ConfigError, match="weights"):
        ipc.averaged_lqr(plant, nrel5mw, 16.0, weights={"torque": 1.0})
    with pytest.raises(ConfigError, match=r"weights\['moment'\]"):
        ipc.averaged_lqr(plant, nrel5mw, 16.0, weights={"moment": math.inf})
    with pytest.raises(DesignError, match="wind"):
        ipc.averaged_lqr(plant, nrel5mw, 8.0)
