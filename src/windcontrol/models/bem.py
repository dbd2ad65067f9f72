"""Blade-element-momentum (BEM) rotor aerodynamics: cp, ct, cq from blade geometry and an aerofoil polar.

SPEC §1.2 (c): a cp(λ[, β]) table computed from a lift/drag polar, so a new blade design gets a table without
a wind tunnel. Per station the induction factors come from Ning's one-equation residual in the inflow angle φ,
bracketed on a grid and refined by (vectorised) bisection; Prandtl tip/hub loss and Buhl's empirical
high-induction (Glauert) correction are included. Offline numpy/scipy code, not for jitted loops.

References: S. A. Ning, "A simple solution method for the blade element momentum equations with guaranteed
convergence", Wind Energy 17 (2014) 1327-1345; M. L. Buhl, NREL/TP-500-36834 (2005); H. Glauert, "Airplane
propellers" (1935); Manwell, McGowan & Rogers, "Wind Energy Explained" (2009) §3.7-3.10.
"""

from __future__ import annotations

import csv
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import trapezoid

from windcontrol.errors import ConfigError, DataError, DesignError

__all__ = ["Polar", "Blade", "BemPoint", "CpSurface", "RotorSpeedSweep", "bem_point", "cp_curve",
           "sweep_rotor_speed"]

FloatArray = NDArray[np.float64]
_EPS_PHI = 1e-6  # [rad] distance of the brackets from the singular angles 0 and π


def _vector(name: str, value: ArrayLike, unit: str, error: type[ValueError] = ConfigError) -> FloatArray:
    """A read-only finite 1-D float copy of ``value``, or ``error`` naming the field and what was found."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f"{name}: expected a 1-D array of numbers [{unit}], found {value!r}") from exc
    if arr.ndim != 1 or arr.size == 0:
        raise error(f"{name}: expected a non-empty 1-D array [{unit}], found shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise error(f"{name}: expected finite values [{unit}], found {arr[bad[0]]} at index {bad[0]}")
    arr.setflags(write=False)
    return arr


def _check_increasing(name: str, arr: FloatArray, unit: str, error: type[ValueError] = ConfigError) -> None:
    bad = np.flatnonzero(np.diff(arr) <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise error(f"{name}: expected strictly increasing values [{unit}], found {name}[{i + 1}] = "
                    f"{arr[i + 1]:.6g} after {name}[{i}] = {arr[i]:.6g}")


def _finite(name: str, value: float, unit: str, error: type[ValueError] = ConfigError,
            minimum: float = -math.inf, strict: bool = False) -> float:
    """``value`` as a float, finite and >= (or > if ``strict``) ``minimum``, else ``error``."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise error(f"{name}: expected a number [{unit}], found {value!r}") from exc
    if not math.isfinite(x) or x < minimum or (strict and x == minimum):
        bound = "" if minimum == -math.inf else f" {'>' if strict else '>='} {minimum:g}"
        raise error(f"{name}: expected a finite value{bound} [{unit}], found {value!r}")
    return x


def _positive(name: str, value: float, unit: str, error: type[ValueError] = ConfigError) -> float:
    return _finite(name, value, unit, error, 0.0, strict=True)


