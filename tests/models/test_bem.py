"""Tests of windcontrol.models.bem against analytic results (Glauert's optimum rotor, identities)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad
from scipy.optimize import brentq

from windcontrol.errors import ConfigError, DataError
from windcontrol.models.bem import Blade, Polar, bem_point, cp_curve, sweep_rotor_speed

ALPHA_D = math.radians(6.0)
CL_D = 2.0 * math.pi * ALPHA_D  # thin-aerofoil lift at the design angle
HUB = 0.05  # hub radius as a fraction of R


def glauert_a(x: float) -> float:
    """Glauert's optimal axial induction at local speed ratio x: 16a³ − 24a² + a(9 − 3x²) − 1 + x² = 0."""
    return brentq(lambda a: 16 * a**3 - 24 * a**2 + a * (9 - 3 * x**2) - 1 + x**2, 0.25, 1.0 / 3.0,
                  xtol=1e-15)


def glauert_cp_max(tsr: float, x_hub: float) -> float:
    """cp_max(λ) = (8/λ²) ∫ a'(1 − a) x³ dx over [x_hub, λ], a' = (1 − 3a)/(4a − 1) (Manwell eq 3.91)."""
    def integrand(x: float) -> float:
        a = glauert_a(x)
        return (1 - 3 * a) / (4 * a - 1) * (1 - a) * x**3

    return 8.0 / tsr**2 * quad(integrand, x_hub, tsr, epsabs=1e-14, epsrel=1e-12)[0]


def optimal_blade(tsr: float = 7.0, n_blades: int = 3, n_stations: int = 100) -> Blade:
    return Blade.betz_optimum(2.0, n_blades, tsr, CL_D, ALPHA_D, n_stations, HUB * 2.0)


@pytest.fixture(scope="module")
def inviscid() -> Polar:
    return Polar.flat_plate_like(alpha_stall=math.radians(12.0), cd0=0.0)


# (1) Tolerance 1e-4 relative. With cd = 0 and F = 1 the BEM equations on the Glauert planform reproduce the
# local optimum exactly (test 2 finds a(x) to 1e-9), so the only difference from Glauert's integral is the
# trapezoid rule over 100 uniform stations, O(h²) with h ≈ 0.01 R: measured 1.2e-5 (λ=2), 6.3e-6 (4),
# 2.3e-6 (7), 3.8e-7 (10). 1e-4 leaves an 8× margin, yet the optimum planform *without* wake rotation
# (φ = atan(2/(3λ_r))) misses by 1.5e-2, 3.1e-3, 8.0e-4, 2.9e-4 and would fail at every λ here; a 3 %
# tolerance could not tell the two apart.
@pytest.mark.parametrize("tsr", [2.0, 4.0, 7.0, 10.0])
def test_betz_optimal_blade_reaches_glauert_limit(inviscid: Polar, tsr: float) -> None:
    p = bem_point(optimal_blade(tsr), inviscid, tsr, tip_loss=False)
    reference = glauert_cp_max(tsr, HUB * tsr)
    assert_allclose(p.cp, reference, rtol=1e-4)
    assert p.cp < 16.0 / 27.0
    assert_allclose(p.alpha, ALPHA_D, atol=1e-9)  # every station works at its design angle of attack


def test_glauert_reference_values() -> None:
    # Manwell et al. Table 3.2 (whole blade, x_hub = 0), printed to 3 decimals: shows that the independent
    # reference above is the classical formula.
    for tsr, table in ((1.0, 0.416), (2.0, 0.512), (2.5, 0.532), (5.0, 0.570), (7.5, 0.582)):
        assert_allclose(glauert_cp_max(tsr, 1e-9), table, atol=1.5e-3)


# (2) axial induction of the optimal rotor
def test_optimal_blade_induction_is_glauerts(inviscid: Polar) -> None:
    tsr = 7.0
    blade = optimal_blade(tsr)
    p = bem_point(blade, inviscid, tsr, tip_loss=False)
    x = tsr * blade.r / blade.radius
    a_ref = np.array([glauert_a(xi) for xi in x])
    assert_allclose(p.a, a_ref, atol=1e-9)
    assert_allclose(p.a_prime, (1 - 3 * a_ref) / (4 * a_ref - 1), rtol=1e-8)
    outboard = blade.r >= 0.5 * blade.radius
    assert_allclose(p.a[outboard], 1.0 / 3.0, atol=3e-3)
    assert np.all(p.a < 1.0 / 3.0)


