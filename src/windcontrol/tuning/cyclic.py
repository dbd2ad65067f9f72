"""The cyclic-pitch designs of :mod:`windcontrol.control.ipc` judged by simulation (SPEC §4.3, Bottasso): in steady
sheared wind with tower shadow and rotor up-tilt (:func:`compare_cyclic`: collective vs (a) periodic, (b) sampled,
(c) averaged LQR, with the linear and orbit criteria beside the non-linear runs) and in turbulent sheared wind
(:func:`turbulent_loads`: every law on common seeded Kaimal records, one batched simulation).

The designs, the controller and the simulation-free evaluations (:func:`~windcontrol.control.ipc.orbit_metrics`,
:func:`~windcontrol.control.ipc.linear_lq_cost`, :func:`~windcontrol.control.ipc.forced_lq_cost`) stay in
:mod:`windcontrol.control.ipc`.
"""

from __future__ import annotations

import logging
import math
from types import SimpleNamespace
from typing import Any

import numpy as np

from windcontrol.analysis.fatigue import damage_equivalent_load
from windcontrol.control.ipc import (
    INPUT_NAMES,
    IPC_WEIGHTS,
    STATE_NAMES,
    IPCDesign,
    PeriodicGainController,
    averaged_lqr,
    blade_load_metrics,
    check_feedforward,
    check_inflow,
    collective_lqr,
    estimate_shear,
    forced_lq_cost,
    ipc_plant,
    linear_lq_cost,
    lq_weights,
    orbit_metrics,
    periodic_lqr,
    sampled_lqr,
    stage_cost,
    wind_harmonics,
)
from windcontrol.errors import ConfigError, require_positive
from windcontrol.models.plant import Plant
from windcontrol.models.wind import kaimal_batch
from windcontrol.sim import simulate, simulate_batch

__all__ = ["turbulent_loads", "compare_cyclic"]

_log = logging.getLogger(__name__)


