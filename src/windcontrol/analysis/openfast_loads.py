"""Loads over a folder of OpenFAST runs (the pCrunch job): per-run statistics, DELs with the DEL definition of
:mod:`windcontrol.analysis.fatigue` (exact ASTM rainflow, N_eq = 1 Hz × the run's duration), lifetime DELs weighted
by a Weibull law over the runs' mean winds, and AEP from the mean power per wind."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.analysis.energy import aep, weibull_pdf, weibull_scale_from_mean
from windcontrol.analysis.fatigue import damage_equivalent_load, lifetime_del
from windcontrol.errors import ConfigError, DataError
from windcontrol.io.openfast import read_openfast_output

__all__ = ["openfast_loads", "DEFAULT_CHANNELS"]

DEFAULT_CHANNELS = ("tower_base_my", "blade_root_my", "torque_shaft")


def _runs(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise ConfigError(f"--openfast-outputs: expected a folder of .out/.outb files, found none at {folder}")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in (".out", ".outb"))
    if not files:
        raise ConfigError(f"--openfast-outputs: expected .out/.outb files in {folder}, found none")
    return files


def _stats(x: np.ndarray) -> dict[str, float]:
    return {"mean": float(np.mean(x)), "std": float(np.std(x)), "min": float(np.min(x)), "max": float(np.max(x))}


def openfast_loads(folder: str | Path, channels: Sequence[str] = DEFAULT_CHANNELS,
                   slopes: Sequence[float] = (4.0, 10.0), *, v_mean: float = 8.5, k: float = 2.0) -> dict[str, Any]:
    """Statistics, DELs (per run, [channel unit]) and AEP [J] of every OpenFAST output in ``folder``.

    Parameters
    ----------
    channels : windcontrol glossary names or OpenFAST channel names (SI units after reading; an OpenFAST name with
        a glossary entry is reported under the glossary name)
    slopes : inverse S-N slopes m [-];  v_mean : annual mean wind [m/s];  k : Weibull shape [-]

    Returns
    -------
    dict
        ``runs`` (file, duration [s], wind_mean [m/s], power_mean [W], stats {channel: mean/std/min/max},
        DEL {channel_m: value}), ``lifetime_del`` (Weibull-weighted over the runs' mean winds; damage-consistent),
        ``aep_J`` (mean power per distinct mean wind, linear between; NaN with fewer than 2 winds), ``units``.
    """
    if not slopes or any(not (math.isfinite(m) and m > 0) for m in slopes):
        raise ConfigError(f"--m: expected positive S-N slopes, found {list(slopes)}")
    runs, units = [], {}
    for f in _runs(Path(folder)):
        res = read_openfast_output(f)
        back = {v: k for k, v in res.metadata["openfast_names"].items()}
        channels = [c if c in res.signals else back.get(c, c) for c in channels]  # OpenFAST names -> glossary
        missing = [c for c in channels if c not in res.signals]
        if missing:
            raise DataError(f"{f}: --channels {missing}: expected channels of the file, found none (it has e.g. "
                            f"{list(res.names[:6])})")
        dur = float(res.time[-1] - res.time[0])
        row: dict[str, Any] = {"file": f.name, "duration": dur,
                               "wind_mean": float(np.mean(res["wind"])) if "wind" in res.signals else math.nan,
                               "power_mean": float(np.mean(res["power"])) if "power" in res.signals else math.nan,
                               "stats": {c: _stats(res[c]) for c in channels}, "DEL": {}}
        for c in channels:
            units[c] = res.units[c]
            for m in slopes:
                row["DEL"][f"{c}_m{m:g}"] = damage_equivalent_load(res[c], m, duration=dur)
        runs.append(row)
    winds = np.array([r["wind_mean"] for r in runs])
    out: dict[str, Any] = {"folder": str(folder), "runs": runs, "units": units, "slopes": list(slopes),
                           "channels": list(channels), "v_mean": v_mean, "k": k}
    if np.all(np.isfinite(winds)):
        w = weibull_pdf(winds, k, weibull_scale_from_mean(v_mean, k))
        out["lifetime_del"] = {key: lifetime_del([r["DEL"][key] for r in runs], w, float(key.rsplit("_m", 1)[1]))
                               for key in runs[0]["DEL"]} if np.sum(w) > 0 else {}
        vs = np.unique(np.round(winds, 6))
        pw = np.array([np.mean([r["power_mean"] for r in runs if round(r["wind_mean"], 6) == v]) for v in vs])
        out["aep_J"] = aep(vs, pw, v_mean, k) if vs.size >= 2 and np.all(np.isfinite(pw)) else math.nan
        out["aep_wind_range"] = [float(vs[0]), float(vs[-1])]  # P = 0 outside the runs' winds
    else:
        out["lifetime_del"], out["aep_J"] = {}, math.nan
    return out
