"""Crane-swing study (SPEC §7): the source's qualitative results as inequalities on the computed numbers, and
bad settings. One reduced-size run (``CraneSettings.quick()``, seeded) is shared by the tests."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from windcontrol.errors import ConfigError
from windcontrol.models.hydraulic import load_crane
from windcontrol.studies import crane
from windcontrol.studies.findings import check_findings


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    """The quick study run through the CLI (``windcontrol study crane --quick --seed 1 --out DIR``); ``crane.run``
    is wrapped to record the stages and keep the result object."""
    from typer.testing import CliRunner

    from windcontrol.cli import app

    out = tmp_path_factory.mktemp("crane")
    stages, kept = [], []
    real_run = crane.run

    def spy(settings, out_dir, progress=None, spec=None):
        def on(stage):
            stages.append(stage)
            if progress is not None:
                progress(stage)

        res = real_run(settings, out_dir, progress=on, spec=spec)
        kept.append(res)
        return res

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(crane, "run", spy)
        r = CliRunner().invoke(app, ["study", "crane", "--quick", "--seed", "1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert stages == list(crane.STAGES)
    assert kept[0].settings == crane.CraneSettings.quick(seed=1)
    return kept[0]


def _row(rows, **kw):
    hits = [r for r in rows if all(r[k] == v for k, v in kw.items())]
    assert len(hits) == 1, kw
    return hits[0]


def test_report_written(result):
    assert result.report_path.exists()
    html = result.report_path.read_text()
    for word in ("LQpmin", "GS LQIreset", "LPV", "RLS", "overshoot_pct"):
        assert word in html
    assert (result.report_path.parent / "results.json").exists()
    for name in ("pressures", "steps", "inertia", "sequence", "estimators", "mass"):  # windcontrol.plotting.crane
        assert (result.report_path.parent / f"{name}.png").stat().st_size > 1000 and f"fig-{name}" in html


def test_lqpmin_avoids_cavitation_where_lq_cavitates(result):
    """Same step at the design mass: plain LQ cavitates (lower pressure < 0.3 bar for > 0.05 s) while LQpmin
    keeps the lower pressure above a 1 bar floor (observed: LQ ~0.02 bar / 0.3 s, LQpmin ~3 bar)."""
    rows = result.fixed["rows"]
    lq, lqp = _row(rows, controller="LQ"), _row(rows, controller="LQpmin")
    assert lq["cavitation_s"] > 0.05 and lq["p_min_bar"] < 0.3
    assert lqp["cavitation_s"] == 0.0 and lqp["p_min_bar"] > 1.0


def test_integral_action_removes_steady_error(result):
    """LQpmin has a steady-state error (source Fig. 7.3); LQI/LQIreset reduce it by at least half."""
    rows = result.fixed["rows"]
    e_p = abs(_row(rows, controller="LQpmin")["steady_error_pct"])
    for k in ("LQI", "LQIreset"):
        assert abs(_row(rows, controller=k)["steady_error_pct"]) < 0.5 * e_p
    assert e_p > 2.0


def test_report_numbers_and_findings(result):
    """The report states overshoot, settling time, residual oscillation, minimum pressure and estimation RMS, and
    a findings table; every claim of the source holds on this run (the 'caveat' row is a shortcoming, checked
    separately below)."""
    out = result.report_path.parent
    html = result.report_path.read_text()
    for word in ("overshoot_pct", "settling_s", "residual_deg_s", "osc_bar", "p_min_bar", "rms_before_deg_s",
                 "rms_active_pct", "Findings"):
        assert word in html, word
    for f in ("findings.csv", "inertia_range.csv", "small_step.csv", "poles.csv"):
        assert (out / f).exists(), f
    saved = json.loads((out / "results.json").read_text())
    assert saved["findings"] == result.findings
    rows = check_findings(saved["findings"])  # the shared shape: every key, a source, a reason where it fails
    assert all(r["source"].startswith("Andersson & Majuri 2012, §") for r in rows)
    claims = [r for r in rows if not r["claim"].startswith("caveat")]
    assert len(claims) >= 11
    # the source's claims this study finds NOT to hold, each with its numbers and a reason (tests below)
    expected_no = {"fixed LQIreset becomes unstable at minimum inertia — linear design model, gains as simulated",
                   "fixed LQIreset becomes unstable at minimum inertia — non-linear plant",
                   "LPV is stable but slightly slower than the gain-scheduled LQIreset — the study's LPV (with x5)"}
    assert {r["claim"] for r in claims if r["holds"] is not True} == expected_no
    for r in rows:
        assert r["holds"] is True or r["reason"], r
    # the findings table is the report's first table
    assert html.index("Findings: the source") < html.index("Designs")


def test_fixed_lqireset_badly_damped_at_minimum_inertia(result):
    """Source: the fixed LQIreset "becomes unstable when reaching minimum inertia".

    Design model (gains as simulated, x5 blend at the reference pressures): at the minimum mass the fixed gain
    is stable but its least-damped pole has ζ < 0.1 (observed 0.042 at 11.8 Hz) where the gain-scheduled one has
    ζ > 0.5; the same LQI design without the x5 penalty is unstable there (spectral radius > 1, observed 1.105).

    Non-linear plant, lever step and release at the minimum mass: after the release the load pressure rings at
    the loop mode. Over 0.5–1 s after the release its 4–30 Hz RMS is over 10× the gain-scheduled controller's in
    the same run (observed 28×, and 42–70× for seeds 2–4), and the damping ratio estimated from the decay is below
    0.1 (observed 0.013; 0.016–0.030 for seeds 2–4): badly damped, not unstable — stated as found."""
    poles = result.design["poles"]
    md = result.design["m_design"]
    fixed, gs, plain = poles["fixed LQIreset"], poles["GS LQIreset"], poles["fixed LQIreset (no x5)"]
    assert fixed[0]["m"] == min(p["m"] for p in fixed)
    assert fixed[0]["radius"] < 1.0 and fixed[0]["zeta_min"] < 0.1
    assert gs[0]["zeta_min"] > 0.5
    assert plain[0]["radius"] > 1.0
    at_design = min(fixed, key=lambda p: abs(p["m"] - md))
    assert at_design["radius"] < 1.0 and at_design["zeta_min"] > 0.5
    rows = result.inertia["rows"]
    m_lo = min(r["mass_kg"] for r in rows)
    f = _row(rows, controller="fixed LQIreset", mass_kg=m_lo)
    g = _row(rows, controller="GS LQIreset", mass_kg=m_lo)
    assert f["osc_first_bar"] > 10.0 * g["osc_first_bar"]
    assert f["osc_bar"] > 10.0 * g["osc_bar"]
    assert 0.0 < f["osc_zeta"] < 0.1
    # the ringing is the fast pressure mode (design model: 11.8 Hz at mid-stroke), not the slow swing
    assert 8.0 < f["osc_hz"] < 25.0
    # and it is specific to the minimum mass: at the design mass the fixed gain is the scheduled gain
    fd = _row(rows, controller="fixed LQIreset", mass_kg=md)
    assert fd["osc_first_bar"] < 0.5 * f["osc_first_bar"]


def test_fixed_lqireset_linear_and_nonlinear_verdicts_side_by_side(result):
    """Source: unstable at minimum inertia. The report's side-by-side table: linear design model with the gains
    as simulated — stable, badly damped; the same LQI without the x5 blend — unstable; non-linear plant — a
    decaying oscillation (0 < ζ_est < 0.1 near 14.5 Hz): badly damped, not unstable. The two 'becomes unstable'
    findings do not hold, with those numbers in their value and a reason."""
    from windcontrol.studies.crane_findings import fixed_lqireset_verdicts

    v = {r["model"].split(",")[0] + ("" if "without" not in r["model"] else " no x5"): r
         for r in fixed_lqireset_verdicts(result)}
    lin, plain, nl = (v["linear design model"], v["linear design model no x5"],
                      v["non-linear plant (decay after the release)"])
    assert lin["spectral_radius"] < 1.0 and lin["verdict"] == "badly damped"
    assert plain["spectral_radius"] > 1.0 and plain["verdict"] == "unstable"
    assert 0.0 < nl["zeta"] < 0.1 and nl["verdict"] == "badly damped"
    assert 8.0 < nl["f_hz"] < 25.0
    out = result.report_path.parent
    assert (out / "fixed_lqireset_verdicts.csv").exists()
    assert "linear and non-linear verdicts" in result.report_path.read_text()
    f = {r["claim"]: r for r in result.findings}
    a = f["fixed LQIreset becomes unstable at minimum inertia — linear design model, gains as simulated"]
    b = f["fixed LQIreset becomes unstable at minimum inertia — non-linear plant"]
    assert a["holds"] is False and f"{lin['spectral_radius']:.4g}" in a["value"] and "badly damped" in a["reason"]
    assert b["holds"] is False and f"{nl['zeta']:.3g}" in b["value"] and "not unstable" in b["reason"]


def test_open_loop_l90_baseline(result):
    """The original system of the source's Fig. 7.8 (lever → valve openings, no feedback), same step and release
    at every mass. After the release the L90 keeps swinging (the oil column's
    spring against the mass, below the 4 Hz band of the load-pressure measure: observed 2.1–5.6 deg/s RMS from
    1 s after the release) where the GS LQIreset and the LPV settle: their residual swing is under a third of
    L90's at every mass — the source's 'all the controllers damp the system much better than L90' — and their
    rise time within 1.5x of L90's (observed 1.09–1.35x): 'the response is not affected'."""
    from windcontrol.studies.crane_findings import L90, l90_comparison

    rows = result.inertia["rows"]
    md = result.design["m_design"]
    ol = [r for r in rows if r["controller"] == L90]
    assert len(ol) == 5
    assert md in {r["mass_kg"] for r in ol}
    cmp = l90_comparison(result)
    for c in cmp:
        o = _row(rows, controller=L90, mass_kg=c["mass_kg"])
        g = _row(rows, controller="GS LQIreset", mass_kg=c["mass_kg"])
        assert c["GS LQIreset residual / L90"] == pytest.approx(g["residual_deg_s"] / o["residual_deg_s"], rel=1e-12)
        assert c["GS LQIreset residual / L90"] < 1 / 3 and c["LPV residual / L90"] < 1 / 3, c
        assert c["GS LQIreset rise / L90"] < 1.5 and c["LPV rise / L90"] < 1.5, c
        assert o["residual_deg_s"] > 1.0  # the open loop really swings (observed ≥ 2.1 deg/s)
    f = {r["claim"]: r for r in result.findings}
    row = f["the controllers damp the swing much better than the original open-loop system L90"]
    assert row["holds"] is True and row["source"].endswith("Fig. 7.8")
    assert f["the response to the driver is not affected (against L90)"]["holds"] is True
    assert (result.report_path.parent / "l90.csv").exists()
    assert L90 in {r["controller"] for r in result.inertia["sequence_rows"]}


