"""The emulator validation study at reduced size (``quick``: two loads, seven load steps (two with the source-like
slow PI), two 6 s turbulent-wind
runs; ≈ 30 s of real time against a virtual rig process)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.integrate

from windcontrol.emulator.loop import EmulatorConfig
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
    assert len(res.steps) == 7
    for r in res.steps:
        assert not r["tripped"], r["case"]
        if not r["inertia_emulation"] or r["source_pi"]:  # the source-like PI is judged in the findings
            continue
        if r["compensation"]:
            assert r["track_rms_pct_of_step"] < 5.0, r
            assert abs(r["end_error_pct"]) < 1.0, r
        else:
            assert r["track_rms_pct_of_step"] > 10.0, r
            assert r["end_error_pct"] < -1.0, r


def test_load_step_without_inertia_emulation_follows_the_rig_inertia(study):
    """Without inertia emulation (compensation on) the rig answers the 3 → 1.5 Ω step with its own 0.864 kg m²:
    its speed follows the J_rig transient (RMS < 5 % of the step, as the emulated cases follow J_t) and misses the
    J_t one (RMS > 5 % and over 3 × the emulated case's; seen ≈ 11 % vs ≈ 1.3 %). The emulated case, conversely,
    is off the J_rig transient (> 5 %, seen ≈ 8 %)."""
    res, _, _ = study
    off = next(r for r in res.steps if not r["inertia_emulation"])
    on = next(r for r in res.steps if r["inertia_emulation"] and r["compensation"] and r["load_to"] == off["load_to"])
    assert not off["tripped"]
    assert off["track_rms_pct_of_step_rig"] < 5.0, off
    assert off["track_rms_pct_of_step"] > 5.0 and off["track_rms_pct_of_step"] > 3.0 * on["track_rms_pct_of_step"]
    assert on["track_rms_pct_of_step_rig"] > 5.0, on


def test_turbulent_wind_tracked_with_inertia_emulation_only(study):
    """Kaimal wind (class B at 9 m/s: σ ≈ 1.7 m/s) for 6 s: with inertia emulation the rig's speed follows the
    simulated 1.81 kg m² turbine (correlation > 0.98, its speed spread within 0.8–1.25 × the simulation's; seen
    0.999 and 0.99, RMS ≈ 10 % of the simulated speed's std), without it the rig's lighter shaft swings about
    twice as far (spread > 1.3 ×; J_t/J_rig ≈ 2.1) and the RMS error is more than twice the emulated run's (seen
    ≈ 15 ×). Without emulation the rig is closer to the J_rig simulation than to the J_t one."""
    res, _, _ = study
    on, off = res.turbulence
    assert on["inertia_emulation"] and not off["inertia_emulation"]
    assert not on["tripped"] and not off["tripped"]
    assert on["wind_std"] == pytest.approx(off["wind_std"], rel=0.1) and on["wind_std"] > 0.8
    assert on["rms_error"] < 0.5 * off["rms_error"]
    assert on["correlation"] > 0.98
    assert 0.8 < on["std_ratio"] < 1.25
    assert off["std_ratio"] > 1.3
    assert off["rms_error_rig_model"] < off["rms_error"]
    tr = res.turbulence_traces[0]
    assert tr["t"].size > 400 and np.ptp(tr["wind"]) > 2.0


def test_simulated_turbine_against_scipy_and_the_jax_models():
    """The study's reference turbine (RK4 on the loop's ticks, the float cq table and PMSG formulas) against
    scipy's solve_ivp on the library's JAX models (aero.torque_aero, generator.pmsg_operating_point) for a wind
    step 8 → 10 m/s at 1 s from an off-equilibrium start: within 0.2 % (the cq table's linear interpolation on a
    0.005 λ grid)."""
    import jax

    from windcontrol.emulator.reference import circuit_of
    from windcontrol.models.aero import torque_aero
    from windcontrol.models.generator import pmsg_operating_point

    tb = load_turbine("small300w")
    t = np.arange(0.0, 16.0, 0.01)
    u = np.where(t < 1.0, 8.0, 10.0)
    sim = E.simulate_turbine(tb, t, u, 2.0, 40.0)
    circ, J = circuit_of(tb), 1.81

    net = jax.jit(lambda w, v: torque_aero(tb.cp_model, w, v, 0.0, tb.radius, tb.rho)
                  - pmsg_operating_point(circ, w, 2.0).torque)

    def f(_t, x, v):
        return [float(net(float(x[0]), v)) / J]

    a = scipy.integrate.solve_ivp(f, (0.0, 1.0), [40.0], args=(8.0,), rtol=1e-8, atol=1e-8, dense_output=True)
    b = scipy.integrate.solve_ivp(f, (1.0, 16.0), a.y[:, -1], args=(10.0,), rtol=1e-8, atol=1e-8,
                                  dense_output=True)
    for tq in (0.5, 1.0, 2.0, 4.0, 8.0, 15.99):
        ref = (a if tq <= 1.0 else b).sol(tq)[0]
        k = int(round(tq / 0.01))
        assert sim[k] == pytest.approx(ref, rel=2e-3), tq
    assert sim[-1] - sim[100] > 5.0  # the step is resolved: the rotor has run up well past its 1 s speed


def test_report_and_files_exist(study):
    res, out, stages = study
    assert res.report_path == out / "report.html"
    html = res.report_path.read_text()
    assert "Emulator vs model" in html and 'id="fig-steady_state"' in html and 'id="fig-load_steps"' in html
    assert 'id="fig-turbulence"' in html and "Rig speed vs the simulated turbine" in html
    for name in ("steady_state.csv", "load_steps.csv", "turbulence.csv", "steady_state.png", "load_steps.png",
                 "turbulence.png"):
        assert (out / name).stat().st_size > 0
    data = json.loads((out / "results.json").read_text())
    assert len(data["steady"]) == 2 and len(data["steps"]) == 7 and len(data["turbulence"]) == 2
    assert stages[0] == "steady state 1 Ω" and stages[-1] == "report"


def test_bad_settings_are_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"loads: expected values of the load bank .* found 5\.0"):
        E.ValidationSettings(loads=(5.0,))
    with pytest.raises(ConfigError, match=r"wind: expected 3–20 m/s, found 30\.0"):
        E.ValidationSettings(wind=30.0)
    with pytest.raises(ConfigError, match=r"settings: expected ValidationSettings, found dict"):
        E.run({}, tmp_path)
    with pytest.raises(ConfigError, match=r"turbulence_time: expected 0 \(none\) or 3–120 s, found 1\.0"):
        E.ValidationSettings(turbulence_time=1.0)
    with pytest.raises(ConfigError, match=r"turbulence_load: expected a value of the load bank .* found 5\.0"):
        E.ValidationSettings(turbulence_load=5.0)


def test_findings_read_back(study):
    """Issue 24 item 5: the quick run's findings (shared shape) state the source's claims, the PI asymmetry among
    them, and say that the steady-state comparison is against windcontrol's own model."""
    from windcontrol.studies.findings import check_findings

    res, out, _ = study
    rows = check_findings(json.loads((out / "results.json").read_text())["findings"])
    claims = " | ".join(r["claim"] for r in rows)
    for key in ("matches the turbine very closely", "load increase overshoots", "steady error persists",
                "ten times too slow", "active compensation", "without inertia emulation"):
        assert key in claims, key
    steady = next(r for r in rows if "very closely" in r["claim"])
    assert "windcontrol's own turbine model" in steady["quantity"] and "wind-tunnel" in steady["quantity"]
    assert steady["holds"] is True  # the same tolerances as test_steady_state_matches_turbine_model
    for r in rows:
        assert r["source"].startswith("Derricott & Hanson")
    src = [r for r in res.steps if r["source_pi"]]
    assert len(src) == 2 and all(r["ki"] == pytest.approx(0.1 * EmulatorConfig().ki) for r in src)
    html = (out / "report.html").read_text()
    assert html.index("Findings") < html.index("Steady state at")