def fixed_point_induction(blade: Blade, polar: Polar, tsr: float, i: int) -> tuple[float, float]:
    """Classical relaxed fixed-point BEM iteration (Hansen, Aerodynamics of Wind Turbines, §6) at station i,
    with Prandtl tip loss and no high-induction correction: an independent solution method."""
    B, R, r, c, tw = blade.n_blades, blade.radius, blade.r[i], blade.chord[i], blade.twist[i]
    sigma, lam_r, a, ap = B * c / (2 * math.pi * r), tsr * r / R, 0.3, 0.0
    for _ in range(20000):
        phi = math.atan2(1 - a, (1 + ap) * lam_r)
        cl, cd = (float(v) for v in polar.coefficients(phi - tw))
        cn, ct = cl * math.cos(phi) + cd * math.sin(phi), cl * math.sin(phi) - cd * math.cos(phi)
        F = 2 / math.pi * math.acos(math.exp(-B / 2 * (R - r) / (r * math.sin(phi))))
        a_new = 1 / (4 * F * math.sin(phi) ** 2 / (sigma * cn) + 1)
        ap_new = 1 / (4 * F * math.sin(phi) * math.cos(phi) / (sigma * ct) - 1)
        if abs(a_new - a) < 1e-15 and abs(ap_new - ap) < 1e-15:
            break
        a, ap = 0.7 * a + 0.3 * a_new, 0.7 * ap + 0.3 * ap_new
    return a, ap


def test_matches_independent_fixed_point_with_tip_loss_and_drag() -> None:
    blade = Blade.betz_optimum(1.0, 3, 7.0, CL_D, ALPHA_D, 25, 0.05)
    polar = Polar.flat_plate_like(cd0=0.01)
    p = bem_point(blade, polar, 7.0)
    checked = 0
    for i in np.flatnonzero((blade.r > 0.2) & (p.a < 0.4)):  # momentum region, single attached-flow root
        assert_allclose(fixed_point_induction(blade, polar, 7.0, i), (p.a[i], p.a_prime[i]), rtol=1e-9)
        checked += 1
    assert checked >= 15
    assert np.nanmax(p.a) > 0.4  # the outermost stations use Buhl's correction (F → 0 at the tip)


# (3) losses lower cp, monotonically
def test_tip_loss_lowers_cp_and_fewer_blades_lose_more(inviscid: Polar) -> None:
    tsr_values = [5.0, 6.0, 7.0, 8.0, 10.0, 12.0]  # attached flow on the whole blade
    blade = optimal_blade()
    with_loss = cp_curve(blade, inviscid, tsr_values, tip_loss=True).cp[:, 0]
    without = cp_curve(blade, inviscid, tsr_values, tip_loss=False).cp[:, 0]
    assert np.all(with_loss < without - 0.01)
    blades = [optimal_blade(n_blades=b) for b in (1, 2, 3, 4, 6)]
    ratio = [bem_point(b, inviscid, 7.0).cp / bem_point(b, inviscid, 7.0, tip_loss=False).cp for b in blades]
    assert np.all(np.diff(ratio) > 0.0) and ratio[-1] < 1.0  # Prandtl's F → 1 as B grows
    hub = bem_point(blade, inviscid, 7.0, tip_loss=False, hub_loss=True)
    assert hub.cp < bem_point(blade, inviscid, 7.0, tip_loss=False).cp
    assert hub.loss[0] == 0.0 and np.isnan(hub.a[0])
    no_live_station = Blade(1.0, 0.5, 3, [0.5, 1.0], [0.1, 0.1], [0.1, 0.0])  # F = 0 at both ends
    assert bem_point(no_live_station, inviscid, 7.0, hub_loss=True).cp == 0.0


def test_drag_lowers_cp_monotonically() -> None:
    blade = optimal_blade()
    tsr_values = [5.0, 7.0, 10.0]
    cp = np.array([cp_curve(blade, Polar.flat_plate_like(cd0=cd0), tsr_values).cp[:, 0]
                   for cd0 in (0.0, 0.005, 0.01, 0.02, 0.04)])
    assert np.all(np.diff(cp, axis=0) < 0.0)
    assert np.all(np.diff(cp[:, -1]) < np.diff(cp[:, 0]))  # drag costs more at high tsr


