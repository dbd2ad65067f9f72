"""NMPC, reference LQR and RAPC on the NREL 5-MW reduced model (issue 13)."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from windcontrol.control import mpc
from windcontrol.errors import ConfigError
from windcontrol.studies import predictive as pr


@pytest.fixture(scope="module")
def eog_run(nrel5mw):
    # a 4 deg/s pitch-rate bound (tighter than the actuator's 10 deg/s) so that the bound is active in the gust
    b = mpc.InputBounds.for_turbine(nrel5mw)
    b = mpc.InputBounds(b.lower, b.upper, (b.rate[0], math.radians(4.0)))
    return pr.nmpc_vs_lqr_eog(nrel5mw, v_hub=15.0, duration=30.0, bounds=b)


def test_reduced_model_trim_is_steady(nrel5mw):
    """The schedule's reduced trims are equilibria of the reduced model (residual ≪ the scale of each state rate)."""
    lqr = mpc.reference_lqr(nrel5mw, 0.1)
    plant = mpc.reduced_plant(nrel5mw)
    for v in (8.0, 15.0, 22.0):
        x, u = lqr.trim(v)
        dx = np.asarray(plant.derivatives(jnp.asarray(x), jnp.asarray(u), jnp.array([v])))
        assert np.max(np.abs(dx[[0, 1, 2, 5]])) < 1e-6
        assert abs(dx[3]) < 1e-6 * nrel5mw.rated_torque


def test_nmpc_respects_bounds_every_step(eog_run, nrel5mw):
    r, ctrl = eog_run["nmpc"], eog_run["controller"]
    b = ctrl.reference.bounds
    m = round(ctrl.dt / 0.01)
    u = np.stack([r["torque_gen_cmd"][::m], r["pitch_cmd"][::m]], axis=1)  # one sample per controller step
    lo, hi, rate = (np.asarray(a) for a in (b.lower, b.upper, b.rate))
    assert np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9)
    du = np.abs(np.diff(u, axis=0))
    assert np.all(du <= rate * ctrl.dt * (1 + 1e-9) + 1e-12)
    # the pitch-rate bound is active during the gust (the constraint matters)
    assert du[:, 1].max() > 0.95 * rate[1] * ctrl.dt


def test_nmpc_lowers_tracking_cost_vs_lqr_on_eog(eog_run):
    """Deterministic run (no noise): the NMPC optimises the same stage cost with the LQR's DARE as terminal weight,
    so its realised cost must be lower; the margin seen is ~1 %, the inequality is strict."""
    c_n, c_l = eog_run["cost_nmpc"], eog_run["cost_lqr"]
    assert c_n["total"] < c_l["total"]
    assert c_n["speed"] < c_l["speed"]
    assert np.isfinite(eog_run["nmpc"]["omega_r"]).all()


def test_rapc_learns_off_design_and_beats_reference(nrel5mw):
    """Iced rotor (cp × 0.8, ct × 0.9), 16 m/s class-B turbulence, seed 1, 40 s: the augmented model's one-step
    prediction error falls from the reference model's (untrained network) to below 0.6 of it; the regulation
    error over the second half is lower than the reference LQR's (seen: about half)."""
    iced = pr.degraded_turbine(nrel5mw, 0.8, 0.9)
    out = pr.rapc_comparison(nrel5mw, off_design=iced, duration=40.0, with_pid=False)
    ea, er = out["pred_err_aug"], out["pred_err_ref"]
    late = slice(len(ea) // 2, None)
    assert ea[late].mean() < 0.6 * er[late].mean()
    # at the first prediction the network (zero output layer) is untrained: the errors coincide; learning then
    # takes the ratio from 1 to below 0.6 (it happens within the first seconds)
    assert ea[1] == pytest.approx(er[1], rel=1e-9)
    assert ea[late].mean() / er[late].mean() < 0.6 * ea[1] / er[1]
    assert out["err_rapc"] < 0.8 * out["err_lqr"]


@pytest.mark.parametrize("kw, field", [
    ({"Tp": 2.05}, "settings.Tp"), ({"Ts": 0.15}, "settings.Ts"), ({"dt": float("nan")}, "settings.dt"),
    ({"n_iter": 0}, "settings.n_iter"), ({"damping": -1.0}, "settings.damping"),
])
def test_nmpc_settings_errors(kw, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        mpc.NMPCSettings(**kw)


def test_bounds_weights_rapc_errors():
    with pytest.raises(ConfigError, match="bounds: expected lower < upper"):
        mpc.InputBounds((0.0, 0.5), (4e6, 0.1), (1e6, 0.1))
    with pytest.raises(ConfigError, match=r"bounds\.rate"):
        mpc.InputBounds((0.0, 0.0), (4e6, 1.0), (1e6, 0.0))
    with pytest.raises(ConfigError, match=r"bounds\.upper"):
        mpc.InputBounds((0.0, 0.0), (math.inf, 1.0), (1e6, 0.1))
    with pytest.raises(ConfigError, match=r"weights\.omega"):
        mpc.TrackingWeights(omega=float("nan"))
    with pytest.raises(ConfigError, match=r"weights\.pitch"):
        mpc.TrackingWeights(pitch=0.0)
    with pytest.raises(ConfigError, match=r"settings\.learning_rate"):
        mpc.RAPCSettings(learning_rate=float("inf"))
    with pytest.raises(ConfigError, match=r"settings\.Tp"):
        mpc.RAPCSettings(Tp=1.01)
    with pytest.raises(ConfigError, match=r"settings\.defect_scale"):
        mpc.RAPCSettings(defect_scale=(0.1, -1.0))


def test_reference_lqr_errors(nrel5mw):
    with pytest.raises(ConfigError, match="winds"):
        mpc.reference_lqr(nrel5mw, 0.1, winds=[10.0, 11.0, 13.0])
    with pytest.raises(ConfigError, match="dt"):
        mpc.reference_lqr(nrel5mw, -0.1)
    with pytest.raises(ConfigError, match="degraded|cp_factor"):
        pr.degraded_turbine(nrel5mw, cp_factor=0.0)
