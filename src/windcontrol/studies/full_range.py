"""Full-range operation study (issue 24; SPEC §4.1 and §4.3, Bottasso 2007 "Supervisory control", "Yaw control",
"Control strategies"): the supervisor's state diagram, the yaw logic and the constant-speed vs constant-TSR energy
yield on one turbine (``windcontrol study full-range``).

Scenario (one timeline, seeded turbulence):

* **wind**: a mean-wind profile — calm hold at 2 m/s, ramp 2 → 30 m/s, storm hold at 30 m/s, ramp 30 → 2 m/s,
  calm hold, ramp 2 → 14 m/s, hold at 14 m/s — plus turbulence: a unit-variance Kaimal record (IEC class
  ``turbulence_class`` spectrum at 15 m/s and the turbine's hub height) scaled by the NTM σ1(V̄(t)) of the local
  mean (an approximation: the spectrum's shape is held at 15 m/s while the level follows the ramp), clipped at 0;
* **supervisor** (:mod:`windcontrol.control.supervisor` over the baseline controller, starting idle, feathered, at
  rest): start-up above cut-in, power production, normal shutdown above cut-out, the restart below
  cut-out − hysteresis, the shutdown below cut-in, the restart, and at the end a **grid loss**: the converter's
  torque vanishes (the plant's generator-torque command is multiplied by 1 − ``grid_loss``). Two runs per seed: with
  the converter's fault flag wired to the supervisor's failure input (emergency on "failure") and without it (the
  supervisor must catch the run-away rotor by overspeed or acceleration);
* **yaw** (:mod:`windcontrol.control.yaw`, its own nacelle plant, run first and coupled one way): the wind
  direction steps 20° during the calm hold (below cut-in: no action until the averaged wind passes cut-in), steps
  10° at ≈ 9.5 m/s on the ramp up (below the 15° region-2 threshold: no action, until region 3 lowers the threshold to
  8°), and drifts slowly in region 3 on the ramp down; a small first-order direction turbulence runs throughout.
  The rotor then sees the wind component normal to it, V cos(yaw error). The same direction record with a short
  averaging window shows what the averaging saves in duty cycle;
* **energy**: steady power curves of the constant-TSR schedule and of constant rotor speed at rated speed and at
  ``low_speed_factor`` × rated, and their annual energy under Rayleigh winds (:func:`windcontrol.analysis.energy.aep`).

Outputs: ``report.html`` (findings near the top, timeline figures), ``findings.csv``, ``transitions.csv``,
``yaw_events.csv``, ``energy.csv`` and ``results.json`` with ``findings``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.errors import ConfigError, require_positive

__all__ = ["FullRangeSettings", "FullRangeResult", "STAGES", "run", "mean_wind_profile", "grid_loss_plant",
           "direction_record", "energy_comparison"]

STAGES = ("yaw", "supervised runs", "energy yield", "report")


@dataclass(frozen=True)
class FullRangeSettings:
    """Settings of the study (SI units; durations [s] of the mean-wind profile's segments). Defaults: full size.

    Attributes
    ----------
    turbine : shipped turbine name or TOML path;  seed : first turbulence seed;  seeds : number of seeds [-]
    hold_calm, ramp_up, hold_storm, ramp_down, hold_calm_2, ramp_restart, hold_end : profile segments [s]
    wind_calm, wind_storm, wind_end : their winds [m/s]
    grid_loss_after : time of the grid loss after the start of the last hold [s]
    turbulence_class : IEC category of the turbulence;  dt_plant, dt_ctrl : [s]
    direction_sigma_deg, direction_tau : the timeline's small direction turbulence (std [deg], time constant [s])
    duty_sigma_deg, duty_tau : the direction turbulence of the duty-cycle comparison (about the lateral turbulence
        of class B at 8 m/s: σ_v/V ≈ 7°, L_v/V ≈ 14 s) [deg], [s]
    drift_deg_s : the slow drift in region 3 [deg/s];  yaw_window, short_window : the averaging windows [s]
    v_annual : Rayleigh annual mean winds of the energy comparison [m/s];  low_speed_factor : the second constant
        speed as a fraction of rated [-]
    """

    turbine: str = "nrel5mw"
    seed: int = 1
    seeds: int = 3
    hold_calm: float = 150.0
    ramp_up: float = 1400.0
    hold_storm: float = 200.0
    ramp_down: float = 1400.0
    hold_calm_2: float = 150.0
    ramp_restart: float = 300.0
    hold_end: float = 200.0
    wind_calm: float = 2.0
    wind_storm: float = 30.0
    wind_end: float = 14.0
    grid_loss_after: float = 100.0
    turbulence_class: str = "B"
    dt_plant: float = 0.01
    dt_ctrl: float = 0.05
    direction_sigma_deg: float = 1.0
    direction_tau: float = 20.0
    duty_sigma_deg: float = 5.0
    duty_tau: float = 10.0
    drift_deg_s: float = 0.03
    yaw_window: float = 30.0
    short_window: float = 3.0
    v_annual: tuple[float, ...] = (6.0, 7.5, 8.5, 10.0)
    low_speed_factor: float = 0.8

    def __post_init__(self) -> None:
        require_positive(self, ("hold_calm", "ramp_up", "hold_storm", "ramp_down", "hold_calm_2", "ramp_restart",
                                "hold_end", "wind_calm", "wind_storm", "wind_end", "grid_loss_after", "dt_plant",
                                "dt_ctrl", "direction_sigma_deg", "direction_tau", "duty_sigma_deg", "duty_tau",
                                "drift_deg_s", "yaw_window",
                                "short_window", "low_speed_factor"), "settings.")
        if not isinstance(self.seeds, int) or isinstance(self.seeds, bool) or self.seeds < 1:
            raise ConfigError(f"settings.seeds: expected an integer >= 1, found {self.seeds!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"settings.seed: expected a non-negative integer, found {self.seed!r}")
        if not self.grid_loss_after < self.hold_end:
            raise ConfigError(f"settings.grid_loss_after: expected below hold_end = {self.hold_end:g} s, found "
                              f"{self.grid_loss_after:g} s")
        if not self.low_speed_factor < 1.0:
            raise ConfigError(f"settings.low_speed_factor: expected < 1, found {self.low_speed_factor!r}")
        if not self.v_annual or not all(isinstance(v, int | float) and v > 0 for v in self.v_annual):
            raise ConfigError(f"settings.v_annual: expected positive mean winds [m/s], found {self.v_annual!r}")

    @classmethod
    def quick(cls, seed: int = 1) -> FullRangeSettings:
        """Reduced size (one seed, a 1,470 s timeline with faster ramps): the same events, seconds of compute."""
        return cls(seed=seed, seeds=1, hold_calm=60.0, ramp_up=500.0, hold_storm=80.0, ramp_down=500.0,
                   hold_calm_2=80.0, ramp_restart=150.0, hold_end=100.0, grid_loss_after=50.0, drift_deg_s=0.05)

    @property
    def segments(self) -> list[tuple[float, float]]:
        """(duration [s], wind at its end [m/s]) of each profile segment, from ``wind_calm`` at t = 0."""
        return [(self.hold_calm, self.wind_calm), (self.ramp_up, self.wind_storm), (self.hold_storm, self.wind_storm),
                (self.ramp_down, self.wind_calm), (self.hold_calm_2, self.wind_calm),
                (self.ramp_restart, self.wind_end), (self.hold_end, self.wind_end)]

    @property
    def duration(self) -> float:
        return float(sum(d for d, _ in self.segments))

    @property
    def t_grid_loss(self) -> float:
        return self.duration - self.hold_end + self.grid_loss_after


@dataclass
class FullRangeResult:
    """What the study measured (SI); ``traces`` hold scenario 0's timeline (and the flag-off grid-loss run)."""

    settings: FullRangeSettings
    transitions: list[list[dict[str, Any]]] = field(default_factory=list)
    yaw_events: list[dict[str, Any]] = field(default_factory=list)
    yaw_duty: dict[str, Any] = field(default_factory=dict)
    energy: list[dict[str, Any]] = field(default_factory=list)
    curves: dict[str, list[float]] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    findings: list[dict[str, Any]] = field(default_factory=list)
    traces: dict[str, Any] = field(default_factory=dict, repr=False)
    report_path: Path | None = None

    def to_json(self) -> dict[str, Any]:
        s = asdict(self.settings)
        return {"settings": s, "findings": self.findings, "transitions": self.transitions,
                "yaw_events": self.yaw_events, "yaw_duty": self.yaw_duty, "energy": self.energy,
                "power_curves": self.curves, "metrics": self.metrics}


# ------------------------------------------------------------------------------------------------------
# Inputs
# ------------------------------------------------------------------------------------------------------
def mean_wind_profile(s: FullRangeSettings, t: np.ndarray) -> np.ndarray:
    """The piecewise-linear mean wind V̄(t) [m/s] of the settings' segments at times ``t`` [s]."""
    knots_t, knots_v = [0.0], [s.wind_calm]
    for d, v in s.segments:
        knots_t.append(knots_t[-1] + d)
        knots_v.append(v)
    return np.interp(t, knots_t, knots_v)


def _turbulent_wind(s: FullRangeSettings, turbine: Any, seed: int, t: np.ndarray) -> np.ndarray:
    from windcontrol.models import wind as W

    ref = W.kaimal(15.0, s.duration, s.dt_plant, seed, hub_height=float(turbine.hub_height),
                   turbulence_class=s.turbulence_class)
    u = np.asarray(ref.values)[: t.size]
    u = (u - u.mean()) / u.std()
    v_bar = mean_wind_profile(s, t)
    sigma = np.array([W.ntm_sigma(float(v), s.turbulence_class) for v in v_bar[:: 100]])
    sigma = np.interp(t, t[:: 100], sigma)
    return np.maximum(v_bar + sigma * u, 0.0)


def direction_record(s: FullRangeSettings, t: np.ndarray, seed: int) -> tuple[np.ndarray, dict[str, float]]:
    """Wind direction [rad] at ``t`` [s]: the 20° step in the calm hold, the 10° step at ≈ 9.5 m/s on the ramp up,
    the slow drift of 12° in region 3 from the start of the ramp down, and first-order direction
    turbulence (std ``direction_sigma_deg``, time constant ``direction_tau``, seed ``seed + 500``). Returns the
    record and the event times [s]."""
    t_step1 = 0.4 * s.hold_calm
    t_step2 = s.hold_calm + s.ramp_up * (9.5 - s.wind_calm) / (s.wind_storm - s.wind_calm)
    t_drift = s.hold_calm + s.ramp_up + s.hold_storm
    drift_len = 12.0 / s.drift_deg_s
    d = np.where(t >= t_step1, 20.0, 0.0) + np.where(t >= t_step2, 10.0, 0.0)
    d = d + s.drift_deg_s * np.clip(t - t_drift, 0.0, drift_len)
    n = _direction_noise(t, s.direction_sigma_deg, s.direction_tau, seed + 500)
    return np.radians(d + n), {"step_calm": t_step1, "step_region2": t_step2, "drift_start": t_drift,
                               "drift_end": t_drift + drift_len}


def _direction_noise(t: np.ndarray, sigma: float, tau: float, seed: int) -> np.ndarray:
    """First-order (Ornstein–Uhlenbeck) direction turbulence [deg] of std ``sigma`` [deg], time constant ``tau``
    [s] on the uniform grid ``t`` [s], seeded."""
    import scipy.signal

    dt = float(t[1] - t[0])
    a = math.exp(-dt / tau)
    w = np.random.default_rng(seed).standard_normal(t.size) * sigma * math.sqrt(1 - a * a)
    return scipy.signal.lfilter([1.0], [1.0, -a], w)


def _grid_f(base_f: Callable, i_q: int, x: Any, u: Any, d: Any, p: Any) -> Any:
    return base_f(x, u.at[i_q].multiply(1.0 - d[1]), d[:1], p)


def _grid_h(base_h: Callable, i_q: int, x: Any, u: Any, d: Any, p: Any) -> Any:
    return base_h(x, u.at[i_q].multiply(1.0 - d[1]), d[:1], p)


def grid_loss_plant(plant: Any) -> Any:
    """The turbine plant with two more disturbances: ``grid_loss`` (1: the converter cannot hold torque, the
    generator-torque command is multiplied by 1 − grid_loss) and ``grid_fault`` (the converter's fault flag, for
    the supervisor's failure input; it does not act on the plant)."""
    if plant.disturbance_names != ("wind",) or "torque_gen_cmd" not in plant.input_names:
        raise ConfigError(f"plant: expected disturbances ('wind',) and the input 'torque_gen_cmd', found "
                          f"{plant.disturbance_names}, {plant.input_names}")
    i_q = plant.input_names.index("torque_gen_cmd")
    units = tuple(plant.disturbance_units) + ("-", "-") if plant.disturbance_units else ()
    return dataclasses.replace(plant, name=f"{plant.name}+grid",
                               derivatives_fn=partial(_grid_f, plant.derivatives_fn, i_q),
                               outputs_fn=partial(_grid_h, plant.outputs_fn, i_q),
                               disturbance_names=("wind", "grid_loss", "grid_fault"), disturbance_units=units)


# ------------------------------------------------------------------------------------------------------
# Stages
# ------------------------------------------------------------------------------------------------------
_YAW_DT = 0.1


def _yaw_runs(s: FullRangeSettings, turbine: Any, wind_hub: np.ndarray, t_plant: np.ndarray) -> dict[str, Any]:
    """The yaw logic on its nacelle plant with the long and the short averaging window (same direction record)."""
    from windcontrol.control.yaw import YawController, YawSettings, yaw_plant, yaw_trace
    from windcontrol.tuning.scenario import Scenario

    n = round(s.duration / _YAW_DT)
    t = _YAW_DT * np.arange(n + 1)
    direction, times = direction_record(s, t, s.seed)
    v = np.interp(t, t_plant, wind_hub)
    noise = np.radians(_direction_noise(t, s.duty_sigma_deg, s.duty_tau, s.seed + 700))
    out: dict[str, Any] = {"t": t[:-1], "direction": direction[:-1], "times": times}
    for key, window, rec in (("long", s.yaw_window, direction), ("duty_long", s.yaw_window, noise),
                             ("duty_short", s.short_window, noise)):
        ctrl = YawController(_YAW_DT, YawSettings.for_turbine(turbine, window=window))
        res = Scenario(turbine, ctrl, np.stack([rec, v], axis=1), s.duration, _YAW_DT, plant=yaw_plant(),
                       actuators=None, x0=[0.0],
                       log=("yaw", "yaw_error", "yaw_rate_cmd", "yaw_error_meas", "wind_meas")).run()
        moving, events = yaw_trace(ctrl, res["yaw_error_meas"], res["wind_meas"])
        out.setdefault("wind", np.asarray(res["wind_meas"]))
        out[key] = {"yaw": res["yaw"], "yaw_error": res["yaw_error"], "rate": res["yaw_rate_cmd"],
                    "moving": moving, "events": events, "settings": ctrl.settings}
    return out


def _supervised_runs(s: FullRangeSettings, turbine: Any, yaw: dict[str, Any], winds: list[np.ndarray],
                     t: np.ndarray) -> tuple[Any, Any, list[int]]:
    """All seeds × (fault flag wired, not wired) in one batch; returns (controller, result, seeds)."""
    from windcontrol.control.baseline import baseline_controller
    from windcontrol.control.supervisor import IDLE, SupervisorSettings, supervised
    from windcontrol.tuning.scenario import Scenario

    plant = grid_loss_plant(turbine.plant("full"))
    ctrl = supervised(baseline_controller(turbine, dt=s.dt_ctrl),
                      SupervisorSettings.for_turbine(turbine, initial_mode=IDLE), fault="grid_fault")
    err = np.interp(t, yaw["t"], yaw["long"]["yaw_error"])
    loss = (t >= s.t_grid_loss).astype(float)
    recs, seeds = [], []
    for k, w in enumerate(winds):
        v = w * np.cos(err)  # rotor-normal component
        for flag in (True, False):
            recs.append(np.stack([v, loss, loss if flag else 0.0 * loss], axis=1))
            seeds.append(s.seed + k)
    M = round(s.dt_ctrl / s.dt_plant)
    x0, u0 = ctrl.initial_plant_state(plant, float(recs[0][0, 0]))
    res = Scenario(turbine, ctrl, recs, s.duration, s.dt_plant, plant=plant, seeds=tuple(seeds), x0=x0, u0=u0,
                   decimation=M, log=("omega_r", "power", "pitch", "torque_gen", "tower_v", "wind", "grid_loss",
                                      "omega_g_meas")).run(chunk_size=len(recs))
    return ctrl, res, seeds


def energy_comparison(turbine: Any, v_annual: tuple[float, ...], low_speed_factor: float,
                      dv: float = 0.05) -> tuple[list[dict[str, Any]], dict[str, list[float]]]:
    """Steady power curves (constant TSR; constant rotor speed at rated and at ``low_speed_factor`` × rated) from
    cut-in to cut-out every ``dv`` [m/s], their aerodynamic cut-in (first wind with P > 0) and rated wind (first
    wind with P ≥ 99.9 % of rated) [m/s], and the annual energy [J] and deficit [%] against constant TSR per
    Rayleigh mean. Returns (rows, curves)."""
    from windcontrol.analysis.energy import aep
    from windcontrol.analysis.power_curve import power_curve

    op = turbine.operation
    v = np.arange(op.wind_cut_in, op.wind_cut_out + 1e-9, dv)
    w_r = op.rated_rotor_speed
    curves = {"wind": v.tolist(), "constant TSR": power_curve(turbine, v, "constant_tsr").tolist(),
              "constant speed (rated)": power_curve(turbine, v, "constant_speed", w_r).tolist(),
              f"constant speed ({low_speed_factor:g} × rated)": power_curve(turbine, v, "constant_speed",
                                                                         low_speed_factor * w_r).tolist()}
    rows = []
    e_ref = {vm: aep(v, np.asarray(curves["constant TSR"]), vm) for vm in v_annual}
    tp = turbine.params
    lam_max = float(np.max(np.asarray(tp.cp_model.tsr)))
    cp_edge = float(tp.cp_model.cp(lam_max, tp.pitch_fine))
    for name in list(curves)[1:]:
        p = np.asarray(curves[name])
        on = np.flatnonzero(p > 0)
        rated = np.flatnonzero(p >= 0.999 * op.rated_power)
        row = {"strategy": name, "aero_cut_in": float(v[on[0]]) if on.size else math.nan,
               "rated_wind": float(v[rated[0]]) if rated.size else math.nan}
        if name != "constant TSR":  # where the table's last TSR is reached: below it the table has no data
            w = w_r * (low_speed_factor if "×" in name else 1.0)
            row["table_edge_wind"] = w * tp.radius / lam_max
            row["cp_at_table_edge"] = cp_edge
            if cp_edge > 0:  # the zero-power TSR lies beyond the table: the cut-in is not determined
                row["aero_cut_in"] = math.nan
        for vm in v_annual:
            e = aep(v, p, vm)
            row[f"aep_GWh_{vm:g}"] = e / 3.6e12
            row[f"deficit_pct_{vm:g}"] = 100.0 * (1.0 - e / e_ref[vm])
        rows.append(row)
    return rows, curves


# ------------------------------------------------------------------------------------------------------
# Judging the rules
# ------------------------------------------------------------------------------------------------------
_SRC_SUP = "Bottasso 2007, Supervisory control: operational states and state diagram"
_SRC_YAW = "Bottasso 2007, Yaw control: active yaw"
_SRC_STRAT = "Bottasso 2007, Control strategies: constant rotor speed vs constant TSR"


def _row(claim: str, source: str, quantity: str, value: str, criterion: str, holds: Any,
         reason: str = "") -> dict[str, Any]:
    """A findings row; a claim that does not hold without a specific reason gets the generic one."""
    from windcontrol.studies.findings import finding

    h = holds if isinstance(holds, str) else bool(holds)
    if h is not True and not reason:
        reason = "the values shown miss the criterion"
    return finding(claim, source, quantity, value, criterion, h, reason if h is not True else "")


def _avg(x: np.ndarray, dt: float, window: float) -> np.ndarray:
    """The first-order average the supervisor and the yaw logic apply (started at the first sample)."""
    a = math.exp(-dt / window)
    out = np.empty_like(x)
    acc = x[0]
    for k, v in enumerate(x):
        acc = acc if k == 0 else a * acc + (1 - a) * v
        out[k] = acc
    return out


def _fmt(vals: list[float], unit: str, ff: str = "{:.3g}") -> str:
    if not vals:
        return "none"
    if len(vals) == 1:
        return f"{ff.format(vals[0])} {unit}"
    return f"{ff.format(min(vals))}–{ff.format(max(vals))} {unit} (n = {len(vals)})"


def _at(trs: list[dict[str, Any]], to: str, cause: str | None = None, frm: str | None = None) -> list[dict]:
    return [x for x in trs if x["to"] == to and (cause is None or x["cause"] == cause)
            and (frm is None or x["from"] == frm)]


def _restart_trip_reason(trans: list[list[dict]], trip: list[tuple[int, dict, dict]]) -> str:
    """Why restarts after a cut-out shutdown tripped, from the transitions: how long their start-up lasted."""
    dur = []
    for i, x, _ in trip:
        prod = [y["time"] - x["time"] for y in _at(trans[i], "power production", frm="start-up")
                if y["time"] >= x["time"]]
        if prod:
            dur.append(min(prod))
    return ("the feathered rotor free-wheels above cut-in speed while idling (no bearing friction; the cp table's "
            "30° column held up to feather); such a start-up (pitch down from feather at the start-up rate, no torque) "
            f"lasts until rated speed or fine pitch, here {_fmt(dur, 's')}; the trip came in production after it")


def _cycling_reason(c: _Runs, back: list[tuple[int, dict]], n_shut: int) -> str:
    """Why the hysteresis row misses its criterion (empty when it does not): restarts shut down again above cut-out."""
    if n_shut == len(c.on):
        return ""
    again = [x for i, x in back if _at([y for y in c.trans[i] if y["time"] > x["time"]], "normal shutdown",
                                       "wind above cut-out")]
    return (f"{n_shut} cut-out shutdowns in {len(c.on)} storm passages: {len(again)} of {len(back)} restarts were "
            f"followed by another ({sum(x['time'] < c.s.hold_calm + c.s.ramp_up for x in again)} on the ramp up): V̄ "
            f"({c.st.wind_window:g} s average) crossed both limits; the {c.st.hysteresis:g} m/s band does not stop it")


def _supervisor_findings(s: FullRangeSettings, turbine: Any, ctrl: Any, res: Any, trans: list[list[dict]],
                         seeds: list[int]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """One row per rule of the state diagram, judged on every seed (flag-wired runs for the normal operation)."""
    st = ctrl.settings
    t = np.asarray(res.time)
    dt = float(t[1] - t[0])
    on = list(range(0, len(trans), 2))   # fault flag wired
    off = list(range(1, len(trans), 2))  # not wired
    v_avg = {i: _avg(np.asarray(res["wind_meas"][i]), dt, st.wind_window) for i in on}
    c = _Runs(s, st, turbine, res, trans, t, dt, on, off, v_avg)
    m: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    _production_rules(c, rows, m)
    # the later rules are judged on the runs that reached them (not latched in an emergency before the grid loss)
    early = {i for i in range(len(trans)) if any(y["time"] < s.t_grid_loss for y in _at(trans[i], "emergency "
                                                                                              "shutdown"))}
    c = dataclasses.replace(c, on=[i for i in on if i not in early], off=[i for i in off if i not in early])
    m["runs_latched_early"] = sorted(early)
    _shutdown_rules(c, rows, m)
    _emergency_rules(c, rows, m)
    return rows, m


@dataclass(frozen=True)
class _Runs:
    """What the supervisor's rules are judged on: the study's settings, the supervisor's, the turbine, the batch
    result and its transitions per run, the time axis [s] and step, the runs with the fault flag wired (``on``) and
    not (``off``), and the averaged measured wind of the wired runs [m/s]."""

    s: Any
    st: Any
    turbine: Any
    res: Any
    trans: list[list[dict]]
    t: np.ndarray
    dt: float
    on: list[int]
    off: list[int]
    v_avg: dict[int, np.ndarray]

    def k_of(self, x: dict) -> int:
        """The sample index of transition ``x``."""
        return min(round(x["time"] / self.dt), self.t.size - 1)


def _production_rules(c: _Runs, rows: list[dict[str, Any]], m: dict[str, Any]) -> None:
    """Rules 1–4b: start-up, production, the cut-out shutdown and the restart after it (with hysteresis)."""
    s, st, turbine, res, trans, t, on, v_avg, k_of = c.s, c.st, c.turbine, c.res, c.trans, c.t, c.on, c.v_avg, c.k_of
    # 1 idling → start-up
    go = [(i, x) for i in on for x in _at(trans[i], "start-up", frm="idling")]
    vals = [float(v_avg[i][k_of(x)]) for i, x in go]
    m["startup_wind"] = vals
    rows.append(_row("idling → start-up when the wind exceeds cut-in", _SRC_SUP,
                        "averaged wind V̄ at each start-up [m/s]", _fmt(vals, "m/s"),
                        f"≥ 1 start-up per run, each at V̄ > cut-in + hysteresis = {st.wind_cut_in + st.hysteresis:g} "
                        "m/s", len(go) >= len(on) and all(v > st.wind_cut_in + st.hysteresis for v in vals),
                        "" if len(go) >= len(on) else "a run without a start-up"))
    # 2 start-up → production
    pr = [(i, x) for i in on for x in _at(trans[i], "power production", frm="start-up")]
    om = [float(res["omega_g_meas"][i][k_of(x)]) for i, x in pr]
    dur = [x["time"] - max(y["time"] for y in trans[i] if y["time"] <= x["time"] and y["to"] == "start-up")
           for i, x in pr]
    m["production_speed"] = om
    rows.append(_row("start-up → power production when the rotor speed exceeds cut-in", _SRC_SUP,
                        "measured rotor speed at each switch to production [rpm]; time in start-up [s]",
                        f"{_fmt([w * 30 / math.pi for w in om], 'rpm')}; start-up {_fmt(dur, 's')}",
                        f"Ω > cut-in speed {st.omega_cut_in * 30 / math.pi:.3g} rpm at every switch",
                        bool(pr) and all(w > st.omega_cut_in for w in om), "" if pr else "no switch to production"))
    # 3 production → normal shutdown above cut-out; power while stopped in the storm
    hi = [(i, x) for i in on for x in _at(trans[i], "normal shutdown", "wind above cut-out")]
    vals = [float(v_avg[i][k_of(x)]) for i, x in hi]
    t0 = s.hold_calm + s.ramp_up
    storm = (t >= t0) & (t < t0 + s.hold_storm)
    p_storm = [float(np.mean(res["power"][i][storm])) / turbine.operation.rated_power * 100 for i in on]
    m["cut_out_wind"], m["storm_power_pct"] = vals, p_storm
    rows.append(_row("power production → normal shutdown when the wind exceeds cut-out", _SRC_SUP,
                        "V̄ at the shutdown [m/s]; mean power during the storm hold [% of rated]",
                        f"{_fmt(vals, 'm/s')}; {_fmt(p_storm, '%')}",
                        f"V̄ > cut-out {st.wind_cut_out:g} m/s at each, one per storm passage, storm power < 5 %",
                        len(hi) == len(on) and all(v > st.wind_cut_out for v in vals) and max(p_storm) < 5.0,
                        "" if len(hi) == len(on) else f"{len(hi)} cut-out shutdowns in {len(on)} storm passages"))
    # 4 hysteresis of the restart after cut-out (every restart that follows a cut-out shutdown)
    def after_cut_out(i: int, x: dict) -> bool:
        prev = [y for y in trans[i] if y["time"] < x["time"] and y["to"] == "normal shutdown"]
        return bool(prev) and prev[-1]["cause"] == "wind above cut-out"

    back = [(i, x) for i in on for x in _at(trans[i], "start-up", frm="idling") if after_cut_out(i, x)]
    vals = [float(v_avg[i][k_of(x)]) for i, x in back]
    m["restart_wind"] = vals
    rows.append(_row("restart after a cut-out shutdown only once the wind is back below cut-out (with "
                        "hysteresis, so the turbine does not cycle)",
                        _SRC_SUP + " (the hysteresis band is windcontrol's, the source names no value)",
                        "V̄ at each restart after a cut-out shutdown [m/s]; cut-out shutdowns per storm passage",
                        f"{_fmt(vals, 'm/s')}; {len(hi)} in {len(on)}",
                        f"V̄ < cut-out − hysteresis = {st.wind_cut_out - st.hysteresis:g} m/s, one shutdown each",
                        bool(back) and all(v < st.wind_cut_out - st.hysteresis for v in vals) and len(hi) == len(on),
                        _cycling_reason(c, back, len(hi)) if back else "no restart on the ramp down"))
    # 4b the restart resumes production (no trip in the 120 s after it)
    trip = [(i, x, y) for i, x in back for y in _at(trans[i], "emergency shutdown") if 0 <= y["time"] - x["time"] < 120]
    m["restart_trips"] = len(trip)
    rows.append(_row("a restart after a cut-out shutdown goes back to power production (idling → start-up → "
                     "production, no emergency)", _SRC_SUP, "emergency trips within 120 s of a restart after cut-out",
                     f"{len(trip)} of {len(back)} restarts"
                     + (f" ({', '.join(sorted({y['cause'] for _, _, y in trip}))}, "
                        f"{_fmt([y['time'] - x['time'] for _, x, y in trip], 's after the restart')})" if trip else ""),
                     "none", not trip and bool(back),
                     _restart_trip_reason(trans, trip) if trip else "no restart after cut-out"))


def _shutdown_rules(c: _Runs, rows: list[dict[str, Any]], m: dict[str, Any]) -> None:
    """Rules 5–7 (runs not latched in an emergency before the grid loss): the shutdown below cut-in, idling after a
    normal shutdown, the emergency on a reported failure."""
    s, st, turbine, res, trans, on, dt, k_of = c.s, c.st, c.turbine, c.res, c.trans, c.on, c.dt, c.k_of
    v_avg = c.v_avg
    # 5 production → normal shutdown below cut-in
    lo = [(i, x) for i in on for x in _at(trans[i], "normal shutdown", "wind below cut-in")]
    vals = [float(v_avg[i][k_of(x)]) for i, x in lo]
    m["cut_in_stop_wind"] = vals
    rows.append(_row("power production → normal shutdown when the wind falls below cut-in", _SRC_SUP,
                        "V̄ at the shutdown [m/s] (runs not latched in an emergency before)",
                        f"{_fmt(vals, 'm/s')}; {len(on)} run(s)", f"V̄ < cut-in {st.wind_cut_in:g} m/s, ≥ 1 per run",
                        bool(on) and len(lo) >= len(on) and all(v < st.wind_cut_in for v in vals),
                        "" if len(lo) >= len(on) else "no shutdown below cut-in"))
    # 6 normal shutdown → idling
    idl = [(i, x) for i in on for x in _at(trans[i], "idling", frm="normal shutdown")]
    q_idle = [float(np.max(np.abs(res["torque_gen"][i][k_of(x) + 1: k_of(x) + round(10 / dt)]))) for i, x in idl]
    n_stop = sum(len(_at(trans[i], "normal shutdown")) for i in on)
    rows.append(_row("a normal shutdown ends in idling (blades feathered, no generator torque)", _SRC_SUP,
                        "idling entries / normal shutdowns; largest |generator torque| in the 10 s after [kN m]",
                        f"{len(idl)} / {n_stop}; {_fmt([q / 1e3 for q in q_idle], 'kN m')}",
                        "every normal shutdown reaches idling; torque < 1 % of rated 10 s after",
                        len(idl) == n_stop and bool(idl) and max(q_idle) < 0.01 * turbine.rated_torque,
                        "" if len(idl) == n_stop else "a normal shutdown did not reach idling"))
    # 7 emergency on failure (grid loss, flag wired)
    fail = [(i, x) for i in on for x in _at(trans[i], "emergency shutdown", "failure")]
    lag = [x["time"] - s.t_grid_loss for _, x in fail]
    m["failure_lag"] = lag
    rows.append(_row("emergency shutdown on a failure (grid loss reported by the converter)", _SRC_SUP,
                        "trip time after the grid loss [s] (runs that reached it)",
                        f"{_fmt(lag, 's')}; {len(on)} run(s)",
                        f"one trip per run, within one controller sample ({s.dt_ctrl:g} s)",
                        bool(on) and len(fail) == len(on) and all(0 <= x <= s.dt_ctrl + 1e-9 for x in lag),
                        "" if len(fail) == len(on) else "no failure trip"))


def _emergency_rules(c: _Runs, rows: list[dict[str, Any]], m: dict[str, Any]) -> None:
    """Rules 8–10: the emergency on overspeed or acceleration (fault not reported), on vibration (not driven by the
    scenario), and that an emergency is final."""
    from windcontrol.studies.findings import NOT_ATTEMPTED

    s, st, turbine, res, trans, t, off = c.s, c.st, c.turbine, c.res, c.trans, c.t, c.off
    # 8 emergency on overspeed / acceleration (flag not wired)
    emg = [(i, x) for i in off for x in _at(trans[i], "emergency shutdown")]
    w_pk = [float(np.max(res["omega_r"][i][t >= s.t_grid_loss])) / turbine.operation.rated_rotor_speed
            for i in off] or [0.0]
    m["overspeed_peak"] = w_pk
    causes = sorted({x["cause"] for _, x in emg})
    lim = st.omega_overspeed / turbine.operation.rated_rotor_speed
    ok = bool(off) and len(emg) == len(off) and set(causes) <= {"overspeed", "high rotor acceleration"}
    triggered = bool(emg) or max(w_pk) > lim
    rows.append(_row("emergency shutdown on overspeed or high rotor acceleration (grid loss not reported: the "
                        "rotor runs away)", _SRC_SUP, "trips, their cause, delay after the grid loss [s], peak rotor "
                        "speed [× rated]",
                        f"{len(emg)} in {len(off)} runs ({', '.join(causes) or 'none'}); delay "
                        f"{_fmt([x['time'] - s.t_grid_loss for _, x in emg], 's')}; peak {_fmt(w_pk, '×')}",
                        f"one trip per run by overspeed (> {st.omega_overspeed / turbine.operation.rated_rotor_speed:g}"
                        " × rated) or acceleration",
                        ok if triggered else NOT_ATTEMPTED,
                        "" if ok else f"not triggered: without the fault report the baseline's pitch loop held the "
                        f"run-away at {max(w_pk):.3g} × rated, below the {lim:g} × limit (the supervisor needs the "
                        "failure input; the overspeed trip is tested closed loop in tests/control/test_supervisor.py)"
                        if not triggered else "a run-away without the trip"))
    # 9 vibration: not driven by the scenario
    v_max = float(np.max(np.abs(res["tower_v"])))
    rows.append(_row("emergency shutdown on vibrations", _SRC_SUP, "largest |tower-top velocity| in the runs [m/s]",
                        f"{v_max:.3g} m/s", f"a trip when |tower_v| > {st.vibration_max:g} m/s", NOT_ATTEMPTED,
                        "the scenario never drives the tower that hard; the rule is tested on a scripted record in "
                        "tests/control/test_supervisor.py"))
    # 10 emergency latched
    after = [y for i in range(len(trans)) for x in _at(trans[i], "emergency shutdown") for y in trans[i]
             if y["time"] > x["time"]]
    pitch_end = [float(res["pitch"][i][-1]) for i in range(len(trans)) if _at(trans[i], "emergency shutdown")]
    rows.append(_row("an emergency shutdown is final (no automatic restart) and feathers the blades", _SRC_SUP,
                        "transitions after an emergency; final pitch [deg]",
                        f"{len(after)}; {_fmt([math.degrees(b) for b in pitch_end], 'deg')}",
                        "no transition after it; pitch > 80° at the end", bool(pitch_end) and not after
                        and min(pitch_end) > math.radians(80),
                        "" if not after else "the supervisor left the emergency state"))


def _yaw_findings(s: FullRangeSettings, yaw: dict[str, Any]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    L, DL, DS = yaw["long"], yaw["duty_long"], yaw["duty_short"]
    ys = L["settings"]
    t = yaw["t"]
    dt = float(t[1] - t[0])
    v_avg = _avg(yaw["wind"], dt, ys.window)
    ev = L["events"]
    starts = [e for e in ev if e.event.startswith("release")]
    times = yaw["times"]
    rows, m = [], {}
    # 1 below cut-in: no action
    calm = v_avg < ys.wind_cut_in
    t_in = float(t[np.argmax(~calm & (t > times["step_calm"]))])
    first = next((e.time for e in starts if e.time >= times["step_calm"]), math.nan)
    still = float(np.max(np.abs(L["rate"][calm]))) if calm.any() else 0.0
    m.update(yaw_cut_in_time=t_in, yaw_first_start=first)
    rows.append(_row("below cut-in the yaw takes no action", _SRC_YAW,
                        "20° direction step at t [s]; V̄ passes cut-in at [s]; first realignment at [s]; largest "
                        "yaw rate while V̄ < cut-in [deg/s]",
                        f"step {times['step_calm']:.0f} s; cut-in {t_in:.0f} s; realign {first:.0f} s; rate "
                        f"{math.degrees(still):.3g} deg/s",
                        "no yaw motion while V̄ < cut-in; the realignment comes after V̄ passes cut-in",
                        still == 0.0 and first >= t_in, "" if first >= t_in else "realigned below cut-in"))
    # 2 averaging reduces the duty cycle
    n_l, n_s = (sum(e.event.startswith("release") for e in D["events"]) for D in (DL, DS))
    f_l, f_s = float(np.mean(DL["moving"])), float(np.mean(DS["moving"]))
    m.update(yaw_starts=(n_l, n_s), yaw_moving=(f_l, f_s))
    rows.append(_row("averaging the yaw error over tens of seconds reduces the duty cycle", _SRC_YAW,
                        f"realignments and time moving with a {ys.window:g} s vs a {s.short_window:g} s window "
                        f"(one record of direction turbulence, σ {s.duty_sigma_deg:g}°, τ {s.duty_tau:g} s)",
                        f"{n_l} vs {n_s} starts; {100 * f_l:.2f} % vs {100 * f_s:.2f} % "
                        "of the time", "fewer starts with the long window", n_l < n_s,
                        "" if n_l < n_s else "the short window did not start more often on this record"))
    # 3 region-2 threshold: the 10° step at 9.5 m/s waits
    region3 = v_avg > ys.wind_rated
    t_r3 = float(t[np.argmax(region3 & (t > times["step_region2"]))])
    waiting = [e for e in starts if times["step_region2"] <= e.time < t_r3]
    r2 = [e for e in starts if "region-2" in e.cause]
    shift = math.degrees(ys.yaw_rate * dt)  # an event's ē is logged after its sample's turn: add it back
    e2 = [math.degrees(abs(e.error_avg)) + shift for e in r2]
    rows.append(_row("region 2: realign when the averaged yaw error exceeds ≈ 15°", _SRC_YAW,
                        "averaged error at region-2 starts (before the first turn step) [deg]; starts between the "
                        "10° step at ≈ 9.5 m/s and region 3",
                        f"{_fmt(e2, 'deg')}; {len(waiting)}", "every region-2 start at |ē| > 15°; the 10° error waits "
                        "(0 starts)", bool(r2) and all(x > 15.0 for x in e2) and not waiting,
                        "" if not waiting else _waiting_reason(ev, times["step_region2"])))
    # 4 region-3 threshold 8°
    r3 = [e for e in starts if "region-3" in e.cause]
    e3 = [math.degrees(abs(e.error_avg)) + shift for e in r3]
    after_step = [e for e in r3 if t_r3 <= e.time < t_r3 + 3 * ys.window]
    rows.append(_row("region 3: realign when the averaged yaw error exceeds ≈ 8°", _SRC_YAW,
                        "averaged error at region-3 starts (before the first turn step) [deg]; the waiting 10° "
                        "error realigned on entering region 3",
                        f"{_fmt(e3, 'deg')}; {'yes' if after_step else 'no'} (region 3 from {t_r3:.0f} s)",
                        "every region-3 start at |ē| > 8°; the 10° error realigns within 3 windows of region 3",
                        bool(after_step) and all(x > 8.0 for x in e3), "" if after_step else
                        "no region-3 start on entering region 3: the 10° error had already been realigned in region 2 "
                        "(see the region-2 row)" if waiting else "no region-3 start"))
    # 5 slow drift
    drift = [e for e in starts if times["drift_start"] <= e.time <= times["drift_end"] + 3 * ys.window]
    rows.append(_row("a slow drift of the wind direction is followed by realignments (averaging does not hide it)",
                        _SRC_YAW, f"realignments during the {s.drift_deg_s:g} deg/s drift of 12° in region 3",
                        f"{len(drift)} ({', '.join(e.cause.split(' ')[4] for e in drift) or 'none'})",
                        "≥ 1 realignment", bool(drift), "" if drift else "the drift was not followed"))
    # 6 low yaw rate
    r_max = math.degrees(float(np.max(np.abs(L["rate"]))))
    rows.append(_row("realign at a low yaw rate (gyroscopic loads)", _SRC_YAW, "largest yaw rate [deg/s]",
                        f"{r_max:.3g} deg/s", f"≤ the setting {math.degrees(ys.yaw_rate):g} deg/s (+1e-9)",
                        r_max <= math.degrees(ys.yaw_rate) + 1e-9))
    # 7 brake below a fraction of a degree
    br = [e for e in ev if e.event == "engage brake" and "error below" in e.cause]
    eb = [math.degrees(abs(e.error_avg)) for e in br]
    moving_braked = float(np.max(np.abs(L["rate"][L["moving"] == 0]))) if np.any(L["moving"] == 0) else 0.0
    rows.append(_row("engage the yaw brake when the error is below a fraction of a degree", _SRC_YAW,
                        "averaged error at each brake engagement [deg]; largest yaw rate while braked [deg/s]",
                        f"{_fmt(eb, 'deg')}; {moving_braked:.3g}",
                        f"every engagement at |ē| < {math.degrees(ys.brake_threshold):g}°, no motion while braked",
                        bool(br) and all(x < math.degrees(ys.brake_threshold) for x in eb) and moving_braked == 0.0,
                        "" if br else "no brake engagement"))
    return rows, m


def _waiting_reason(events: list[Any], t_step: float) -> str:
    """Why a region-2 start came after the 10° step: an error left by a realignment the cut-in rule halted."""
    halts = [e for e in events if e.time < t_step and "below cut-in" in e.cause]
    if halts:
        return (f"the 10° step came on top of a {math.degrees(abs(halts[-1].error_avg)):.1f}° error left when the "
                f"cut-in rule halted the first realignment ({len(halts)} halt(s): V̄ dipped below cut-in during the "
                "turn; the rule has no hysteresis), so the sum passed 15°")
    return "a region-2 start between the 10° step and region 3"


def _energy_findings(rows_e: list[dict[str, Any]], v_annual: tuple[float, ...]) -> list[dict[str, Any]]:
    from windcontrol.studies.findings import NOT_ATTEMPTED

    vm = 8.5 if 8.5 in v_annual else v_annual[len(v_annual) // 2]
    rated, low = rows_e[1], rows_e[2]
    d_r, d_l = rated[f"deficit_pct_{vm:g}"], low[f"deficit_pct_{vm:g}"]
    deficits = "; ".join(f"{v:g} m/s: {rated[f'deficit_pct_{v:g}']:.2f} % / {low[f'deficit_pct_{v:g}']:.2f} %"
                         for v in v_annual)
    note = ("steady power curves on a 0.05 m/s grid, Rayleigh law: deterministic; the grid step changes the energies "
            "by < 0.05 %")
    return [
        _row("constant rotor speed loses energy against constant TSR (the power deficit)", _SRC_STRAT,
                f"annual-energy deficit against constant TSR at a Rayleigh mean of {vm:g} m/s [%] ({note})",
                f"rated speed {d_r:.2f} %, {low['strategy']} {d_l:.2f} %", "> 0 for both constant speeds",
                d_r > 0 and d_l > 0),
        _row("a higher constant speed (strategy 2 vs 1) has a higher cut-in speed", _SRC_STRAT,
                "aerodynamic cut-in (lowest wind with P > 0) [m/s]",
                f"{rated['aero_cut_in']:.3g} (rated) vs {low['aero_cut_in']:.3g} ({low['strategy']}); the cp table "
                f"ends at {rated['table_edge_wind']:.3g} / {low['table_edge_wind']:.3g} m/s with cp "
                f"{rated['cp_at_table_edge']:.3g}", "higher for the higher speed",
                rated["aero_cut_in"] > low["aero_cut_in"] if math.isfinite(rated["aero_cut_in"] + low["aero_cut_in"])
                else NOT_ATTEMPTED,
                "the cp table ends (highest TSR) while cp is still positive: the zero-power wind of a constant-speed "
                "rotor lies outside it" if not math.isfinite(rated["aero_cut_in"] + low["aero_cut_in"]) else ""),
        _row("a higher constant speed reaches rated power at a lower wind", _SRC_STRAT,
                "first wind with P ≥ 99.9 % of rated [m/s]",
                f"{rated['rated_wind']:.3g} (rated) vs {low['rated_wind']:.3g} ({low['strategy']})",
                "lower for the higher speed", rated["rated_wind"] < low["rated_wind"],
                "" if rated["rated_wind"] < low["rated_wind"] else "not lower here"),
        _row("a higher constant speed has a smaller power deficit", _SRC_STRAT,
                "annual-energy deficit, rated vs low constant speed, per Rayleigh mean [%]", deficits,
                f"smaller for the higher speed at {vm:g} m/s", d_r < d_l,
                "" if d_r < d_l else f"at {vm:g} m/s the lower speed loses less (its cp is better in the frequent "
                                     "low winds)"),
    ]


# ------------------------------------------------------------------------------------------------------
# Study
# ------------------------------------------------------------------------------------------------------
def run(settings: FullRangeSettings, out: str | Path, progress: Callable[[str], None] | None = None
        ) -> FullRangeResult:
    """Run the study and write ``out/report.html`` plus PNG/CSV files and ``results.json``.

    Raises
    ------
    ConfigError   bad settings, turbine or output folder (the message names the field)
    """
    from windcontrol.control.supervisor import MODES, transitions_from_result
    from windcontrol.models.turbine import load_turbine
    from windcontrol.report import writable_folder

    if not isinstance(settings, FullRangeSettings):
        raise ConfigError(f"settings: expected FullRangeSettings, found {type(settings).__name__}")
    out = writable_folder(out)
    done = progress or (lambda name: None)
    s = settings
    turbine = load_turbine(s.turbine)
    n = round(s.duration / s.dt_plant)
    t_p = s.dt_plant * np.arange(n + 1)
    winds = [_turbulent_wind(s, turbine, s.seed + k, t_p) for k in range(s.seeds)]
    yaw = _yaw_runs(s, turbine, winds[0], t_p)
    done(STAGES[0])
    ctrl, res, seeds = _supervised_runs(s, turbine, yaw, winds, t_p)
    result = FullRangeResult(s)
    modes = []
    for i in range(len(seeds)):
        md, tr = transitions_from_result(ctrl, res.scenario(i))
        modes.append(md)
        result.transitions.append([{"time": x.time, "from": x.from_mode, "to": x.to_mode, "cause": x.cause}
                                   for x in tr])
    done(STAGES[1])
    result.energy, result.curves = energy_comparison(turbine, s.v_annual, s.low_speed_factor)
    done(STAGES[2])
    rows_s, m_s = _supervisor_findings(s, turbine, ctrl, res, result.transitions, seeds)
    rows_y, m_y = _yaw_findings(s, yaw)
    result.findings = rows_s + rows_y + _energy_findings(result.energy, s.v_annual)
    result.metrics = {**m_s, **m_y, "seeds": seeds, "energy_MWh_run": [
        float(np.sum(res["power"][i]) * s.dt_ctrl / 3.6e9) for i in range(len(seeds))]}
    result.yaw_events = [{"time": e.time, "event": e.event, "cause": e.cause,
                          "error_avg_deg": math.degrees(e.error_avg)} for e in yaw["long"]["events"]]
    result.yaw_duty = {"window_long": s.yaw_window, "window_short": s.short_window,
                       "starts": list(m_y["yaw_starts"]), "moving_fraction": list(m_y["yaw_moving"])}
    result.traces = {"t": np.asarray(res.time), "mode": modes[0], "mode_off": modes[1], "modes": MODES,
                     "wind": res["wind"][0], "omega_r": res["omega_r"][0], "power": res["power"][0],
                     "pitch": res["pitch"][0], "omega_r_off": res["omega_r"][1], "power_off": res["power"][1],
                     "pitch_off": res["pitch"][1], "yaw": yaw, "v_bar": mean_wind_profile(s, np.asarray(res.time))}
    (out / "results.json").write_text(json.dumps(result.to_json(), default=float, indent=1))
    result.report_path = _write_report(result, turbine, ctrl, out)
    done(STAGES[3])
    return result


def _write_report(r: FullRangeResult, turbine: Any, ctrl: Any, out: Path) -> Path:
    from windcontrol.plotting import full_range as P
    from windcontrol.report import Report
    from windcontrol.studies.findings import add_findings_table

    s, st = r.settings, ctrl.settings
    rep = Report(f"Full-range operation: supervisor, yaw and operating strategies ({turbine.name})", out)
    rep.text(f"{turbine.name} under the supervisor (cut-in {st.wind_cut_in:g} m/s, cut-out {st.wind_cut_out:g} m/s, "
             f"hysteresis {st.hysteresis:g} m/s on a {st.wind_window:g} s wind average, overspeed "
             f"{st.omega_overspeed * 30 / math.pi:.3g} rpm) over the baseline controller, on a {s.duration:g} s "
             f"turbulent ramp {s.wind_calm:g} → {s.wind_storm:g} → {s.wind_calm:g} → {s.wind_end:g} m/s (class "
             f"{s.turbulence_class}, {s.seeds} seed(s)), with a grid loss at {s.t_grid_loss:g} s, once reported to "
             "the supervisor and once not. The yaw logic runs on its own nacelle model first; the rotor sees "
             "V cos(yaw error). Values over several seeds are given as their range (n = number of events).")
    add_findings_table(rep, r.findings)
    rep.settings({k: (str(v) if isinstance(v, tuple) else v) for k, v in asdict(s).items()})
    for fig, name, caption in P.full_range_figures(r, st, turbine):
        rep.figure(fig, name, caption)
    rep.heading("Supervisor transitions (seed 1, grid loss reported)")
    rep.table(r.transitions[0], "Transitions", "transitions.csv")
    rep.heading("Yaw events (30 s window)")
    rep.table(r.yaw_events, "Yaw events", "yaw_events.csv")
    rep.heading("Energy yield: constant TSR vs constant rotor speed")
    rep.text("Steady power curves (no turbulence), electrical, capped at rated power; annual energy under a Rayleigh "
             "law per annual mean wind; deficits against the constant-TSR schedule. The constant-speed curves are "
             "the rotor at that speed and fine pitch, pitched to rated power above it (negative power clipped to 0).")
    rep.table(r.energy, "Energy", "energy.csv")
    return rep.write()
