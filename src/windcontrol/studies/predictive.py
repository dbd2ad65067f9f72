"""Predictive and adaptive control study (SPEC §4.3, Bottasso): NMPC vs the reference LQR on an extreme operating
gust; RAPC vs the reference LQR and the baseline PID in nominal and off-design (iced-rotor or air-density)
conditions; cyclic pitch (see :func:`windcontrol.tuning.cyclic.compare_cyclic`).

The off-design plant is the full turbine plant with its cp (and optionally ct) table scaled, the way ice accretion
degrades the airfoils, or with another air density; the controllers keep the nominal reduced model.

The PID of the comparison is the baseline controller (pole-placement gain-scheduled pitch PI + torque law) with its
closed-loop natural frequency ω_n and damping ζ tuned by :func:`tune_pid`: a grid search on the *nominal* turbine
minimising the same regulation error as the comparison, on a turbulent record whose seed differs from the
evaluation seed (so the PID is tuned as well as the LQR/RAPC are designed: on the nominal model, for this cost).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from windcontrol.control import mpc
from windcontrol.control.baseline import BaselineSettings, baseline_controller
from windcontrol.errors import ConfigError
from windcontrol.models import aero
from windcontrol.models import wind as windmod
from windcontrol.models.turbine import Turbine
from windcontrol.sim import ActuatorLimits
from windcontrol.tuning.scenario import Scenario

__all__ = ["degraded_turbine", "nmpc_vs_lqr_eog", "rapc_comparison", "regulation_error", "tune_pid",
           "optimised_pid", "double_eog", "double_eog_comparison"]

_LOG = ["omega_r", "omega_g", "pitch", "tower_v", "torque_gen_cmd", "pitch_cmd", "wind", "power"]


def degraded_turbine(turbine: Turbine, cp_factor: float = 1.0, ct_factor: float = 1.0,
                     rho: float | None = None) -> Turbine:
    """A copy of ``turbine`` with its cp/ct table scaled (icing) and/or another air density.

    Parameters
    ----------
    turbine : Turbine  with a :class:`~windcontrol.models.aero.CpTable`
    cp_factor, ct_factor : scale factors of the power and thrust coefficients [-]
    rho : air density [kg/m³] (default: unchanged)
    """
    for name, v in (("cp_factor", cp_factor), ("ct_factor", ct_factor)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{name}: expected a positive finite factor, found {v!r}")
    if rho is not None and not (math.isfinite(rho) and rho > 0):
        raise ConfigError(f"rho: expected a positive finite air density [kg/m^3], found {rho!r}")
    t = turbine.params.cp_model
    if not isinstance(t, aero.CpTable):
        raise ConfigError(f"{turbine.name}: field 'aero.model': expected a cp table, found {type(t).__name__}")
    ct = None if t.ct_values is None else t.ct_values * ct_factor
    table = aero.CpTable(t.tsr, t.pitch, t.cp_values * cp_factor, ct, None, f"{t.source} (cp x {cp_factor:g})")
    params = replace(turbine.params, cp_model=table, rho=turbine.params.rho if rho is None else float(rho))
    return replace(turbine, params=params)


def regulation_error(result: Any, omega_rated: float, weights: mpc.TrackingWeights | None = None,
                     t_from: float = 0.0) -> float:
    """Normalised regulation error: mean of ((ω − ω_rated)/s_ω)² + (ẋ_T/s_v)² over ``t ≥ t_from`` [-]."""
    w = weights or mpc.TrackingWeights()
    sel = np.asarray(result.time) >= t_from
    e_w = (np.asarray(result["omega_r"])[sel] - omega_rated) / w.omega
    e_v = np.asarray(result["tower_v"])[sel] / w.tower_v
    return float(np.mean(e_w**2 + e_v**2))


def nmpc_vs_lqr_eog(turbine: Turbine, *, v_hub: float = 15.0, duration: float = 30.0, t_gust: float = 5.0,
                    settings: mpc.NMPCSettings | None = None, bounds: mpc.InputBounds | None = None,
                    dt_plant: float = 0.01) -> dict[str, Any]:
    """NMPC and the reference LQR on an IEC EOG (class I B) without actuator limits in the loop (the commands are
    the controllers' own; both respect ``bounds``, default the turbine's).

    Returns
    -------
    dict: ``nmpc``, ``lqr`` (SimResult), ``cost_nmpc``, ``cost_lqr`` (see :func:`~windcontrol.control.mpc.
    tracking_cost`), ``controller`` (the NMPC).
    """
    S = settings or mpc.NMPCSettings()
    ctrl = mpc.nmpc(turbine, S, bounds=bounds)
    w = windmod.eog(v_hub, "B", "I", 2 * turbine.radius, turbine.hub_height, t_gust, duration, dt_plant)
    log = _LOG + ["pitch_rate", "tower_x"]
    r_n = Scenario(turbine, ctrl, w, duration, dt_plant, actuators=None, log=log).run()
    r_l = Scenario(turbine, ctrl.reference, w, duration, dt_plant, actuators=None, log=log).run()
    return {"nmpc": r_n, "lqr": r_l, "cost_nmpc": mpc.tracking_cost(r_n, ctrl),
            "cost_lqr": mpc.tracking_cost(r_l, ctrl.reference), "controller": ctrl}


def rapc_comparison(turbine: Turbine, *, off_design: Turbine | None = None, v_mean: float = 16.0,
                    duration: float = 60.0, seed: int = 1, settings: mpc.RAPCSettings | None = None,
                    dt_plant: float = 0.01, with_pid: bool = True, pid_settings: BaselineSettings | None = None,
                    pid_controller: Any = None) -> dict[str, Any]:
    """RAPC, its reference LQR and the baseline PID on the same turbulent wind (Kaimal, class B).

    Parameters
    ----------
    turbine : Turbine  the nominal turbine (the controllers' model)
    off_design : Turbine, optional  the plant actually simulated (default: the nominal one)
    v_mean : mean hub wind [m/s];  duration : [s];  seed : wind seed [-];  dt_plant : RK4 step [s]
    settings : RAPCSettings, optional;  with_pid : also run the baseline controller (PID)
    pid_settings : BaselineSettings, optional  the PID's tuning (default: :func:`tune_pid` on the nominal turbine at
        ``v_mean`` with the tuning seeds ``seed + 100``, ``seed + 101``: other records than the evaluation's)
    pid_controller : optional  the PID controller itself (e.g. :func:`optimised_pid`'s); replaces ``pid_settings``

    Returns
    -------
    dict: results ``rapc``, ``lqr``, ``pid``; regulation errors ``err_rapc``, ``err_lqr``, ``err_pid`` (second half
    of the run, see :func:`regulation_error`); ``pred_err_aug``, ``pred_err_ref`` (n,) one-step prediction errors of
    the augmented and the reference model [-] (norm of the normalised defects); ``controller``; ``pid_settings``.
    """
    S = settings or mpc.RAPCSettings()
    ctrl = mpc.rapc(turbine, S)
    plant_t = off_design or turbine
    plant = plant_t.plant("full")
    w = windmod.kaimal(v_mean, duration, 0.05, seed, hub_height=turbine.hub_height)
    lim = ActuatorLimits.for_turbine(turbine)
    x0, u0 = ctrl.reference.initial_plant_state(plant, v_mean)
    out: dict[str, Any] = {"controller": ctrl}
    out["rapc"] = _run_rapc(Scenario(plant_t, ctrl, w, duration, dt_plant, plant=plant, x0=x0, u0=u0,
                                     actuators=lim))
    out["lqr"] = Scenario(plant_t, ctrl.reference, w, duration, dt_plant, plant=plant, x0=x0, u0=u0,
                          actuators=lim, log=_LOG).run()
    w_r = turbine.operation.rated_rotor_speed
    t_half = 0.5 * duration
    if with_pid:
        pid = pid_controller
        if pid is None:
            if pid_settings is None:
                pid_settings, _ = tune_pid(turbine, v_mean=v_mean, duration=duration, seeds=(seed + 100, seed + 101),
                                           dt_plant=dt_plant)
            pid = baseline_controller(turbine, dt=0.01, settings=pid_settings)
            out["pid_settings"] = pid_settings
        out["pid"] = Scenario(plant_t, pid, w, duration, dt_plant, plant=plant, x0=x0, u0=u0, actuators=lim,
                              log=_LOG).run()
        out["err_pid"] = regulation_error(out["pid"], w_r, t_from=t_half)
    out["err_rapc"] = regulation_error(out["rapc"], w_r, t_from=t_half)
    out["err_lqr"] = regulation_error(out["lqr"], w_r, t_from=t_half)
    out["pred_err_aug"] = out["rapc"].metadata["pred_err_aug"]
    out["pred_err_ref"] = out["rapc"].metadata["pred_err_ref"]
    return out


def tune_pid(turbine: Turbine, *, v_mean: float = 16.0, duration: float = 40.0, seeds: Any = (101, 102),
             omega_n: Any = (0.3, 0.45, 0.6, 0.75, 0.9, 1.2), zeta: Any = (0.3, 0.5, 0.7, 1.0),
             dt_plant: float = 0.01) -> tuple[BaselineSettings, dict[tuple[float, float], float]]:
    """Tune the baseline pitch PI for the regulation error on the nominal turbine by grid search.

    Every (ω_n, ζ) of the grid gives pole-placement gains (:class:`~windcontrol.control.baseline.BaselineSettings`);
    all variants run in one batch on ``turbine``'s full plant in Kaimal class-B turbulence (``v_mean``, one record
    per seed of ``seeds``, ``duration``) with the turbine's actuator limits, and the one with the lowest
    :func:`regulation_error` over the second half, averaged over the records, wins.

    Parameters
    ----------
    turbine : Turbine  the nominal turbine;  v_mean : mean hub wind [m/s];  duration : [s];  seeds : tuning seeds
    omega_n : candidate closed-loop natural frequencies [rad/s];  zeta : candidate damping ratios [-]
    dt_plant : RK4 step [s]

    Returns
    -------
    The best settings and the mean regulation error [-] of every grid point {(ω_n, ζ): error}.

    Raises
    ------
    ConfigError
        An empty grid or invalid values (from :class:`BaselineSettings`).
    """
    grid = [(float(a), float(b)) for a in np.atleast_1d(omega_n) for b in np.atleast_1d(zeta)]
    if not grid:
        raise ConfigError("omega_n, zeta: expected non-empty grids of candidate values, found an empty one")
    ctrls = [baseline_controller(turbine, dt=0.01, settings=BaselineSettings(omega_n=a, zeta=b)) for a, b in grid]
    plant = turbine.plant("full")
    seeds = [int(k) for k in np.atleast_1d(seeds)]
    if not seeds:
        raise ConfigError("seeds: expected at least one tuning seed, found none")
    winds = [windmod.kaimal(v_mean, duration, 0.05, k, hub_height=turbine.hub_height) for k in seeds]
    x0, u0 = ctrls[0].initial_plant_state(plant, v_mean)
    r = Scenario(turbine, ctrls[0], winds, duration, dt_plant, plant=plant, x0=x0, u0=u0,
                 controller_params=[c.params for c in ctrls], log=("omega_r", "tower_v"),
                 common_random_numbers=True).run()
    w_r = turbine.operation.rated_rotor_speed
    n_s = len(seeds)
    errs = {g: float(np.mean([regulation_error(r.scenario(i * n_s + j), w_r, t_from=0.5 * duration)
                              for j in range(n_s)])) for i, g in enumerate(grid)}
    best = min(errs, key=errs.get)
    return BaselineSettings(omega_n=best[0], zeta=best[1]), errs


def _run_rapc(scenario: Scenario) -> Any:
    """Run a scenario of the RAPC (its log and decimation are set here) and recover the controller's per-sample
    prediction errors by replaying its measurements."""
    import jax

    ctrl = scenario.controller
    r = replace(scenario, log=_LOG + [f"{m}_meas" for m in mpc.MEASUREMENTS][:1],
                decimation=round(ctrl.dt / scenario.dt_plant)).run()
    meas = np.stack([np.asarray(r[f"{m}_meas"]) for m in mpc.MEASUREMENTS], axis=1)

    def body(state, m):
        state, _ = ctrl.step(ctrl.params, state, m, 0.0)
        return state, (jax.numpy.linalg.norm(state.err_aug), jax.numpy.linalg.norm(state.err_ref))

    _, (ea, er) = jax.lax.scan(body, ctrl.init(ctrl.params), meas)
    r.metadata["pred_err_aug"] = np.asarray(ea)
    r.metadata["pred_err_ref"] = np.asarray(er)
    return r


def optimised_pid(turbine: Turbine, *, v_mean: float = 16.0, duration: float = 60.0, seeds: Any = (101, 102),
                  de_popsize: int = 5, de_maxiter: int = 6, local_maxiter: int = 15) -> tuple[Any, Any]:
    """Bottasso's wind-scheduled PID optimised on the comparison's criterion with the package's optimiser
    (:func:`windcontrol.tuning.pid.optimize_pid`: differential evolution, then L-BFGS-B on exact gradients).

    The regulation error (:func:`regulation_error`) weighs the rotor-speed error and the tower-top motion; the
    optimiser's cost terms closest to it are its mean squared speed error and its tower fore-aft DEL (m = 4,
    from the tower-top displacement), weighted equally (``CostWeights(tower=1, blade=0, speed=1, pitch_rate=0,
    power=0)``; each term normalised by the pole-placement PI's, as the optimiser does). Kaimal class B at
    ``v_mean`` [m/s] on the tuning ``seeds`` (other records than the evaluation's), ``duration`` [s] evaluated
    after a 10 s transient.

    Returns
    -------
    (controller :class:`~windcontrol.control.pitch.WindScheduledPID`,
    the :class:`~windcontrol.tuning.pid.PIDOptimisation`)
    """
    from windcontrol.control import pitch
    from windcontrol.tuning import pid

    w = pid.CostWeights(tower=1.0, blade=0.0, speed=1.0, pitch_rate=0.0, power=0.0)
    opt = pid.optimize_pid(turbine, [float(v_mean)], seeds=tuple(int(k) for k in seeds), duration=duration,
                           discard=10.0, weights=w, de_popsize=de_popsize, de_maxiter=de_maxiter,
                           local_maxiter=local_maxiter, compare_local=False, turbulence_class="B")
    return pitch.wind_scheduled_pid(turbine, opt.gains, dt=0.01), opt


_T_EOG = 10.5  # IEC EOG length [s]


def double_eog(turbine: Turbine, v_hub: float, t_gust: float, duration: float, dt: float) -> Any:
    """Two consecutive IEC EOGs (class I B) at hub height: the second starts when the first ends (``t_gust`` [s]
    and ``t_gust`` + 10.5 s) — the source's "two consecutive EOG1-13" case."""
    if duration < t_gust + 2 * _T_EOG:
        raise ConfigError(f"duration: expected at least t_gust + 21 s = {t_gust + 2 * _T_EOG:g} s (two gusts), "
                          f"found {duration:g} s")
    args = (v_hub, "B", "I", 2 * turbine.radius, turbine.hub_height)
    a = windmod.eog(*args, t_gust, duration, dt)
    b = windmod.eog(*args, t_gust + _T_EOG, duration, dt)
    return windmod.WindSeries(dt, np.asarray(a.values) + np.asarray(b.values) - float(v_hub), name="wind",
                              meta={"model": "two consecutive eog", "v_hub": float(v_hub),
                                    "t_start": float(t_gust), "period": _T_EOG})


def double_eog_comparison(turbine: Turbine, pid: Any, *, v_hub: float = 15.0, duration: float = 30.0,
                          t_gust: float = 5.0, bounds: mpc.InputBounds | None = None,
                          nmpc_settings: mpc.NMPCSettings | None = None, rapc_settings: mpc.RAPCSettings | None = None,
                          dt_plant: float = 0.01) -> dict[str, Any]:
    """PID, the reference LQR, NMPC and RAPC on two consecutive EOGs (:func:`double_eog`), nominal turbine.

    Every controller's commands stay within the same bounds (``bounds``: the NMPC's, default the turbine's): the
    NMPC and its reference LQR respect them by design and run without actuator limits in the loop (so that their
    own commands can be checked, as in :func:`nmpc_vs_lqr_eog`); the PID and RAPC run through the turbine's
    actuator limits with the pitch rate bounded to ``bounds``', so none gains from a faster actuator.

    Returns
    -------
    dict: SimResults ``pid``, ``lqr``, ``nmpc``, ``rapc``; ``cost`` {name: :func:`~windcontrol.control.mpc.
    tracking_cost` dict, on the LQR's weights and trims}; ``regulation`` {name: :func:`regulation_error`}
    over the whole run.
    """
    import dataclasses

    b = bounds or mpc.InputBounds.for_turbine(turbine)
    ctrl = mpc.nmpc(turbine, nmpc_settings or mpc.NMPCSettings(), bounds=b)
    rap = mpc.rapc(turbine, rapc_settings or mpc.RAPCSettings())
    w = double_eog(turbine, v_hub, t_gust, duration, dt_plant)
    plant = turbine.plant("full")
    lim = ActuatorLimits.for_turbine(turbine)
    lim = dataclasses.replace(lim, rate={**dict(lim.rate), "pitch_cmd": float(np.asarray(b.rate)[1])})
    log = _LOG + ["pitch_rate"]
    out: dict[str, Any] = {}
    for name, c, act in (("pid", pid, lim), ("lqr", ctrl.reference, None), ("nmpc", ctrl, None),
                         ("rapc", rap, lim)):
        out[name] = Scenario(turbine, c, w, duration, dt_plant, plant=plant, actuators=act, log=log).run()
    w_r = turbine.operation.rated_rotor_speed
    out["cost"] = {k: mpc.tracking_cost(out[k], ctrl) for k in ("pid", "lqr", "nmpc", "rapc")}
    out["regulation"] = {k: regulation_error(out[k], w_r) for k in ("pid", "lqr", "nmpc", "rapc")}
    out["wind"] = w
    out["controller"] = ctrl
    return out
