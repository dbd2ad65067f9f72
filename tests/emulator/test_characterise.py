"""Turbine characterisation from steady-state records (SPEC §6): synthetic wind-tunnel data from a known cp curve."""

from __future__ import annotations

import math

import numpy as np
import pytest

from windcontrol.emulator.characterise import (
    characterise,
    compare_bem,
    cp_table,
    electrical_power,
    export_turbine,
)
from windcontrol.errors import DataError
from windcontrol.models.aero import HeierCp, find_cp_max
from windcontrol.models.turbine import load_turbine

R, RHO = 0.8, 1.21
TRUE = HeierCp(cp_scale=0.458, tsr_scale=1.8)  # small300w's curve


def _records(seed: int = 3, n: int = 600, noise: float = 0.02) -> dict[str, np.ndarray]:
    """Points of the true curve at 6–12 m/s and λ 1.5–7.5, the source's loss terms inverted, with seeded 2 %
    multiplicative noise on the power and 0.3 % on the speed readings."""
    rng = np.random.default_rng(seed)
    wind = rng.uniform(6.0, 12.0, n)
    lam = rng.uniform(1.5, 7.5, n)
    cp = np.array([float(TRUE.cp(x, 0.0)) for x in lam])
    p_shaft = cp * 0.5 * RHO * math.pi * R**2 * wind**3 * (1 + noise * rng.standard_normal(n))
    rpm = lam * wind * 60.0 / (2 * math.pi * R) * (1 + 0.003 * rng.standard_normal(n))
    i_dc = np.maximum(p_shaft, 0.0) / 40.0  # a 40 V DC bus
    p_el = p_shaft - 3.0 * i_dc - 0.1 * i_dc**2
    ac_share = 0.3
    v_ac = np.full(n, 30.0)
    i_ac = ac_share * p_el / (math.sqrt(3.0) * v_ac)
    v_dc = (1 - ac_share) * p_el / np.where(i_dc > 0, i_dc, 1.0)
    return {"wind": wind, "rpm": rpm, "v_ac": v_ac, "i_ac": i_ac, "v_dc": v_dc, "i_dc": i_dc}


@pytest.fixture(scope="module")
def truth():
    cp_max, tsr_opt, _ = find_cp_max(TRUE, pitch=0.0)
    return cp_max, tsr_opt


def test_power_formula_is_the_sources():
    assert electrical_power(20.0, 2.0, 30.0, 3.0) == pytest.approx(math.sqrt(3) * 40 + 90 + 9 + 0.9, rel=1e-12)


@pytest.mark.parametrize("fit, cp_tol, tsr_tol", [("polynomial", 0.02, 0.03), ("heier", 0.01, 0.01)])
def test_recovers_cp_max_and_tsr_opt(truth, fit, cp_tol, tsr_tol):
    """600 noisy points: cp_max within 2 % (polynomial of degree 4 over bins of 0.25; its λ_opt is biased by
    ≈ +1.7 % over seeds 1–5, the shape error of a quartic) / 1 % (Heier form, the
    model the data came from), λ_opt within 3 % / 1 %."""
    cp_max, tsr_opt = truth
    res = characterise(_records(), R, RHO, fit=fit)
    assert res.cp_max == pytest.approx(cp_max, rel=cp_tol)
    assert res.tsr_opt == pytest.approx(tsr_opt, rel=tsr_tol)
    assert res.rms < 0.01
    assert np.all(res.bin_count >= 5)
    np.testing.assert_allclose(res.bin_cq, res.bin_cp / res.bin_tsr)
    if fit == "heier":
        assert res.params[0] == pytest.approx(0.458, rel=0.02)
        assert res.params[1] == pytest.approx(1.8, rel=0.02)


def test_power_column_with_losses_equals_the_four_meter_form():
    rec = _records(n=300)
    p_el = math.sqrt(3) * rec["v_ac"] * rec["i_ac"] + rec["v_dc"] * rec["i_dc"]
    a = characterise(rec, R, RHO)
    b = characterise({"wind": rec["wind"], "rpm": rec["rpm"], "power": p_el, "i_dc": rec["i_dc"]}, R, RHO)
    np.testing.assert_allclose(a.cp, b.cp, rtol=1e-12)
    assert a.cp_max == pytest.approx(b.cp_max, rel=1e-10)