def test_lpv_certified_and_stable_everywhere(result):
    """LMI certificates (every vertex LMI positive definite, both x5 designs and the reference LPV) and grid
    checks: spectral radius < 1 on the affine model (500 points per design; for the x5 LPV also its blends
    wa ∈ [0, 1]) and on the exact discretisations over the whole range; every grid point of the poles table;
    and in simulation the LPV steps settle (finite settling time) at every one of the five masses."""
    for key in ("lpv", "lpv_ref"):
        lp = result.design[key]
        assert lp["status"] == "optimal", key
        assert min(lp["lmi_min_eig"]) > 0.0, key
        assert lp["affine_grid_stable"] and lp["affine_grid_worst_radius"] < 1.0, key
        assert lp["exact_grid_worst_radius"] < 1.0, key
    lp = result.design["lpv"]
    assert len(lp["lmi_min_eig"]) == 4 and len(lp["gamma"]) == 2 and all(g > 0 for g in lp["gamma"])
    assert lp["blend_shares"][0] == 0.0 and lp["blend_shares"][-1] == 1.0
    for name in ("LPV", "LPV (no x5)", "GS LQIreset"):
        assert all(p["radius"] < 1.0 for p in result.design["poles"][name]), name
    for name in ("LPV", "LPV (no x5)"):
        rows = [r for r in result.inertia["rows"] if r["controller"] == name]
        assert len(rows) == 5
        assert all(math.isfinite(r["settling_s"]) for r in rows)


