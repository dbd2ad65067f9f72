"""DisconController with ROSCO's real compiled library (rosco 2.10.6, installed with --no-deps by the test set-up) and
its own NREL-5MW DISCON.IN, on windcontrol's full plant; plus a tiny C controller compiled here for the NaN case."""

from __future__ import annotations

import ctypes.util
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from windcontrol.control.discon import DisconController, rosco_discon_in, rosco_library
from windcontrol.errors import ConfigError, DeviceError, SimulationError
from windcontrol.models import aero
from windcontrol.models.turbine import load_turbine
from windcontrol.models.wind import kaimal, steady
from windcontrol.sim import ActuatorLimits, Stepper, simulate, simulate_stepping

DT_CTRL = 0.05   # communication interval [s] (ROSCO discretises its filters with the dt it is given)
DT_PLANT = 0.01


@pytest.fixture(scope="module")
def turbine():
    return load_turbine("nrel5mw")


@pytest.fixture(scope="module")
def plant(turbine):
    return turbine.plant("full")


@pytest.fixture(scope="module")
def rosco(turbine):
    return DisconController(rosco_library(), rosco_discon_in("nrel5mw"), turbine=turbine, dt=DT_CTRL)


def _field(path: Path, name: str) -> float:
    for line in path.read_text().splitlines():
        if f"! {name}" in line:
            return float(line.split()[0])
    raise AssertionError(name)


def _variant(tmp_path: Path, name: str, edit) -> Path:
    """A copy of ROSCO's NREL-5MW DISCON.IN (with its Cp file beside it) changed by ``edit``."""
    src = rosco_discon_in("nrel5mw")
    shutil.copy(src.parent / "Cp_Ct_Cq.NREL5MW.txt", tmp_path)
    dst = tmp_path / name
    dst.write_text(edit(src.read_text()))
    return dst


def _run(plant, ctrl, wind, duration, actuators=None):
    return simulate_stepping(plant, ctrl, wind, duration=duration, dt_plant=DT_PLANT, actuators=actuators,
                             decimation=5)


def test_rosco_steady_operating_points(turbine, plant, rosco):
    """Steady wind: region 2 tracks ROSCO's own VS_TSRopt (read from its DISCON.IN); region 3 holds rated speed and
    power at the pitch windcontrol's cp table trims to (independent bisection here, scipy.brentq)."""
    tsr_opt = _field(rosco_discon_in("nrel5mw"), "VS_TSRopt")
    r8 = _run(plant, rosco, steady(8.0, 30.0, DT_PLANT), 30.0, ActuatorLimits.for_turbine(turbine))
    # 0.2 %: the single-precision swap array and ROSCO's filters leave ~1e-4 after 30 s
    np.testing.assert_allclose(r8["tsr"][-1], tsr_opt, rtol=2e-3)
    r18 = _run(plant, rosco, steady(18.0, 30.0, DT_PLANT), 30.0, ActuatorLimits.for_turbine(turbine))
    w_r = turbine.operation.rated_rotor_speed
    q_r = turbine.rated_torque
    tp = turbine.params
    beta = brentq(lambda b: float(aero.torque_aero(tp.cp_model, w_r, 18.0, b, tp.radius, tp.rho)) - q_r, 0.0, 0.6)
    np.testing.assert_allclose(r18["omega_r"][-1], w_r, rtol=2e-3)   # PI integral action: no steady error
    np.testing.assert_allclose(r18["power"][-1], turbine.operation.rated_power, rtol=5e-3)
    assert abs(r18["pitch"][-1] - beta) < math.radians(0.1)          # 0.1°: float32 pitch, settling after 30 s


