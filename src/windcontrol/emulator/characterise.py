"""Turbine characterisation from steady-state measurements (SPEC §6, the source's cp from wind-tunnel data).

From records of wind speed, rotor speed and electrical output the source computes

    P = √3 V_ac I_ac + V_dc I_dc + 2·1.5·I_dc + 0.1·I_dc²       (electrical power + rectifier + converter loss)
    cp = P / (½ ρ π R² V³),    λ = 2π R · rpm / 60 / V.

:func:`characterise` bins the points by λ, fits a smooth curve to the bin means (a low-order polynomial, or the
Heier form with ``cp_scale``/``tsr_scale`` by least squares), and :func:`export_turbine` writes a turbine file
the emulator can load (a ROSCO cp table next to it, ``[aero] model = "table"``). :func:`compare_bem` sets the
fitted curve beside a BEM curve from a blade and its polar.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike

from windcontrol.errors import ConfigError, DataError

__all__ = ["RECTIFIER_DROP", "CONVERTER_RESISTANCE", "electrical_power", "coefficients", "Characterisation",
           "characterise", "cp_table", "export_turbine", "compare_bem"]

log = logging.getLogger(__name__)

#: Rectifier loss of the source: two diodes of 1.5 V in the current path [V] (loss 2·1.5·I_dc [W]).
RECTIFIER_DROP: float = 2 * 1.5
#: Converter loss of the source: 0.1 Ω series resistance [Ω] (loss 0.1·I_dc² [W]).
CONVERTER_RESISTANCE: float = 0.1

_HEIER_C = (0.5176, 116.0, 0.4, 0.0, 5.0, 21.0, 0.0068)


def _column(records: Mapping[str, Any], name: str, unit: str, n: int | None = None,
            minimum: float | None = None, strict: bool = False) -> np.ndarray:
    """A named column as a finite 1-D float array, checked against ``minimum`` (DataError naming the field)."""
    if name not in records:
        raise DataError(f"records: expected a '{name}' column [{unit}], found columns {sorted(map(str, records))}")
    try:
        v = np.asarray(records[name], dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{name}: expected numbers [{unit}], found {type(records[name]).__name__}") from exc
    if n is not None and v.size != n:
        raise DataError(f"{name}: expected {n} values (the length of 'wind'), found {v.size}")
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        raise DataError(f"{name}: expected finite values [{unit}], found {v[bad[0]]} at index {bad[0]}")
    if minimum is not None:
        low = np.flatnonzero(v <= minimum) if strict else np.flatnonzero(v < minimum)
        if low.size:
            rel = ">" if strict else ">="
            raise DataError(f"{name}: expected values {rel} {minimum:g} [{unit}], found {v[low[0]]:g} at index "
                            f"{low[0]}")
    return v


def electrical_power(v_ac: ArrayLike, i_ac: ArrayLike, v_dc: ArrayLike, i_dc: ArrayLike) -> np.ndarray:
    """The source's shaft-side power estimate P = √3 V_ac I_ac + V_dc I_dc + 2·1.5·I_dc + 0.1·I_dc² [W].

    Parameters
    ----------
    v_ac, i_ac : array_like  RMS line-to-line voltage [V] and line current [A] of the generator
    v_dc, i_dc : array_like  DC voltage [V] and current [A] after the rectifier
    """
    v_ac, i_ac, v_dc, i_dc = (np.asarray(x, dtype=float) for x in (v_ac, i_ac, v_dc, i_dc))
    return (math.sqrt(3.0) * v_ac * i_ac + v_dc * i_dc + RECTIFIER_DROP * i_dc
            + CONVERTER_RESISTANCE * i_dc**2)


def coefficients(wind: ArrayLike, rpm: ArrayLike, power: ArrayLike, radius: float,
                 rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Tip-speed ratio λ = 2πR·rpm/60/V [-] and cp = P/(½ρπR²V³) [-].

    Parameters
    ----------
    wind : array_like  wind speed [m/s];  rpm : array_like  rotor speed [rpm];  power : array_like  [W]
    radius : float  rotor radius [m];  rho : float  air density [kg/m³]
    """
    wind, rpm, power = (np.asarray(x, dtype=float) for x in (wind, rpm, power))
    tsr = 2.0 * math.pi * radius * rpm / 60.0 / wind
    cp = power / (0.5 * rho * math.pi * radius**2 * wind**3)
    return tsr, cp


