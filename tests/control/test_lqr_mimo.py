"""Wind-scheduled MIMO LQR with the constant-gain EKF: stable design and closed loop across 4–24 m/s."""

import numpy as np
import pytest

from windcontrol.control.lqr_mimo import MIMOLQRSettings, mimo_lqr
from windcontrol.errors import ConfigError
from windcontrol.models import wind as W
from windcontrol.sim import ActuatorLimits, simulate


@pytest.fixture(scope="module")
def lqr_ctrl(nrel5mw):
    return mimo_lqr(nrel5mw, dt=0.01, settings=MIMOLQRSettings(n_grid=21))


def test_design_is_stable(lqr_ctrl):
    assert lqr_ctrl.design_poles.shape == (21, 7)
    assert np.all(lqr_ctrl.design_poles.real < 0)


def test_runs_stably_4_to_24(nrel5mw, lqr_ctrl):
    plant = nrel5mw.plant("full")
    w_r = nrel5mw.operation.rated_rotor_speed
    for i, v in enumerate((4.0, 8.0, 12.0, 16.0, 20.0, 24.0)):
        w = W.kaimal(v, 60.0, 0.01, 20 + i, hub_height=nrel5mw.hub_height)
        x0, u0 = lqr_ctrl.initial_plant_state(plant, float(w.values[0]))
        res = simulate(plant, lqr_ctrl, w, duration=60.0, dt_plant=0.01, x0=x0, u0=u0,
                       actuators=ActuatorLimits.for_turbine(nrel5mw), decimation=10,
                       log=["omega_r", "pitch", "power", "tower_x"])
        tail = slice(200, None)
        om = res["omega_r"][tail]
        assert np.all(np.isfinite(om)) and om.max() < 1.25 * w_r and om.min() > 0.4 * w_r, v
        assert res["power"][tail].mean() < 1.05 * nrel5mw.operation.rated_power
        if v >= 16.0:
            assert abs(om.mean() / w_r - 1) < 0.03, v  # rated speed held (speed-error integral)
            assert res["pitch"][tail].mean() > 0.1
        if v <= 8.0:
            assert res["pitch"][tail].max() < 0.02  # blades stay near fine pitch below rated


def test_bad_inputs(nrel5mw):
    with pytest.raises(ConfigError, match=r"found 2 m/s \(below cut-in\)"):
        mimo_lqr(nrel5mw, winds=(2.0, 24.0))
    with pytest.raises(ConfigError, match=r"lqr.u_max: expected 2 positive scales"):
        MIMOLQRSettings(u_max=(0.05, -1.0))
