import json
import re
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose
from typer.testing import CliRunner

from windcontrol.errors import ConfigError, DataError
from windcontrol.sim import SimResult, simulate


@pytest.fixture(scope="module")
def run(nrel_plant, nrel_ctrl, nrel_act):
    t = 0.01 * np.arange(501)
    return simulate(nrel_plant, nrel_ctrl, 12.0 + np.sin(t), duration=5.0, dt_plant=0.01, actuators=nrel_act,
                    decimation=10, metadata={"wind_seeds": [3]})


def test_summary_and_pandas(run):
    s = run.summary()
    for k in ("power_mean", "rotor_speed_mean", "rotor_speed_max", "rotor_speed_std", "tsr_mean", "gen_torque_std",
              "pitch_mean", "duration"):
        assert np.isfinite(s[k]), k
    assert s["duration"] == 5.0
    assert_allclose(s["rotor_speed_max"], run["omega_r"].max())
    assert_allclose(s["gen_torque_std"], np.std(run["torque_gen"]))
    df = run.to_pandas()
    assert list(df.columns[:3]) == ["time", "omega_g", "omega_r"] and len(df) == 50
    assert df.attrs["units"]["power"] == "W"
    meta = run.metadata
    assert meta["turbine"] == "nrel5mw" and meta["controller"] == "BaselineController"
    assert meta["seeds"] == [0] and meta["wind_seeds"] == [3] and "jax" in meta["versions"]
    with pytest.raises(ConfigError, match=r"signal: expected one of .*found 'nope'"):
        run["nope"]


def test_parquet_round_trip(run, tmp_path):
    p = run.to_parquet(tmp_path / "r.parquet")
    back = SimResult.from_parquet(p)
    assert back.equals(run)  # exact: float64 columns, units and metadata
    assert back.units == run.units and back.metadata == json.loads(json.dumps(run.metadata))
    (tmp_path / "x.parquet").write_text("not parquet")
    with pytest.raises(DataError, match="expected a Parquet file written by SimResult.to_parquet"):
        SimResult.from_parquet(tmp_path / "x.parquet")


def test_plot(run, tmp_path):
    from windcontrol.plotting import plot_simulation

    fig = plot_simulation(run)
    assert len(fig.axes) == 5
    fig.savefig(tmp_path / "r.png")
    assert (tmp_path / "r.png").stat().st_size > 1000


def test_cli_simulate_parquet_round_trip(tmp_path, nrel5mw, nrel_plant, nrel_ctrl, nrel_act):
    from windcontrol.cli import app
    from windcontrol.control.supervisor import SupervisorSettings, supervised
    from windcontrol.models.wind import wind_from_spec
    from windcontrol.sim import Sensor

    out = tmp_path / "run.parquet"
    r = CliRunner().invoke(app, ["simulate", "--turbine", "nrel5mw", "--wind", "ntm", "--mean", "12", "--class", "B",
                                 "--seed", "1", "--duration", "20", "--out", str(out), "--plot",
                                 str(tmp_path / "run.png"), "--json"])
    assert r.exit_code == 0, r.output
    summ = json.loads(r.stdout.strip().splitlines()[-1])
    back = SimResult.from_parquet(out)
    for k, v in back.summary().items():
        assert_allclose(summ[k], v, rtol=1e-12, err_msg=k)
    assert back.metadata["turbine"] == "nrel5mw" and back.metadata["wind_seeds"] == [1]
    assert back.to_parquet(tmp_path / "again.parquet") and SimResult.from_parquet(tmp_path / "again.parquet").equals(
        back)
    # the same run through the library
    w = wind_from_spec("ntm", 12.0, 20.0, 0.01, 1, "B", rotor_diameter=126.0, hub_height=90.0)
    # the CLI runs the baseline under the supervisor (issue 19: shutdown above cut-out) and adds its replayed mode
    ref = simulate(nrel_plant, supervised(nrel_ctrl, SupervisorSettings.for_turbine(nrel5mw)), w, duration=20.0,
                   dt_plant=0.01, seed=1, actuators=nrel_act,
                   sensors={"omega_g": Sensor(0.0)}, decimation=10)
    assert back.names == ref.names + ("supervisor_mode",)
    assert back.metadata["supervisor"]["transitions"] == [] and np.all(back["supervisor_mode"] == 2)  # production
    for name in ref.names:
        assert_allclose(back[name], ref[name], rtol=1e-12, atol=1e-12 * np.max(np.abs(ref[name])), err_msg=name)
    assert (tmp_path / "run.png").exists()


@pytest.mark.parametrize("args, message", [
    (["--turbine", "nrel6mw"], "turbine: expected a shipped name"),
    (["--dt-ctrl", "0.015"], "controller.dt: expected an integer multiple of dt_plant = 0.01 s"),
])
def test_cli_bad_input_exit_2_one_line(args, message):
    """Through the console entry point (``main``): exit status 2 and one line on stderr."""
    p = subprocess.run([sys.executable, "-m", "windcontrol.cli", "simulate", "--duration", "10", *args],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], p.stderr


@pytest.mark.parametrize("args, exc, message", [
    (["--duration", "-5"], ConfigError, r"duration \[s\]: expected > 0, found -5.0"),
    (["--wind", "file:/nonexistent/wind.csv"], DataError, "/nonexistent/wind.csv"),
    (["--seeds", "0"], ConfigError, "--seeds: expected a positive number of seeds, found 0"),
    (["--decimation", "7"], ConfigError, "decimation: expected a multiple of the 1 plant steps"),
])
def test_cli_bad_input_raises_library_errors(args, exc, message):
    """The command raises the library's ConfigError/DataError (``main`` turns them into exit 2, tested above)."""
    from windcontrol.cli import app

    r = CliRunner().invoke(app, ["simulate", "--duration", "10", *args])
    assert isinstance(r.exception, exc), r.output
    assert re.search(message, str(r.exception)), str(r.exception)


def test_cli_help_documents_units():
    from windcontrol.cli import app

    r = CliRunner().invoke(app, ["simulate", "--help"], env={"COLUMNS": "200"})
    assert r.exit_code == 0
    for opt, unit in (("--mean", "[m/s]"), ("--duration", "[s]"), ("--dt ", "[s]"), ("--omega-n", "[rad/s]"),
                      ("--speed-noise", "[rad/s]")):
        line = next(ln for ln in r.output.splitlines() if opt in ln)
        assert unit in line, line
