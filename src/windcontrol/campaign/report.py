"""Campaign aggregation: statistics per load case, lifetime DELs and AEP per turbine × controller variant, as
tables (DataFrames, CSV) and a self-contained HTML report with plots.

Wind-speed weights (lifetime DELs) and AEP use the distribution of ``postprocess.aep`` (Weibull of mean
``v_mean`` and shape ``k``, or Rayleigh): the NTM speeds of the campaign split [cut-in, cut-out] into bins at their
midpoints, each speed weighted by its bin's probability, shared equally by its seeds. Without ``postprocess.aep``
every speed weighs the same (said in the report). AEP integrates the seed-averaged NTM power curve over the
simulated speed range only (zero outside it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.campaign.store import CampaignStore
from windcontrol.errors import DataError
from windcontrol.plotting.campaign import campaign_figures

__all__ = ["CampaignTables", "campaign_tables", "campaign_report"]

_GROUP = ["turbine", "controller", "variant", "settings"]


@dataclass(frozen=True)
class CampaignTables:
    """Aggregated results.

    Attributes
    ----------
    statistics : DataFrame  per (turbine, controller, variant, wind type, speed): cases and seed-averaged
        statistics [SI] and DELs
    lifetime_del : DataFrame  per (turbine, controller, variant): lifetime-weighted DEL of each DEL column
        [signal unit] and its ratio to the first variant
    aep : DataFrame  per (turbine, controller, variant): AEP [MWh] and its ratio to the first variant
    weights_note : str  how the speeds were weighted
    """

    statistics: Any
    lifetime_del: Any
    aep: Any
    weights_note: str


def _bin_weights(speeds: np.ndarray, lo: float, hi: float, aep_spec: Any) -> np.ndarray:
    from windcontrol.analysis import weibull_pdf, weibull_scale_from_mean

    if aep_spec is None:
        return np.full(speeds.size, 1.0 / speeds.size)
    k = 2.0 if aep_spec.distribution == "rayleigh" else aep_spec.k
    c = weibull_scale_from_mean(aep_spec.v_mean, k)
    edges = np.concatenate([[min(lo, speeds[0])], 0.5 * (speeds[1:] + speeds[:-1]), [max(hi, speeds[-1])]])
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        g = np.linspace(a, b, 201)
        out.append(np.trapezoid(weibull_pdf(g, k, c), g))
    return np.asarray(out)


def campaign_tables(store: CampaignStore) -> CampaignTables:
    """Aggregate the finished cases of a store (see the module docstring).

    Raises
    ------
    DataError
        No finished case yet, or a catalogued file cannot be read.
    """
    import pandas as pd

    from windcontrol.analysis import aep, lifetime_del
    from windcontrol.models.turbine import load_turbine

    camp = store.campaign
    df = store.results_frame()
    if df.empty:
        raise DataError(f"{store.folder}: expected finished cases to report, found none")
    del_cols = [c for c in df.columns if c.startswith("del_")]
    val_cols = [c for c in df.columns if c.endswith(("_mean", "_std", "_max", "_min"))] + del_cols
    stats = (df.groupby([*_GROUP, "wind_type", "wind_speed"], dropna=False, sort=True)[val_cols].mean()
             .reset_index())
    stats.insert(len(_GROUP) + 2, "cases", df.groupby([*_GROUP, "wind_type", "wind_speed"], dropna=False,
                                                       sort=True).size().to_numpy())
    ntm = df[df["wind_type"] == "ntm"]
    spec = camp.postprocess.aep
    note = ("speeds weighted by the probability of their bin under "
            f"{'a Rayleigh' if spec is None or spec.distribution == 'rayleigh' else 'a Weibull'} law"
            + (f" of mean {spec.v_mean:g} m/s" if spec is not None else "")) if spec is not None else \
        "no [postprocess.aep] distribution: every NTM speed weighs the same"
    ld_rows, aep_rows = [], []
    ranges = {}
    for t in camp.turbines:
        op = load_turbine(t.name, variant=t.variant).operation
        ranges[t.key] = (op.wind_cut_in, op.wind_cut_out)
    for key, g in ntm.groupby(_GROUP, sort=False):
        speeds = np.sort(g["wind_speed"].unique())
        lo, hi = ranges[key[0]]
        w_speed = dict(zip(speeds, _bin_weights(speeds, lo, hi, spec), strict=True))
        n_seed = g.groupby("wind_speed")["case_id"].transform("count").to_numpy()
        weights = np.array([w_speed[v] for v in g["wind_speed"]]) / n_seed
        row = dict(zip(_GROUP, key, strict=True))
        for c in del_cols:
            m = float(c.rsplit("_m", 1)[1])
            row[c] = lifetime_del(g[c].to_numpy(), weights, m)
        ld_rows.append(row)
        if spec is not None and speeds.size >= 2:
            curve = g.groupby("wind_speed")["power_mean"].mean()
            e = aep(curve.index.to_numpy(), curve.to_numpy(), spec.v_mean, 2.0 if spec.distribution == "rayleigh"
                    else spec.k, availability=spec.availability)
            aep_rows.append({**dict(zip(_GROUP, key, strict=True)), "aep_MWh": e / 3.6e9,
                             "speeds": f"{speeds[0]:g}–{speeds[-1]:g} m/s"})
    lifetime = pd.DataFrame(ld_rows)
    for c in del_cols:
        if len(lifetime):
            lifetime[f"{c}_ratio"] = lifetime[c] / lifetime[c].iloc[0]
    aep_df = pd.DataFrame(aep_rows)
    if len(aep_df):
        aep_df["aep_ratio"] = aep_df["aep_MWh"] / aep_df["aep_MWh"].iloc[0]
    return CampaignTables(stats, lifetime, aep_df, note)


def campaign_report(folder: str | Path) -> tuple[CampaignTables, Path]:
    """Write ``DIR/report/report.html`` (tables, CSV files and plots) for a campaign result folder.

    Parameters
    ----------
    folder : str or Path
        A campaign result folder.

    Returns
    -------
    (CampaignTables, Path)
        The tables and the report's path.

    Raises
    ------
    DataError
        The store fails its integrity check (:meth:`CampaignStore.verify`) or has no finished case.
    """
    from windcontrol.report import Report

    store = CampaignStore.open(folder)
    problems = store.verify()  # a damaged or edited store is not reported on
    if problems:
        raise DataError(f"{store.folder}: expected a sound result store, found {len(problems)} problem(s), the first: "
                        f"{problems[0]} (see 'windcontrol campaign status')")
    tables = campaign_tables(store)
    out = store.folder / "report"
    out.mkdir(exist_ok=True)
    camp = store.campaign
    counts = store.counts()
    rep = Report(f"Campaign {camp.name}", out)
    rep.text(camp.description or f"{counts['total']} cases of {camp.duration:g} s.")
    rep.settings({"cases": counts["total"], "done": counts["done"], "failed": counts["failed"],
                  "pending": counts["pending"], "duration [s]": camp.duration, "dt [s]": camp.dt,
                  "transient [s]": camp.transient, "batch size": camp.batch_size,
                  "turbines": ", ".join(t.key for t in camp.turbines),
                  "controllers": ", ".join(c.key for c in camp.controllers), "weights": tables.weights_note})
    rep.heading("Lifetime damage-equivalent loads")
    rep.text(f"Normal-turbulence cases, {tables.weights_note}; ratios to the first variant.")
    rep.table(tables.lifetime_del.to_dict("records"), "Lifetime DEL [SI]", csv_name="lifetime_del.csv")
    rep.heading("Annual energy production")
    if len(tables.aep):
        rep.table(tables.aep.to_dict("records"), "AEP [MWh] over the simulated speed range", csv_name="aep.csv")
    else:
        rep.text("No AEP: the campaign has no [postprocess.aep] section or fewer than two NTM speeds.")
    for fig, name, caption in campaign_figures(tables, _GROUP):
        rep.figure(fig, name, caption)
    rep.heading("Statistics per load case")
    tables.statistics.to_csv(out / "statistics.csv", index=False)
    cols = [c for c in tables.statistics.columns if not c.endswith(("_std", "_min", "_max"))]
    rep.table(tables.statistics[cols].to_dict("records"), "Seed-averaged means [SI] and DELs over [transient, "
              "duration); statistics.csv has std, min and max too")
    return tables, rep.write()
