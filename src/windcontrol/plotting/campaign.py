"""Figures of the campaign report (matplotlib Agg; returned, never shown)."""

from __future__ import annotations

import json
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["campaign_figures"]


def _label(row: Any) -> str:
    s = json.loads(row["settings"]) if isinstance(row["settings"], str) else {}
    pts = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in s.items())
    return f"{row['turbine']} · {row['controller']}" + (f" ({pts})" if pts else "")


def campaign_figures(tables: Any, group: list[str]) -> list[tuple[Any, str, str]]:
    """The campaign report's figures (a ``CampaignTables``; rows grouped by the ``group`` columns) as (figure,
    file name, caption): seed-averaged power curve and the first DEL column per wind speed under normal
    turbulence."""
    out = []
    st = tables.statistics[tables.statistics["wind_type"] == "ntm"]
    if st.empty:
        return out
    fig, ax = plt.subplots(figsize=(7, 4))
    for _, g in st.groupby(group, sort=False):
        ax.plot(g["wind_speed"], g["power_mean"] / 1e6, "o-", label=_label(g.iloc[0]))
    ax.set_xlabel("mean wind speed [m/s]")
    ax.set_ylabel("mean power [MW]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    out.append((fig, "power_curve", "Seed-averaged power curve under normal turbulence"))
    del_cols = [c for c in st.columns if c.startswith("del_")]
    if del_cols:
        c = del_cols[0]
        fig, ax = plt.subplots(figsize=(7, 4))
        for _, g in st.groupby(group, sort=False):
            ax.plot(g["wind_speed"], g[c], "o-", label=_label(g.iloc[0]))
        ax.set_xlabel("mean wind speed [m/s]")
        ax.set_ylabel(f"{c} [SI]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
        out.append((fig, "del_vs_speed", f"Seed-averaged damage-equivalent load {c} per wind speed"))
    return out
