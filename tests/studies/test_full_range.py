"""The full-range operation study (issue 24): `windcontrol study full-range --quick` through the CLI; its findings
read back from results.json cover every rule of the source's state diagram and yaw logic."""

import json
import math

import pytest
from typer.testing import CliRunner

from windcontrol.errors import ConfigError
from windcontrol.studies import full_range as fr
from windcontrol.studies.findings import NOT_ATTEMPTED, check_findings

# one row per rule of Bottasso's state diagram and yaw logic (a keyword of its claim)
SUPERVISOR_RULES = ("idling → start-up when", "start-up → power production when", "exceeds cut-out", "hysteresis",
                    "goes back to power production",
                    "falls below cut-in", "ends in idling", "on a failure", "on overspeed", "on vibrations",
                    "emergency shutdown is final")
YAW_RULES = ("below cut-in the yaw takes no action", "reduces the duty cycle", "region 2", "region 3", "slow drift",
             "low yaw rate", "yaw brake")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    from windcontrol.cli import app

    out = tmp_path_factory.mktemp("full-range")
    r = CliRunner().invoke(app, ["study", "full-range", "--quick", "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out, json.loads((out / "results.json").read_text())


def _row(rows, key):
    hits = [r for r in rows if key in r["claim"]]
    assert len(hits) == 1, (key, [r["claim"] for r in rows])
    return hits[0]


def test_findings_cover_every_rule(quick):
    out, res = quick
    rows = check_findings(res["findings"])
    for key in SUPERVISOR_RULES + YAW_RULES:
        r = _row(rows, key)
        assert r["source"].startswith("Bottasso 2007")
    assert any("constant rotor speed loses energy" in r["claim"] for r in rows)
    html = (out / "report.html").read_text()
    assert html.index("Findings") < html.index("Supervisor transitions")  # near the top
    for name in ("timeline.png", "grid_loss.png", "power_curves.png", "findings.csv", "transitions.csv"):
        assert (out / name).exists(), name


def test_the_rules_hold_on_the_quick_run(quick):
    _, res = quick
    rows = res["findings"]
    # the rules the scenario drives must hold; only these two may be not attempted (reasons in the table)
    for key in SUPERVISOR_RULES + YAW_RULES:
        r = _row(rows, key)
        if key in ("on overspeed", "on vibrations"):
            assert r["holds"] in (True, NOT_ATTEMPTED) and (r["holds"] is True or r["reason"])
        else:
            assert r["holds"] is True, r
    # the transitions of the timeline, in the source's order (seed 1, fault reported)
    seq = [(x["from"], x["to"], x["cause"]) for x in res["transitions"][0]]
    assert seq[:4] == [("idling", "start-up", "wind above cut-in"),
                       ("start-up", "power production", "rotor speed above cut-in"),
                       ("power production", "normal shutdown", "wind above cut-out"),
                       ("normal shutdown", "idling", "blades feathered")]
    assert ("power production", "normal shutdown", "wind below cut-in") in seq
    assert seq[-1] == ("power production", "emergency shutdown", "failure")
    # the criterion for the shutdown above cut-out: < 5 % of rated power during the storm
    assert max(res["metrics"]["storm_power_pct"]) < 5.0
    # the yaw cut-in rule (failed before the fix: the 20° calm-wind step realigned at once): not before V̄ > cut-in
    m = res["metrics"]
    assert m["yaw_first_start"] >= m["yaw_cut_in_time"]


def test_energy_rows_match_an_independent_integration(quick):
    """The constant-TSR vs constant-speed deficit at 8.5 m/s, recomputed from the study's own steady power curves with
    scipy's Rayleigh law and Simpson's rule on a 10× finer grid: agreement to 0.05 % points (the study integrates by
    the trapezoid rule on 4001 points; the difference is quadrature error, ≈ 1e-3 % here)."""
    import numpy as np
    from scipy import integrate, stats

    _, res = quick
    c = res["power_curves"]
    v = np.asarray(c["wind"])
    x = np.linspace(v[0], v[-1], 40001)
    f = stats.weibull_min(2.0, scale=8.5 / math.gamma(1.5)).pdf(x)
    e = {k: integrate.simpson(np.interp(x, v, np.asarray(c[k])) * f, x=x) for k in c if k != "wind"}
    row = next(r for r in res["energy"] if r["strategy"] == "constant speed (rated)")
    assert row["deficit_pct_8.5"] == pytest.approx(100 * (1 - e["constant speed (rated)"] / e["constant TSR"]),
                                                   abs=0.05)
    assert row["deficit_pct_8.5"] > 0  # the source's power deficit of constant speed


def test_settings_validation():
    with pytest.raises(ConfigError, match=r"settings.grid_loss_after: expected below hold_end = 100 s, found 200 s"):
        fr.FullRangeSettings(hold_end=100.0, grid_loss_after=200.0)
    with pytest.raises(ConfigError, match=r"settings.seeds: expected an integer >= 1, found 0"):
        fr.FullRangeSettings(seeds=0)
    q = fr.FullRangeSettings.quick()
    assert q.duration < fr.FullRangeSettings().duration and q.seeds == 1
