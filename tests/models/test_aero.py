import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from numpy.testing import assert_allclose

from windcontrol.errors import ConfigError
from windcontrol.models import aero
from windcontrol.models.turbine import load_turbine


def _random_table(seed: int) -> aero.CpTable:
    """A seeded smooth cp(λ, β) surface on a uniform grid (peak location and width drawn at random)."""
    rng = np.random.default_rng(seed)
    tsr = np.linspace(2.0, 14.0, 25)
    pitch = np.deg2rad(np.linspace(-2.0, 20.0, 12))
    lam0, width, top = rng.uniform(6, 9), rng.uniform(2.5, 4.0), rng.uniform(0.35, 0.5)
    L, B = np.meshgrid(tsr, pitch, indexing="ij")
    cp = top * np.exp(-(((L - lam0) / width) ** 2)) * np.cos(B) ** 2 - 0.002 * (L - lam0)
    return aero.CpTable(tsr, pitch, cp, 0.8 * cp + 0.1, source=f"random{seed}")


def test_interpolant_hits_grid_points_and_is_c1():
    t = load_turbine("nrel5mw").cp_model
    i, j = 9, 5
    assert_allclose(float(t.cp(t.tsr[i], t.pitch[j])), t.cp_values[i, j], rtol=0, atol=1e-12)
    # C¹: one-sided slopes at a knot agree (to finite-difference accuracy, h = 1e-6 ⇒ error O(h)).
    g = jax.grad(lambda x: t.cp(x, t.pitch[j]))
    knot = float(t.tsr[i])
    left, right = float(g(knot - 1e-7)), float(g(knot + 1e-7))
    assert abs(left - right) < 1e-5 * max(1.0, abs(left))
    # Not piecewise linear: the slope changes inside a cell.
    assert abs(float(g(knot + 0.1)) - float(g(knot + 0.4))) > 1e-3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_eta_is_minus_one_at_cp_max(seed):
    t = _random_table(seed)
    cpm, lam, p = aero.find_cp_max(t, pitch=0.0)
    assert_allclose(aero.eta(t, lam, p), -1.0, atol=1e-6)  # λcq'/cq = λcp'/cp − 1, cp'(λopt) ≈ 0 (xatol 1e-10)


@pytest.mark.parametrize("model", ["nrel5mw", "nwp400", "small300w", "random3", "random4"])
def test_k_omega2_trims_rotor_at_lambda_opt(model):
    """For any cp model, QE = K ω² with K = ½ρπR⁵cp_max/λ³ balances the aero torque exactly at λ_opt."""
    if model.startswith("random"):
        cpm_model, R, rho = _random_table(int(model[-1])), 40.0, 1.225
    else:
        tb = load_turbine(model)
        cpm_model, R, rho = tb.cp_model, tb.radius, tb.rho
    cpm, lam_opt, _ = aero.find_cp_max(cpm_model, pitch=0.0)
    K = aero.k_opt(cpm, lam_opt, R, rho)
    wind = 7.0
    f = lambda w: float(aero.torque_aero(cpm_model, w, wind, 0.0, R, rho)) - K * w**2  # noqa: E731
    lo = 0.7 * lam_opt * wind / R
    hi = 1.3 * lam_opt * wind / R
    omega = scipy.optimize.brentq(f, lo, hi, xtol=1e-14)
    assert_allclose(omega * R / wind, lam_opt, rtol=1e-7)
    # and the balance is stable: the net torque derivative is negative there
    assert (f(omega * (1 + 1e-4)) - f(omega)) < 0


def test_linearization_coefficients_match_autodiff_of_torque():
    tb = load_turbine("nwp400")
    w, wind = 4.5, 9.0
    gamma, c = aero.linearization_coefficients(tb.cp_model, w, wind, 0.0, tb.radius, tb.rho)
    dqa = jax.grad(lambda o, v: aero.torque_aero(tb.cp_model, o, v, 0.0, tb.radius, tb.rho), argnums=(0, 1))
    g2, c2 = dqa(jnp.float64(w), jnp.float64(wind))
    assert_allclose([gamma, c], [float(g2), float(c2)], rtol=1e-12)
    assert gamma < 0  # normal (attached-flow) region above the stall TSR


def test_gamma_positive_in_stall():
    tb = load_turbine("nwp400")
    gamma, _ = aero.linearization_coefficients(tb.cp_model, 1.5, 12.0, 0.0, tb.radius, tb.rho)  # λ ≈ 2.2
    assert gamma > 0


