"""The predictive and cyclic-pitch study end to end (issues 13, 24): `windcontrol study predictive --quick` through
the CLI, the findings table (the shared shape, read back with check_findings) against the numbers it is judged on,
the PID optimised on the comparison's criterion, the two-consecutive-EOG comparison of all four controllers, the
report, and bad input. The claims themselves are tested at their source (tests/control/test_mpc.py, test_rapc.py,
test_ipc.py); here the study must judge them from its own numbers correctly."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from windcontrol.cli import app
from windcontrol.errors import ConfigError
from windcontrol.studies import predictive as pr
from windcontrol.studies import predictive_study as ps
from windcontrol.studies.findings import check_findings

# the smallest sizes the settings accept (27 s for the two EOGs, 12 s cyclic, one 40 s turbulent record) and the
# smallest PID optimisation (a population of 6 for one generation, 2 gradient iterations, on one 20 s record)
_SMALL = {"eog_duration": 27.0, "rapc_duration": 20.0, "pid_seeds": 1, "pid_de_popsize": 2, "pid_de_maxiter": 1,
          "pid_local_maxiter": 2, "cyclic_duration": 12.0, "turbulent_duration": 40.0, "turbulent_seeds": 1}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("predictive")
    stages, kept = [], []
    real_run = ps.run

    def spy(settings, out_dir, progress=None):
        def on(stage):
            stages.append(stage)
            if progress is not None:
                progress(stage)

        res = real_run(ps.PredictiveSettings(seed=settings.seed, **_SMALL), out_dir, progress=on)
        kept.append(res)
        return res

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ps, "run", spy)
        r = CliRunner().invoke(app, ["study", "predictive", "--quick", "--seed", "3", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert stages == list(ps.STAGES)
    return kept[0], out


def test_findings_follow_from_the_numbers(study):
    """Every finding's verdict, recomputed here from results.json with the stated criterion (an independent
    reading of the numbers, not the study's code path)."""
    res, out = study
    j = json.loads((out / "results.json").read_text())
    rows = check_findings(j["findings"])  # the shared shape: every key, a source, a reason where it does not hold
    assert all(r["source"].startswith("Bottasso 2007, Part II, '") for r in rows)
    f = {r["claim"]: r["holds"] for r in rows}
    assert len(f) == 19 and all(isinstance(v, bool) for v in f.values())
    e = j["eog"]
    assert e["case"].startswith("two consecutive EOGs")
    c = {k: e[f"cost_{k}"]["total"] for k in ("pid", "lqr", "nmpc", "rapc")}
    assert f["Strong gusts: NMPC lowers the tracking cost against the LQR"] == (c["nmpc"] < c["lqr"])
    key = "Strong gusts: significant advantage of the model-based controllers (LQR, NMPC, RAPC) over the PID"
    assert f[key] == (max(c["lqr"], c["nmpc"], c["rapc"]) < c["pid"])
    key = "Strong gusts: the non-linear and adaptive controllers (NMPC, RAPC) beat the reference LQR"
    assert f[key] == (max(c["nmpc"], c["rapc"]) < c["lqr"])
    ch = e["checks"]["nmpc"]
    assert f["NMPC respects input and rate bounds in every step"] == (ch["bound_violation"] <= 1e-9
                                                                      and ch["rate_violation"] <= 1e-9)
    ri, rn = j["rapc"]["iced"], j["rapc"]["nominal"]
    assert f["RAPC beats the reference LQR off-design (iced rotor)"] == (ri["err_rapc"] < ri["err_lqr"])
    assert f["RAPC beats a tuned PID off-design (iced rotor)"] == (ri["err_rapc"] < ri["err_pid"])
    assert f["Nominal rotor: the difference RAPC vs LQR is small"] == (abs(rn["err_rapc"] / rn["err_lqr"] - 1) < 0.1)
    key = "Nominal rotor: a well-tuned PID is hard to beat — neither LQR nor RAPC very significantly outperforms it"
    assert f[key] == (min(rn["err_lqr"], rn["err_rapc"]) >= 0.5 * rn["err_pid"])
    key = "Nominal rotor: the differences between PID, LQR and RAPC are less pronounced than off-design"
    assert f[key] == (rn["err_pid"] / min(rn["err_lqr"], rn["err_rapc"])
                      < ri["err_pid"] / min(ri["err_lqr"], ri["err_rapc"]))
    for r in rows:  # a claim that does not hold keeps its numbers and a one-line reason
        assert r["holds"] is True or (r["reason"] and "\n" not in r["reason"] and r["value"]), r
    rows = {r["design"]: r for r in j["cyclic"]["rows"]}
    a, c, col = rows["periodic"], rows["averaged"], rows["collective"]
    key = [k for k in f if k.startswith("Cyclic pitch: (c) slightly worse — on the designs' criterion")][0]
    assert f[key] == (a["orbit cost [1/s]"] < c["orbit cost [1/s]"] < 1.01 * a["orbit cost [1/s]"])
    assert f["Cyclic pitch: (c) slightly worse — 1P loads at equal weights"] == (c["1P p2p run [MN m]"]
                                                                               > a["1P p2p run [MN m]"])
    assert f["Cyclic pitch: clear 1P reduction against collective, at more pitch duty"] == (
        a["1P p2p run [MN m]"] < 0.5 * col["1P p2p run [MN m]"]
        and a["pitch duty run [deg/s]"] > col["pitch duty run [deg/s]"])
    turb = {(r["variant"], r["design"]): r for r in j["cyclic"]["turbulent"]}
    assert len(turb) == 8 and j["cyclic"]["turbulent_seeds"] == [3]
    fb = {k: turb[("feedback only", k)] for k in ("periodic", "sampled", "averaged", "collective")}
    ff = {k: turb[("closed-loop feed-forward", k)] for k in ("periodic", "sampled", "averaged")}
    for q, name in (("RMS M [MN m]", "RMS"), ("DEL10 M [MN m]", "DEL10"), ("cost [1/s]", "cost")):
        assert fb["averaged"][f"{name} vs (a) [%]"] == pytest.approx(
            100 * (fb["averaged"][q] / fb["periodic"][q] - 1), rel=1e-9, abs=1e-12)
    key = [k for k in f if k.startswith("Cyclic pitch in turbulence: (a) and (b) alike")][0]
    assert f[key] == all(fb["periodic"][q] < fb["sampled"][q] < fb["averaged"][q] < 1.02 * fb["periodic"][q]
                         for q in ("RMS M [MN m]", "cost [1/s]"))
    key = [k for k in f if k.startswith("Cyclic pitch in turbulence, with the feed-forward")][0]
    exc_b = ff["sampled"]["RMS M [MN m]"] / ff["periodic"]["RMS M [MN m]"] - 1
    exc_c = ff["averaged"]["RMS M [MN m]"] / ff["periodic"]["RMS M [MN m]"] - 1
    assert f[key] == (0.0 < exc_c < 0.02 and abs(exc_b) < 0.5 * exc_c)  # one record: "every record" is this one
    assert f["Cyclic pitch in turbulence: clear load reduction against collective"] == (
        fb["collective"]["RMS M [MN m]"] > 1.3 * fb["periodic"]["RMS M [MN m]"]
        and fb["collective"]["DEL10 M [MN m]"] > 1.3 * fb["periodic"]["DEL10 M [MN m]"])
    (vs, vc), (es, ec) = j["cyclic"]["shear_true"], j["cyclic"]["shear_estimate"]
    assert f["The rotor as a sensor: vertical and horizontal shear from the blade loads"] == (
        abs(es / vs - 1) < 0.1 and abs(ec / vc - 1) < 0.1)
    # the numbers are the comparisons' own (no rounding in results.json) and the run used the CLI's seed
    assert j["settings"]["seed"] == 3 and res.settings.seed == 3
    assert math.isfinite(a["orbit cost [1/s]"]) and a["feed-forward iterations"] >= 1


