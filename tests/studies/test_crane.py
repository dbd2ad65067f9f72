"""Crane-swing study (SPEC §7): the source's qualitative results as inequalities on the computed numbers, and
bad settings. One reduced-size run (``CraneSettings.quick()``, seeded) is shared by the tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from windcontrol.errors import ConfigError
from windcontrol.models.hydraulic import load_crane
from windcontrol.studies import crane


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("crane")
    stages = []
    res = crane.run(crane.CraneSettings.quick(seed=1), out, progress=stages.append)
    assert stages == list(crane.STAGES)
    return res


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


def test_fixed_lqireset_unstable_at_minimum_inertia(result):
    """Design model: the fixed gain's closed loop is unstable (spectral radius > 1) at the minimum mass and
    stable at the design mass; in simulation its residual oscillation after release at the minimum mass is
    over 3× that of the gain-scheduled controller (observed ~1.6 vs ~0.2 deg/s)."""
    poles = result.design["poles"]
    fixed = poles["fixed LQIreset"]
    assert fixed[0]["radius"] > 1.0
    md = result.design["m_design"]
    at_design = min(fixed, key=lambda p: abs(p["m"] - md))
    assert at_design["radius"] < 1.0
    rows = result.inertia["rows"]
    m_lo = min(r["mass_kg"] for r in rows)
    f = _row(rows, controller="fixed LQIreset", mass_kg=m_lo)
    g = _row(rows, controller="GS LQIreset", mass_kg=m_lo)
    assert f["residual_deg_s"] > 3.0 * g["residual_deg_s"]


def test_lpv_certified_and_stable_everywhere(result):
    """LMI certificate (every vertex LMI positive definite) and grid checks: spectral radius < 1 on the affine
    model and on the exact discretisations over the whole range; every grid point of the poles table."""
    lp = result.design["lpv"]
    assert lp["status"] == "optimal"
    assert min(lp["lmi_min_eig"]) > 0.0
    assert lp["affine_grid_stable"] and lp["affine_grid_worst_radius"] < 1.0
    assert lp["exact_grid_worst_radius"] < 1.0
    assert all(p["radius"] < 1.0 for p in result.design["poles"]["LPV"])
    assert all(p["radius"] < 1.0 for p in result.design["poles"]["GS LQIreset"])


def test_lpv_slower_than_gain_scheduled(result):
    """At every tested mass the LPV rise time exceeds the GS LQIreset's by at least 10 % (observed 1.1–6×)."""
    rows = result.inertia["rows"]
    for m in sorted({r["mass_kg"] for r in rows}):
        lpv = _row(rows, controller="LPV", mass_kg=m)
        gs = _row(rows, controller="GS LQIreset", mass_kg=m)
        assert lpv["rise_s"] > 1.1 * gs["rise_s"]
        assert math.isfinite(gs["settling_s"]) and gs["residual_deg_s"] < 0.5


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
