"""The predictive and cyclic-pitch study end to end (issue 13): `windcontrol study predictive --quick` through the
CLI, the findings table against the numbers it is judged on, the report, and bad input. The claims themselves are
tested at their source (tests/control/test_mpc.py, test_rapc.py, test_ipc.py); here the study must judge them
from its own numbers correctly."""

from __future__ import annotations

import csv
import json
import math

import pytest
from typer.testing import CliRunner

from windcontrol.cli import app
from windcontrol.errors import ConfigError
from windcontrol.studies import predictive_study as ps

# the smallest sizes the settings accept (16 s EOG, 12 s cyclic, one 40 s turbulent record), a 2 x 1 PID grid
_SMALL = {"eog_duration": 16.0, "rapc_duration": 20.0, "pid_omega_n": (0.45, 0.6), "pid_zeta": (0.7,),
          "pid_seeds": 1, "cyclic_duration": 12.0, "turbulent_duration": 40.0, "turbulent_seeds": 1}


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
    f = {r["claim"]: r["holds"] for r in j["findings"]}
    assert len(f) == 15 and all(isinstance(v, bool) for v in f.values())
    e = j["eog"]
    assert f["NMPC lowers the EOG tracking cost against the LQR"] == (e["cost_nmpc"]["total"] < e["cost_lqr"]["total"])
    ch = e["checks"]["nmpc"]
    assert f["NMPC respects input and rate bounds in every step"] == (ch["bound_violation"] <= 1e-9
                                                                      and ch["rate_violation"] <= 1e-9)
    ri, rn = j["rapc"]["iced"], j["rapc"]["nominal"]
    assert f["RAPC beats the reference LQR off-design (iced rotor)"] == (ri["err_rapc"] < ri["err_lqr"])
    assert f["RAPC beats a tuned PID off-design (iced rotor)"] == (ri["err_rapc"] < ri["err_pid"])
    assert f["Nominal rotor: the difference RAPC vs LQR is small"] == (abs(rn["err_rapc"] / rn["err_lqr"] - 1) < 0.1)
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
    assert len(rows) == 15 and {r["holds"] for r in rows} <= {"yes", "NO"}
    assert "Findings: the source" in html and "Software versions" in html and "Settings and seeds" in html


@pytest.mark.parametrize("kw, field", [
    ({"eog_duration": 10.0}, "settings.eog_duration"), ({"cyclic_duration": 5.0}, "settings.cyclic_duration"),
    ({"rapc_duration": float("nan")}, "settings.rapc_duration"), ({"seed": -1}, "settings.seed"),
    ({"pid_omega_n": ()}, "settings.pid_omega_n"), ({"pid_seeds": 0}, "settings.pid_seeds"),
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
    assert len(q.pid_omega_n) * len(q.pid_zeta) < len(full.pid_omega_n) * len(full.pid_zeta)