def _heier(tsr: np.ndarray, cp_scale: float, tsr_scale: float) -> np.ndarray:
    """Heier cp at zero pitch (numpy; same formula as :class:`windcontrol.models.aero.HeierCp`)."""
    c1, c2, _, _, c5, c6, c7 = _HEIER_C
    lam = np.maximum(np.asarray(tsr, float) * tsr_scale, 1e-3)
    inv_li = 1.0 / lam - 0.035
    return cp_scale * np.maximum(c1 * (c2 * inv_li - c5) * np.exp(-c6 * inv_li) + c7 * lam, 0.0)


@dataclass(frozen=True)
class Characterisation:
    """Binned and fitted cp–λ curve of a turbine.

    Attributes
    ----------
    tsr, cp : ndarray  every record's tip-speed ratio and power coefficient [-]
    bin_tsr, bin_cp, bin_cp_std, bin_count : ndarray
        Mean λ [-], mean and standard deviation of cp [-] and number of points [-] of each kept bin.
    fit : {"polynomial", "heier"}
    params : tuple of float
        Polynomial coefficients (highest power first, numpy order) or (cp_scale, tsr_scale) [-].
    cp_max, tsr_opt : float  maximum of the fitted curve [-] and its tip-speed ratio [-]
    rms : float  root-mean-square residual of the bin means about the fit [-]
    radius, rho : float  rotor radius [m] and air density [kg/m³] used
    """

    tsr: np.ndarray
    cp: np.ndarray
    bin_tsr: np.ndarray
    bin_cp: np.ndarray
    bin_cp_std: np.ndarray
    bin_count: np.ndarray
    fit: Literal["polynomial", "heier"]
    params: tuple[float, ...]
    cp_max: float
    tsr_opt: float
    rms: float
    radius: float
    rho: float

    def cp_fit(self, tsr: ArrayLike) -> np.ndarray:
        """The fitted curve cp(λ) [-] at ``tsr`` [-] (the polynomial is only meaningful over the data)."""
        x = np.asarray(tsr, dtype=float)
        if self.fit == "heier":
            return _heier(x, *self.params)
        return np.polyval(np.asarray(self.params), x)

    def cq_fit(self, tsr: ArrayLike) -> np.ndarray:
        """The fitted torque coefficient cq = cp/λ [-] at ``tsr`` [-] (> 0)."""
        x = np.asarray(tsr, dtype=float)
        return self.cp_fit(x) / x

    @property
    def bin_cq(self) -> np.ndarray:
        """Torque coefficient of each bin, mean cp / mean λ [-]."""
        return self.bin_cp / self.bin_tsr


def _bins(tsr: np.ndarray, cp: np.ndarray, bin_width: float, min_per_bin: int,
          min_bins: int) -> tuple[np.ndarray, ...]:
    idx = np.floor(tsr / bin_width).astype(int)
    keys, inv, counts = np.unique(idx, return_inverse=True, return_counts=True)
    keep = counts >= min_per_bin
    dropped = int(np.sum(~keep))
    if dropped:
        log.warning("characterise: %d tip-speed-ratio bin(s) with fewer than %d points dropped", dropped,
                    min_per_bin)
    if int(np.sum(keep)) < min_bins:
        raise DataError(f"min_per_bin: expected at least {min_bins} tip-speed-ratio bins (width {bin_width:g}) "
                        f"with >= {min_per_bin} points each, found {int(np.sum(keep))} (bin counts "
                        f"{counts.tolist()})")
    rows = []
    for k in np.flatnonzero(keep):
        m = inv == k
        rows.append((tsr[m].mean(), cp[m].mean(), cp[m].std(ddof=1) if m.sum() > 1 else 0.0, m.sum()))
    out = np.array(rows)
    return out[:, 0], out[:, 1], out[:, 2], out[:, 3].astype(int)