def test_rosco_round_trip(tmp_path):
    t = load_turbine("nrel5mw").cp_model
    out = tmp_path / "Cp_Ct_Cq.copy.txt"
    aero.write_rosco_cp(t, out)
    t2 = aero.read_rosco_cp(out)
    assert_allclose(t2.tsr, t.tsr, rtol=0, atol=0)
    assert_allclose(t2.pitch, t.pitch, rtol=1e-15)
    for a, b in ((t2.cp_values, t.cp_values), (t2.ct_values, t.ct_values), (t2.cq_values, t.cq_values)):
        assert_allclose(a, b, rtol=0, atol=0)


def test_shipped_nrel_table_values():
    t = load_turbine("nrel5mw").cp_model
    assert t.cp_values.shape == (26, 36)
    # Values printed in the file: cp(TSR 7.5, pitch 0°) = 0.465861 (ROSCO's Cp_max) and ct there.
    assert_allclose(float(t.cp(7.5, 0.0)), 0.465861, atol=1e-12)
    assert t.has_ct


def test_heier_ct_actuator_disc_consistency():
    h = aero.HeierCp()
    lam = jnp.linspace(3.0, 12.0, 7)
    cpv = jax.vmap(lambda x: h.cp(x, 0.0))(lam)
    ctv = jax.vmap(lambda x: h.ct(x, 0.0))(lam)
    a = (1 - np.sqrt(1 - np.asarray(ctv))) / 2
    assert_allclose(4 * a * (1 - a) ** 2, cpv, rtol=1e-9)


def test_torque_power_relation():
    h = aero.HeierCp()
    w, v, R, rho = 3.0, 8.0, 20.0, 1.2
    assert_allclose(float(aero.power_aero(h, w, v, 0.0, R, rho)), float(aero.torque_aero(h, w, v, 0.0, R, rho)) * w,
                    rtol=1e-13)
    assert_allclose(aero.k_opt(0.5, 8.0, 10.0, 1.0), 0.5 * math.pi * 1e5 * 0.5 / 512)


# ------------------------------------------------------------------------------------- bad input
def _write(tmp_path, text):
    p = tmp_path / "Cp_bad.txt"
    p.write_text(text)
    return p


GOOD = """# Pitch angle vector, 2 entries - x axis (matrix columns) (deg)
0.0 1.0
# TSR vector, 3 entries - y axis (matrix rows) (-)
{tsr}
# Wind speed vector - z axis (m/s)
10
# Power coefficient
{cp}
"""


def test_non_increasing_tsr_rejected(tmp_path):
    p = _write(tmp_path, GOOD.format(tsr="2 4 3", cp="0.1 0.1\n0.2 0.2\n0.3 0.3"))
    with pytest.raises(ConfigError, match=r"Cp_bad.txt: field 'tsr': expected strictly increasing.*found 4"):
        aero.read_rosco_cp(p)


def test_nan_in_table_rejected(tmp_path):
    p = _write(tmp_path, GOOD.format(tsr="2 3 4", cp="0.1 0.1\n0.2 nan\n0.3 0.3"))
    with pytest.raises(ConfigError, match=r"field 'cp': expected finite values, found nan at tsr=3"):
        aero.read_rosco_cp(p)


def test_wrong_shape_rejected(tmp_path):
    p = _write(tmp_path, GOOD.format(tsr="2 3 4", cp="0.1 0.1\n0.2 0.2"))
    with pytest.raises(ConfigError, match=r"field 'cp': expected 3 rows of 2 values"):
        aero.read_rosco_cp(p)


def test_non_uniform_grid_rejected_and_resampling_offered():
    with pytest.raises(ConfigError, match="uniformly spaced"):
        aero.CpTable(np.array([1.0, 2.0, 4.0, 5.0]), np.array([0.0]), np.ones(4))
    t = aero.CpTable.resampled([1.0, 2.0, 4.0, 5.0], [0.0], [0.1, 0.3, 0.35, 0.2])
    assert t.tsr.size == 8


def test_single_pitch_table_under_vmap_and_cp_max():
    """A fixed-pitch (one-column) table works under vmap (the slice start must be of one integer type) and its
    cp maximum is found: here a parabola cp = 0.4 − 0.01 (λ − 6)² sampled on a uniform grid, whose cubic
    interpolant reproduces it exactly (Catmull–Rom is exact for quadratics away from the ends)."""
    tsr = np.linspace(2.0, 10.0, 17)
    t = aero.CpTable(tsr, np.array([0.0]), 0.4 - 0.01 * (tsr - 6.0) ** 2)
    lam = jnp.linspace(3.0, 9.0, 5)
    assert_allclose(np.asarray(jax.vmap(lambda x: t.cp(x, 0.0))(lam)), 0.4 - 0.01 * (np.asarray(lam) - 6) ** 2,
                    rtol=1e-12)
    cpm, lam_opt, _ = aero.find_cp_max(t, pitch=0.0)
    assert_allclose([cpm, lam_opt], [0.4, 6.0], rtol=1e-8)
