"""Yaw logic in the simulator: averaged error, region thresholds, low rate, brake; events with causes."""

import math

import numpy as np
import pytest

from windcontrol.control.yaw import YawController, YawSettings, yaw_plant, yaw_trace
from windcontrol.errors import ConfigError
from windcontrol.sim import simulate

DT, T = 0.1, 300.0


def _run(step_deg, wind):
    n = round(T / DT)
    t = DT * np.arange(n + 1)
    direction = np.where(t >= 10.0, math.radians(step_deg), 0.0)
    d = np.stack([direction, np.full(n + 1, wind)], axis=1)
    ctrl = YawController(DT, YawSettings(wind_rated=11.4))
    res = simulate(yaw_plant(), ctrl, d, duration=T, dt_plant=DT, x0=[0.0],
                   log=["yaw", "yaw_error", "yaw_rate_cmd", "yaw_error_meas", "wind_meas"])
    _, ev = yaw_trace(ctrl, res["yaw_error_meas"], res["wind_meas"])
    return res, ev


def test_realign_in_region_2_above_15_deg():
    res, ev = _run(20.0, 8.0)
    assert [e.event for e in ev] == ["release brake, realign", "engage brake"]
    assert "region-2 threshold 15°" in ev[0].cause
    # averaged error 20°(1 − e^(−t/30)) passes 15° after 30 ln 4 ≈ 41.6 s
    assert ev[0].time == pytest.approx(10 + 30 * math.log(4), abs=0.5)
    assert np.max(np.abs(res["yaw_rate_cmd"])) <= math.radians(0.3) + 1e-15
    # the brake engages when the *averaged* error is < 0.5°; the average lags the 20° step by 5° at the start
    # and that lag decays over the ~50 s turn (τ = 30 s): 5° e^(−50/30) ≈ 1° left, below every threshold
    assert abs(math.degrees(res["yaw_error"][-1])) < 1.5


def test_threshold_depends_on_region():
    _, ev = _run(10.0, 8.0)
    assert ev == []  # 10° < 15° in region 2: no yaw activity
    _, ev = _run(10.0, 15.0)
    assert ev and "region-3 threshold 8°" in ev[0].cause


def test_bad_settings():
    with pytest.raises(ConfigError, match=r"yaw.yaw_rate: expected a positive finite number, found -1"):
        YawSettings(wind_rated=11.4, yaw_rate=-1)
    with pytest.raises(ConfigError, match=r"brake_threshold: expected below both realignment thresholds"):
        YawSettings(wind_rated=11.4, brake_threshold=math.radians(10))