def _fit_heier(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Least squares over (cp_scale, tsr_scale): a scan over tsr_scale with cp_scale in closed form, refined."""
    def best_scale(k: float) -> tuple[float, float]:
        f = _heier(x, 1.0, k)
        den = float(np.sum(w * f * f))
        s = float(np.sum(w * f * y) / den) if den > 0 else 0.0
        return s, float(np.sum(w * (y - s * f) ** 2))

    grid = np.geomspace(0.2, 5.0, 200)
    k0 = grid[int(np.argmin([best_scale(k)[1] for k in grid]))]
    s0 = best_scale(k0)[0]
    res = scipy.optimize.least_squares(lambda p: np.sqrt(w) * (_heier(x, p[0], p[1]) - y), [s0, k0],
                                       bounds=([1e-6, 1e-3], [10.0, 50.0]), xtol=1e-12, ftol=1e-12)
    return float(res.x[0]), float(res.x[1])


def characterise(records: Mapping[str, Any], radius: float, rho: float, *, bin_width: float = 0.25,
                 min_per_bin: int = 5, fit: Literal["polynomial", "heier"] = "polynomial",
                 degree: int = 4) -> Characterisation:
    """cp–λ curve from steady-state records.

    Parameters
    ----------
    records : mapping of column name → array (a dict or a pandas DataFrame), one row per steady-state point:
        ``wind`` [m/s] (> 0), ``rpm`` [rpm] (>= 0), and either ``v_ac`` [V], ``i_ac`` [A], ``v_dc`` [V],
        ``i_dc`` [A] (the source's formula, :func:`electrical_power`) or ``power`` [W] (electrical output;
        the rectifier and converter losses are added when an ``i_dc`` [A] column is present too).
    radius : float  rotor radius [m];  rho : float  air density [kg/m³]
    bin_width : float  width of the λ bins [-];  min_per_bin : int  bins with fewer points are dropped [-]
    fit : "polynomial" (of ``degree``) or "heier" (cp_scale, tsr_scale of the Heier form)
    degree : int  polynomial degree [-] (2–8)

    Raises
    ------
    DataError
        A missing, non-finite or out-of-range column (named), or too few well-filled bins (``min_per_bin``);
        a polynomial fit whose maximum lies at the edge of the data (the records do not bracket cp_max).
    ConfigError
        Bad settings (radius, rho, bin_width, min_per_bin, fit, degree).
    """
    for name, v in (("radius", radius), ("rho", rho), ("bin_width", bin_width)):
        if not (isinstance(v, float | int) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{name}: expected a positive number, found {v!r}")
    if not (isinstance(min_per_bin, int) and min_per_bin >= 2):
        raise ConfigError(f"min_per_bin: expected an integer >= 2, found {min_per_bin!r}")
    if fit not in ("polynomial", "heier"):
        raise ConfigError(f"fit: expected 'polynomial' or 'heier', found {fit!r}")
    if not (isinstance(degree, int) and 2 <= degree <= 8):
        raise ConfigError(f"degree: expected an integer 2–8, found {degree!r}")
    wind = _column(records, "wind", "m/s", minimum=0.0, strict=True)
    n = wind.size
    rpm = _column(records, "rpm", "rpm", n, minimum=0.0)
    if "power" in records:
        power = _column(records, "power", "W", n)
        if "i_dc" in records:
            i_dc = _column(records, "i_dc", "A", n, minimum=0.0)
            power = power + RECTIFIER_DROP * i_dc + CONVERTER_RESISTANCE * i_dc**2
    else:
        v_ac = _column(records, "v_ac", "V", n, minimum=0.0)
        i_ac = _column(records, "i_ac", "A", n, minimum=0.0)
        v_dc = _column(records, "v_dc", "V", n, minimum=0.0)
        i_dc = _column(records, "i_dc", "A", n, minimum=0.0)
        power = electrical_power(v_ac, i_ac, v_dc, i_dc)
    tsr, cp = coefficients(wind, rpm, power, float(radius), float(rho))
    min_bins = degree + 2 if fit == "polynomial" else 3
    bx, by, bs, bc = _bins(tsr, cp, float(bin_width), min_per_bin, min_bins)
    w = bc.astype(float)
    if fit == "polynomial":
        params = tuple(float(c) for c in np.polyfit(bx, by, degree, w=np.sqrt(w)))
    else:
        params = _fit_heier(bx, by, w)
    proto = Characterisation(tsr, cp, bx, by, bs, bc, fit, params, 0.0, 0.0, 0.0, float(radius), float(rho))
    lo, hi = (float(bx[0]), float(bx[-1])) if fit == "polynomial" else (0.5, 30.0)
    grid = np.linspace(lo, hi, 2000)
    i = int(np.argmax(proto.cp_fit(grid)))
    if fit == "polynomial" and i in (0, grid.size - 1):
        raise DataError(f"tsr: expected records on both sides of the cp maximum, found the fitted maximum at the "
                        f"edge of the data λ = {grid[i]:.3g} (records span λ = {lo:.3g}–{hi:.3g})")
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    opt = scipy.optimize.minimize_scalar(lambda x: -float(proto.cp_fit(x)), bounds=(a, b), method="bounded",
                                         options={"xatol": 1e-10})
    rms = float(np.sqrt(np.mean((proto.cp_fit(bx) - by) ** 2)))
    return Characterisation(tsr, cp, bx, by, bs, bc, fit, params, float(-opt.fun), float(opt.x), rms,
                            float(radius), float(rho))


def cp_table(result: Characterisation, n: int = 200) -> Any:
    """The fitted curve as a :class:`windcontrol.models.aero.CpTable` of a fixed-pitch rotor.

    The curve is stored at pitch 0 and 1° (two equal columns: a single-column table does not evaluate under
    ``jax.vmap`` in this version of ``CpTable``, which ``find_cp_max`` and the emulator's cq curve use); the
    emulator runs at pitch 0.

    The table runs from the data's smallest λ (0.5 for the Heier fit) to past the runaway point, where cp ≤ 0
    (the emulator needs the whole reachable λ range). Beyond the data a polynomial is continued along its
    tangent at the last bin down to cp = 0 and a little below.

    Raises
    ------
    DataError
        The polynomial still rises at the end of the data (no runaway point can be estimated).
    """
    from windcontrol.models.aero import CpTable

    if result.fit == "heier":
        probe = np.linspace(0.5, 40.0, 8000)
        vals = result.cp_fit(probe)
        after = np.flatnonzero((probe > result.tsr_opt) & (vals <= 0.0))
        hi = 1.1 * float(probe[after[0]]) if after.size else 40.0
        tsr = np.linspace(0.5, hi, n)
        cpv = result.cp_fit(tsr)
    else:
        x_end = float(result.bin_tsr[-1])
        slope = float(np.polyval(np.polyder(np.asarray(result.params)), x_end))
        y_end = float(result.cp_fit(x_end))
        if slope >= 0:
            raise DataError(f"tsr: expected the fitted cp to fall at the end of the data (λ = {x_end:.3g}), found "
                            f"slope {slope:.3g}; add records at higher rotor speed")
        x_zero = x_end + y_end / -slope if y_end > 0 else x_end
        hi = max(x_zero * 1.05, x_end + 0.1)
        tsr = np.linspace(float(result.bin_tsr[0]), hi, n)
        cpv = np.where(tsr <= x_end, result.cp_fit(tsr), y_end + slope * (tsr - x_end))
    return CpTable(tsr, np.array([0.0, math.radians(1.0)]), np.column_stack([cpv, cpv]), source="characterise")


_SECTION = re.compile(r"^\[aero\][^\[]*", re.MULTILINE)


def export_turbine(result: Characterisation, path: str | Path, base: str | Path = "small300w",
                   name: str | None = None) -> Path:
    """Write a turbine file with the fitted curve as its cp table; returns the TOML path.

    The file is ``base``'s turbine file (shipped name or path) with its ``[aero]`` section replaced by
    ``model = "table"`` and ``file = "<stem>_cp.txt"`` (a ROSCO ``Cp_Ct_Cq`` table written next to it by
    :func:`windcontrol.models.aero.write_rosco_cp`), and its name and description changed.

    Parameters
    ----------
    result : Characterisation
    path : str or Path  the ``.toml`` file to write (its folder must exist)
    base : str or Path  turbine whose other sections are kept (its radius and density should be the ones used)
    name : str, optional  the new turbine's name (default: the file's stem)
    """
    from windcontrol.models.aero import write_rosco_cp
    from windcontrol.models.turbine import load_turbine

    path = Path(path)
    if path.suffix != ".toml":
        raise ConfigError(f"path: expected a .toml file name, found {str(path)!r}")
    turbine = load_turbine(base)
    if not (math.isclose(turbine.radius, result.radius, rel_tol=1e-9)
            and math.isclose(turbine.rho, result.rho, rel_tol=1e-9)):
        raise ConfigError(f"base: expected a turbine with radius {result.radius:g} m and rho {result.rho:g} kg/m^3 "
                          f"(those of the characterisation), found {turbine.radius:g} m and {turbine.rho:g}")
    text = Path(turbine.source).read_text(encoding="utf-8")
    if not _SECTION.search(text):
        raise ConfigError(f"{turbine.source}: expected an [aero] section, found none")
    name = name or path.stem
    table_name = f"{path.stem}_cp.txt"
    aero = (f"[aero]\nmodel = \"table\"\nfile = \"{table_name}\"\npitch_fine = \"0 deg\"\n"
            f"# fitted ({result.fit}) from {result.tsr.size} steady-state records: cp_max {result.cp_max:.4f} at "
            f"λ {result.tsr_opt:.3f}\n\n")
    text = _SECTION.sub(lambda m: aero, text, count=1)
    text = re.sub(r'^name = ".*"$', f'name = "{name}"', text, count=1, flags=re.MULTILINE)
    text = re.sub(r'^description = ".*"$', f'description = "{turbine.name} characterised from measurements"',
                  text, count=1, flags=re.MULTILINE)
    write_rosco_cp(cp_table(result), path.parent / table_name, title=name)
    tmp = path.with_suffix(".toml.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return path


def compare_bem(result: Characterisation, blade: Any, polar: Any, tsr: ArrayLike | None = None,
                pitch: float = 0.0) -> dict[str, Any]:
    """The fitted curve beside a BEM curve (:func:`windcontrol.models.bem.cp_curve`) of ``blade``/``polar``.

    Parameters
    ----------
    result : Characterisation
    blade, polar : windcontrol.models.bem.Blade, Polar
    tsr : array_like, optional  tip-speed ratios [-] (default: 25 points over the binned data)
    pitch : float  blade pitch [rad]

    Returns
    -------
    dict with ``tsr``, ``cp_fit``, ``cp_bem`` (arrays [-]), ``cp_max_bem``, ``tsr_opt_bem`` (the BEM curve's
    largest sampled value and its λ [-]) and ``rms_difference`` [-] (fit − BEM over the points).
    """
    from windcontrol.models.bem import cp_curve

    x = np.linspace(result.bin_tsr[0], result.bin_tsr[-1], 25) if tsr is None else np.asarray(tsr, float)
    surf = cp_curve(blade, polar, x, (float(pitch),))
    cb = np.asarray(surf.cp[:, 0])
    cf = result.cp_fit(x)
    i = int(np.argmax(cb))
    return {"tsr": x, "cp_fit": cf, "cp_bem": cb, "cp_max_bem": float(cb[i]), "tsr_opt_bem": float(x[i]),
            "rms_difference": float(np.sqrt(np.mean((cf - cb) ** 2)))}