def test_lpv_slower_than_gain_scheduled(result):
    """The source's claim, judged on the stabilising-only LPV without x5 (the source's LPV construction): at
    every one of the five masses (1e6 … 7e6 kg) its settling and rise times exceed the GS LQIreset's by at least
    10 % (observed settling ratio 5.7, 4.5, 1.9, 1.5, 1.26; rise 1.18–6.8×; the same to ±0.02 for seeds 2–4),
    and the GS controller settles with a small residual everywhere. The LPV with x5 is not slower (observed
    settling ratio 0.96–1.0); the findings row says so."""
    rows = result.inertia["rows"]
    masses = sorted({r["mass_kg"] for r in rows})
    assert len(masses) == 5 and masses[0] == 1e6 and masses[-1] == 7e6
    for m in masses:
        lpv = _row(rows, controller="LPV (no x5)", mass_kg=m)
        gs = _row(rows, controller="GS LQIreset", mass_kg=m)
        assert lpv["settling_s"] > 1.1 * gs["settling_s"], m
        assert lpv["rise_s"] > 1.1 * gs["rise_s"], m
        assert math.isfinite(gs["settling_s"]) and gs["residual_deg_s"] < 0.5
    row = [r for r in result.findings if r["claim"].startswith("LPV is slower")]
    assert len(row) == 1 and row[0]["holds"] and "reference design" in row[0]["claim"]