def turbulent_loads(designs: dict[str, IPCDesign], plant: Plant, turbine: Any, *, duration: float = 200.0,
                    t_from: float = 20.0, seeds: tuple[int, ...] = (0, 1, 2, 3), turbulence_class: str = "C",
                    dt: float = 0.01, wohler: float = 10.0, rate_max: float = math.radians(10.0),
                    weights: dict[str, float] | None = None) -> dict[str, Any]:
    """The designs in turbulent sheared wind: every law runs on the same seeded Kaimal hub-wind records (common
    random numbers, one batched simulation) with the plant's shear, tower shadow and tilt on top.

    The hub wind of :func:`windcontrol.models.wind.kaimal_batch` (mean: the designs' wind; IEC class
    ``turbulence_class``) is uniform over the rotor: the blades see the shear's 1P plus the record, not the 1P of
    rotationally sampled turbulence, so the figures are for the feedback's turbulence response and the deterministic
    1P together. Controller as in :func:`compare_cyclic` (10 ms, pitch rate limited to ``rate_max``); every
    run starts from the first design's trim (ψ = 0).

    Returns
    -------
    dict: ``metrics`` {name: {``rms_moment`` [N m] (std of the out-of-plane root moment), ``del_moment`` [N m]
    (damage-equivalent load range, Wöhler exponent ``wohler``, 1 Hz equivalent cycles), ``pitch_duty`` mean|β̇|
    [rad/s], ``pitch_rms`` std of β [rad] (each averaged over the blades), ``speed_rms`` std of ω [rad/s],
    ``cost``: the time-mean of the design criterion (x̄ − x̄_ref)ᵀQ(x̄ − x̄_ref) + (u − β*)ᵀR(u − β*) with
    ``weights`` (as :func:`orbit_metrics`, here along the turbulent run) [1/s]; each of shape (len(seeds),), over
    t ≥ ``t_from``}}, ``seeds``, ``wind`` (the records) and ``results`` (the batched
    SimResult, scenario index p·S + s for design p and seed s).

    Raises
    ------
    ConfigError
        No designs, or designs for different winds; ``t_from`` not in [0, duration); no seeds; a non-positive
        ``duration``, ``dt``, ``wohler`` or ``rate_max``; an unknown turbulence class (named).
    """
    if not designs:
        raise ConfigError("designs: expected at least one IPCDesign, found none")
    winds = {float(d.wind) for d in designs.values()}
    if len(winds) != 1:
        raise ConfigError(f"designs: expected designs for one mean wind, found {sorted(winds)} m/s")
    require_positive(SimpleNamespace(duration=duration, dt=dt, wohler=wohler, rate_max=rate_max),
                     ("duration", "dt", "wohler", "rate_max"))
    if not (isinstance(t_from, int | float) and 0.0 <= t_from < duration):
        raise ConfigError(f"t_from: expected a start of the evaluation in [0, duration = {duration:g}) s, "
                          f"found {t_from!r}")
    seeds = tuple(seeds)
    if not seeds:
        raise ConfigError("seeds: expected at least one wind seed, found none")
    mean = winds.pop()
    names = list(designs)
    ctrls = [PeriodicGainController.from_design(designs[k], plant, dt, rate_max) for k in names]
    wind = kaimal_batch(mean, duration, dt, seeds, hub_height=turbine.hub_height, turbulence_class=turbulence_class)
    x0, u0 = ctrls[0].initial_plant_state(plant, mean)
    log = [*STATE_NAMES[1:], *INPUT_NAMES, "root_moment_1", "root_moment_2", "root_moment_3"]
    Q, R = lq_weights(plant, weights)
    res = simulate_batch(plant, ctrls[0], wind, duration=duration, dt_plant=dt, controller_params=[c.params for c in
                         ctrls], common_random_numbers=True, x0=x0, u0=u0, log=log)
    sel = np.asarray(res.time) >= t_from
    window = float(np.sum(sel)) * dt
    n_s = len(seeds)
    metrics = {}
    for p, k in enumerate(names):
        rows = slice(p * n_s, (p + 1) * n_s)
        m = np.stack([np.asarray(res[f"root_moment_{i}"])[rows][:, sel] for i in (1, 2, 3)])  # (3, S, n)
        X = np.stack([np.asarray(res[n])[rows][:, sel] for n in STATE_NAMES[1:]], axis=-1)  # (S, n, 10)
        U = np.stack([np.asarray(res[n])[rows][:, sel] for n in INPUT_NAMES], axis=-1)  # (S, n, 3)
        b = np.moveaxis(X[..., 1:4], -1, 0)  # (3, S, n)
        cost = stage_cost(X - designs[k].x_trim, U - designs[k].u_trim, Q, R)
        dels = np.array([[damage_equivalent_load(m[i, j], wohler, duration=window) for j in range(n_s)]
                         for i in range(3)])
        metrics[k] = {"rms_moment": m.std(axis=2).mean(axis=0), "del_moment": dels.mean(axis=0),
                      "pitch_duty": (np.abs(np.diff(b, axis=2)).mean(axis=2) / dt).mean(axis=0),
                      "pitch_rms": b.std(axis=2).mean(axis=0),
                      "speed_rms": X[..., 0].std(axis=1), "cost": cost.mean(axis=1)}
    return {"metrics": metrics, "seeds": seeds, "wind": wind, "results": res}


_DUTY_SCALES = (0.94, 1.0, 1.06)  # pitch-weight scales of the (a) designs that trace its load/duty trade-off


