"""`SimResult`: time, named signals with units, metadata; pandas/Parquet round-trip; summary statistics."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.errors import ConfigError, DataError

__all__ = ["SimResult"]

_META_KEY = b"windcontrol.simresult"

# summary key -> (signal, statistic)
_SUMMARY = {
    "power_mean": ("power", "mean"),
    "power_std": ("power", "std"),
    "rotor_speed_mean": ("omega_r", "mean"),
    "rotor_speed_max": ("omega_r", "max"),
    "rotor_speed_std": ("omega_r", "std"),
    "tsr_mean": ("tsr", "mean"),
    "gen_torque_mean": ("torque_gen", "mean"),
    "gen_torque_std": ("torque_gen", "std"),
    "pitch_mean": ("pitch", "mean"),
    "pitch_max": ("pitch", "max"),
    "wind_mean": ("wind", "mean"),
}


@dataclass(frozen=True, eq=False)
class SimResult:
    """Logged signals of one simulation (or a batch).

    Attributes
    ----------
    time : ndarray, shape (n,)
        Log instants [s].
    signals : dict of str -> ndarray
        Shape (n,) for one run, (batch, n) for a batch [SI units, see ``units``].
    units : dict of str -> str
        Unit of each signal (``"rad/s"``, ``"N m"`` …).
    metadata : dict
        JSON-ready: turbine/plant, controller, seeds, dt_plant, dt_ctrl, decimation, duration, versions.
    """

    time: np.ndarray
    signals: dict[str, np.ndarray]
    units: dict[str, str] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    # -- access ------------------------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.signals)

    @property
    def batch_size(self) -> int | None:
        """Number of scenarios of a batch result, ``None`` for a single run."""
        first = next(iter(self.signals.values()), None)
        return None if first is None or first.ndim == 1 else int(first.shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.signals:
            raise ConfigError(f"signal: expected one of {list(self.signals)}, found {name!r}")
        return self.signals[name]

    def scenario(self, i: int) -> SimResult:
        """Scenario ``i`` of a batch as a single-run result."""
        b = self.batch_size
        if b is None:
            raise ConfigError("scenario: expected a batch result, found a single run")
        if not 0 <= i < b:
            raise ConfigError(f"scenario: expected an index in [0, {b}), found {i}")
        meta = dict(self.metadata)
        for k in ("seeds", "wind_seeds"):
            if isinstance(meta.get(k), list) and len(meta[k]) == b:
                meta[k] = [meta[k][i]]
        meta["scenario"] = i
        return SimResult(self.time, {k: v[i] for k, v in self.signals.items()}, dict(self.units), meta)

    def truncated(self, t_end: float) -> SimResult:
        """Samples with time < ``t_end`` [s] (used for the partial result of a diverged run)."""
        n = int(np.searchsorted(self.time, t_end, side="left"))
        return SimResult(self.time[:n], {k: v[..., :n] for k, v in self.signals.items()}, dict(self.units),
                         dict(self.metadata))

    # -- statistics --------------------------------------------------------------------------------------
    def summary(self) -> dict[str, float]:
        """Summary statistics in SI units (NaN where the signal was not logged).

        Keys: ``power_mean`` [W], ``power_std`` [W], ``rotor_speed_mean``/``_max``/``_std`` [rad/s],
        ``tsr_mean`` [-], ``gen_torque_mean``/``_std`` [N m] (low-speed side), ``pitch_mean``/``_max`` [rad],
        ``wind_mean`` [m/s], ``duration`` [s]. For a batch, means and extremes pool all scenarios and standard
        deviations are the mean of the per-scenario values.
        """
        out: dict[str, float] = {}
        for key, (sig, stat) in _SUMMARY.items():
            v = self.signals.get(sig)
            if v is None or v.size == 0:
                out[key] = math.nan
                continue
            if stat == "std" and v.ndim == 2:
                out[key] = float(np.mean(np.std(v, axis=-1)))
            else:
                out[key] = float(getattr(np, stat)(v))
        out["duration"] = float(self.metadata.get("duration", self.time[-1] if self.time.size else 0.0))
        return out

    # -- tables and files --------------------------------------------------------------------------------
    def to_pandas(self) -> Any:
        """A DataFrame with a ``time`` column [s] and one column per signal (plus ``scenario`` for a batch).
        Units and metadata are in ``df.attrs``."""
        import pandas as pd

        b = self.batch_size
        if b is None:
            data = {"time": self.time, **{k: np.asarray(v) for k, v in self.signals.items()}}
        else:
            n = self.time.size
            data = {"scenario": np.repeat(np.arange(b), n), "time": np.tile(self.time, b),
                    **{k: np.asarray(v).reshape(-1) for k, v in self.signals.items()}}
        df = pd.DataFrame(data)
        df.attrs["units"] = dict(self.units)
        df.attrs["metadata"] = dict(self.metadata)
        return df

    def to_parquet(self, path: str | Path) -> Path:
        """Write a Parquet file (signals as float64 columns; units and metadata in the schema metadata)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        table = pa.Table.from_pandas(self.to_pandas(), preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[_META_KEY] = json.dumps({"units": self.units, "metadata": self.metadata,
                                      "signals": list(self.signals), "batch": self.batch_size},
                                     default=_json_default).encode()
        pq.write_table(table.replace_schema_metadata(meta), path)
        return path

    @classmethod
    def from_parquet(cls, path: str | Path) -> SimResult:
        """Read a file written by :meth:`to_parquet`.

        Raises
        ------
        DataError
            The file does not exist, is not Parquet, or was not written by ``SimResult.to_parquet``.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        try:
            table = pq.read_table(path)
        except (OSError, pa.ArrowInvalid) as exc:
            raise DataError(f"{path}: expected a Parquet file written by SimResult.to_parquet, found: {exc}") \
                from exc
        raw = (table.schema.metadata or {}).get(_META_KEY)
        if raw is None:
            raise DataError(f"{path}: expected windcontrol SimResult metadata in the Parquet schema, found none")
        info = json.loads(raw)
        df = table.to_pandas()
        b = info.get("batch")
        if b is None:
            time = df["time"].to_numpy()
            signals = {k: df[k].to_numpy() for k in info["signals"]}
        else:
            n = len(df) // b
            time = df["time"].to_numpy()[:n]
            signals = {k: df[k].to_numpy().reshape(b, n) for k in info["signals"]}
        return cls(time, signals, dict(info["units"]), dict(info["metadata"]))

    def equals(self, other: SimResult, rtol: float = 0.0, atol: float = 0.0) -> bool:
        """Same signal names, units, metadata, and values within tolerance."""
        if list(self.signals) != list(other.signals) or self.units != other.units:
            return False
        if json.dumps(self.metadata, default=_json_default, sort_keys=True) != \
                json.dumps(other.metadata, default=_json_default, sort_keys=True):
            return False
        if self.time.shape != other.time.shape or not np.allclose(self.time, other.time, rtol=rtol, atol=atol):
            return False
        return all(self.signals[k].shape == other.signals[k].shape
                   and np.allclose(self.signals[k], other.signals[k], rtol=rtol, atol=atol, equal_nan=True)
                   for k in self.signals)


def _json_default(o: object) -> object:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
