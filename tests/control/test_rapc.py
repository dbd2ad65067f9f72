"""RAPC (reference LQR + neural correction, EKF-identified model defect) and its comparison with the reference LQR
and a tuned PID (issue 13)."""

from __future__ import annotations

import pytest

from windcontrol.control import rapc
from windcontrol.errors import ConfigError
from windcontrol.studies import predictive as pr


def test_rapc_learns_off_design_and_beats_reference_and_tuned_pid(nrel5mw):
    """Iced rotor (cp × 0.8, ct × 0.9), 16 m/s class-B turbulence, seed 1, 40 s: the augmented model's one-step
    prediction error falls from the reference model's (untrained network) to below 0.6 of it; the regulation
    error over the second half is lower than the reference LQR's (seen: 0.83 vs 1.78) and than a PID tuned on the
    nominal turbine for the same error (grid search over ω_n, ζ of the baseline pitch PI on another record, seed
    101; seen ~12, the PID feeds back neither tower motion nor the wind)."""
    pid_settings, errs = pr.tune_pid(nrel5mw, duration=40.0, seeds=(101,), omega_n=(0.45, 0.6, 0.75),
                                     zeta=(0.5, 0.7))
    assert errs[(pid_settings.omega_n, pid_settings.zeta)] == min(errs.values())
    iced = pr.degraded_turbine(nrel5mw, 0.8, 0.9)
    out = pr.rapc_comparison(nrel5mw, off_design=iced, duration=40.0, pid_settings=pid_settings)
    ea, er = out["pred_err_aug"], out["pred_err_ref"]
    late = slice(len(ea) // 2, None)
    assert ea[late].mean() < 0.6 * er[late].mean()
    # at the first prediction the network (zero output layer) is untrained: the errors coincide; learning then
    # takes the ratio from 1 to below 0.6 (it happens within the first seconds)
    assert ea[1] == pytest.approx(er[1], rel=1e-9)
    assert ea[late].mean() / er[late].mean() < 0.6 * ea[1] / er[1]
    assert out["err_rapc"] < 0.8 * out["err_lqr"]
    assert out["err_rapc"] < 0.5 * out["err_pid"]


def test_rapc_nominal_difference_is_small(nrel5mw):
    """Nominal turbine, same wind (16 m/s class B, seed 1, 40 s): the reference model is right, so the adaptive
    element has little to correct — RAPC's regulation error within 10 % of the LQR's (seen 0.97 vs 0.99, −2 %) and
    not worse than it by more than 5 % (the source: differences less pronounced in nominal conditions)."""
    out = pr.rapc_comparison(nrel5mw, duration=40.0, with_pid=False)
    assert abs(out["err_rapc"] - out["err_lqr"]) < 0.1 * out["err_lqr"]
    assert out["err_rapc"] < 1.05 * out["err_lqr"]


def test_rapc_import_paths_agree():
    """The split keeps the public names: ``mpc.rapc`` is ``rapc.rapc`` (and the settings class)."""
    from windcontrol.control import mpc

    assert mpc.rapc is rapc.rapc and mpc.RAPCSettings is rapc.RAPCSettings


def test_rapc_and_study_errors(nrel5mw):
    with pytest.raises(ConfigError, match=r"settings\.learning_rate"):
        rapc.RAPCSettings(learning_rate=float("inf"))
    with pytest.raises(ConfigError, match=r"settings\.Tp"):
        rapc.RAPCSettings(Tp=1.01)
    with pytest.raises(ConfigError, match=r"settings\.defect_scale"):
        rapc.RAPCSettings(defect_scale=(0.1, -1.0))
    with pytest.raises(ConfigError, match="degraded|cp_factor"):
        pr.degraded_turbine(nrel5mw, cp_factor=0.0)
    with pytest.raises(ConfigError, match="omega_n, zeta"):
        pr.tune_pid(nrel5mw, omega_n=())
    with pytest.raises(ConfigError, match=r"settings\.dt"):
        rapc.rapc(nrel5mw, rapc.RAPCSettings(dt=-1.0))