def test_main_lpv_judged_against_the_scheduled_lqireset(result):
    """'LPV stable but slightly slow', judged on the study's own LPV (with x5), not on the degraded reference:
    the verdict follows from the settling ratios LPV / GS recomputed here (criterion: every ratio in (1.1, 3));
    observed 0.96–1.0, so it does not hold, and the reason says the study's LPV is as fast."""
    rows = result.inertia["rows"]
    masses = sorted({r["mass_kg"] for r in rows})
    ratios = [_row(rows, controller="LPV", mass_kg=m)["settling_s"] / _row(rows, controller="GS LQIreset",
                                                                          mass_kg=m)["settling_s"] for m in masses]
    row = {r["claim"]: r for r in result.findings}[
        "LPV is stable but slightly slower than the gain-scheduled LQIreset — the study's LPV (with x5)"]
    assert row["holds"] is (min(ratios) > 1.1 and max(ratios) < 3.0)
    assert row["value"] == ", ".join(f"{x:.3g}" for x in ratios)
    assert row["holds"] is False and "as fast as" in row["reason"]


def test_lpv_x5_does_not_cavitate_where_lpv_without_x5_does(result):
    """The study's LPV penalises the lowest-pressure state x5 (one ℓ2 design per x5 linearisation, blended
    like LQpmin): in the same steps and release it keeps the lowest chamber pressure above 1 bar at every mass
    (observed 4.7, 6.0, 3.5, 2.9, 1.85 bar at 1e6 … 7e6 kg) and in the changing-mass operator sequence
    (observed 1.84 bar), while the reference LPV without x5 cavitates braking the heavier masses (observed at
    4e6, 5.3e6, 7e6 kg: 0.7–1.5 s, p_min ≈ 0 bar). The report says both; the caveat row on the reference LPV
    does not claim it fine. The x5 LPV's ringing after the release at the minimum mass (observed 17.6 vs GS
    0.54 bar) is reported as a caveat."""
    rows = result.inertia["rows"]
    x5 = [r for r in rows if r["controller"] == "LPV"]
    assert len(x5) == 5
    for r in x5:
        assert r["cavitation_s"] == 0.0 and r["p_min_bar"] > 1.0, r["mass_kg"]
    seq = _row(result.inertia["sequence_rows"], controller="LPV")
    assert seq["p_min_bar"] > 1.0
    cav = [r for r in rows if r["controller"] == "LPV (no x5)" and r["cavitation_s"] > 0.0]
    assert cav and all(r["p_min_bar"] < 0.3 for r in cav)  # observed; a fix there must change the report text
    for r in cav:
        gs = _row(rows, controller="GS LQIreset", mass_kg=r["mass_kg"])
        assert gs["cavitation_s"] == 0.0 and gs["p_min_bar"] > 1.0
    html = result.report_path.read_text()
    assert "The LPV with x5 does not cavitate" in html
    assert "Caveat — the reference LPV (no x5) cavitates" in html
    assert "Caveat — the LPV controller cavitates" not in html
    row = [r for r in result.findings if r["claim"].startswith("the LPV with the lowest-pressure state x5")]
    assert len(row) == 1 and row[0]["holds"] is True
    row = [r for r in result.findings if r["claim"].startswith("caveat: the LPV without x5")]
    assert len(row) == 1 and row[0]["holds"] is False
    ring = [r for r in result.findings if r["claim"].startswith("caveat: the LPV with x5")]
    lo = _row(x5, mass_kg=1e6)
    gs_lo = _row(rows, controller="GS LQIreset", mass_kg=1e6)
    assert len(ring) == 1 and ring[0]["holds"] is (lo["osc_first_bar"] < 3.0 * gs_lo["osc_first_bar"])