@pytest.mark.parametrize("fit", ["polynomial", "heier"])
def test_exported_turbine_round_trips_through_load_turbine(tmp_path, fit):
    """The file loads, its cp table reproduces the fit (cp_max within 0.5 %) and the emulator's cq curve
    accepts it (the table reaches the runaway point)."""
    from windcontrol.emulator.loop import CqCurve

    res = characterise(_records(), R, RHO, fit=fit)
    path = export_turbine(res, tmp_path / "measured.toml")
    t = load_turbine(path)
    assert t.name == "measured"
    assert t.spec.aero.model == "table"
    assert (tmp_path / "measured_cp.txt").exists()
    assert t.radius == pytest.approx(R) and t.rho == pytest.approx(RHO)
    assert t.cp_max == pytest.approx(res.cp_max, rel=5e-3)
    assert t.tsr_opt == pytest.approx(res.tsr_opt, rel=1e-2)
    base = load_turbine("small300w")
    assert t.spec.drivetrain == base.spec.drivetrain and t.spec.generator == base.spec.generator
    curve = CqCurve(t)
    assert 6.0 < curve.tsr_runaway < 12.0
    table = cp_table(res)
    np.testing.assert_allclose(np.asarray([float(t.cp_model.cp(x, 0.0)) for x in table.tsr[::20]]),
                               table.cp_values[::20, 0], atol=1e-9)


def test_compare_with_bem_curve():
    """A Betz-optimum blade (design λ 4.5) with a thin-aerofoil polar: BEM cp_max is higher than the small
    turbine's measured 0.22-ish (an ideal blade) and peaks nearer its design λ; the comparison is finite."""
    from windcontrol.models.bem import Blade, Polar

    res = characterise(_records(), R, RHO, fit="heier")
    blade = Blade.betz_optimum(R, 3, tsr_design=4.5, cl_design=1.0, alpha_design=math.radians(6.0), n_stations=20)
    polar = Polar.flat_plate_like(cd0=0.02)
    cmp = compare_bem(res, blade, polar, tsr=np.linspace(2.0, 7.0, 11))
    assert cmp["cp_bem"].shape == cmp["cp_fit"].shape == (11,)
    assert np.all(np.isfinite(cmp["cp_bem"]))
    assert cmp["cp_max_bem"] > res.cp_max
    assert 3.5 <= cmp["tsr_opt_bem"] <= 5.5
    assert cmp["rms_difference"] > 0


def test_bad_input_names_the_field():
    rec = _records(n=200)
    bad = dict(rec, wind=rec["wind"].copy())
    bad["wind"][5] = np.nan
    with pytest.raises(DataError, match=r"wind: expected finite values \[m/s\], found nan at index 5"):
        characterise(bad, R, RHO)
    bad = dict(rec, wind=rec["wind"].copy())
    bad["wind"][2] = -3.0
    with pytest.raises(DataError, match=r"wind: expected values > 0 \[m/s\], found -3 at index 2"):
        characterise(bad, R, RHO)
    bad = dict(rec, rpm=-rec["rpm"])
    with pytest.raises(DataError, match=r"rpm: expected values >= 0 \[rpm\]"):
        characterise(bad, R, RHO)
    bad = dict(rec, i_ac=rec["i_ac"].copy())
    bad["i_ac"][0] = np.inf
    with pytest.raises(DataError, match=r"i_ac: expected finite values \[A\], found inf at index 0"):
        characterise(bad, R, RHO)
    with pytest.raises(DataError, match=r"records: expected a 'v_dc' column \[V\]"):
        characterise({k: v for k, v in rec.items() if k != "v_dc"}, R, RHO)
    with pytest.raises(DataError, match=r"rpm: expected 200 values \(the length of 'wind'\), found 199"):
        characterise(dict(rec, rpm=rec["rpm"][:-1]), R, RHO)
    few = {k: v[:12] for k, v in rec.items()}
    with pytest.raises(DataError, match=r"min_per_bin: expected at least 6 tip-speed-ratio bins .* with >= 5 "
                                        r"points each, found \d"):
        characterise(few, R, RHO)
