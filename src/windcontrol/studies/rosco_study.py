"""windcontrol against ROSCO side by side (issue 22, ``windcontrol study rosco``): the same plant (windcontrol's full
8-state model), the same Kaimal winds (common random numbers: every controller sees the same records), three
controllers — ROSCO's compiled library with ROSCO's own DISCON.IN, ROSCO's library with windcontrol's exported
DISCON.IN (:mod:`windcontrol.io.discon_out`), and windcontrol's baseline controller — and, on the turbines of
``pid_turbines`` (nrel5mw), a fourth: windcontrol's DEL-optimised wind-scheduled PID, the design of the controller
registry's ``pid-opt`` (:func:`windcontrol.tuning.pid.optimize_pid` at the registry's default budget: tuning winds 14,
18, 22 m/s, seeds 101, 102, 120 s each; differential evolution then L-BFGS-B on exact gradients, at the optimiser's
dt 0.01 s, the gains in continuous-time units) run at the study's controller interval ``dt_ctrl``.

Per wind and seed: mean power, damage-equivalent loads (tower base and shaft m = 4, blade root m = 10, per analysed
time, the channels of :mod:`windcontrol.studies.loads`), pitch travel [deg per 10 min] and duty (time fraction with
|pitch rate| > 0.1 °/s), peak rotor speed and time above rated speed. AEP for Rayleigh winds of 8.5 and 10 m/s mean
(from the per-wind mean power), each per seed, so every estimate is a mean over seeds with its standard deviation and
95 % interval; controller differences are taken seed by seed (common random numbers). ``report.html``, ``table.csv``
(per wind and controller), ``findings.csv`` and ``results.json``; figures from :mod:`windcontrol.plotting.rosco`.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.errors import ConfigError, require_positive

__all__ = ["RoscoSettings", "RoscoResult", "CONTROLLERS", "run", "findings"]

_log = logging.getLogger(__name__)
CONTROLLERS = ("ROSCO (own DISCON.IN)", "ROSCO (windcontrol's DISCON.IN)", "windcontrol baseline",
               "windcontrol DEL-optimised PID")
_LOG = ("omega_r", "pitch", "pitch_rate", "power", "tower_x", "thrust", "torque_shaft", "wind")
_SRC_ROSCO = "Abbas et al. 2022, WES 7, 53-73 (ROSCO), and ROSCO 2.10.6's NREL-5MW DISCON.IN"
_SRC_ISSUE = "windcontrol issue 22 (windcontrol vs ROSCO)"


@dataclass(frozen=True)
class RoscoSettings:
    """Settings (SI). Defaults are the full size; :meth:`quick` the test size.

    Attributes
    ----------
    turbines : turbines compared (those not shipped in this build are listed as not attempted)
    winds : mean hub winds [m/s];  seeds : turbulence seeds per wind (seeds ``seed`` …) [-]
    duration : analysed time per run [s];  lead_in : discarded start [s]
    dt_plant : RK4 step [s];  dt_ctrl : controller (DISCON communication) interval [s], a multiple of dt_plant
    (0.02 s: ROSCO's own simulator runs at 0.025 s, which is no multiple of the plant's 0.01 s)
    turbulence_class : IEC category of the Kaimal records;  seed : first seed [-];  decimation : log every N steps
    rotor_wind : feed the rotor the rotor-effective wind — the hub-point Kaimal record through
        :func:`~windcontrol.models.wind.rotor_effective` (first-order spatial filter, τ = 1.3 R / V) — instead of the
        hub-point record itself (``False``: the CLI's ``ntm`` and ROSCO's own simple simulator). A 240 m rotor
        averages the eddies that the hub point sees; on the point record ROSCO's own controller overspeeds the
        iea15mw to 1.5× rated (BENCHMARKS.md, session 7)
    pid_turbines : turbines that also run the DEL-optimised PID (the fourth controller) [-]
    pid_winds : its tuning mean winds [m/s] (region 3);  pid_seeds : its tuning seeds [-] (other records than the
        study's);  pid_duration, pid_discard : evaluated time and discarded start of each tuning run [s]
    pid_de_popsize, pid_de_maxiter, pid_local_maxiter : the optimiser's budget [-] (defaults: the registry's
        ``pid-opt``, with optimize_pid's population size and discard)
    """

    turbines: tuple[str, ...] = ("nrel5mw", "iea15mw")
    winds: tuple[float, ...] = (4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0, 22.0, 24.0)
    seeds: int = 3
    duration: float = 600.0
    lead_in: float = 60.0
    dt_plant: float = 0.01
    dt_ctrl: float = 0.02
    turbulence_class: str = "B"
    seed: int = 1
    decimation: int = 10
    rotor_wind: bool = True
    pid_turbines: tuple[str, ...] = ("nrel5mw",)
    pid_winds: tuple[float, ...] = (14.0, 18.0, 22.0)
    pid_seeds: tuple[int, ...] = (101, 102)
    pid_duration: float = 120.0
    pid_discard: float = 30.0
    pid_de_popsize: int = 5
    pid_de_maxiter: int = 3
    pid_local_maxiter: int = 5

    def __post_init__(self) -> None:
        require_positive(self, ("duration", "dt_plant", "dt_ctrl", "seeds", "decimation", "pid_duration",
                                "pid_de_popsize", "pid_de_maxiter", "pid_local_maxiter"), "rosco.")
        if not (isinstance(self.pid_discard, int | float) and self.pid_discard >= 0):
            raise ConfigError(f"rosco.pid_discard: expected a non-negative time [s], found {self.pid_discard!r}")
        if any(not isinstance(n, str) for n in self.pid_turbines):
            raise ConfigError(f"rosco.pid_turbines: expected turbine names, found {self.pid_turbines!r}")
        if not self.pid_winds or any(not (isinstance(v, int | float) and v > 0) for v in self.pid_winds):
            raise ConfigError(f"rosco.pid_winds: expected positive winds [m/s], found {self.pid_winds!r}")
        if not self.pid_seeds or any(not isinstance(k, int) for k in self.pid_seeds):
            raise ConfigError(f"rosco.pid_seeds: expected integer seeds, found {self.pid_seeds!r}")
        if not isinstance(self.rotor_wind, bool):
            raise ConfigError(f"rosco.rotor_wind: expected true or false, found {self.rotor_wind!r}")
        ratio = self.dt_ctrl / self.dt_plant
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ConfigError(f"rosco.dt_ctrl: expected an integer multiple of dt_plant = {self.dt_plant:g} s, "
                              f"found {self.dt_ctrl:g} s (ratio {ratio:g})")
        if not (isinstance(self.lead_in, int | float) and self.lead_in >= 0):
            raise ConfigError(f"rosco.lead_in: expected a non-negative time [s], found {self.lead_in!r}")
        if not self.winds or any(not (isinstance(v, int | float) and v > 0) for v in self.winds):
            raise ConfigError(f"rosco.winds: expected positive winds [m/s], found {self.winds!r}")

    @classmethod
    def quick(cls, seed: int = 1) -> RoscoSettings:
        """Test size: nrel5mw, 3 winds, 1 seed, 30 s analysed after 10 s, controller dt 0.05 s; the PID optimised
        once at a small budget — the one of ``tests/tuning/test_pid.py``'s optimisation (16 m/s, seeds 11 and 12,
        60 s after 10 s, population 9 for two generations, three gradient iterations), so that the test suite
        compiles that optimisation once (its persistent compilation cache), not twice."""
        return cls(turbines=("nrel5mw",), winds=(8.0, 14.0, 20.0), seeds=1, duration=30.0, lead_in=10.0,
                   dt_ctrl=0.05, seed=seed, pid_winds=(16.0,), pid_seeds=(11, 12), pid_duration=60.0,
                   pid_discard=10.0, pid_de_popsize=3, pid_de_maxiter=2, pid_local_maxiter=3)


@dataclass(frozen=True)
class RoscoResult:
    """``rows`` (one per turbine, controller, wind, seed), ``summary`` (per turbine and controller: AEP and lifetime
    DELs with their spread over seeds), ``findings``, ``report_path``, ``traces`` (one SimResult per controller at the
    highest wind, first seed, for the figures; not in results.json)."""

    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    findings: list[dict[str, Any]]
    report_path: Path
    traces: dict[str, Any]
    settings: RoscoSettings
    pid_design: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"settings": asdict(self.settings), "rows": self.rows, "summary": self.summary,
                "findings": self.findings, "pid_design": self.pid_design}


def _metrics(turbine: Any, res: Any, b: int | None, keep: np.ndarray, duration: float) -> dict[str, float]:
    """The per-run numbers (see the module docstring) of run ``b`` of ``res`` (``None``: a single run)."""
    from windcontrol.analysis.fatigue import damage_equivalent_load

    sig = {n: (res[n] if b is None else res[n][b])[keep] for n in _LOG}
    tp = turbine.params
    arm = 2.0 * tp.radius / (3.0 * turbine.spec.rotor.n_blades)
    w_r = turbine.operation.rated_rotor_speed
    rate = np.abs(sig["pitch_rate"])
    return {"power_mean": float(sig["power"].mean()), "wind_mean": float(sig["wind"].mean()),
            "DEL_tower_base_m4": damage_equivalent_load(tp.tower_stiffness * turbine.hub_height * sig["tower_x"], 4.0,
                                                        duration=duration),
            "DEL_shaft_m4": damage_equivalent_load(sig["torque_shaft"], 4.0, duration=duration),
            "DEL_blade_root_m10": damage_equivalent_load(arm * sig["thrust"], 10.0, duration=duration),
            "pitch_travel_deg_10min": float(np.sum(np.abs(np.diff(sig["pitch"]))) * 180 / math.pi * 600 / duration),
            "pitch_duty": float(np.mean(rate > math.radians(0.1))),
            "omega_max_rel": float(sig["omega_r"].max() / w_r),
            "time_above_rated": float(np.mean(sig["omega_r"] > w_r))}


def _turbine_runs(name: str, s: RoscoSettings, out: Path, progress: Callable[[str], None] | None):
    """All runs of one turbine: (rows, traces, export, PID design or None)."""
    from windcontrol.control.baseline import baseline_controller
    from windcontrol.control.discon import DisconController, rosco_discon_in, rosco_library, steady_start
    from windcontrol.io.discon_out import write_discon_in
    from windcontrol.models.turbine import load_turbine
    from windcontrol.models.wind import kaimal_batch, rotor_effective
    from windcontrol.sim import ActuatorLimits
    from windcontrol.tuning.scenario import Scenario

    t = load_turbine(name)
    plant = t.plant("full")
    lim = ActuatorLimits.for_turbine(t)
    base = baseline_controller(t, dt=s.dt_ctrl)
    export = write_discon_in(t, base, out / f"DISCON_{name}_windcontrol.IN")
    ctrls = {CONTROLLERS[0]: DisconController(rosco_library(), rosco_discon_in(name), turbine=t, dt=s.dt_ctrl),
             CONTROLLERS[1]: DisconController(rosco_library(), export.path, turbine=t, dt=s.dt_ctrl)}
    total = s.lead_in + s.duration
    seeds = list(range(s.seed, s.seed + s.seeds))
    recs, keys = [], []
    for v in s.winds:
        hub = kaimal_batch(float(v), total, s.dt_plant, seeds, hub_height=t.hub_height,
                           turbulence_class=s.turbulence_class)
        ser = (rotor_effective(hub, t.radius, mean=float(v)) if s.rotor_wind else hub).values
        recs += [ser[i] for i in range(len(seeds))]
        keys += [(float(v), sd) for sd in seeds]
    rows, traces = [], {}
    kw = dict(duration=total, dt_plant=s.dt_plant, plant=plant, actuators=lim, log=tuple(_LOG),
              decimation=s.decimation)  # the Scenario fields every run shares
    for label, c in ctrls.items():
        for rec, (v, sd) in zip(recs, keys, strict=True):
            x0, u0 = steady_start(t, plant, float(rec[0]))
            r = Scenario(t, c, rec, x0=x0, u0=u0, seeds=(sd,), **kw).run(stepping=True)
            keep = r.time >= s.lead_in - 1e-9
            rows.append({"turbine": name, "controller": label, "wind": v, "seed": sd,
                         **_metrics(t, r, None, keep, s.duration)})
            if v == max(s.winds) and sd == seeds[0]:
                traces[label] = r
        if progress:
            progress(f"{name}: {label}")
    batch = {CONTROLLERS[2]: base}
    design = None
    if name in s.pid_turbines:
        batch[CONTROLLERS[3]], design = _pid_design(t, s)
    for label, c in batch.items():
        rows += _batch_rows(t, c, label, recs, keys, s, kw, traces)
        if progress:
            progress(f"{name}: {label}")
    return rows, traces, export, design


def _batch_rows(t: Any, ctrl: Any, label: str, recs: list[np.ndarray], keys: list[tuple[float, int]],
                s: RoscoSettings, kw: dict[str, Any], traces: dict[str, Any]) -> list[dict[str, Any]]:
    """The rows of a JAX controller (one ``simulate_batch`` over every record, each from the controller's operating
    point at its own record's first sample); its trace at the highest wind, first seed, goes into ``traces``.

    ``x0="operating_point"``: simulate_batch's default starts *every* record at the first record's operating point
    (the lowest wind's), which put the baseline's 20 m/s run of ``--quick`` through a start from 8 m/s equilibrium
    (fine pitch, 0.83x rated speed) whose tower oscillation outlived the lead-in: tower DEL 4.6e7 N m in the batch
    against 1.7e7 N m for the same record alone."""
    from windcontrol.tuning.scenario import Scenario

    r = Scenario(t, ctrl, recs, seeds=tuple(k[1] for k in keys), x0="operating_point", **kw).run()
    keep = r.time >= s.lead_in - 1e-9
    rows = [{"turbine": t.name, "controller": label, "wind": v, "seed": sd, **_metrics(t, r, b, keep, s.duration)}
            for b, (v, sd) in enumerate(keys)]
    traces[label] = r.scenario(keys.index((max(s.winds), s.seed)))
    return rows


def _pid_design(t: Any, s: RoscoSettings) -> tuple[Any, dict[str, Any]]:
    """The DEL-optimised PID (:func:`windcontrol.tuning.pid.optimize_pid` on the ``pid_*`` settings, the optimiser's
    0.01 s step; its table is in continuous-time units, so it runs at ``dt_ctrl``) and a record of its design."""
    import time

    from windcontrol.control.pitch import wind_scheduled_pid
    from windcontrol.tuning.pid import optimize_pid

    t0 = time.perf_counter()
    opt = optimize_pid(t, list(s.pid_winds), seeds=list(s.pid_seeds), duration=s.pid_duration,
                       discard=s.pid_discard, de_popsize=s.pid_de_popsize, de_maxiter=s.pid_de_maxiter,
                       local_maxiter=s.pid_local_maxiter, compare_local=False, turbulence_class=s.turbulence_class)
    seconds = time.perf_counter() - t0
    _log.info("rosco study: PID optimised for %s in %.1f s", t.name, seconds)
    design = {"turbine": t.name, "method": "tuning.pid.optimize_pid (differential evolution, then L-BFGS-B)",
              "winds": opt.winds.tolist(), "seeds": list(opt.seeds), "duration": opt.duration,
              "factors_kp_ki_kd": opt.factors.tolist(), "cost": opt.cost.tolist(),
              "cost_pole_placement": opt.cost_reference.tolist(), "seconds": seconds,
              "gains": opt.gains.to_records()}
    return wind_scheduled_pid(t, opt.gains, dt=s.dt_ctrl), design


def _mean_ci(x: np.ndarray) -> tuple[float, float, float, float]:
    """(mean, std, 95 % interval low, high) over seeds (Student t; NaN spread for one seed)."""
    from scipy import stats

    x = np.asarray(x, float)
    m = float(np.mean(x))
    if x.size < 2:
        return m, float("nan"), float("nan"), float("nan")
    sd = float(np.std(x, ddof=1))
    h = float(stats.t.ppf(0.975, x.size - 1)) * sd / math.sqrt(x.size)
    return m, sd, m - h, m + h


def _summary(rows: list[dict[str, Any]], s: RoscoSettings) -> list[dict[str, Any]]:
    """Per turbine and controller: AEP (Rayleigh 8.5, 10 m/s) and lifetime DELs per seed, then mean ± spread; the
    differences to ROSCO (own DISCON.IN) seed by seed, and the DEL-optimised PID's to the baseline."""
    import pandas as pd

    from windcontrol.analysis.energy import aep
    from windcontrol.analysis.fatigue import lifetime_del
    from windcontrol.studies.loads import wind_bin_weights

    df = pd.DataFrame(rows)
    out = []
    per_seed: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    for (tb, ctrl), g in df.groupby(["turbine", "controller"], sort=False):
        vals: dict[str, list[float]] = {}
        for _sd, gs in g.groupby("seed"):
            gs = gs.sort_values("wind")
            w, p = gs["wind"].to_numpy(), gs["power_mean"].to_numpy()
            for vm in (8.5, 10.0):
                vals.setdefault(f"AEP_MWh_rayleigh_{vm:g}", []).append(aep(w, p, vm, 2.0) / 3.6e9 if w.size > 1
                                                                       else float("nan"))
            wt = wind_bin_weights(w, 8.5, 2.0)
            for c, m in (("DEL_tower_base_m4", 4.0), ("DEL_shaft_m4", 4.0), ("DEL_blade_root_m10", 10.0)):
                vals.setdefault(f"lifetime_{c}", []).append(lifetime_del(gs[c].to_numpy(), wt, m))
            vals.setdefault("pitch_travel_deg_10min", []).append(float(np.sum(wt * gs["pitch_travel_deg_10min"])))
            vals.setdefault("omega_max_rel", []).append(float(gs["omega_max_rel"].max()))
            vals.setdefault("time_above_rated", []).append(float(np.sum(wt * gs["time_above_rated"])))
        per_seed[(tb, ctrl)] = {k: np.asarray(v) for k, v in vals.items()}
        row: dict[str, Any] = {"turbine": tb, "controller": ctrl, "n_seeds": int(g["seed"].nunique())}
        for k, v in vals.items():
            m, sd, lo, hi = _mean_ci(np.asarray(v))
            row.update({k: m, f"{k}_std": sd, f"{k}_ci95_low": lo, f"{k}_ci95_high": hi})
        out.append(row)
    for row in out:
        mine = per_seed[(row["turbine"], row["controller"])]
        refs = [(CONTROLLERS[0], "rosco")] + ([(CONTROLLERS[2], "baseline")] if row["controller"] == CONTROLLERS[3]
                                              else [])
        for ref_ctrl, tag in refs:
            ref = per_seed.get((row["turbine"], ref_ctrl))
            if ref is None or row["controller"] == ref_ctrl:
                continue
            for k in mine:
                d = 100.0 * (mine[k] / ref[k] - 1.0)
                m, sd, lo, hi = _mean_ci(d)
                row.update({f"{k}_vs_{tag}_pct": m, f"{k}_vs_{tag}_pct_ci95_low": lo,
                            f"{k}_vs_{tag}_pct_ci95_high": hi})
    return out


def _fmt_pct(row: dict[str, Any], k: str, tag: str = "rosco") -> str:
    m = row.get(f"{k}_vs_{tag}_pct", float("nan"))
    lo, hi = row.get(f"{k}_vs_{tag}_pct_ci95_low", float("nan")), row.get(f"{k}_vs_{tag}_pct_ci95_high", float("nan"))
    ci = "" if not math.isfinite(lo) else f" (95 % CI {lo:+.2f} … {hi:+.2f} %)"
    return f"{m:+.2f} %{ci} over {row['n_seeds']} seed(s)"



def _verdict(d: float, better: str) -> str:
    """One line on a baseline-vs-ROSCO difference ``d`` [%] of a quantity where ``better`` ('higher' or 'lower') is
    good: which controller is ahead and by how much (the old line called every difference 'worse')."""
    if not math.isfinite(d):
        return "no difference computed"
    ahead = (d > 0) == (better == "higher")
    if d == 0:
        return "windcontrol's baseline and ROSCO are equal here"
    return f"windcontrol's baseline is {'better' if ahead else 'worse'} here by {abs(d):.2f} %"

def findings(rows: list[dict[str, Any]], summary: list[dict[str, Any]], s: RoscoSettings,
             missing: list[str], designs: dict[str, dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """The claims judged on the numbers (including where windcontrol's controller is worse); those of the
    DEL-optimised PID (``designs``: turbine -> its design record) after each turbine's."""
    from windcontrol.studies.findings import NOT_ATTEMPTED, finding

    f = []
    for name in missing:
        f.append(finding(f"The comparison covers {name}", _SRC_ISSUE, "runs", "none",
                         "the turbine is shipped", NOT_ATTEMPTED, reason=f"{name} is not shipped in this build"))
    by = {(r["turbine"], r["controller"]): r for r in summary}
    for tb in sorted({r["turbine"] for r in summary}):
        runs = [r for r in rows if r["turbine"] == tb]
        for ctrl in CONTROLLERS[:2]:
            peak = max(r["omega_max_rel"] for r in runs if r["controller"] == ctrl)
            n = sum(r["controller"] == ctrl for r in runs)
            f.append(finding(f"ROSCO's compiled library with {ctrl.split('(')[1][:-1]} runs stably in windcontrol's "
                             f"full plant ({tb})", _SRC_ISSUE, "runs finished; peak rotor speed / rated",
                             f"{n} of {n}; {peak:.3f}", "all finish and peak < 1.25", peak < 1.25,
                             reason=f"peak rotor speed {peak:.3f} x rated"))
        wc, ex = by[(tb, CONTROLLERS[2])], by[(tb, CONTROLLERS[1])]
        k = "AEP_MWh_rayleigh_8.5"
        d_ex = 100.0 * (ex[k] / wc[k] - 1.0)
        f.append(finding("The exported DISCON.IN carries windcontrol's tuning: ROSCO's library with it yields the "
                         f"baseline's energy ({tb})", _SRC_ISSUE, "AEP (Rayleigh 8.5 m/s), export vs baseline",
                         f"{ex[k]:.4g} vs {wc[k]:.4g} MWh ({d_ex:+.2f} %)", "|difference| < 1 %", abs(d_ex) < 1.0,
                         reason="ROSCO's torque law (PI transitions, no 2½ line) and filters differ from the "
                                "baseline's"))
        for key, what, better in (("AEP_MWh_rayleigh_8.5", "AEP (Rayleigh 8.5 m/s)", "higher"),
                                  ("AEP_MWh_rayleigh_10", "AEP (Rayleigh 10 m/s)", "higher"),
                                  ("lifetime_DEL_tower_base_m4", "lifetime tower-base DEL (m = 4)", "lower"),
                                  ("lifetime_DEL_shaft_m4", "lifetime shaft DEL (m = 4)", "lower"),
                                  ("lifetime_DEL_blade_root_m10", "lifetime blade-root DEL (m = 10)", "lower"),
                                  ("pitch_travel_deg_10min", "pitch travel (Rayleigh 8.5 weighted) [deg/10 min]",
                                   "lower"),
                                  ("omega_max_rel", "peak rotor speed / rated", "lower")):
            d = wc.get(f"{key}_vs_rosco_pct", float("nan"))
            ok = d >= -0.5 if better == "higher" else d <= 0.5
            f.append(finding(f"windcontrol's baseline is no worse than ROSCO (own DISCON.IN) in {what} ({tb})",
                             _SRC_ROSCO, f"{what}, baseline vs ROSCO", _fmt_pct(wc, key),
                             f"{'≥ −0.5 %' if better == 'higher' else '≤ +0.5 %'} (mean over seeds)", bool(ok),
                             reason=_verdict(d, better)))
        if (tb, CONTROLLERS[3]) in by:
            f += _pid_findings(tb, runs, by[(tb, CONTROLLERS[3])], (designs or {}).get(tb))
    return f


def _pid_findings(tb: str, runs: list[dict[str, Any]], pid: dict[str, Any],
                  design: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The DEL-optimised PID's claims on turbine ``tb``: its design, stability, and its DELs and energy against the
    baseline (seed-by-seed differences, ``pid`` its summary row)."""
    from windcontrol.studies.findings import NOT_ATTEMPTED, finding

    f = []
    if design is None:
        f.append(finding(f"The DEL-optimised PID's design is no worse than its pole-placement start ({tb})",
                         _SRC_ISSUE, "smooth cost on the tuning records", "none", "cost ≤ pole-placement cost",
                         NOT_ATTEMPTED, reason="no design record"))
    else:
        c, c0 = max(design["cost"]), min(design["cost_pole_placement"])
        f.append(finding(f"The DEL-optimised PID's design is no worse than its pole-placement start ({tb})",
                         _SRC_ISSUE, "smooth cost on the tuning records (worst tuning wind) vs the pole-placement "
                         "PI's", f"{c:.4g} vs {c0:.4g}", "cost ≤ pole-placement cost", bool(c <= c0 + 1e-12),
                         reason=f"tuned at {', '.join(f'{v:g}' for v in design['winds'])} m/s, seeds "
                                f"{design['seeds']}, {design['duration']:g} s, in {design['seconds']:.0f} s"))
    peak = max(r["omega_max_rel"] for r in runs if r["controller"] == CONTROLLERS[3])
    n = sum(r["controller"] == CONTROLLERS[3] for r in runs)
    f.append(finding(f"windcontrol's DEL-optimised PID runs stably in the full plant ({tb})", _SRC_ISSUE,
                     "runs finished; peak rotor speed / rated", f"{n} of {n}; {peak:.3f}",
                     "all finish and peak < 1.25", peak < 1.25, reason=f"peak rotor speed {peak:.3f} x rated"))
    for key, what in (("lifetime_DEL_tower_base_m4", "lifetime tower-base DEL (m = 4)"),
                      ("lifetime_DEL_shaft_m4", "lifetime shaft DEL (m = 4)"),
                      ("lifetime_DEL_blade_root_m10", "lifetime blade-root DEL (m = 10)")):
        d = pid.get(f"{key}_vs_baseline_pct", float("nan"))
        f.append(finding(f"The DEL-optimised PID lowers the {what} against windcontrol's baseline ({tb})",
                         _SRC_ISSUE, f"{what}, PID vs baseline", _fmt_pct(pid, key, "baseline"),
                         "< 0 % (mean over seeds)", bool(d < 0.0),
                         reason=f"the PID is {'lower' if d < 0 else 'not lower'} by {abs(d):.2f} %"))
    for key, what in (("AEP_MWh_rayleigh_8.5", "AEP (Rayleigh 8.5 m/s)"),
                      ("AEP_MWh_rayleigh_10", "AEP (Rayleigh 10 m/s)")):
        d = pid.get(f"{key}_vs_baseline_pct", float("nan"))
        f.append(finding(f"The DEL-optimised PID costs less than 0.5 % of {what} against windcontrol's baseline "
                         f"({tb})", _SRC_ISSUE, f"{what}, PID vs baseline", _fmt_pct(pid, key, "baseline"),
                         "≥ −0.5 % (mean over seeds)", bool(d >= -0.5),
                         reason=f"the PID's energy is {'higher' if d >= 0 else 'lower'} by {abs(d):.2f} %"))
    return f


def run(settings: RoscoSettings, out: str | Path, progress: Callable[[str], None] | None = None) -> RoscoResult:
    """Run the comparison and write ``out/report.html``, ``table.csv``, ``summary.csv``, ``findings.csv``,
    ``results.json``, the figures (PNG) and the exported DISCON.IN files.

    Raises
    ------
    ConfigError   bad settings, an unwritable folder, ROSCO not installed
    """
    import pandas as pd

    from windcontrol.models.turbine import list_turbines
    from windcontrol.report import writable_folder

    out = writable_folder(out)
    shipped = set(list_turbines())
    names = [n for n in settings.turbines if n in shipped]
    missing = [n for n in settings.turbines if n not in shipped]
    if not names:
        raise ConfigError(f"rosco.turbines: expected shipped turbines among {sorted(shipped)}, found "
                          f"{list(settings.turbines)}")
    rows, traces, exports, designs = [], {}, {}, {}
    for n in names:
        r, tr, ex, de = _turbine_runs(n, settings, out, progress)
        rows += r
        traces[n] = tr
        exports[n] = ex
        if de is not None:
            designs[n] = de
    summary = _summary(rows, settings)
    fnd = findings(rows, summary, settings, missing, designs)
    pd.DataFrame(rows).to_csv(out / "table.csv", index=False)
    pd.DataFrame(summary).to_csv(out / "summary.csv", index=False)
    res = RoscoResult(rows, summary, fnd, out / "report.html", traces, settings, designs)
    (out / "results.json").write_text(json.dumps(res.to_json(), default=float, indent=1))
    _report(res, out, exports)
    if progress:
        progress("report")
    return res


def _report(res: RoscoResult, out: Path, exports: dict[str, Any]) -> None:
    from windcontrol.plotting import rosco as P
    from windcontrol.report import Report
    from windcontrol.studies.findings import add_findings_table

    s = res.settings
    rep = Report("windcontrol vs ROSCO on the same plant and the same winds", out)
    rep.text("Three controllers on windcontrol's full 8-state plant with identical Kaimal records (common random "
             f"numbers): {', '.join(CONTROLLERS[:3])}; on {', '.join(s.pid_turbines)} a fourth, "
             f"{CONTROLLERS[3]}. {len(s.winds)} winds × {s.seeds} seed(s) × {s.duration:g} s "
             f"(after {s.lead_in:g} s lead-in), controller dt {s.dt_ctrl:g} s; the rotor sees "
             + ("the rotor-effective wind (the hub-point record through a first-order spatial filter, τ = 1.3 R/V)"
                if s.rotor_wind else "the hub-point wind record itself")
             + ". Differences to ROSCO are taken seed by seed; a 95 % interval is given where there are at least two "
             "seeds.")
    add_findings_table(rep, res.findings)
    rep.heading("Who wins what")
    for row in res.summary:
        if row["controller"] == CONTROLLERS[0]:
            continue
        parts = [f"{k.replace('_', ' ')}: {_fmt_pct(row, k)}" for k in
                 ("AEP_MWh_rayleigh_8.5", "lifetime_DEL_tower_base_m4", "lifetime_DEL_blade_root_m10",
                  "pitch_travel_deg_10min", "omega_max_rel")]
        rep.text(f"{row['turbine']} · {row['controller']} vs ROSCO (own DISCON.IN): " + "; ".join(parts) + ".")
        if row["controller"] == CONTROLLERS[3]:
            parts = [f"{k.replace('_', ' ')}: {_fmt_pct(row, k, 'baseline')}" for k in
                     ("AEP_MWh_rayleigh_8.5", "lifetime_DEL_tower_base_m4", "lifetime_DEL_shaft_m4",
                      "lifetime_DEL_blade_root_m10", "pitch_travel_deg_10min", "omega_max_rel")]
            rep.text(f"{row['turbine']} · {row['controller']} vs windcontrol baseline: " + "; ".join(parts) + ".")
    for tb, d in res.pid_design.items():
        rep.text(f"{tb} · the DEL-optimised PID: {d['method']} at {', '.join(f'{v:g}' for v in d['winds'])} m/s on "
                 f"seeds {d['seeds']} ({d['duration']:g} s each; budget: population {s.pid_de_popsize} × 3, "
                 f"{s.pid_de_maxiter} generation(s), {s.pid_local_maxiter} gradient iteration(s)), "
                 f"{d['seconds']:.0f} s; factors (f_p, f_i, f_d) on the pole-placement PI per tuning wind "
                 f"{[[round(x, 3) for x in r] for r in d['factors_kp_ki_kd']]}, smooth cost "
                 f"{[round(c, 3) for c in d['cost']]} against {d['cost_pole_placement'][0]:.3g} for the "
                 "pole-placement PI. Its gains are continuous-time, designed at 0.01 s and run at the study's "
                 f"controller dt {s.dt_ctrl:g} s.")
    rep.table([{k: v for k, v in r.items() if not k.endswith(("_std", "_low", "_high"))} for r in res.summary],
              "AEP, lifetime DELs, pitch travel, peak speed (means over seeds)", None)
    for tb, tr in res.traces.items():
        runs = [r for r in res.rows if r["turbine"] == tb]
        rep.figure(P.fig_power_curve(runs, CONTROLLERS), f"power_curve_{tb}", f"{tb}: mean power per wind")
        rep.figure(P.fig_loads(runs, CONTROLLERS), f"loads_{tb}", f"{tb}: DELs, pitch travel, peak speed per wind")
        rep.figure(P.fig_traces(tr), f"traces_{tb}", f"{tb}: the controllers on the same record "
                                                     f"({max(s.winds):g} m/s, seed {s.seed})")
        rep.text(f"Exported DISCON.IN: {exports[tb].path.name} with {exports[tb].perf_path.name}.")
    rep.table(res.rows, "Per wind, seed and controller", "table.csv")
    rep.settings({**{k: str(v) for k, v in asdict(s).items()}})
    rep.write()