def test_fixed_lqireset_slow_above_design_mass(result):
    """Source: the fixed LQIreset "is a bit slow for higher inertias than designed for". Small lever step (4 deg/s,
    no valve or pressure limit reached): above the design mass the fixed design settles later than the scheduled
    one (observed 0.50 vs 0.45 s at 5.3e6 kg, 0.59 vs 0.48 s at 7e6 kg; ratios ≥ 1.10 for seeds 1–4). Large
    step (20 deg/s) at the maximum mass: both are limited by the supply pressure — their settling times agree
    within 5 % and neither beats the plant's acceleration limit t90 (analytic, see test_accel_limit_t90)."""
    md = result.design["m_design"]
    small = result.inertia["small_step_rows"]
    above = sorted({r["mass_kg"] for r in small})
    assert above and all(m > md for m in above)
    for m in above:
        f = _row(small, controller="fixed LQIreset", mass_kg=m)
        g = _row(small, controller="GS LQIreset", mass_kg=m)
        assert f["settling_s"] > 1.05 * g["settling_s"], m
        assert f["p_min_bar"] > 1.0 and g["p_min_bar"] > 1.0
    rows = result.inertia["rows"]
    m_hi = max(r["mass_kg"] for r in rows)
    f = _row(rows, controller="fixed LQIreset", mass_kg=m_hi)
    g = _row(rows, controller="GS LQIreset", mass_kg=m_hi)
    assert abs(f["settling_s"] / g["settling_s"] - 1.0) < 0.05
    for r in (f, g):
        assert r["settling_s"] >= r["t90_limit_s"]


def test_velocity_estimators(result):
    """Differentiated position: stable but noisy (error RMS > 2× the known-inertia EKF's, and about equal
    before and after the mass step); EKF with known inertia good everywhere (< 1 deg/s)."""
    rows = result.estimators["rows"]
    diff = _row(rows, estimator="differentiated + 20 rad/s")
    ekf = _row(rows, estimator="EKF (known inertia)")
    assert diff["rms_before_deg_s"] > 2.0 * ekf["rms_before_deg_s"]
    assert diff["rms_after_deg_s"] > 2.0 * ekf["rms_after_deg_s"]
    assert 0.7 < diff["rms_after_deg_s"] / diff["rms_before_deg_s"] < 1.4
    assert ekf["rms_before_deg_s"] < 1.0 and ekf["rms_after_deg_s"] < 1.0


