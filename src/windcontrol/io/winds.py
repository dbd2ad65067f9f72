"""Wind files of the OpenFAST chain: TurbSim full fields (``.bts``, read by ``openfast_io.turbsim_file``) and
InflowWind uniform wind files (``.wnd``/``.hh``), as windcontrol :class:`~windcontrol.models.wind.WindSeries`."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.errors import DataError
from windcontrol.io._common import existing_file, quiet_call
from windcontrol.models.wind import WindSeries

__all__ = ["WindField", "read_turbsim", "read_inflow_wind", "wind_from_openfast_file"]


@dataclass(frozen=True)
class WindField:
    """A TurbSim full field.

    Attributes
    ----------
    time : (nt,) [s];  y : (ny,) lateral grid, centred on the hub [m];  z : (nz,) heights [m]
    u : (3, nt, ny, nz) velocity components (longitudinal, lateral, vertical) [m/s]
    hub_height : reference height of the file [m];  u_ref : reference mean wind of the file [m/s]
    source : the file;  tower : (3, nt, n_tower) tower-point velocities [m/s] (may be empty)
    """

    time: np.ndarray
    y: np.ndarray
    z: np.ndarray
    u: np.ndarray
    hub_height: float
    u_ref: float
    source: str = ""
    tower: np.ndarray = field(default_factory=lambda: np.zeros((3, 0, 0)))

    @property
    def dt(self) -> float:
        """Time step [s]."""
        return float(self.time[1] - self.time[0])

    def at(self, y: float, z: float) -> np.ndarray:
        """Longitudinal wind at (y, z) [m], bilinear in the grid [m/s], shape (nt,)."""
        for name, v, grid in (("y", y, self.y), ("z", z, self.z)):
            if not grid[0] - 1e-9 <= v <= grid[-1] + 1e-9:
                raise DataError(f"{name}: expected a point inside the grid [{grid[0]:g}, {grid[-1]:g}] m, found {v:g}")
        iy = int(np.clip(np.searchsorted(self.y, y) - 1, 0, self.y.size - 2))
        iz = int(np.clip(np.searchsorted(self.z, z) - 1, 0, self.z.size - 2))
        ty = (y - self.y[iy]) / (self.y[iy + 1] - self.y[iy])
        tz = (z - self.z[iz]) / (self.z[iz + 1] - self.z[iz])
        u = self.u[0]
        return ((1 - ty) * (1 - tz) * u[:, iy, iz] + ty * (1 - tz) * u[:, iy + 1, iz]
                + (1 - ty) * tz * u[:, iy, iz + 1] + ty * tz * u[:, iy + 1, iz + 1])

    def _series(self, values: np.ndarray, kind: str) -> WindSeries:
        return WindSeries(self.dt, np.asarray(values, float), float(self.time[0]), None, "wind",
                          {"model": f"turbsim:{kind}", "file": self.source})

    def hub(self, hub_height: float | None = None) -> WindSeries:
        """Longitudinal wind at the hub (y = 0, z = ``hub_height``, default the file's reference height)."""
        return self._series(self.at(0.0, self.hub_height if hub_height is None else hub_height), "hub")

    def rotor_effective(self, radius: float, hub_height: float | None = None) -> WindSeries:
        """Rotor-effective wind: the mean longitudinal wind over the grid points inside the rotor disc of
        ``radius`` [m] centred at (0, ``hub_height``) [m] (equal weights; the grid is uniform)."""
        zh = self.hub_height if hub_height is None else hub_height
        if not (math.isfinite(radius) and radius > 0):
            raise DataError(f"radius: expected a positive rotor radius [m], found {radius}")
        yy, zz = np.meshgrid(self.y, self.z, indexing="ij")
        inside = (yy**2 + (zz - zh) ** 2) <= radius**2
        if not inside.any():
            raise DataError(f"radius: expected grid points inside the rotor disc (R = {radius:g} m at {zh:g} m), "
                            "found none")
        return self._series(self.u[0][:, inside].mean(axis=1), f"rotor_effective R={radius:g}")


def read_turbsim(path: str | Path) -> WindField:
    """Read a TurbSim ``.bts`` full field with ``openfast_io.turbsim_file.TurbSimFile``.

    Raises
    ------
    DataError
        Missing file, wrong suffix, a truncated or unreadable file, fewer than 2 time steps or grid points.
    """
    from openfast_io.turbsim_file import TurbSimFile

    p = existing_file(path, "TurbSim file", (".bts",))
    where = f"TurbSim file {p}"
    size = p.stat().st_size
    ts = quiet_call(TurbSimFile, str(p), where=where, expected="a TurbSim binary full field (.bts)")
    nt, ny, nz = ts["u"].shape[1:]
    expected = 2 * 3 * nt * (ny * nz + ts["uTwr"].shape[2])
    if size < expected or nt < 2 or ny < 2 or nz < 2:
        raise DataError(f"{where}: expected {expected} bytes of field data for {nt} x {ny} x {nz} points and at "
                        f"least 2 of each, found a file of {size} bytes (truncated?)")
    return WindField(np.asarray(ts["t"], float), np.asarray(ts["y"], float), np.asarray(ts["z"], float),
                     np.asarray(ts["u"], float), float(ts["zRef"]), float(ts["uRef"]), str(p),
                     np.asarray(ts["uTwr"], float))


def read_inflow_wind(path: str | Path, dt: float | None = None) -> WindSeries:
    """An InflowWind uniform wind file (``.wnd``/``.hh``: time, speed, direction [deg], vertical speed, shears,
    gust) as a WindSeries on a uniform grid (linear interpolation between rows, as InflowWind does).

    Only time, horizontal speed and direction are used; non-zero vertical speed, shear or gust columns are noted
    in ``meta["ignored"]`` and warned about (never silently dropped).

    Parameters
    ----------
    dt : output step [s]; default the smallest time step of the file (at least 0.01 s)
    """
    p = existing_file(path, "InflowWind file", (".wnd", ".hh"))
    rows = []
    for k, line in enumerate(p.read_text(errors="replace").splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith(("!", "#")):
            continue
        try:
            rows.append([float(v) for v in s.split()])
        except ValueError:
            raise DataError(f"InflowWind file {p}: line {k}: expected numbers, found {s[:40]!r}") from None
    if len(rows) < 2 or min(len(r) for r in rows) < 3:
        raise DataError(f"InflowWind file {p}: expected at least 2 rows of time, speed and direction, found "
                        f"{len(rows)} rows")
    width = min(len(r) for r in rows)
    a = np.asarray([r[:width] for r in rows], float)
    dup = np.concatenate([[False], np.diff(a[:, 0]) == 0])
    if np.any(dup & np.any(a != np.roll(a, 1, axis=0), axis=1)):
        k = int(np.argmax(dup & np.any(a != np.roll(a, 1, axis=0), axis=1)))
        raise DataError(f"InflowWind file {p}: expected one set of values per time, found two at t = {a[k, 0]} s")
    a = a[~dup]  # repeated identical rows (ROSCO's NoShr_9-14 file has them)
    t = a[:, 0]
    if np.any(np.diff(t) <= 0):
        k = int(np.argmin(np.diff(t) > 0))
        raise DataError(f"InflowWind file {p}: column time must increase; row {k + 2} has {t[k + 1]} after {t[k]}")
    names = ["vertical_speed", "horizontal_shear", "vertical_shear", "linear_vertical_shear", "gust"][:width - 3]
    ignored = [n for j, n in enumerate(names, start=3) if np.any(a[:, j] != 0)]
    if ignored:
        warnings.warn(f"{p.name}: columns {ignored} are not represented by a hub-height WindSeries", stacklevel=2)
    step = dt if dt is not None else max(float(np.min(np.diff(t))), 0.01)
    if not step > 0:
        raise DataError(f"dt: expected a positive time step [s], found {step}")
    grid = t[0] + step * np.arange(int(math.floor((t[-1] - t[0]) / step + 1e-9)) + 1)
    speed = np.interp(grid, t, a[:, 1])
    direction = np.radians(np.interp(grid, t, a[:, 2]))
    meta: dict[str, Any] = {"model": "inflowwind:uniform", "file": str(p), "ignored": ignored}
    return WindSeries(step, speed, float(grid[0]), direction if np.any(direction != 0) else None, "wind", meta)


def wind_from_openfast_file(spec: str, duration: float, radius: float, hub_height: float,
                            dt: float | None = None) -> WindSeries | None:
    """The wind of a CLI ``--wind file:PATH`` for an OpenFAST-chain file (``.bts`` → rotor-effective wind of the
    field for ``radius`` [m] at ``hub_height`` [m]; ``.wnd``/``.hh`` → the uniform wind), resampled linearly to
    ``dt`` [s] (default the file's) from 0 s and cut to ``duration`` [s]; ``None`` for another suffix (handled by
    :func:`windcontrol.models.wind.wind_from_spec`)."""
    if not spec.lower().startswith("file:"):
        return None
    path = Path(spec[5:])
    suffix = path.suffix.lower()
    if suffix == ".bts":
        series = read_turbsim(path).rotor_effective(radius, hub_height)
    elif suffix in (".wnd", ".hh"):
        series = read_inflow_wind(path)
    else:
        return None
    if series.t0 + series.duration < duration - 1e-9 or series.t0 > 1e-9:
        raise DataError(f"wind file {path}: covers [{series.t0:g}, {series.t0 + series.duration:g}] s, duration asks "
                        f"for [0, {duration:g}] s")
    step = series.dt if dt is None else dt
    grid = step * np.arange(int(math.floor(duration / step + 1e-9)) + 1)
    vals = np.interp(grid, series.time, series.values)
    d = None if series.direction is None else np.interp(grid, series.time, series.direction)
    return WindSeries(step, vals, 0.0, d, series.name, dict(series.meta))