# (4) limits and identities
def test_cp_vanishes_linearly_at_low_tsr_and_cq_identity() -> None:
    blade, polar = optimal_blade(), Polar.flat_plate_like(cd0=0.01)
    tsr_values = np.array([0.01, 0.05, 0.2, 1.0, 4.0, 7.0, 12.0, 15.0])
    s = cp_curve(blade, polar, tsr_values, np.radians([0.0, 3.0]))
    assert_allclose(s.cq, s.cp / tsr_values[:, None], rtol=1e-14)
    assert s.cp[0, 0] < 1e-4
    assert_allclose(s.cq[0, 0], s.cq[1, 0], rtol=0.02)  # cp ≈ cq(0) λ: a finite starting-torque coefficient
    assert s.cq[0, 0] > 0.0


def test_cp_crosses_zero_at_runaway_with_drag() -> None:
    blade, polar = optimal_blade(), Polar.flat_plate_like(cd0=0.01)
    assert bem_point(blade, polar, 7.0).cp > 0.4
    assert bem_point(blade, polar, 20.0).cp < 0.0
    runaway = brentq(lambda lam: bem_point(blade, polar, lam).cp, 7.0, 20.0, xtol=1e-10)
    p = bem_point(blade, polar, runaway)
    assert abs(p.cp) < 1e-9 and abs(p.cq) < 1e-9 and p.ct > 0.5


def test_rosco_layout() -> None:
    blade, polar = optimal_blade(), Polar.flat_plate_like()
    s = cp_curve(blade, polar, [4.0, 6.0, 8.0], np.radians([-1.0, 0.0, 2.0, 5.0]))
    pitch_deg, tsr, cp, ct, cq = s.to_rosco_arrays()
    assert_allclose(pitch_deg, [-1.0, 0.0, 2.0, 5.0], atol=1e-12)
    assert_allclose(tsr, [4.0, 6.0, 8.0])
    assert cp.shape == ct.shape == cq.shape == (3, 4)
    assert_allclose(cp[1, 2], bem_point(blade, polar, 6.0, math.radians(2.0)).cp, rtol=1e-14)
    assert np.argmax(cp[2]) == 1  # fine pitch is best near design tsr; feathering to 5° costs power


# (5) dimensional sweep (Derricott §7.3: 300-1000 rpm at 13.4 m/s, R ≈ 0.8 m, ρ = 1.21)
def test_sweep_rotor_speed_is_dimensional_cq() -> None:
    R, U, rho = 0.8, 13.4, 1.21
    blade = Blade.betz_optimum(R, 3, 5.0, CL_D, ALPHA_D, 100, 0.1)
    polar = Polar.flat_plate_like(cd0=0.01)
    rpm = np.linspace(300.0, 1000.0, 8)
    sw = sweep_rotor_speed(blade, polar, U, rpm, rho)
    omega = rpm * 2.0 * math.pi / 60.0
    assert_allclose(sw.tsr, omega * R / U, rtol=1e-14)
    assert_allclose(sw.tsr[[0, -1]], [1.875, 6.251], atol=1e-3)  # SPEC §6: λ ≈ 1.9–6.3
    cq = np.array([bem_point(blade, polar, lam).cq for lam in sw.tsr])
    assert_allclose(sw.torque_aero, 0.5 * rho * math.pi * R**3 * cq * U**2, rtol=1e-10)
    assert_allclose(sw.power_aero, 0.5 * rho * math.pi * R**2 * sw.cp * U**3, rtol=1e-10)
    assert_allclose(sw.power_aero, sw.torque_aero * omega, rtol=1e-14)


def test_polar_csv_round_trip_and_lookup(tmp_path: object) -> None:
    path = tmp_path / "polar.csv"  # type: ignore[operator]
    path.write_text("Alpha,CL,CD,cm\n-10,-0.9,0.02,0\n0,0.1,0.01,0\n10,1.1,0.015,0\n\n")
    polar = Polar.from_csv(path)
    assert_allclose(polar.alpha, np.radians([-10.0, 0.0, 10.0]))
    cl, cd = polar.coefficients(math.radians(5.0))
    assert_allclose([cl, cd], [0.6, 0.0125])
    cl_wrapped, _ = polar.coefficients(math.radians(5.0) + 2.0 * math.pi)
    assert_allclose(cl_wrapped, 0.6)
    blade = Blade(1.0, 0.1, 3, [0.2, 0.6, 1.0], [0.1, 0.08, 0.05], np.radians([20.0, 5.0, 0.0]))
    with pytest.warns(RuntimeWarning, match="outside the polar's range"):
        bem_point(blade, polar, 0.5)


