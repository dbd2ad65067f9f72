"""Design of the wind-scheduled pitch PID by simulation: its gain optimisation on fatigue (DEL) and weighted
errors (SPEC §4.3), and the comparison of gain tables on common turbulent winds.

The controller itself (:class:`~windcontrol.control.pitch.WindScheduledPID`, the pole-placement PI gains) is in
:mod:`windcontrol.control.pitch`; this module designs it by running it.

Optimisation (:func:`optimize_pid`). For each mean wind the gains are K = (f_p K_p,pp, f_i K_i,pp, f_d K_p,pp·1 s)
with factors θ = (f_p, f_i, f_d) on the pole-placement gains, minimising over turbulent runs

    J(θ) = w_T DEL_tower/DEL_tower,PI + w_B DEL_blade/DEL_blade,PI + w_Ω ⟨ΔΩ²⟩/⟨ΔΩ²⟩_PI + w_β ⟨β̇²⟩/⟨β̇²⟩_PI
           + w_P ⟨ΔP²⟩/⟨ΔP²⟩_PI

(so J = Σw for the pole-placement PI). Tower-base moment k_tower x H (m = 4), blade-root flap proxy
T/B · 2R/3 (m = 10). Rainflow counting is not differentiable, so the optimiser uses a smooth narrow-band
(Rice/Rayleigh) DEL: DEL_m ≈ 2√2 σ_x Γ(1 + m/2)^(1/m) (ν₀ T/N_eq)^(1/m), ν₀ = σ_ẋ/(2π σ_x) (:func:`smooth_del`);
reports use the rainflow DEL (:func:`evaluate_pid`). Stages: differential evolution (scipy, the population as one
batch), then local refinement from its best point by L-BFGS-B on exact gradients ``jax.value_and_grad`` through the
batched closed-loop runs, compared with Nelder–Mead (derivative-free) on time and result.

The gradients go through the simulator's pure core :func:`windcontrol.sim.rollout` (:func:`rollout` here only
selects the load signals at the controller instants), the same loop that :func:`windcontrol.sim.simulate` runs; a
test checks the two against each other.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize
import scipy.stats

from windcontrol.analysis.fatigue import damage_equivalent_load
from windcontrol.control.pitch import PIDGains, PIDParams, WindScheduledPID, wind_scheduled_pid
from windcontrol.errors import ConfigError
from windcontrol.linear.operating import check_winds, operating_schedule
from windcontrol.models import wind as W
from windcontrol.sim.core import rollout as core_rollout
from windcontrol.tuning.scenario import Scenario

__all__ = ["CostWeights", "smooth_del", "rollout", "PIDOptimisation", "optimize_pid", "evaluate_pid",
           "LOAD_SIGNALS", "turbine_limits"]

Array = jax.Array
LOAD_SIGNALS = ("omega_r", "pitch", "power", "tower_x", "thrust")

# ------------------------------------------------------------------------------------------------------
# Differentiable rollout and cost
# ------------------------------------------------------------------------------------------------------
def turbine_limits(turbine: Any, torque_max_factor: float = 1.2) -> tuple[Array, Array, Array]:
    """(lower, upper, rate) of (torque_gen_cmd [N m], pitch_cmd [rad]) — the values of
    ``windcontrol.sim.ActuatorLimits.for_turbine``."""
    p, op = turbine.params, turbine.operation
    rate_q = op.torque_rate_max if op.torque_rate_max is not None else math.inf
    return (jnp.asarray([0.0, p.pitch_min]), jnp.asarray([torque_max_factor * turbine.rated_torque, p.pitch_max]),
            jnp.asarray([rate_q, p.pitch_rate_max]))


def rollout(plant: Any, controller: Any, params: Any, x0: Array, u0: Array, wind: Array, dt_plant: float,
            limits: tuple[Array, Array, Array], signals: tuple[str, ...] = LOAD_SIGNALS) -> Array:
    """Differentiable closed loop: the simulator's core :func:`windcontrol.sim.rollout` (ZOH commands through
    saturation and rate limits, RK4 with linear wind inside a step), outputs sampled at the controller instants,
    each controller step recomputed in the backward pass (memory for long runs).

    Parameters
    ----------
    plant : Plant;  controller : DiscreteController (traceable);  params : its parameter pytree
    x0, u0 : initial state and inputs [SI];  wind : (n_steps + 1,) wind on the plant grid [m/s]
    dt_plant : RK4 step [s];  limits : (lower, upper, rate) arrays per command [unit], [unit/s]
    signals : plant output names to return

    Returns
    -------
    (n_ctrl, len(signals)) array of the outputs at the start of each controller interval [SI].
    """
    M = round(controller.dt / dt_plant)
    n_ctrl = (wind.shape[0] - 1) // M
    lo, hi, rate = limits
    out = core_rollout(plant, controller, wind, duration=n_ctrl * M * dt_plant, dt_plant=dt_plant, x0=x0, u0=u0,
                       controller_params=params, actuators=_Limits(controller.command_names, lo, hi, rate),
                       log=signals, decimation=M, checkpoint=True)
    return jnp.stack([out[n] for n in signals], axis=1)


class _Limits:
    """(lower, upper, rate) arrays presented as the mappings of ``windcontrol.sim.ActuatorLimits``."""

    def __init__(self, names: tuple[str, ...], lo: Array, hi: Array, rate: Array) -> None:
        self.lower = {n: lo[i] for i, n in enumerate(names)}
        self.upper = {n: hi[i] for i, n in enumerate(names)}
        self.rate = {n: rate[i] for i, n in enumerate(names)}


def smooth_del(signal: Array, m: float, dt: float, f_eq: float = 1.0) -> Array:
    """Smooth (differentiable) narrow-band estimate of the damage-equivalent load range [signal unit].

    Rayleigh-distributed amplitudes of a Gaussian narrow-band process with σ_x (std) and ν₀ = σ_ẋ/(2πσ_x)
    (Rice's zero-upcrossing rate): DEL_m = 2√2 σ_x Γ(1 + m/2)^(1/m) (ν₀/f_eq)^(1/m).

    Parameters
    ----------
    signal : (n,) load history sampled at ``dt`` [s];  m : Wöhler slope [-];  f_eq : equivalent-cycle rate [Hz]
    """
    x = signal - jnp.mean(signal)
    sx = jnp.sqrt(jnp.mean(x * x) + 1e-30)
    xd = jnp.diff(signal) / dt
    sxd = jnp.sqrt(jnp.mean(xd * xd) + 1e-30)
    nu0 = sxd / (2.0 * math.pi * sx)
    return 2.0 * math.sqrt(2.0) * sx * math.gamma(1.0 + m / 2.0) ** (1.0 / m) * (nu0 / f_eq) ** (1.0 / m)


class CostWeights(NamedTuple):
    """Weights of the normalised cost terms [-] (each term is 1 for the pole-placement PI)."""

    tower: float = 1.0
    blade: float = 1.0
    speed: float = 1.0
    pitch_rate: float = 0.2
    power: float = 0.5


@dataclass(frozen=True)
class _LoadGeometry:
    tower_stiffness: float
    hub_height: float
    blade_arm: float
    omega_rated: float
    rated_power: float


def _geometry(turbine: Any) -> _LoadGeometry:
    tp = turbine.params
    return _LoadGeometry(tp.tower_stiffness, turbine.hub_height, 2.0 * tp.radius / (3.0 * turbine.spec.rotor.n_blades),
                         turbine.operation.rated_rotor_speed, turbine.operation.rated_power)


def _raw_terms(ys: Array, geo: _LoadGeometry, dt: float) -> Array:
    """Unnormalised cost terms from rollout outputs (LOAD_SIGNALS order): smooth DEL tower (m 4), blade (m 10),
    ⟨ΔΩ²⟩, ⟨β̇²⟩, ⟨ΔP²⟩."""
    omega, pitch, power, tx, thrust = (ys[:, i] for i in range(5))
    m_tower = geo.tower_stiffness * geo.hub_height * tx
    m_blade = geo.blade_arm * thrust
    return jnp.stack([smooth_del(m_tower, 4.0, dt), smooth_del(m_blade, 10.0, dt),
                      jnp.mean((omega - geo.omega_rated) ** 2), jnp.mean((jnp.diff(pitch) / dt) ** 2),
                      jnp.mean((power - geo.rated_power) ** 2)])


# ------------------------------------------------------------------------------------------------------
# Optimisation
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PIDOptimisation:
    """Result of :func:`optimize_pid`.

    Attributes
    ----------
    gains : PIDGains   the optimised table (factors interpolated between the optimised winds)
    reference : PIDGains   the pole-placement PI
    winds : (k,) optimised mean winds [m/s];  factors : (k, 3) best (f_p, f_i, f_d)
    cost_reference : (k,) smooth cost of the PI [-] (= Σw);  cost : (k,) smooth cost of the best factors [-]
    stages : list of dicts per wind: method → {"theta", "cost", "seconds", "evaluations"}
    seeds : list of int;  duration [s];  weights : CostWeights
    """

    gains: PIDGains
    reference: PIDGains
    winds: np.ndarray
    factors: np.ndarray
    cost_reference: np.ndarray
    cost: np.ndarray
    stages: list[dict[str, Any]]
    seeds: list[int]
    duration: float
    weights: CostWeights


_BOUNDS = ((0.3, 3.0), (0.2, 3.0), (0.0, 1.5))


def _theta_params(ctrl: WindScheduledPID, ref: PIDGains, theta: Array) -> PIDParams:
    grid = ctrl.grid()
    kp0, ki0, _ = ref.at(grid)
    return ctrl.params._replace(kp=theta[0] * kp0, ki=theta[1] * ki0, kd=theta[2] * kp0 * 1.0)


def optimize_pid(turbine: Any, winds: Any, *, seeds: Any = (1, 2), duration: float = 600.0, dt: float = 0.01,
                 discard: float = 30.0, weights: CostWeights = CostWeights(), omega_n: float = 0.6, zeta: float = 0.7,
                 de_popsize: int = 5, de_maxiter: int = 6, local_maxiter: int = 15, compare_local: bool = True,
                 turbulence_class: str = "B", de_seed: int = 0,
                 progress: Any = None) -> PIDOptimisation:
    """Optimise the wind-scheduled PID gains per mean wind (module docstring): differential evolution on batched
    runs, then L-BFGS-B with exact gradients (and Nelder–Mead for comparison, ``compare_local``).

    Parameters
    ----------
    turbine : Turbine;  winds : region-3 mean winds to optimise [m/s] (within cut-in/cut-out, increasing)
    seeds : turbulence seeds (Kaimal, class ``turbulence_class``) shared by every candidate [-]
    duration : evaluated time per run [s];  dt : plant and controller step [s]
    discard : initial transient simulated before the evaluated window [s]
    weights : CostWeights;  omega_n [rad/s], zeta [-] : the reference pole-placement PI
    de_popsize, de_maxiter : differential-evolution sizes [-];  local_maxiter : iterations of each local method [-]
    de_seed : seed of the differential evolution [-]
    progress : callable ``(wind_index, n_winds, stage)`` or None

    Raises
    ------
    ConfigError   winds outside cut-in/cut-out or not above the model's rated wind, invalid sizes
    """
    v, seeds, sched = _pid_inputs(turbine, winds, seeds, duration, dt)
    ctrl = wind_scheduled_pid(turbine, dt=dt, schedule=sched, omega_n=omega_n, zeta=zeta)
    ref = ctrl.gains
    plant = turbine.plant("full")
    limits = turbine_limits(turbine)
    geo = _geometry(turbine)
    n_total = round((duration + discard) / dt)
    n_skip = round(discard / ctrl.dt)

    def terms(theta, x0, u0, w):
        ys = rollout(plant, ctrl, _theta_params(ctrl, ref, theta), x0, u0, w, dt, limits)
        return _raw_terms(ys[n_skip:], geo, ctrl.dt)

    wvec = jnp.asarray(np.asarray(weights, dtype=float))
    batched = jax.jit(jax.vmap(terms, in_axes=(0, None, None, 0)))
    sizes = _SearchSizes(de_popsize, de_maxiter, de_seed, local_maxiter, compare_local)
    results, stages = [], []
    for j, vm in enumerate(v):
        ws = W.kaimal_batch(float(vm), duration + discard, dt, seeds, hub_height=turbine.hub_height,
                            turbulence_class=turbulence_class).values
        ws = np.concatenate([ws, ws[:, -1:]], axis=1)[:, : n_total + 1]
        x0, u0 = (jnp.asarray(a) for a in ctrl.initial_plant_state(plant, float(ws[0, 0])))
        theta0 = np.array([1.0, 1.0, 0.0])
        cost_np, vg = _wind_costs(terms, batched, wvec, ws, x0, u0, theta0, de_popsize * 3)
        st: dict[str, Any] = {"wind": float(vm)}
        stage = (lambda name, j=j: progress(j, len(v), name)) if progress is not None else (lambda name: None)
        results.append(_search(cost_np, vg, theta0, sizes, st, stage))
        st["reference_cost"] = float(np.sum(np.asarray(wvec)))
        stages.append(st)
    factors = np.stack([r[0] for r in results])
    cost = np.array([r[1] for r in results])
    fi = [np.interp(ref.wind, v, factors[:, i]) for i in range(3)]
    gains = replace(ref, kp=fi[0] * ref.kp, ki=fi[1] * ref.ki, kd=fi[2] * ref.kp * 1.0)
    return PIDOptimisation(gains, ref, v, factors, np.full(v.size, float(np.sum(np.asarray(wvec)))), cost, stages,
                           seeds, float(duration), weights)


def _pid_inputs(turbine: Any, winds: Any, seeds: Any, duration: float,
                dt: float) -> tuple[np.ndarray, list[int], Any]:
    """(winds [m/s], seeds, operating schedule) of :func:`optimize_pid`, validated (ConfigError naming the field)."""
    v = check_winds(turbine, winds)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ConfigError("seeds: expected at least one seed, found none")
    for name, val in (("duration", duration), ("dt", dt)):
        if not (math.isfinite(val) and val > 0):
            raise ConfigError(f"{name}: expected a positive time [s], found {val!r}")
    sched = operating_schedule(turbine)
    if np.any(v <= sched.wind_rated):
        raise ConfigError(f"winds: expected region-3 mean winds above the model's rated {sched.wind_rated:.3g} m/s, "
                          f"found {v[v <= sched.wind_rated][0]:g} m/s")
    return v, seeds, sched


def _wind_costs(terms: Any, batched: Any, wvec: Array, ws: np.ndarray, x0: Array, u0: Array, theta0: np.ndarray,
                pop_n: int) -> tuple[Any, Any]:
    """The cost at one mean wind, each term normalised by the pole-placement PI's (``theta0``) and averaged over the
    seeds (rows of ``ws``): (population (k, 3) -> (k,) costs in chunks of ``pop_n`` candidates [numpy], jitted
    value and gradient of one θ's cost)."""
    S = ws.shape[0]
    w_rep = jnp.asarray(np.tile(ws, (pop_n, 1)))

    def eval_pop(thetas):
        th = np.asarray(thetas, dtype=float).reshape(-1, 3)
        k = th.shape[0]
        n_chunks = -(-k // pop_n)
        pad = np.concatenate([th, np.repeat(th[-1:], n_chunks * pop_n - k, axis=0)])
        out = [np.asarray(batched(jnp.asarray(np.repeat(pad[c * pop_n:(c + 1) * pop_n], S, axis=0)), x0, u0,
                                  w_rep)).reshape(pop_n, S, 5) for c in range(n_chunks)]
        return np.concatenate(out)[:k]

    raw0 = eval_pop(theta0[None])[0]          # (S, 5)
    scale = jnp.asarray(np.mean(raw0, axis=0))

    def cost_np(thetas):
        raw = eval_pop(thetas)                 # (k, S, 5)
        return np.mean(np.sum(raw / np.asarray(scale) * np.asarray(wvec), axis=-1), axis=-1)

    def cost_j(theta, ws=jnp.asarray(ws)):
        raw = jax.vmap(terms, in_axes=(None, None, None, 0))(theta, x0, u0, ws)
        return jnp.mean(jnp.sum(raw / scale * wvec, axis=-1))

    return cost_np, jax.jit(jax.value_and_grad(cost_j))


@dataclass(frozen=True)
class _SearchSizes:
    """Sizes of :func:`optimize_pid`'s stages (its arguments of the same names)."""

    de_popsize: int
    de_maxiter: int
    de_seed: int
    local_maxiter: int
    compare_local: bool


def _search(cost_np: Any, vg: Any, theta0: np.ndarray, sizes: _SearchSizes, st: dict[str, Any],
            stage: Any) -> tuple[np.ndarray, float]:
    """Differential evolution, then L-BFGS-B on exact gradients from its best point (and Nelder–Mead from it when
    ``compare_local``); each stage's record goes into ``st``. Returns the best (θ, cost)."""
    stage("global")
    t0 = time.perf_counter()
    n_eval = [0]

    def de_fun(x):
        n_eval[0] += x.shape[1]
        return cost_np(x.T)

    de = scipy.optimize.differential_evolution(de_fun, _BOUNDS, popsize=sizes.de_popsize, maxiter=sizes.de_maxiter,
                                               seed=sizes.de_seed, vectorized=True, polish=False, updating="deferred",
                                               x0=theta0)
    st["global"] = {"theta": de.x.tolist(), "cost": float(de.fun), "seconds": time.perf_counter() - t0,
                    "evaluations": n_eval[0]}
    stage("gradient")
    lb = _gradient_stage(vg, de.x, theta0, sizes.local_maxiter, st)
    best_x, best_f = (lb.x, float(lb.fun)) if lb.fun < de.fun else (de.x, float(de.fun))
    if sizes.compare_local:
        stage("derivative-free")
        nm = _derivative_free_stage(cost_np, de.x, sizes.local_maxiter, st)
        if nm.fun < best_f:
            best_x, best_f = nm.x, float(nm.fun)
    return np.asarray(best_x, dtype=float), best_f


def _gradient_stage(vg: Any, x_start: np.ndarray, theta0: np.ndarray, maxiter: int, st: dict[str, Any]) -> Any:
    """L-BFGS-B from ``x_start`` on the exact gradient ``vg`` (compiled first, outside the timed refinement)."""
    t0 = time.perf_counter()
    vg(jnp.asarray(theta0))[0].block_until_ready()   # compile outside the timed refinement
    st["gradient_compile_seconds"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    n_g = [0]

    def fg(x):
        n_g[0] += 1
        val, g = vg(jnp.asarray(x))
        return float(val), np.asarray(g, dtype=float)

    lb = scipy.optimize.minimize(fg, x_start, jac=True, method="L-BFGS-B", bounds=_BOUNDS,
                                 options={"maxiter": maxiter})
    st["gradient"] = {"theta": lb.x.tolist(), "cost": float(lb.fun), "seconds": time.perf_counter() - t0,
                      "evaluations": n_g[0]}
    return lb


def _derivative_free_stage(cost_np: Any, x_start: np.ndarray, maxiter: int, st: dict[str, Any]) -> Any:
    """Nelder–Mead from ``x_start`` (inside the bounds), for comparison with the gradient stage."""
    t0 = time.perf_counter()
    n_nm = [0]

    def fn(x):
        n_nm[0] += 1
        return float(cost_np(np.clip(x, [b[0] for b in _BOUNDS], [b[1] for b in _BOUNDS])[None])[0])

    nm = scipy.optimize.minimize(fn, x_start, method="Nelder-Mead", bounds=_BOUNDS,
                                 options={"maxfev": 4 * maxiter, "xatol": 1e-3, "fatol": 1e-4})
    st["derivative_free"] = {"theta": nm.x.tolist(), "cost": float(nm.fun), "seconds": time.perf_counter() - t0,
                             "evaluations": n_nm[0]}
    return nm


def evaluate_pid(turbine: Any, gain_tables: dict[str, PIDGains], wind: float, *, seeds: Any, duration: float = 600.0,
                 dt: float = 0.01, discard: float = 30.0, weights: CostWeights = CostWeights(),
                 turbulence_class: str = "B") -> dict[str, Any]:
    """Compare gain tables on the same turbulent winds and noise (one ``simulate_batch`` with common random
    numbers), with the *rainflow* DELs in the cost, normalised by the first table's means.

    Parameters
    ----------
    turbine : Turbine;  gain_tables : label → PIDGains (the first is the reference);  wind : mean wind [m/s]
    seeds, duration [s], dt [s], discard [s], weights, turbulence_class : as in :func:`optimize_pid`

    Returns
    -------
    dict with ``labels``, ``cost`` (label → per-seed cost list [-]), ``terms`` (label → per-seed raw terms:
    DEL_tower [N m], DEL_blade [N m], ⟨ΔΩ²⟩ [(rad/s)²], ⟨β̇²⟩ [(rad/s)²], ⟨ΔP²⟩ [W²]), and per label ≠ reference
    ``difference`` {mean, std, n, ci95} of the paired per-seed cost difference (label − reference) [-].
    """
    check_winds(turbine, [wind], "wind")
    seeds = [int(s) for s in seeds]
    labels = list(gain_tables)
    ctrl = wind_scheduled_pid(turbine, gain_tables[labels[0]], dt=dt)
    plist = [ctrl.params_for(gain_tables[k]) for k in labels]
    ws = W.kaimal_batch(float(wind), duration + discard, dt, seeds, hub_height=turbine.hub_height,
                        turbulence_class=turbulence_class).values
    res = Scenario(turbine, ctrl, list(ws), duration + discard, dt, seeds=tuple(seeds), controller_params=plist,
                   common_random_numbers=True, log=tuple(LOAD_SIGNALS), decimation=round(ctrl.dt / dt)).run()
    geo = _geometry(turbine)
    keep = res.time >= discard - 1e-9
    S = len(seeds)
    raw = np.zeros((len(labels), S, 5))
    for b in range(len(labels) * S):
        p, s = divmod(b, S)
        y = {n: res[n][b][keep] for n in LOAD_SIGNALS}
        raw[p, s] = [damage_equivalent_load(geo.tower_stiffness * geo.hub_height * y["tower_x"], 4.0,
                                            duration=duration),
                     damage_equivalent_load(geo.blade_arm * y["thrust"], 10.0, duration=duration),
                     np.mean((y["omega_r"] - geo.omega_rated) ** 2), np.mean((np.diff(y["pitch"]) / ctrl.dt) ** 2),
                     np.mean((y["power"] - geo.rated_power) ** 2)]
    scale = raw[0].mean(axis=0)
    w = np.asarray(weights, dtype=float)
    cost = np.sum(raw / scale * w, axis=-1)
    out: dict[str, Any] = {"labels": labels, "wind": float(wind), "seeds": seeds,
                           "cost": {k: cost[i].tolist() for i, k in enumerate(labels)},
                           "terms": {k: raw[i].tolist() for i, k in enumerate(labels)}, "difference": {}}
    for i, k in enumerate(labels[1:], start=1):
        d = cost[i] - cost[0]
        sd = float(np.std(d, ddof=1)) if S > 1 else float("nan")
        tq = float(scipy.stats.t.ppf(0.975, S - 1)) if S > 1 else float("nan")
        out["difference"][k] = {"mean": float(d.mean()), "std": sd, "n": S, "ci95": tq * sd / math.sqrt(S)}
    return out