@pytest.mark.parametrize("mean", [12.0, 18.0])
def test_rosco_turbulent_120s(turbine, plant, rosco, mean):
    """120 s of Kaimal turbulence (class B, seeded) without error. Region 3 = the samples (after a 10 s start) whose
    10-s mean hub wind is at least 1 m/s above the rated 11.4 m/s: there the mean rotor speed is within 3 % of rated
    and at least 90 % of the samples within ±10 % (the gusts of class B at 18 m/s, σ ≈ 2.7 m/s, push single peaks
    to about +12 % with ROSCO's gains). At 12 m/s (around rated) the mean speed is within 10 % of rated."""
    w = kaimal(mean, 120.0, DT_PLANT, seed=7, hub_height=turbine.hub_height)
    r = _run(plant, rosco, w, 120.0, ActuatorLimits.for_turbine(turbine))
    assert np.all(np.isfinite(r["omega_r"])) and r.time[-1] > 119.9
    ratio = r["omega_r"] / turbine.operation.rated_rotor_speed
    n = int(round(10.0 / (r.time[1] - r.time[0])))
    wind_10s = np.convolve(r["wind"], np.ones(n) / n, mode="same")
    late = r.time >= 10.0
    assert ratio.max() < 1.2                              # no runaway
    if mean < 15.0:
        assert abs(ratio[late].mean() - 1.0) < 0.10
    else:
        reg3 = late & (wind_10s >= turbine.operation.wind_rated + 1.0)
        assert reg3.mean() > 0.5
        assert abs(ratio[reg3].mean() - 1.0) < 0.03
        assert np.mean(np.abs(ratio[reg3] - 1.0) < 0.10) >= 0.90


def test_instances_share_no_state(turbine, plant, rosco):
    """Two instances stepped in lock-step in one process give what one instance gives run twice (bit for bit)."""
    w = kaimal(14.0, 10.0, DT_PLANT, seed=3, hub_height=turbine.hub_height)
    a1 = _run(plant, rosco, w, 10.0)
    a2 = _run(plant, rosco, w, 10.0)
    other = DisconController(rosco_library(), rosco_discon_in("nrel5mw"), turbine=turbine, dt=DT_CTRL)
    steppers = [Stepper(plant, c, w, duration=10.0, dt_plant=DT_PLANT, decimation=5) for c in (rosco, other)]
    states = [rosco.init(), other.init()]
    while not steppers[0].done:
        for i, (c, st) in enumerate(zip((rosco, other), steppers, strict=True)):
            states[i], cmd = c.step(None, states[i], st.measure(), st.t)
            st.apply(cmd)
    for c, s in zip((rosco, other), states, strict=True):
        c.finish(None, s)
        assert s.finished and not s.folder.exists()
    b1, b2 = (st.result() for st in steppers)
    for name in ("omega_r", "pitch", "torque_gen"):
        np.testing.assert_array_equal(a1[name], a2[name])
        np.testing.assert_array_equal(a1[name], b1[name])
        np.testing.assert_array_equal(a1[name], b2[name])


def test_simulate_refuses_and_points_to_stepping(turbine, plant, rosco):
    with pytest.raises(ConfigError, match="simulate_stepping or Stepper"):
        simulate(plant, rosco, steady(10.0, 1.0, DT_PLANT), duration=1.0, dt_plant=DT_PLANT)


def test_missing_and_non_library_files(turbine, tmp_path):
    with pytest.raises(ConfigError, match=r"library: expected a DISCON shared library file, found no file at"):
        DisconController(tmp_path / "nope.so", rosco_discon_in("nrel5mw"), turbine=turbine, dt=DT_CTRL)
    with pytest.raises(ConfigError, match=r"infile: expected .*found no file"):
        DisconController(rosco_library(), tmp_path / "DISCON.IN", turbine=turbine, dt=DT_CTRL)
    # a text file is not a library for this machine: dlopen's own message is in the line
    with pytest.raises(ConfigError, match=r"library: expected a shared library for this machine .* cannot be loaded: "
                                          r".*(invalid ELF header|file too short)"):
        DisconController(rosco_discon_in("nrel5mw"), rosco_discon_in("nrel5mw"), turbine=turbine, dt=DT_CTRL)
    libz = ctypes.util.find_library("z")
    assert libz is not None
    path = next(Path(p) for p in ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/usr/lib")
                if (Path(p) / libz).exists()) / libz
    with pytest.raises(ConfigError, match="expected a Bladed-style controller exporting 'DISCON', found .* without"):
        DisconController(path, rosco_discon_in("nrel5mw"), turbine=turbine, dt=DT_CTRL)


