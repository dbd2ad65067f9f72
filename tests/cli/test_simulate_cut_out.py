"""Issue 19: above cut-out the turbine shuts down. `simulate --mean 30 --wind steady` reported 5 MW before the
baseline ran under the supervisor; now the supervisor feathers the blades, ramps the torque to zero and says so."""

import numpy as np
from typer.testing import CliRunner

from windcontrol.sim import SimResult


def test_simulate_above_cut_out_shuts_down(tmp_path):
    from windcontrol.cli import app

    out = tmp_path / "run.parquet"
    r = CliRunner().invoke(app, ["simulate", "--turbine", "nrel5mw", "--wind", "steady", "--mean", "30",
                                 "--duration", "120", "--out", str(out)], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    assert "supervisor: power production → normal shutdown at 0.0 s (wind above cut-out)" in r.stdout
    assert "supervisor: final mode idling" in r.stdout
    res = SimResult.from_parquet(out)
    # the criterion: mean power < 5 % of the 5 MW rating (before: ≈ 5 MW). Over 120 s the torque ramp
    # (rated torque to zero in 5 s) leaves ≈ 12 MJ, ≈ 2 % of rated; the bound is the issue's, not a fit
    assert np.mean(res["power"]) < 0.05 * 5e6
    sup = res.metadata["supervisor"]
    assert [(x["from"], x["to"], x["cause"]) for x in sup["transitions"]] == [
        ("power production", "normal shutdown", "wind above cut-out"),
        ("normal shutdown", "idling", "blades feathered")]
    assert sup["transitions"][0]["time"] == 0.0  # the 30 s average starts at the first sample, 30 > 25 m/s
    assert res["supervisor_mode"][0] == 3 and res["supervisor_mode"][-1] == 0  # normal shutdown … idling
    assert res["pitch"][-1] > 1.55  # feathered (NREL 5-MW pitch_max 90° = 1.571 rad)
    assert np.all(res["torque_gen_cmd"][-100:] == 0.0)  # idling: no torque, exactly