def test_error_shape_on_analytic_responses():
    """Overshoot and settling against closed forms: a first-order error e^(−t/τ) settles into 10 % of its peak at
    τ ln 10 with no overshoot; the error 1 − y of a second-order step (ζ = 0.3) overshoots past zero by
    exp(−πζ/√(1 − ζ²)) = 37.2 %. Tolerances: one sample of the 1 ms grid; 0.1 % points (the sampled extremum)."""
    import math

    t = np.arange(0.0, 10.0, 1e-3)
    tau = 0.5
    s = E.error_shape(t, 2.0 * np.exp(-t / tau))
    assert s["peak"] == 2.0 and s["overshoot_pct"] == 0.0
    assert s["settle_time"] == pytest.approx(tau * math.log(10), abs=1e-3)
    z, wn = 0.3, 6.0
    wd = wn * math.sqrt(1 - z * z)
    y = 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    s = E.error_shape(t, -(1 - y))  # a negative error (measured torque above its reference)
    assert s["peak"] == -1.0
    assert s["overshoot_pct"] == pytest.approx(100 * math.exp(-math.pi * z / math.sqrt(1 - z * z)), abs=0.1)
    assert E.error_shape(t, np.ones_like(t))["settle_time"] == math.inf  # a steady error: never settles
    assert E.error_shape(t, 0.01 * np.ones_like(t), floor=0.05)["settle_time"] == 0.0  # inside the noise floor