# (6) bad input
def test_bad_polar() -> None:
    with pytest.raises(ConfigError, match=r"alpha: expected strictly increasing .* found alpha\[2\]"):
        Polar([0.0, 0.1, 0.1], [0.0, 0.5, 0.6], [0.01, 0.01, 0.01])
    with pytest.raises(ConfigError, match="cl: expected finite values .* found nan at index 1"):
        Polar([0.0, 0.1, 0.2], [0.0, np.nan, 0.6], [0.01, 0.01, 0.01])
    with pytest.raises(ConfigError, match=r"cl, cd: expected the length of alpha \(3\), found 2 and 3"):
        Polar([0.0, 0.1, 0.2], [0.0, 0.6], [0.01, 0.01, 0.01])
    with pytest.raises(ConfigError, match="cd: expected values >= 0"):
        Polar([0.0, 0.1], [0.0, 0.6], [0.01, -0.01])
    with pytest.raises(ConfigError, match="alpha_unit: expected 'rad' or 'deg', found 'grad'"):
        Polar.from_arrays([0.0, 1.0], [0.0, 0.1], [0.0, 0.0], alpha_unit="grad")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="alpha_stall: expected < pi/2"):
        Polar.flat_plate_like(alpha_stall=2.0)


def test_bad_csv(tmp_path: object) -> None:
    path = tmp_path / "bad.csv"  # type: ignore[operator]
    path.write_text("alpha,lift,cd\n0,0,0\n")
    with pytest.raises(ConfigError, match=r"expected columns alpha, cl, cd .*\(missing \['cl'\]\)"):
        Polar.from_csv(path)
    path.write_text("alpha,cl,cd\n0,0,0\n1,x,0\n")
    with pytest.raises(ConfigError, match="line 3: expected numbers"):
        Polar.from_csv(path)


def test_bad_blade() -> None:
    ok = {"radius": 1.0, "hub_radius": 0.1, "n_blades": 3, "r": [0.1, 0.5, 1.0], "chord": [0.1, 0.1, 0.1],
          "twist": [0.1, 0.0, 0.0]}
    Blade(**ok)
    cases = [({"r": [0.1, 0.5, 0.5]}, r"r: expected strictly increasing values \[m\]"),
             ({"r": [0.1, 0.5, 1.2]}, r"r: expected stations within .* found \[0.1, 1.2\]"),
             ({"chord": [0.1, -0.1, 0.1]}, r"chord: expected values >= 0 \[m\], found -0.1 at index 1"),
             ({"hub_radius": 1.0}, r"hub_radius: expected 0 <= hub_radius < radius"),
             ({"n_blades": 0}, "n_blades: expected an integer >= 1, found 0"),
             ({"n_blades": 2.5}, "n_blades: expected an integer >= 1, found 2.5"),
             ({"twist": [0.0, 0.0]}, r"chord, twist: expected the length of r \(3\)"),
             ({"radius": -1.0}, r"radius: expected a finite value > 0 \[m\]")]
    for change, message in cases:
        with pytest.raises(ConfigError, match=message):
            Blade(**{**ok, **change})
    with pytest.raises(ConfigError, match=r"hub_radius: expected a finite value > 0 \[m\], found 0.0"):
        Blade.betz_optimum(1.0, 3, 7.0, CL_D, ALPHA_D, hub_radius=0.0)


def test_bad_operating_point() -> None:
    blade, polar = optimal_blade(), Polar.flat_plate_like()
    with pytest.raises(DataError, match=r"tsr: expected a finite value > 0 \[-\], found 0.0"):
        bem_point(blade, polar, 0.0)
    with pytest.raises(DataError, match=r"pitch: expected a finite value \[rad\], found nan"):
        bem_point(blade, polar, 7.0, pitch=float("nan"))
    with pytest.raises(DataError, match=r"tsr_values: expected strictly increasing values"):
        cp_curve(blade, polar, [7.0, 5.0])
    with pytest.raises(DataError, match=r"tsr_values: expected values > 0"):
        cp_curve(blade, polar, [-1.0, 5.0])
    with pytest.raises(DataError, match=r"rho: expected a finite value > 0 \[kg/m\^3\]"):
        sweep_rotor_speed(blade, polar, 10.0, [100.0], 0.0)
    with pytest.raises(DataError, match=r"rpm_values: expected values > 0 \[rpm\]"):
        sweep_rotor_speed(blade, polar, 10.0, [0.0, 100.0], 1.2)
