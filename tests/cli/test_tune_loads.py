"""`windcontrol tune` and `windcontrol loads`."""

import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from windcontrol.cli import app
from windcontrol.errors import ConfigError

runner = CliRunner()


def test_tune_json():
    r = runner.invoke(app, ["tune", "--turbine", "nrel5mw", "--json"])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)
    for k in ("cp_max", "tsr_opt", "k_opt_lss", "k_opt_hss", "rated_torque_hss", "pitch_schedule"):
        assert k in obj
    assert abs(obj["k_opt_hss"] * 97**3 / obj["k_opt_lss"] - 1) < 1e-12
    assert abs(obj["rated_torque_hss"] - 5e6 / 0.944 / (12.1 * 3.141592653589793 / 30) / 97) < 1e-6
    rows = obj["pitch_schedule"]
    assert set(rows[0]) == {"wind", "pitch", "kp", "ki"}
    assert all(b["wind"] > a["wind"] and b["pitch"] > a["pitch"] for a, b in zip(rows, rows[1:], strict=False))


def test_loads_json_and_plot(tmp_path):
    png = tmp_path / "loads.png"
    r = runner.invoke(app, ["loads", "--winds", "10:14:4", "--seeds", "1", "--duration", "30", "--lead-in", "10",
                            "--json", "--plot", str(png)])
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout.strip().splitlines()[-1])
    assert obj["controller"] == "baseline" and len(obj["per_wind"]) == 2 and obj["aep_J"] > 0
    assert "DEL_tower_base_m4" in obj["lifetime_del"] and png.stat().st_size > 1000


def test_loads_bad_winds():
    r = runner.invoke(app, ["loads", "--winds", "1:30:2", "--seeds", "1"])
    assert isinstance(r.exception, ConfigError) and "below cut-in" in str(r.exception)
    r = runner.invoke(app, ["loads", "--controller", "fuzzy", "--winds", "8:10:2"])
    assert isinstance(r.exception, ConfigError)


@pytest.mark.parametrize("args", [["loads", "--winds", "4:30:2"]])
def test_main_prints_one_line_and_exits_2(args):
    p = subprocess.run([sys.executable, "-c", "from windcontrol.cli import main; main()", *args],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0 and "above cut-out" in p.stderr
