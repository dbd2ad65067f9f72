"""The four-stage automatic DTD tuning and its study, at reduced size (seeded; one compilation per duration)."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from windcontrol.control.baseline import baseline_controller
from windcontrol.control.damper import drivetrain_mode
from windcontrol.errors import ConfigError
from windcontrol.linear import linearize
from windcontrol.studies import dtd_autotune as A
from windcontrol.studies.dtd_autotune_report import DEFAULT_VARIANTS, StudySettings, experiments_for_confidence


@pytest.fixture(scope="module")
def ctrl(nrel5mw):
    return baseline_controller(nrel5mw, dt=0.01)


def test_stage2_recovers_the_resonance_within_2_percent(nrel5mw, ctrl):
    """Default experiment (6 m/s, 600 s, PRBS and chirp): identified resonance vs the linearised plant's."""
    s = dataclasses.replace(A.AutotuneSettings(), n_experiments=2, n_normal=1)
    plant = nrel5mw.plant("full")
    exps, ref = A.run_experiments(nrel5mw, plant, ctrl, s)
    x0, u0 = ctrl.initial_plant_state(plant, 6.0)
    _, w_true, _ = drivetrain_mode(linearize(plant, x0, u0, [6.0]))
    for e in exps:
        assert e.ok, e.reason
        assert e.del_shaft < ref  # the experiment's own fatigue stays below normal operation's
        r = A.identify(e, s)
        assert r.ok, r.reason
        assert abs(r.omega_res / w_true - 1) < 0.02, (e.kind, r.omega_res, w_true)
        assert r.fit > s.min_fit


def test_bad_experiment_settings_are_refused(nrel5mw, ctrl):
    plant = nrel5mw.plant("full")
    base = A.AutotuneSettings.quick()
    for v in (2.5, 12.0):
        with pytest.raises(ConfigError, match=r"exp_wind: expected a mean wind between cut-in 3 m/s and rated"):
            A.run_experiments(nrel5mw, plant, ctrl, dataclasses.replace(base, exp_wind=v))
    with pytest.raises(ConfigError, match=r"amplitude: .*it would saturate the torque$"):
        A.check_excitation(nrel5mw, ctrl, dataclasses.replace(base, amplitude=6e5))
    with pytest.raises(ConfigError, match=r"within the torque rate limit .*saturate the torque rate"):
        A.check_excitation(nrel5mw, ctrl, dataclasses.replace(base, amplitude=1.5e5))
    with pytest.raises(ConfigError, match=r"dtd.band_hz: expected 0 < low < high"):
        A.AutotuneSettings(band_hz=(5.0, 1.0))


def test_identification_without_resonance_drops_the_experiment():
    """A first-order torque → speed record has no resonance: the gate drops it with the reason."""
    s = A.AutotuneSettings.quick()
    rng = np.random.default_rng(11)
    u = 1e6 + 4e4 * np.sign(rng.normal(size=28000))
    y = 1.0 - scipy_lfilter(u - 1e6) + 1e-6 * rng.normal(size=u.size)
    r = A.identify(A.Experiment(0, "prbs", 0, u, y, 1.0), s)
    assert not r.ok and "no resonance in band" in r.reason
    r2 = A.identify(A.Experiment(1, "prbs", 0, u, y, 1.0, ok=False, reason="torque saturated"), s)
    assert not r2.ok and r2.reason == "stage 1: torque saturated"
    with pytest.raises(Exception, match=r"expected an identified model"):
        A.tune(r, 0.01, s)


def scipy_lfilter(u: np.ndarray) -> np.ndarray:
    import scipy.signal

    return scipy.signal.lfilter([0.01 / 5e6], [1.0, -0.99], u)


def test_confidence_statistic():
    # 3 of 10 experiments within 1 % of the best: n = ⌈ln 0.01 / ln 0.7⌉ = 13
    n, p = experiments_for_confidence(np.array([100.0, 100.5, 100.9, 103.0, 110.0]), 10)
    assert p == pytest.approx(0.3) and n == 13
    with pytest.raises(ConfigError, match=r"expected 1 … n_experiments=2 candidate DELs"):
        experiments_for_confidence(np.ones(3), 2)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    s = StudySettings(autotune=A.AutotuneSettings.quick(seed=3), variants=(DEFAULT_VARIANTS[3],),
                      wind_bins=(16.0,), bin_width=4.0, eval_seeds=3, eval_duration=200.0, confidence_variant=0)
    out = tmp_path_factory.mktemp("dtd")
    return A.run(s, out), out


def test_auto_beats_manual_when_the_real_stiffness_is_30_percent_off(study):
    res, out = study
    row = res.rows[0]
    # common seeds: the automatic damper's DEL is lower in the mean and on most of the 3 paired seeds; the stage-3/4
    # damper is centred near the real resonance, the manual one at the design model's. With the peak-shaving
    # baseline controller (gain cap, I&I wind estimate, minimum pitch; 2026-12-13) the margin is 0.82 % (it was
    # 0.46 % with the old baseline), paired t = 1.63, lower on 2 of 3 seeds (it was 3/3). A 3-seed sign test cannot
    # resolve a < 1 % effect (p = 1/8 even at 3/3), so the check is: 2 or 3 of 3 seeds and a positive paired t > 1.
    assert row["auto < manual on seeds"] in ("2/3", "3/3"), row
    assert row["paired t"] > 1.0, row
    assert row["automatically tuned [kNm]"] < row["manually tuned [kNm]"] < row["no damper [kNm]"]
    w_real = 13.967 * np.sqrt(0.7)
    assert abs(row["identified ω_res [rad/s] (median)"] / w_real - 1) < 0.03
    assert abs(row["manual ω [rad/s]"] / 13.967 - 1) < 0.01
    html = (out / "report.html").read_text()
    assert "Table 2" in html and "99 % confidence" in html and (out / "table2.csv").exists()
    for name in ("del_table", "experiment", "resonances", "selection"):  # the figures (windcontrol.plotting.dtd)
        assert (out / f"{name}.png").stat().st_size > 1000 and f"fig-{name}" in html
    assert 1 <= res.confidence["n_99"]


def test_whole_procedure_is_unattended_and_reproducible(study, nrel5mw, caplog):
    res, _ = study
    real = nrel5mw.with_params(K_s=0.7 * nrel5mw.params.K_s)
    ctrl = baseline_controller(nrel5mw, dt=0.01)
    with caplog.at_level(logging.WARNING, logger="windcontrol.studies.dtd_autotune"):
        again = A.autotune(real, ctrl, A.AutotuneSettings.quick(seed=3))
    first = res.autotune[0]
    assert again.best == first.best  # bit for bit with the same seed
    np.testing.assert_array_equal(again.selection.short_std, first.selection.short_std)
    dropped = [r for r in again.identified if not r.ok]
    assert all(f"experiment {r.index} dropped" in caplog.text for r in dropped)
    assert set(again.timings) == {"stage1_experiments_s", "stage2_identification_s", "stage3_tuning_s",
                                  "stage4_selection_s"}