def test_report_has_every_section_figure_and_table(study):
    res, out = study
    html = res.report_path.read_text()
    for name in ("eog", "rapc", "cyclic", "tradeoff", "turbulent"):
        assert (out / f"{name}.png").stat().st_size > 1000 and f"fig-{name}" in html
    for name in ("findings", "eog", "rapc", "cyclic", "cyclic_turbulent"):
        assert (out / f"{name}.csv").exists()
    with open(out / "findings.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 19 and {r["holds"] for r in rows} <= {"yes", "NO"}
    assert all(r["source"] for r in rows) and all(r["reason"] for r in rows if r["holds"] == "NO")
    assert "Findings: the source" in html and "Software versions" in html and "Settings and seeds" in html
    # the findings table comes before the first section of numbers
    assert html.index("Findings: the source") < html.index("two consecutive extreme operating gusts")


@pytest.mark.parametrize("kw, field", [
    ({"eog_duration": 10.0}, "settings.eog_duration"), ({"cyclic_duration": 5.0}, "settings.cyclic_duration"),
    ({"rapc_duration": float("nan")}, "settings.rapc_duration"), ({"seed": -1}, "settings.seed"),
    ({"pid_de_popsize": 0}, "settings.pid_de_popsize"), ({"pid_seeds": 0}, "settings.pid_seeds"),
    ({"pid_local_maxiter": True}, "settings.pid_local_maxiter"), ({"eog_duration": 26.0}, "settings.eog_duration"),
    ({"cp_factor": 0.0}, "settings.cp_factor"), ({"pitch_rate_deg_s": True}, "settings.pitch_rate_deg_s"),
    ({"turbulent_duration": 30.0}, "settings.turbulent_duration"), ({"turbulent_seeds": 0}, "settings.turbulent_seeds"),
    ({"turbulent_seeds": True}, "settings.turbulent_seeds"),
])
def test_settings_errors(kw, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        ps.PredictiveSettings(**kw)


def test_run_errors(tmp_path):
    with pytest.raises(ConfigError, match="settings: expected PredictiveSettings"):
        ps.run({"seed": 1}, tmp_path)
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ConfigError, match="out: expected a writable folder"):
        ps.run(ps.PredictiveSettings.quick(), f)
    with pytest.raises(ConfigError, match="nosuch"):
        ps.run(ps.PredictiveSettings(turbine="nosuch"), tmp_path / "o")


def test_quick_settings_are_valid_and_smaller():
    q, full = ps.PredictiveSettings.quick(5), ps.PredictiveSettings(seed=5)
    assert q.seed == 5 and q.eog_duration < full.eog_duration and q.cyclic_duration < full.cyclic_duration
    assert q.turbulent_duration < full.turbulent_duration and q.turbulent_seeds < full.turbulent_seeds
    assert q.pid_de_popsize * q.pid_de_maxiter < full.pid_de_popsize * full.pid_de_maxiter
    assert q.pid_local_maxiter < full.pid_local_maxiter


def test_pid_is_optimised_on_the_comparison_criterion(study):
    """The PID comes from tuning.pid.optimize_pid with the regulation criterion's terms (speed error and tower
    motion, nothing else), on a tuning record other than the evaluation's; its optimised cost is no worse than the
    pole-placement PI it starts from (the optimiser keeps the best point, and the start is in its population)."""
    res, _ = study
    p = res.pid
    assert p["method"].startswith("tuning.pid.optimize_pid")
    assert p["weights"] == {"tower": 1.0, "blade": 0.0, "speed": 1.0, "pitch_rate": 0.0, "power": 0.0}
    assert p["tuning_seeds"] == [103] and res.settings.seed == 3  # seed + 100: not the evaluation record
    assert p["cost"] <= p["cost_pole_placement"] + 1e-12
    assert len(p["factors_kp_ki_kd"]) == 3


def test_two_consecutive_eogs_cover_all_four_controllers(study):
    """Two EOGs back to back: the wind record is the sum of two IEC EOGs (the second starting as the first ends,
    recomputed here from windcontrol.models.wind.eog), all four controllers ran on it, and every cost is the same
    measure (the tracking cost on the LQR's weights: speed + tower + torque + pitch terms sum to the total)."""
    res, out = study
    tr = res.traces["eog"]
    assert set(tr) >= {"pid", "lqr", "nmpc", "rapc"}
    from windcontrol.models import wind as W
    from windcontrol.models.turbine import load_turbine

    t = load_turbine("nrel5mw")
    args = (15.0, "B", "I", 2 * t.radius, t.hub_height)
    one, two = W.eog(*args, 5.0, 27.0, 0.01), W.eog(*args, 15.5, 27.0, 0.01)
    expect = np.asarray(one.values) + np.asarray(two.values) - 15.0
    got = np.asarray(tr["nmpc"]["wind"])
    n = min(got.size, expect.size)
    np.testing.assert_allclose(got[:n], expect[:n], rtol=0, atol=1e-9)  # the logged wind is the record itself
    # two real gusts: each peaks at V_hub + 2·0.37·V_gust (shape −2 at mid-gust), V_gust ≈ 6 m/s here → ≈ +4.4 m/s
    tt = np.arange(expect.size) * 0.01
    peaks = [expect[(tt >= a) & (tt < a + 10.5)].max() for a in (5.0, 15.5)]
    assert min(peaks) > 15.0 + 3.0
    j = json.loads((out / "results.json").read_text())["eog"]
    for k in ("pid", "lqr", "nmpc", "rapc"):
        c = j[f"cost_{k}"]
        assert c["total"] == pytest.approx(c["speed"] + c["tower"] + c["torque"] + c["pitch"], rel=1e-12)
        assert math.isfinite(j["regulation"][k]) and j["regulation"][k] > 0


def test_double_eog_needs_room_for_two_gusts():
    from windcontrol.errors import ConfigError as CE
    from windcontrol.models.turbine import load_turbine

    with pytest.raises(CE, match=r"duration: expected at least t_gust \+ 21 s = 26 s"):
        pr.double_eog(load_turbine("nrel5mw"), 15.0, 5.0, 20.0, 0.01)