def compare_cyclic(turbine: Any, wind: float = 16.0, *, duration: float = 40.0, dt: float = 0.01,
                   weights: dict[str, float] | None = None, n_psi: int = 72, plant: Plant | None = None,
                   n_initial: int = 8, seed: int = 0, inflow: str = "sheared", feedforward: str = "closed-loop"
                   ) -> dict[str, Any]:
    """Collective vs cyclic (a) periodic, (b) sampled, (c) averaged LQR in steady sheared wind with tower shadow
    and rotor up-tilt (``plant``'s; default :func:`ipc_plant` with the turbine's or 5° tilt), all designed on the
    ``inflow`` model (:func:`linear_periodic`; the simulated plant is always the sheared one) with the same
    ``feedforward`` (see :func:`periodic_lqr`; ``"none"`` for ``inflow="uniform"``).

    Returns
    -------
    dict: ``metrics`` {method: blade_load_metrics over the second half of the non-linear run, plus ``lq_cost``:
    the mean of the design's quadratic criterion along that forced run (speed, root-moment and pitch deviations from
    trim, normalised) [-], ``linear_cost`` (n_initial,): :func:`linear_lq_cost` on the sheared linear model
    about the constant-pitch trim (the one the ``"none"``/``"trim"`` gains are designed on) from
    ``n_initial`` seeded initial deviations (normal, std 0.05 rad/s, 1°, 0.1 m, 0.2 m/s for speed, pitch, flap,
    flap rate) [-], and ``forced_cost``: :func:`forced_lq_cost` (on the sheared linear model) [1/s]},
    ``results`` {method: SimResult},
    ``orbit``: :func:`orbit_metrics` (the non-linear periodic steady state), and for (b) and (c)
    ``excess_1p_at_equal_duty``: their orbit's 1P p2p over that of (a) at the *same* pitch duty, minus 1 [-] —
    (a)'s load/duty trade-off traced by designs with the pitch weight scaled by 0.94, 1 and 1.06 and interpolated
    quadratically (the designs differ in aggressiveness at equal weights, so the raw p2p mixes load reduction and
    pitch effort); ``trade_off`` holds those (a) points},
    ``results`` {method: SimResult},
    ``designs``, ``shear_true`` (V_s, V_c) [m/s], ``shear_estimate`` (from the collective run) [m/s] and
    ``initial_deviations`` (n_initial, 10) [SI].
    """
    plant = plant or ipc_plant(turbine)
    kw = {"weights": weights, "n_psi": n_psi, "inflow": check_inflow(inflow),
          "feedforward": check_feedforward(feedforward, inflow)}
    designs = {"collective": collective_lqr(plant, turbine, wind, **kw),
               "periodic": periodic_lqr(plant, turbine, wind, **kw),
               "sampled": sampled_lqr(plant, turbine, wind, **kw),
               "averaged": averaged_lqr(plant, turbine, wind, **kw)}
    results, metrics = {}, {}
    ctrls = {k: PeriodicGainController.from_design(d, plant, dt) for k, d in designs.items()}
    x0, u0 = ctrls["collective"].initial_plant_state(plant, wind)
    log = ["azimuth", "omega_r", "pitch_1", "pitch_2", "pitch_3", "root_moment_1", "root_moment_2", "root_moment_3"]
    w = dict(IPC_WEIGHTS, **(weights or {}))
    kq = plant.params.r_c * plant.params.flap_stiffness
    xs = designs["collective"].x_trim
    for k, c in ctrls.items():
        r = simulate(plant, c, wind, duration=duration, dt_plant=dt, x0=x0, u0=u0, log=log)
        results[k] = r
        metrics[k] = blade_load_metrics(r, 0.5 * duration)
        sel = r.time >= 0.5 * duration
        j = ((r["omega_r"][sel] - xs[0]) / w["omega"]) ** 2
        for i in range(3):
            j = j + ((r[f"root_moment_{i + 1}"][sel] - kq * xs[4 + i]) / w["moment"]) ** 2
            j = j + ((r[f"pitch_{i + 1}"][sel] - xs[1 + i]) / w["pitch"]) ** 2
        metrics[k]["lq_cost"] = float(np.mean(j))
    scale = np.array([0.05, *[math.radians(1.0)] * 3, *[0.1] * 3, *[0.2] * 3])
    X0 = np.random.default_rng(seed).normal(size=(n_initial, 10)) * scale
    for k, d in designs.items():
        metrics[k]["linear_cost"] = linear_lq_cost(d, plant, turbine, X0, weights=weights)
        metrics[k]["forced_cost"] = forced_lq_cost(d, plant, turbine, weights=weights)
    for k, d in designs.items():
        metrics[k]["orbit"] = orbit_metrics(d, plant, turbine, weights=weights)
    trade = []
    for sc in _DUTY_SCALES:
        d = designs["periodic"] if sc == 1.0 else periodic_lqr(plant, turbine, wind, **dict(kw, weights=dict(
            w, pitch=w["pitch"] * sc)))
        trade.append(metrics["periodic"]["orbit"] if sc == 1.0 else orbit_metrics(d, plant, turbine, weights=weights))
    duties = np.array([t["pitch_duty"] for t in trade])
    coef = np.polyfit(duties, [t["p2p_1p"] for t in trade], 2)
    for k in ("sampled", "averaged"):
        o = metrics[k]["orbit"]
        if not duties.min() <= o["pitch_duty"] <= duties.max():
            _log.warning("compare_cyclic: the %s design's pitch duty %.4g rad/s lies outside (a)'s traced range "
                         "%.4g-%.4g rad/s; its equal-duty comparison is extrapolated", k, o["pitch_duty"],
                         duties.min(), duties.max())
        metrics[k]["excess_1p_at_equal_duty"] = float(o["p2p_1p"] / np.polyval(coef, o["pitch_duty"]) - 1.0)
    _, vs, vc = wind_harmonics(plant, wind)
    est = estimate_shear(results["collective"], plant, turbine, wind, 0.5 * duration)
    return {"metrics": metrics, "results": results, "designs": designs, "shear_true": (vs, vc),
            "shear_estimate": est, "initial_deviations": X0, "trade_off": trade}