def test_rejected_discon_in_surfaces_the_library_message(turbine, plant, tmp_path):
    """A DISCON.IN missing a required entry (as one of another ROSCO version would): ROSCO's own message, one line."""
    bad = _variant(tmp_path, "DISCON_old.IN",
                   lambda s: "\n".join(x for x in s.splitlines() if "! F_LPFCornerFreq" not in x))
    c = DisconController(rosco_library(), bad, turbine=turbine, dt=DT_CTRL)
    with pytest.raises(DeviceError, match=r"aviFAIL = -1\) at t = 0 s: ROSCO:SetParameters:.*F_LPFCornerFreq") as ei:
        _run(plant, c, steady(10.0, 1.0, DT_PLANT), 1.0)
    assert "\n" not in str(ei.value)
    garbled = _variant(tmp_path, "DISCON_bad.IN", lambda s: s.replace("30                  ! PC_GS_n",
                                                                       "thirty              ! PC_GS_n"))
    c = DisconController(rosco_library(), garbled, turbine=turbine, dt=DT_CTRL)
    with pytest.raises(DeviceError, match=r"fatal error occurred when parsing data from .*DISCON_bad.IN") as ei:
        _run(plant, c, steady(10.0, 1.0, DT_PLANT), 1.0)
    assert "\n" not in str(ei.value) and "windcontrol-discon-" not in str(ei.value)


def test_pitch_outside_limits_is_clamped_by_the_actuator(turbine, plant, tmp_path):
    """ROSCO told to go to −0.1 rad below rated: with a −1 rad lower limit the plant gets −0.1 rad; with the
    turbine's actuator limits the command is clamped at its 0 rad minimum."""
    low = _variant(tmp_path, "DISCON_low.IN", lambda s: re.sub(
        r"^[^!\n]*(! PC_MinPit|! PC_FinePit)", r"-0.100000000000      \1", s, flags=re.M).replace(
        "1                   ! PS_Mode", "0                   ! PS_Mode"))
    c = DisconController(rosco_library(), low, turbine=turbine, dt=DT_CTRL)
    lim = ActuatorLimits.for_turbine(turbine)
    wide = ActuatorLimits(lower={**lim.lower, "pitch_cmd": -1.0}, upper=lim.upper, rate=lim.rate)
    free = _run(plant, c, steady(8.0, 5.0, DT_PLANT), 5.0, wide)
    np.testing.assert_allclose(free["pitch_cmd"].min(), -0.1, atol=1e-6)   # float32 of −0.1
    lim = _run(plant, c, steady(8.0, 5.0, DT_PLANT), 5.0, lim)
    assert lim["pitch_cmd"].min() == turbine.params.pitch_min == 0.0
    assert lim["pitch"].min() > -1e-9


def test_nan_demand_stops_the_run_naming_the_step(turbine, plant, tmp_path):
    """A real compiled controller (C, built here) that returns NaN from t = 1 s: SimulationError at step 20."""
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc is not None, "a C compiler is part of the test set-up"
    lib = tmp_path / "libnan.so"
    src = Path(__file__).parent / "data" / "nan_discon.c"
    subprocess.run([cc, "-shared", "-fPIC", "-O1", "-o", str(lib), str(src)], check=True)
    c = DisconController(lib, rosco_discon_in("nrel5mw"), turbine=turbine, dt=DT_CTRL)
    with pytest.raises(SimulationError, match=r"non-finite demand at controller step 20 \(t = 1 s\)") as ei:
        _run(plant, c, steady(10.0, 3.0, DT_PLANT), 3.0)
    assert ei.value.time == pytest.approx(1.0)
