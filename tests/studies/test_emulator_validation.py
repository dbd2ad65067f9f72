"""The emulator validation study at reduced size (``quick``: two loads, four load steps; ≈ 25 s of real time
against a virtual rig process)."""

from __future__ import annotations

import json

import pytest

from windcontrol.emulator.reference import steady_state
from windcontrol.errors import ConfigError
from windcontrol.models.turbine import load_turbine
from windcontrol.studies import emulator_validation as E


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("emulator-study")
    stages = []
    res = E.run(E.ValidationSettings.quick(), out, progress=stages.append)
    return res, out, stages


def test_steady_state_matches_turbine_model(study):
    """Each load at 9 m/s: speed, TSR, rpm, frequency within 1 % of ``reference.steady_state`` (the issue's figure
    for speed; they are all ω times a constant), voltage, current and torque within 2 % (one meter each, 0.2 %
    noise, plus the model's L and R_g), power within 3 % (two meters); no trip."""
    res, _, _ = study
    t = load_turbine("small300w")
    assert [r["load"] for r in res.steady] == [1.0, 12.0]
    for r in res.steady:
        ss = steady_state(t, 9.0, r["load"])
        assert r["omega_model"] == pytest.approx(ss["omega"], rel=1e-12)
        for k in ("omega", "tsr", "frequency"):
            assert r[f"{k}_emulator"] == pytest.approx(ss[k], rel=0.01), (r["load"], k)
        assert r["rpm_emulator"] == pytest.approx(ss["omega"] * 30 / 3.141592653589793, rel=0.01)
        for k in ("voltage_ll", "current", "torque"):
            assert r[f"{k}_emulator"] == pytest.approx(ss[k], rel=0.02), (r["load"], k)
        assert r["power_emulator"] == pytest.approx(ss["power"], rel=0.03)
        assert not r["tripped"]


def test_load_steps_track_the_model_only_with_compensation(study):
    """With compensation and inertia emulation the speed follows the model's J_t transient (RMS within 5 % of the
    step, end speed within 1 %); without, the friction leaves it well off (RMS > 10 % of the step, end speed
    lower than the model's)."""
    res, _, _ = study
    assert len(res.steps) == 4
    for r in res.steps:
        assert not r["tripped"], r["case"]
        if r["compensation"]:
            assert r["track_rms_pct_of_step"] < 5.0, r
            assert abs(r["end_error_pct"]) < 1.0, r
        else:
            assert r["track_rms_pct_of_step"] > 10.0, r
            assert r["end_error_pct"] < -1.0, r


def test_report_and_files_exist(study):
    res, out, stages = study
    assert res.report_path == out / "report.html"
    html = res.report_path.read_text()
    assert "Emulator vs model" in html and 'id="fig-steady_state"' in html and 'id="fig-load_steps"' in html
    for name in ("steady_state.csv", "load_steps.csv", "steady_state.png", "load_steps.png"):
        assert (out / name).stat().st_size > 0
    data = json.loads((out / "results.json").read_text())
    assert len(data["steady"]) == 2 and len(data["steps"]) == 4
    assert stages[0] == "steady state 1 Ω" and stages[-1] == "report"


def test_bad_settings_are_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"loads: expected values of the load bank .* found 5\.0"):
        E.ValidationSettings(loads=(5.0,))
    with pytest.raises(ConfigError, match=r"wind: expected 3–20 m/s, found 30\.0"):
        E.ValidationSettings(wind=30.0)
    with pytest.raises(ConfigError, match=r"settings: expected ValidationSettings, found dict"):
        E.run({}, tmp_path)
