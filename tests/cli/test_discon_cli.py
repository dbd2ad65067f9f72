"""`windcontrol simulate --controller rosco|discon:PATH` and `tune --discon-out` with ROSCO's real library."""

import json
import subprocess
import sys

import numpy as np
from typer.testing import CliRunner

from windcontrol.cli import app
from windcontrol.control.discon import DisconController, rosco_discon_in, rosco_library
from windcontrol.errors import ConfigError
from windcontrol.io.discon_in import read_discon_in
from windcontrol.models.aero import read_rosco_cp
from windcontrol.models.turbine import load_turbine
from windcontrol.models.wind import kaimal, steady
from windcontrol.sim import ActuatorLimits, simulate_stepping

runner = CliRunner()


def _main(*args):
    return subprocess.run([sys.executable, "-c", "from windcontrol.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=300)


def test_tune_discon_out_is_read_and_run_by_rosco(tmp_path):
    out = tmp_path / "export" / "DISCON.IN"
    r = runner.invoke(app, ["tune", "--turbine", "nrel5mw", "--json", "--discon-out", str(out)])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)
    f = read_discon_in(out)
    # the region-2 gain and the rated torque equal windcontrol's to the precision `tune` prints (5 digits)
    assert f"{f['VS_Rgn2K']:.5g}" == f"{obj['k_opt_hss']:.5g}"
    assert f"{f['VS_RtTq']:.5g}" == f"{obj['rated_torque_hss']:.5g}"
    perf = out.parent / f["PerfFileName"]
    assert perf.name == "Cp_Ct_Cq.nrel5mw.txt" and perf.is_file()
    table = read_rosco_cp(perf)
    assert f["PerfTableSize"] == [table.pitch.size, table.tsr.size]
    t = load_turbine("nrel5mw")
    plant = t.plant("full")
    c = DisconController(rosco_library(), out, turbine=t, dt=0.05)
    lim = ActuatorLimits.for_turbine(t)
    # ROSCO follows the exported K·ω² law: below rated the rotor settles at windcontrol's λ_opt (0.5 %: float32 and
    # ROSCO's PI transitions), above rated at rated speed and power (the exported pitch gains are stable)
    r8 = simulate_stepping(plant, c, steady(8.0, 30.0, 0.01), duration=30.0, dt_plant=0.01, actuators=lim,
                           decimation=10)
    np.testing.assert_allclose(r8["tsr"][-1], obj["tsr_opt"], rtol=5e-3)
    r18 = simulate_stepping(plant, c, kaimal(18.0, 40.0, 0.01, seed=5, hub_height=t.hub_height), duration=40.0,
                            dt_plant=0.01, actuators=lim, decimation=10)
    ratio = r18["omega_r"] / t.operation.rated_rotor_speed
    assert abs(ratio[r18.time > 10].mean() - 1.0) < 0.03 and ratio.max() < 1.2   # stable, regulated


def test_simulate_rosco_json():
    r = runner.invoke(app, ["simulate", "--controller", "rosco", "--mean", "16", "--duration", "10", "--dt-ctrl",
                            "0.05", "--json"])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)   # nothing the library printed (ROSCO's banner) is in the JSON output
    assert 0.8 < obj["rotor_speed_mean"] / (12.1 * np.pi / 30) < 1.2 and obj["power_mean"] > 3e6


def test_simulate_bad_discon_one_line(tmp_path):
    bad = tmp_path / "DISCON.IN"
    text = rosco_discon_in("nrel5mw").read_text()
    bad.write_text("\n".join(x for x in text.splitlines() if "! VS_RtPwr" not in x))
    p = _main("simulate", "--controller", "rosco", "--discon-in", str(bad), "--duration", "1", "--dt-ctrl", "0.05")
    assert p.returncode == 2 and p.stderr.strip().count("\n") == 0, p.stderr
    assert "DISCON reported an error" in p.stderr and "VS_RtPwr" in p.stderr      # ROSCO's own message
    r = runner.invoke(app, ["simulate", "--controller", "discon:" + str(bad), "--discon-in", str(bad),
                            "--duration", "1"])
    assert isinstance(r.exception, ConfigError) and "cannot be loaded" in str(r.exception)
    r = runner.invoke(app, ["simulate", "--controller", "discon:" + str(rosco_library()), "--duration", "1"])
    assert isinstance(r.exception, ConfigError) and "--discon-in: expected the parameter file" in str(r.exception)
    r = runner.invoke(app, ["simulate", "--controller", "fuzzy", "--duration", "1"])
    assert isinstance(r.exception, ConfigError) and "'baseline', 'rosco' or 'discon:PATH'" in str(r.exception)