def test_kalman_good_at_fixed_inertia_poor_when_it_changes(result):
    """SPEC §7: the Kalman filter at fixed (design) inertia is good while the true mass is the design mass — within
    10 % of the known-inertia EKF and < 1 deg/s — and poor after the mass steps down to the minimum: over 2× its
    own error before and over 10× the known-inertia EKF's (observed, seed 1 quick: 0.38 → 1.69 deg/s; known-inertia
    EKF 0.38 / 0.02). The stationary filter linearised once at x0 is shown for reference only: its large error
    before the step (~9 deg/s) comes from braking the heavy mass against the supply/relief pressures (valves out
    of pressure compensation), so only its smallness after the step is checked."""
    rows = result.estimators["rows"]
    kf = _row(rows, estimator="Kalman (fixed inertia)")
    ekf = _row(rows, estimator="EKF (known inertia)")
    assert kf["rms_before_deg_s"] < 1.0
    assert kf["rms_before_deg_s"] < 1.1 * ekf["rms_before_deg_s"]
    assert kf["rms_after_deg_s"] > 2.0 * kf["rms_before_deg_s"]
    assert kf["rms_after_deg_s"] > 10.0 * ekf["rms_after_deg_s"]
    lin = _row(rows, estimator="Kalman (linearised once at x0)")
    assert lin["rms_after_deg_s"] < 1.0


def test_mass_estimation_ekf_vs_rls(result):
    """EKF with the mass as a state converges (RMS error < 20 % while operated) and stays bounded in the
    quiet stretch (< 20 %); RLS is unreliable there: its quiet-stretch error exceeds the EKF's by 3×."""
    rows = result.mass["rows"]
    ekf = _row(rows, estimator="EKF (mass state)")
    rls = _row(rows, estimator="RLS (variable forgetting)")
    assert ekf["rms_active_pct"] < 20.0
    assert ekf["max_abs_quiet_pct"] < 20.0
    assert rls["rms_quiet_pct"] > 3.0 * ekf["rms_quiet_pct"]


# ------------------------------------------------------------------------------------------------------
# bad input
# ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kw, match", [
    (dict(dt_ctrl=0.0123), r"settings\.dt_ctrl: expected a multiple of dt_plant"),
    (dict(v_max=-1.0), r"settings\.v_max: expected a positive number, found -1\.0"),
    (dict(lpv_alpha=1.5), r"settings\.lpv_alpha: expected a spectral-radius bound"),
    (dict(n_schedule=1), r"settings\.n_schedule: expected an integer >= 2"),
    (dict(mass_time=30.0, quiet_after=25.0), r"settings\.mass_time: expected at least"),
    (dict(seed=-3), r"settings\.seed: expected a non-negative integer"),
    (dict(small_step_deg_s=0.0), r"settings\.small_step_deg_s: expected a positive number, found 0\.0"),
])
def test_bad_settings(kw, match):
    with pytest.raises(ConfigError, match=match):
        crane.CraneSettings(**kw)


def test_out_of_range_masses_and_references():
    spec = load_crane()
    s = crane.CraneSettings.quick()
    with pytest.raises(ConfigError, match=r"settings\.m_design: expected an equivalent mass in"):
        crane.design_all(spec, crane.CraneSettings(m_design=9e6))
    v = np.full(1000, 0.05)  # 10 s at 0.05 m/s: 0.5 m, beyond the 0.35 m stroke
    with pytest.raises(ConfigError, match=r"settings\.step_deg_s: expected a lever sequence that keeps the piston"):
        crane.check_reference(spec, v, s.dt_ctrl, 0.175, "settings.step_deg_s")
    with pytest.raises(ConfigError, match=r"settings: expected CraneSettings"):
        crane.run({"seed": 1}, "/tmp")
    # constant masses of the inertia-range test outside the plant file's range (checked before any run)
    with pytest.raises(ConfigError, match=r"settings\.range_masses: expected an equivalent mass in \[1e\+06, 7e\+06\]"):
        crane.inertia_range_study(spec, crane.CraneSettings(range_masses=(2e6, 5e5)), SimpleNamespace(m_design=4e6))