def _count(name: str, value: int, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(f"{name}: expected an integer >= {minimum}, found {value!r}")
    return int(value)


@dataclass(frozen=True, eq=False)
class Polar:
    """Aerofoil lift and drag coefficients against angle of attack.

    Parameters
    ----------
    alpha : array_like
        Angle of attack, strictly increasing [rad].
    cl, cd : array_like
        Lift and drag coefficients at ``alpha`` [-]; ``cd >= 0``.

    Notes
    -----
    Look-up (:meth:`coefficients`) wraps α into [−π, π) and interpolates linearly; outside the tabulated range
    the end values are held (and :func:`bem_point` warns when a solved station lies there).
    """

    alpha: FloatArray
    cl: FloatArray
    cd: FloatArray

    def __post_init__(self) -> None:
        alpha = _vector("alpha", self.alpha, "rad")
        cl = _vector("cl", self.cl, "-")
        cd = _vector("cd", self.cd, "-")
        if not (cl.size == alpha.size == cd.size):
            raise ConfigError(f"cl, cd: expected the length of alpha ({alpha.size}), found {cl.size} and "
                              f"{cd.size}")
        if alpha.size < 2:
            raise ConfigError(f"alpha: expected at least 2 points, found {alpha.size}")
        _check_increasing("alpha", alpha, "rad")
        if np.any(cd < 0.0):
            i = int(np.flatnonzero(cd < 0.0)[0])
            raise ConfigError(f"cd: expected values >= 0 [-], found {cd[i]:.6g} at index {i}")
        for name, arr in (("alpha", alpha), ("cl", cl), ("cd", cd)):
            object.__setattr__(self, name, arr)

    @classmethod
    def from_arrays(cls, alpha: ArrayLike, cl: ArrayLike, cd: ArrayLike,
                    alpha_unit: Literal["rad", "deg"] = "rad") -> Polar:
        """Build a polar from arrays; ``alpha`` in ``alpha_unit`` ("rad" or "deg")."""
        if alpha_unit not in ("rad", "deg"):
            raise ConfigError(f"alpha_unit: expected 'rad' or 'deg', found {alpha_unit!r}")
        a = _vector("alpha", alpha, alpha_unit)
        return cls(np.deg2rad(a) if alpha_unit == "deg" else a, np.asarray(cl), np.asarray(cd))

    @classmethod
    def from_csv(cls, path: str | Path, alpha_unit: Literal["rad", "deg"] = "deg") -> Polar:
        """Load a CSV file whose header names columns ``alpha`` [``alpha_unit``], ``cl``, ``cd`` [-].

        Header names are case-insensitive, other columns are ignored; ``alpha_unit`` is "deg" or "rad".
        """
        path = Path(path)
        with path.open(newline="") as fh:
            reader = csv.reader(fh)
            header = [h.strip().lower() for h in next(reader, [])]
            missing = [c for c in ("alpha", "cl", "cd") if c not in header]
            if missing:
                raise ConfigError(f"{path}: expected columns alpha, cl, cd in the header, found {header} "
                                  f"(missing {missing})")
            idx = [header.index(c) for c in ("alpha", "cl", "cd")]
            rows: list[list[float]] = []
            for line_no, row in enumerate(reader, start=2):
                if not row or all(not cell.strip() for cell in row):
                    continue
                try:
                    rows.append([float(row[i]) for i in idx])
                except (ValueError, IndexError) as exc:
                    raise ConfigError(f"{path}, line {line_no}: expected numbers in columns alpha, cl, cd, "
                                      f"found {row}") from exc
        if not rows:
            raise ConfigError(f"{path}: expected at least 2 data rows, found none")
        data = np.array(rows)
        return cls.from_arrays(data[:, 0], data[:, 1], data[:, 2], alpha_unit=alpha_unit)

    @classmethod
    def flat_plate_like(cls, cl_alpha: float = 2.0 * math.pi, alpha_stall: float = math.radians(12.0),
                        cd0: float = 0.01, cd_max: float = 2.0, n_points: int = 721) -> Polar:
        """An analytic 360° polar: thin-aerofoil lift up to stall, flat-plate behaviour beyond.

        ``cl = cl_alpha α, cd = cd0`` for ``|α| <= alpha_stall``; beyond, ``cl = sin 2α`` and
        ``cd = cd0 + cd_max sin² α`` (the flat plate's normal-force model).

        Parameters
        ----------
        cl_alpha, alpha_stall : float
            Lift-curve slope [1/rad] (2π for a thin aerofoil) and stall angle, 0 < alpha_stall < π/2 [rad].
        cd0, cd_max : float
            Attached-flow drag and the flat plate's extra drag at α = 90° [-], both >= 0.
        n_points : int
            Points of the uniform grid over [−π, π] (the ±alpha_stall points are added) [-].
        """
        cl_alpha = _positive("cl_alpha", cl_alpha, "1/rad")
        alpha_stall = _positive("alpha_stall", alpha_stall, "rad")
        if alpha_stall >= math.pi / 2:
            raise ConfigError(f"alpha_stall: expected < pi/2 [rad], found {alpha_stall!r}")
        cd0 = _finite("cd0", cd0, "-", minimum=0.0)
        cd_max = _finite("cd_max", cd_max, "-", minimum=0.0)
        grid = np.linspace(-math.pi, math.pi, _count("n_points", n_points, 3))
        alpha = np.unique(np.concatenate([grid, [-alpha_stall, alpha_stall]]))
        attached = np.abs(alpha) <= alpha_stall
        cl = np.where(attached, cl_alpha * alpha, np.sin(2.0 * alpha))
        cd = np.where(attached, cd0, cd0 + cd_max * np.sin(alpha) ** 2)
        return cls(alpha, cl, cd)

    def coefficients(self, alpha: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Lift and drag coefficients [-] at angle(s) of attack ``alpha`` [rad] (wrapped into [−π, π))."""
        a = np.mod(np.asarray(alpha, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
        return np.interp(a, self.alpha, self.cl), np.interp(a, self.alpha, self.cd)


@dataclass(frozen=True, eq=False)
class Blade:
    """Rotor blade geometry at stations along the span.

    Parameters
    ----------
    radius : float
        Tip radius R [m].
    hub_radius : float
        Hub radius [m], 0 <= hub_radius < R.
    n_blades : int
        Number of blades [-].
    r : array_like
        Station radii, strictly increasing, hub_radius <= r[0], r[0] > 0, r[-1] <= R [m]. Loads are
        integrated by the trapezoid rule over exactly these stations: include r = hub_radius and r = R to
        cover the whole span.
    chord : array_like
        Chord at each station [m], >= 0.
    twist : array_like
        Twist at each station [rad]; the section's pitch is ``twist + pitch`` and α = φ − twist − pitch.
    """

    radius: float
    hub_radius: float
    n_blades: int
    r: FloatArray
    chord: FloatArray
    twist: FloatArray

    def __post_init__(self) -> None:
        radius = _positive("radius", self.radius, "m")
        hub = _finite("hub_radius", self.hub_radius, "m", minimum=0.0)
        if hub >= radius:
            raise ConfigError(f"hub_radius: expected 0 <= hub_radius < radius = {radius:.6g} [m], found {hub!r}")
        n_blades = _count("n_blades", self.n_blades, 1)
        r = _vector("r", self.r, "m")
        chord = _vector("chord", self.chord, "m")
        twist = _vector("twist", self.twist, "rad")
        if not (chord.size == r.size == twist.size):
            raise ConfigError(f"chord, twist: expected the length of r ({r.size}), found {chord.size} and "
                              f"{twist.size}")
        if r.size < 2:
            raise ConfigError(f"r: expected at least 2 stations, found {r.size}")
        _check_increasing("r", r, "m")
        if r[0] < hub or r[0] <= 0.0 or r[-1] > radius:
            raise ConfigError(f"r: expected stations within [max(hub_radius, >0), radius] = [{hub:.6g}, "
                              f"{radius:.6g}] [m], found [{r[0]:.6g}, {r[-1]:.6g}]")
        if np.any(chord < 0.0):
            i = int(np.flatnonzero(chord < 0.0)[0])
            raise ConfigError(f"chord: expected values >= 0 [m], found {chord[i]:.6g} at index {i}")
        for name, value in (("radius", radius), ("hub_radius", hub), ("n_blades", n_blades), ("r", r),
                            ("chord", chord), ("twist", twist)):
            object.__setattr__(self, name, value)

    @classmethod
    def betz_optimum(cls, R: float, n_blades: int, tsr_design: float, cl_design: float,
                     alpha_design: float, n_stations: int = 100, hub_radius: float | None = None) -> Blade:
        """The ideal planform with wake rotation (Glauert; Manwell et al. eqs 3.105-3.106).

        At local speed ratio λ_r = λ r/R: φ = (2/3) atan(1/λ_r), chord c = 8π r (1 − cos φ)/(B cl_design),
        twist = φ − alpha_design. With cd = 0 and no tip loss, BEM on this blade at ``tsr_design`` reproduces
        Glauert's local optimum a(λ_r) and so his cp limit with wake rotation.

        Parameters
        ----------
        R, hub_radius : float
            Tip and hub radius [m]; ``hub_radius=None`` gives 0.05 R.
        n_blades, n_stations : int
            Number of blades B, and of stations, spaced uniformly from hub to tip inclusive [-].
        tsr_design, cl_design, alpha_design : float
            Design tip-speed ratio λ [-], lift coefficient (> 0) [-] and angle of attack [rad].
        """
        R = _positive("R", R, "m")
        tsr = _positive("tsr_design", tsr_design, "-")
        cl_d = _positive("cl_design", cl_design, "-")
        alpha_d = _finite("alpha_design", alpha_design, "rad")
        B = _count("n_blades", n_blades, 1)
        hub = 0.05 * R if hub_radius is None else _positive("hub_radius", hub_radius, "m")
        if hub >= R:
            raise ConfigError(f"hub_radius: expected 0 < hub_radius < R = {R:.6g} [m], found {hub_radius!r}")
        r = np.linspace(hub, R, _count("n_stations", n_stations, 2))
        phi = (2.0 / 3.0) * np.arctan(R / (tsr * r))
        chord = 8.0 * math.pi * r * (1.0 - np.cos(phi)) / (B * cl_d)
        return cls(R, hub, B, r, chord, phi - alpha_d)


@dataclass(frozen=True, eq=False)
class BemPoint:
    """Rotor coefficients and station solution at one operating point.

    Attributes
    ----------
    tsr, pitch : float
        Tip-speed ratio [-] and blade pitch [rad].
    cp, ct, cq : float
        Power, thrust and torque coefficients [-] (cq = cp/λ).
    r, a, a_prime, phi, alpha, loss : ndarray
        Per station: radius [m], axial and tangential induction [-], inflow angle [rad], angle of attack
        [rad], Prandtl loss factor F [-]. Stations where F = 0 (tip with tip loss, hub with hub loss) carry
        no load and report NaN for a, a_prime, phi, alpha.
    """

    tsr: float
    pitch: float
    cp: float
    ct: float
    cq: float
    r: FloatArray
    a: FloatArray
    a_prime: FloatArray
    phi: FloatArray
    alpha: FloatArray
    loss: FloatArray


def _station_terms(phi: FloatArray, sigma: FloatArray, lam_r: FloatArray, theta: FloatArray,
                   r: FloatArray, blade: Blade, polar: Polar, tip_loss: bool, hub_loss: bool
                   ) -> tuple[FloatArray, ...]:
    """Ning's residual at inflow angles ``phi`` (broadcast over stations) and a, a', cn, ct, α, F there."""
    B, R, hub = blade.n_blades, blade.radius, blade.hub_radius
    sphi, cphi = np.sin(phi), np.cos(phi)
    alpha = phi - theta
    cl, cd = polar.coefficients(alpha)
    cn = cl * cphi + cd * sphi
    ctan = cl * sphi - cd * cphi
    F = np.ones_like(phi)
    if tip_loss:  # Prandtl
        F = F * (2.0 / math.pi) * np.arccos(np.exp(-0.5 * B * (R - r) / (r * np.abs(sphi))))
    if hub_loss and hub > 0.0:
        F = F * (2.0 / math.pi) * np.arccos(np.exp(-0.5 * B * (r - hub) / (hub * np.abs(sphi))))
    k = sigma * cn / (4.0 * F * sphi**2)
    kp = sigma * ctan / (4.0 * F * sphi * cphi)
    with np.errstate(divide="ignore", invalid="ignore"):
        # Buhl's empirical high-induction (Glauert) correction, used where k > 2/3 (a > 0.4)
        g1 = 2.0 * F * k - (10.0 / 9.0 - F)
        g2 = np.maximum(2.0 * F * k - F * (4.0 / 3.0 - F), 0.0)
        g3 = 2.0 * F * k - (25.0 / 9.0 - 2.0 * F)
        a_buhl = np.where(np.abs(g3) < 1e-6, 1.0 - 0.5 / np.sqrt(g2), (g1 - np.sqrt(g2)) / g3)
        momentum = k <= 2.0 / 3.0
        a_wind = np.where(momentum, k / (1.0 + k), a_buhl)
        lhs_wind = np.where(momentum, sphi * (1.0 + k), sphi / (1.0 - a_buhl))  # sin φ/(1 − a), no pole
        a = np.where(phi > 0.0, a_wind, np.where(k > 1.0, k / (k - 1.0), 0.0))  # else propeller brake
        lhs = np.where(phi > 0.0, lhs_wind, sphi * (1.0 - k))
        ap = kp / (1.0 - kp)
    resid = lhs - (cphi - sigma * ctan / (4.0 * F * sphi)) / lam_r  # cos φ (1 − k')/λ_r without 1/cos φ
    return resid, a, ap, cn, ctan, alpha, F


# Scan grids of φ [rad], in Ning's order of preference: windmill, propeller brake, φ > π/2.
_PHI_GRIDS = (np.linspace(_EPS_PHI, math.pi / 2, 181), np.linspace(-math.pi / 4, -_EPS_PHI, 46),
              np.linspace(math.pi / 2, math.pi - _EPS_PHI, 91))


def _solve_phi(res: Callable[[FloatArray], FloatArray], n: int, where: str) -> FloatArray:
    """Smallest-φ root per station in the first region with a sign change, refined by bisection."""
    lo, hi = np.full(n, np.nan), np.full(n, np.nan)
    if n == 0:
        return lo
    for grid in _PHI_GRIDS:
        todo = np.isnan(lo)
        if not todo.any():
            break
        v = res(np.broadcast_to(grid[:, None], (grid.size, n)))
        change = (v[:-1] * v[1:] <= 0.0) & todo
        has = change.any(axis=0)
        j = np.argmax(change, axis=0)
        lo = np.where(has, grid[j], lo)
        hi = np.where(has, grid[np.minimum(j + 1, grid.size - 1)], hi)
    if np.isnan(lo).any():
        i = int(np.flatnonzero(np.isnan(lo))[0])
        raise DesignError(f"{where}, station {i}: expected a sign change of the BEM residual in phi over "
                          "(-pi/4, pi), found none")
    f_lo = res(lo)
    for _ in range(60):  # bisection: the bracket shrinks from < 0.018 rad to below 1e-14 rad
        mid = 0.5 * (lo + hi)
        f_mid = res(mid)
        same = np.sign(f_mid) == np.sign(f_lo)
        lo, f_lo = np.where(same, mid, lo), np.where(same, f_mid, f_lo)
        hi = np.where(same, hi, mid)
        if np.max(hi - lo) < 1e-14:
            break
    return 0.5 * (lo + hi)


def bem_point(blade: Blade, polar: Polar, tsr: float, pitch: float = 0.0, tip_loss: bool = True,
              hub_loss: bool = False) -> BemPoint:
    """Steady BEM solution of the rotor at one tip-speed ratio and pitch.

    Parameters
    ----------
    blade, polar : Blade, Polar
        Geometry and aerofoil coefficients (the same polar at every station).
    tsr : float
        Tip-speed ratio λ = Ω R / U [-], > 0.
    pitch : float
        Collective blade pitch [rad], positive towards feather (reduces α).
    tip_loss, hub_loss : bool
        Apply Prandtl's tip / hub loss factor (hub loss needs hub_radius > 0).

    Returns
    -------
    BemPoint
        cp, ct, cq [-] (torque and thrust integrated over the stations by the trapezoid rule, normalised by
        ½ρπR³U² and ½ρπR²U²) and the per-station solution.

    Raises
    ------
    DataError
        ``tsr`` not finite and positive or ``pitch`` not finite.
    DesignError
        No root of the BEM residual at some station.

    Notes
    -----
    Per station the residual is scanned on a grid of φ and the smallest-φ sign change in the first region
    that has one (windmill 0 < φ <= π/2, then propeller brake, then φ > π/2) is refined by bisection to
    1e-14 rad. Where stall gives several roots this picks the attached-flow (lowest α) branch.
    """
    tsr = _positive("tsr", tsr, "-", DataError)
    pitch = _finite("pitch", pitch, "rad", DataError)
    R, n = blade.radius, blade.r.size
    live = np.ones(n, dtype=bool)  # stations where the loss factor F = 0 carry no load
    if tip_loss:
        live &= blade.r < R
    if hub_loss and blade.hub_radius > 0.0:
        live &= blade.r > blade.hub_radius
    r, c = blade.r[live], blade.chord[live]
    sigma = blade.n_blades * c / (2.0 * math.pi * r)
    lam_r = tsr * r / R
    theta = blade.twist[live] + pitch

    def res(p: FloatArray) -> FloatArray:
        return _station_terms(p, sigma, lam_r, theta, r, blade, polar, tip_loss, hub_loss)[0]

    phi = _solve_phi(res, r.size, f"bem_point(tsr = {tsr:.6g}, pitch = {pitch:.6g} rad)")
    _, a, ap, cn, ctan, alpha, F = _station_terms(phi, sigma, lam_r, theta, r, blade, polar, tip_loss,
                                                  hub_loss)
    w2 = (1.0 - a) ** 2 + (lam_r * (1.0 + ap)) ** 2  # (relative speed / U)²
    dT, dQ = np.zeros(n), np.zeros(n)  # thrust and torque per unit span / (½ρU²) [m, m²]
    dT[live] = blade.n_blades * w2 * c * cn
    dQ[live] = blade.n_blades * w2 * c * ctan * r
    wrapped = np.mod(alpha + math.pi, 2.0 * math.pi) - math.pi
    if np.any((wrapped < polar.alpha[0]) | (wrapped > polar.alpha[-1])):
        warnings.warn(f"bem_point: angle of attack outside the polar's range [{polar.alpha[0]:.4g}, "
                      f"{polar.alpha[-1]:.4g}] rad at tsr = {tsr:.6g}; end values of cl, cd were held",
                      RuntimeWarning, stacklevel=2)
    station = []
    for values, fill in ((a, np.nan), (ap, np.nan), (phi, np.nan), (alpha, np.nan), (F, 0.0)):
        full = np.full(n, fill)
        full[live] = values
        full.setflags(write=False)
        station.append(full)
    cq = float(trapezoid(dQ, blade.r)) / (math.pi * R**3)
    ct = float(trapezoid(dT, blade.r)) / (math.pi * R**2)
    return BemPoint(tsr, pitch, cq * tsr, ct, cq, blade.r, *station)


@dataclass(frozen=True, eq=False)
class CpSurface:
    """cp, ct, cq on a (tsr × pitch) grid.

    Attributes
    ----------
    tsr, pitch : ndarray, shapes (n_tsr,), (n_pitch,)
        Tip-speed ratios [-] and blade pitch [rad].
    cp, ct, cq : ndarray, shape (n_tsr, n_pitch)
        Power, thrust and torque coefficients [-].
    """

    tsr: FloatArray
    pitch: FloatArray
    cp: FloatArray
    ct: FloatArray
    cq: FloatArray

    def to_rosco_arrays(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(pitch_deg, tsr, cp, ct, cq)`` in the layout of ROSCO's ``Cp_Ct_Cq`` file.

        Pitch in degrees (the file's columns), TSR [-] (its rows), matrices of shape (n_tsr, n_pitch).
        """
        return (np.rad2deg(self.pitch), self.tsr.copy(), self.cp.copy(), self.ct.copy(), self.cq.copy())


def cp_curve(blade: Blade, polar: Polar, tsr_values: ArrayLike, pitch_values: ArrayLike = (0.0,),
             tip_loss: bool = True, hub_loss: bool = False) -> CpSurface:
    """BEM cp, ct, cq over a grid of tip-speed ratios and pitch angles.

    Parameters
    ----------
    blade, polar : Blade, Polar
        Geometry and aerofoil.
    tsr_values, pitch_values : array_like
        Tip-speed ratios [-] (> 0) and pitch angles [rad], each strictly increasing.
    tip_loss, hub_loss : bool
        As in :func:`bem_point`.

    Returns
    -------
    CpSurface
        Arrays of shape (n_tsr, n_pitch).
    """
    tsr = _vector("tsr_values", tsr_values, "-", DataError)
    pitch = _vector("pitch_values", pitch_values, "rad", DataError)
    _check_increasing("tsr_values", tsr, "-", DataError)
    _check_increasing("pitch_values", pitch, "rad", DataError)
    if tsr[0] <= 0.0:
        raise DataError(f"tsr_values: expected values > 0 [-], found {tsr[0]:.6g}")
    res = np.empty((3, tsr.size, pitch.size))
    for i, lam in enumerate(tsr):
        for j, beta in enumerate(pitch):
            p = bem_point(blade, polar, float(lam), float(beta), tip_loss=tip_loss, hub_loss=hub_loss)
            res[:, i, j] = p.cp, p.ct, p.cq
    for arr in res:
        arr.setflags(write=False)
    return CpSurface(tsr, pitch, res[0], res[1], res[2])


@dataclass(frozen=True, eq=False)
class RotorSpeedSweep:
    """Rotor loads over a sweep of rotor speed at a fixed wind (Derricott §7.3).

    Attributes
    ----------
    rpm, omega_r, tsr, cp, cq, torque_aero, power_aero : ndarray
        Rotor speed [rpm] and [rad/s], tip-speed ratio, power and torque coefficients [-], aerodynamic
        torque [N m] and power [W].
    """

    rpm: FloatArray
    omega_r: FloatArray
    tsr: FloatArray
    cp: FloatArray
    cq: FloatArray
    torque_aero: FloatArray
    power_aero: FloatArray


def sweep_rotor_speed(blade: Blade, polar: Polar, wind: float, rpm_values: ArrayLike, rho: float,
                      pitch: float = 0.0, tip_loss: bool = True) -> RotorSpeedSweep:
    """Torque and power of the rotor over rotor speeds at one wind speed.

    Parameters
    ----------
    blade, polar : Blade, Polar
        Geometry and aerofoil.
    wind, rho : float
        Free-stream wind speed U [m/s] and air density [kg/m³], both > 0.
    rpm_values : array_like
        Rotor speeds [rpm], > 0 (rpm only at this edge).
    pitch, tip_loss : float, bool
        Blade pitch [rad]; apply Prandtl's tip loss.

    Returns
    -------
    RotorSpeedSweep
        With ``torque_aero = cq ½ρπR³U²`` [N m] and ``power_aero = torque_aero Ω`` [W].
    """
    wind = _positive("wind", wind, "m/s", DataError)
    rho = _positive("rho", rho, "kg/m^3", DataError)
    rpm = _vector("rpm_values", rpm_values, "rpm", DataError)
    if np.any(rpm <= 0.0):
        raise DataError(f"rpm_values: expected values > 0 [rpm], found {rpm.min():.6g}")
    omega = rpm * (2.0 * math.pi / 60.0)
    tsr = omega * blade.radius / wind
    cq = np.array([bem_point(blade, polar, float(lam), pitch, tip_loss=tip_loss).cq for lam in tsr])
    torque = cq * 0.5 * rho * math.pi * blade.radius**3 * wind**2
    arrays = (rpm, omega, tsr, cq * tsr, cq, torque, torque * omega)
    for arr in arrays[1:]:
        arr.setflags(write=False)
    return RotorSpeedSweep(*arrays)
