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
    wind = np.broadcast_to(np.asarray(wind, float), (n + 1,))
    d = np.stack([direction, wind], axis=1)
    ctrl = YawController(DT, YawSettings(wind_rated=11.4, wind_cut_in=3.0))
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
        YawSettings(wind_rated=11.4, wind_cut_in=3.0, yaw_rate=-1)
    with pytest.raises(ConfigError, match=r"brake_threshold: expected below both realignment thresholds"):
        YawSettings(wind_rated=11.4, wind_cut_in=3.0, brake_threshold=math.radians(10))


def test_below_cut_in_no_action():
    """Bottasso, Yaw Control: "If V < V_cut-in = no action". A 20° step at 2 m/s (cut-in 3 m/s) realigned on the
    code before the fix (the region-2 rule fired at ≈ 51.6 s); now the nacelle stays braked and the error stays."""
    res, ev = _run(20.0, 2.0)
    assert ev == []
    assert np.all(res["yaw_rate_cmd"] == 0.0)
    assert math.degrees(res["yaw_error"][-1]) == pytest.approx(20.0, abs=1e-9)  # nothing moved: exact


def test_realignment_halts_when_the_wind_drops_below_cut_in():
    # 8 m/s until 60 s, then calm (1 m/s): the 30 s wind average falls below 3 m/s at 60 + 30 ln(7/2) ≈ 97.6 s,
    # during the ≈ 50 s turn that started at ≈ 51.6 s; the brake engages there with the error part-way
    n = round(T / DT)
    t = DT * np.arange(n + 1)
    res, ev = _run(20.0, np.where(t < 60.0, 8.0, 1.0))
    assert [e.event for e in ev] == ["release brake, realign", "engage brake"]
    assert "below cut-in" in ev[1].cause
    assert ev[1].time == pytest.approx(60 + 30 * math.log(7 / 2), abs=0.5)  # ±0.5 s: 5 samples of the 0.1 s grid
    assert 2.0 < math.degrees(res["yaw_error"][-1]) < 15.0  # stopped part-way, not realigned


def test_for_turbine(nrel5mw):
    s = YawSettings.for_turbine(nrel5mw)
    assert (s.wind_cut_in, s.wind_rated) == (nrel5mw.operation.wind_cut_in, nrel5mw.operation.wind_rated)
    with pytest.raises(ConfigError, match=r"yaw.wind_cut_in: expected below wind_rated = 11.4 m/s, found 12 m/s"):
        YawSettings(wind_rated=11.4, wind_cut_in=12.0)