def test_cli_bad_out_prints_one_line_and_exits_2(tmp_path):
    """`windcontrol study crane --out FILE` (a file, not a folder): one line on stderr naming the field, exit
    status 2, before any design or simulation."""
    import subprocess
    import sys

    f = tmp_path / "not_a_folder"
    f.write_text("x")
    p = subprocess.run([sys.executable, "-c", "from windcontrol.cli import main; main()", "study", "crane",
                        "--quick", "--out", str(f)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.stdout.strip() == ""  # the folder is checked before the progress display starts
    assert len(lines) == 1 and "out: expected a writable folder" in lines[0] and "not_a_folder" in lines[0]


# ------------------------------------------------------------------------------------------------------
# metrics on signals with known answers (no study run)
# ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("zeta, f_hz", [(0.01, 8.0), (0.02, 14.5), (0.05, 12.0), (0.08, 5.0)])
def test_release_oscillation_recovers_known_damping(zeta, f_hz):
    """A free decay ``A e^(−ζωn t) cos(ωd t)`` after the release, in seeded white noise (2 % of A): the estimated
    ζ is within 10 % of the true one (observed ≤ 6 %: Hilbert-envelope ripple and noise) and the frequency within
    one FFT bin (0.5 Hz over the 2 s window, plus the window's half bin)."""
    t = np.arange(600) * 0.01
    wn = 2 * np.pi * f_hz / np.sqrt(1 - zeta**2)
    rng = np.random.default_rng(7)
    x = 50e5 + np.where(t >= 3.5, 10e5 * np.exp(-zeta * wn * (t - 3.5)) * np.cos(2 * np.pi * f_hz * (t - 3.5)), 0.0)
    x = x + 0.2e5 * rng.standard_normal(t.size)
    r = crane.release_oscillation(t, x, 3.5)
    assert r["osc_zeta"] == pytest.approx(zeta, rel=0.1)
    assert abs(r["osc_hz"] - f_hz) <= 1.0
    # band RMS over [4, 6] s, analytic: the decaying cosine A/√2 · √(mean of e^(−2στ)) and the noise's 4–30 Hz
    # share σn·√(26/50), added in power (10 %: 200 samples of noise, Butterworth skirts)
    s = zeta * wn
    tau = t[t >= 4.0] - 3.5
    sig = 10e5 / np.sqrt(2) * np.sqrt(np.mean(np.exp(-2 * s * tau)))
    expect = np.hypot(sig, 0.2e5 * np.sqrt(26 / 50)) / 1e5
    assert r["osc_bar"] == pytest.approx(expect, rel=0.1)


def test_release_oscillation_noise_only_claims_no_decay():
    """Seeded white noise only: no free decay is claimed (σ, ζ NaN) and the band RMS is the noise's share in
    4–30 Hz of the 0–50 Hz band: σ·√(26/50) (within 15 %: 200 samples)."""
    t = np.arange(600) * 0.01
    x = 50e5 + 0.5e5 * np.random.default_rng(3).standard_normal(t.size)
    r = crane.release_oscillation(t, x, 3.5)
    assert math.isnan(r["osc_zeta"]) and math.isnan(r["osc_decay_1_s"])
    assert r["osc_bar"] == pytest.approx(0.5 * np.sqrt(26 / 50), rel=0.15)


@pytest.mark.parametrize("m", [1e6, 4e6, 7e6])
def test_accel_limit_t90_matches_ode_integration(m):
    """t90 from the closed form equals the time scipy's ODE solver needs to bring m v̇ = F_max − Bp v from rest to
    90 % of 20 deg/s (event location; rtol 1e-10 → agreement to 1e-6 relative)."""
    from scipy.integrate import solve_ivp

    spec = load_crane()
    prm = spec.params
    v90 = 0.9 * 20.0 * np.pi / 180.0 / prm.angle_ratio
    f_max = prm.A1 * prm.p_s - prm.A2 * prm.p_t

    def hit(t, v):
        return v[0] - v90

    hit.terminal = True
    sol = solve_ivp(lambda t, v: [(f_max - prm.Bp * v[0]) / m], (0.0, 10.0), [0.0], events=hit, rtol=1e-10,
                    atol=1e-14)
    assert crane.accel_limit_t90(spec, m, v90 / 0.9) == pytest.approx(sol.t_events[0][0], rel=1e-6)


def test_x5_blend_weight():
    """wa = p2²/(p1² + p2²) at the reference pressures (p2 = p_c, p1 = p_c A2/A1 at rest, no load)."""
    spec = load_crane()
    prm = spec.params
    p1, p2 = 60e5 * prm.A2 / prm.A1, 60e5
    assert crane.x5_blend(spec, 60e5) == pytest.approx(p2**2 / (p1**2 + p2**2), rel=1e-12)
