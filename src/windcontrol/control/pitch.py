"""Collective-pitch control over the full range: pole-placement PI gains on the model's linearisation, Bottasso's
wind-scheduled PID, and its gain optimisation on fatigue (DEL) and weighted errors (SPEC §4.3).

Pole placement. At each region-3 trim of :func:`~windcontrol.linear.operating.operating_schedule` the rigid rotor
J Ω̇ = Q_A(Ω, β, V) − P/(η Ω) linearises to δΩ̇ = a δΩ + b δβ with a = (∂Q_A/∂Ω + P_mech/Ω²)/J, b = (∂Q_A/∂β)/J
(∂Q_A from the full plant's output Jacobian). The PI δβ = K_p e + K_i ∫e places the poles of s² − (a + b K_p) s −
b K_i at s² + 2ζω_n s + ω_n²: K_p = −(2ζω_n + a)/b [s], K_i = −ω_n²/b [-].

Wind-scheduled PID (Bottasso): β_c = K_p(V_m) e + K_i(V_m) ∫e + K_d(V_m) Ω̇ with e = Ω − Ω_rated on the low-pass
filtered generator speed, gains tabulated on a uniform grid of mean wind V_m (index arithmetic in the loop). V_m is
estimated without an anemometer: the pitch, low-pass filtered with ``mean_wind_tau``, is mapped through the inverse
of the trim pitch schedule β*(V). The generator torque is the baseline's tabulated law Q_E(Ω) (reused from
:mod:`windcontrol.control.baseline`), blended to constant power above fine pitch.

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
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize
import scipy.stats

from windcontrol.control.baseline import BaselineController, BaselineParams, baseline_controller, torque_law
from windcontrol.errors import ConfigError, DesignError
from windcontrol.linear.operating import OperatingSchedule, check_winds, operating_schedule
from windcontrol.linear.operating import lerp_uniform as _lerp

__all__ = ["PIDGains", "pole_placement_pi", "PIDParams", "PIDState", "WindScheduledPID", "wind_scheduled_pid",
           "CostWeights", "smooth_del", "rollout", "PIDOptimisation", "optimize_pid", "evaluate_pid",
           "LOAD_SIGNALS", "turbine_limits"]

Array = jax.Array
LOAD_SIGNALS = ("omega_r", "pitch", "power", "tower_x", "thrust")


# ------------------------------------------------------------------------------------------------------
# Gain tables
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PIDGains:
    """Pitch gains tabulated against mean wind.

    Parameters
    ----------
    wind : (n,) strictly increasing mean winds [m/s]
    kp : (n,) proportional gains [rad per rad/s = s];  ki : (n,) integral gains [rad per rad = -]
    kd : (n,) derivative gains [rad per rad/s² = s²] (zeros for a PI)
    pitch : (n,) trim pitch [rad] (informative);  a, b : (n,) rigid-rotor coefficients [1/s], [1/s²]
    """

    wind: np.ndarray
    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    pitch: np.ndarray | None = None
    a: np.ndarray | None = None
    b: np.ndarray | None = None

    def __post_init__(self) -> None:
        w = np.atleast_1d(np.asarray(self.wind, dtype=float))
        if w.ndim != 1 or w.size < 2:
            raise ConfigError(f"gains.wind: expected at least 2 mean winds [m/s], found shape {w.shape}")
        d = np.diff(w)
        if not np.all(d > 0):
            i = int(np.argmax(~(d > 0)))
            raise ConfigError(f"gains.wind: expected a strictly increasing gain table, found {w[i + 1]:g} m/s after "
                              f"{w[i]:g} m/s")
        object.__setattr__(self, "wind", w)
        for name in ("kp", "ki", "kd", "pitch", "a", "b"):
            v = getattr(self, name)
            if v is None:
                continue
            v = np.broadcast_to(np.asarray(v, dtype=float), w.shape).copy()
            if not np.all(np.isfinite(v)):
                i = int(np.argmax(~np.isfinite(v)))
                raise ConfigError(f"gains.{name}: expected finite gains, found {v[i]} at {w[i]:g} m/s")
            object.__setattr__(self, name, v)

    def at(self, wind: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linear interpolation (clamped) of (kp, ki, kd) at mean wind(s) [m/s]."""
        return (np.interp(wind, self.wind, self.kp), np.interp(wind, self.wind, self.ki),
                np.interp(wind, self.wind, self.kd))

    def to_records(self) -> list[dict[str, float]]:
        """JSON-ready rows {wind [m/s], pitch [rad], kp [s], ki [-], kd [s²]}."""
        pitch = self.pitch if self.pitch is not None else np.full_like(self.wind, np.nan)
        return [{"wind": float(w), "pitch": float(p), "kp": float(a), "ki": float(b), "kd": float(c)}
                for w, p, a, b, c in zip(self.wind, pitch, self.kp, self.ki, self.kd, strict=True)]


def pole_placement_pi(schedule: OperatingSchedule, omega_n: float = 0.6, zeta: float = 0.7) -> PIDGains:
    """Gain-scheduled pitch PI by pole placement on the region-3 trims of ``schedule`` (module docstring).

    Parameters
    ----------
    schedule : OperatingSchedule   from :func:`~windcontrol.linear.operating.operating_schedule`
    omega_n : closed-loop natural frequency [rad/s];  zeta : damping ratio [-]

    Raises
    ------
    ConfigError   non-positive ω_n or ζ, or fewer than 2 region-3 points
    DesignError   ∂Q_A/∂β ≥ 0 at a region-3 trim (names the wind speed)
    """
    for name, v in (("omega_n", omega_n), ("zeta", zeta)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{name}: expected a positive finite number, found {v!r}")
    m = schedule.above_rated()
    if m.sum() < 2:
        raise ConfigError(f"schedule: expected at least 2 region-3 winds for the pitch schedule, found {int(m.sum())}")
    w = schedule.omega_r[m]
    J = schedule.inertia
    a = (schedule.dqa_domega[m] + schedule.power_mech / w**2) / J
    b = schedule.dqa_dpitch[m] / J
    if np.any(b >= 0):
        i = int(np.argmax(b >= 0))
        raise DesignError(f"pitch PI: expected ∂Q_A/∂β < 0 above rated, found {b[i] * J:.4g} N m/rad at "
                          f"{schedule.wind[m][i]:g} m/s")
    kp = -(2.0 * zeta * omega_n + a) / b
    ki = -(omega_n**2) / b
    return PIDGains(schedule.wind[m], kp, ki, np.zeros_like(kp), schedule.pitch[m], a, b)


# ------------------------------------------------------------------------------------------------------
# Controller
# ------------------------------------------------------------------------------------------------------
class PIDParams(NamedTuple):
    """Parameters (pytree) of :class:`WindScheduledPID` [SI, low-speed side]."""

    torque: BaselineParams   # torque law, limits, speed set point, speed filter
    wind0: Any               # first wind of the gain grid [m/s]
    dwind: Any               # its step [m/s]
    kp: Any                  # (n,) [s]
    ki: Any                  # (n,) [-]
    kd: Any                  # (n,) [s²]
    pitch0: Any              # first pitch of the wind-estimate grid [rad]
    dpitch: Any              # its step [rad]
    wind_of_pitch: Any       # (m,) mean wind at each grid pitch [m/s]
    alpha_mean: Any          # exp(−dt/τ_m) of the pitch filter [-]
    alpha_d: Any             # exp(−dt/τ_d) of the derivative filter [-]


class PIDState(NamedTuple):
    """Filtered speed [rad/s], its filtered rate [rad/s²], integrator [rad], filtered pitch [rad], last commands
    [rad], [N m], started flag."""

    omega_f: Array
    domega_f: Array
    integ: Array
    pitch_f: Array
    pitch_cmd: Array
    torque_cmd: Array
    started: Array


@dataclass(frozen=True, eq=False)
class WindScheduledPID:
    """Bottasso's wind-scheduled PID pitch loop with the baseline torque law (DiscreteController protocol).

    Build it with :func:`wind_scheduled_pid`. ``params_for(gains)`` gives the parameters of other gain tables for
    the same controller object (batches over gain variants compile once).
    """

    dt: float
    params: PIDParams
    gains: PIDGains
    baseline: BaselineController = field(repr=False)
    n_grid: int = 40
    measurement_names: tuple[str, ...] = ("omega_g", "pitch")
    command_names: tuple[str, ...] = ("torque_gen_cmd", "pitch_cmd")

    @property
    def description(self) -> str:
        return f"wind-scheduled PID pitch + baseline torque law (dt = {self.dt:g} s)"

    def params_for(self, gains: PIDGains) -> PIDParams:
        """Parameters with another gain table (resampled on this controller's uniform wind grid)."""
        grid = float(self.params.wind0) + float(self.params.dwind) * np.arange(self.n_grid)
        kp, ki, kd = gains.at(grid)
        return self.params._replace(kp=jnp.asarray(kp), ki=jnp.asarray(ki), kd=jnp.asarray(kd))

    def grid(self) -> np.ndarray:
        """The uniform mean-wind grid of the gain tables [m/s]."""
        return float(self.params.wind0) + float(self.params.dwind) * np.arange(self.n_grid)

    def init(self, params: PIDParams) -> PIDState:
        z = jnp.zeros((), dtype=jnp.float64)
        p = params.torque
        return PIDState(z + p.omega_rated, z, z + p.pitch_min, z + p.pitch_min, z + p.pitch_min, z, z)

    def step(self, params: PIDParams, state: PIDState, measurement: Array, t: Array) -> tuple[PIDState, Array]:
        p, tq = params, params.torque
        w_meas, beta_meas = measurement[0], measurement[1]
        first = state.started == 0
        w_f = jnp.where(first, w_meas, tq.filter_alpha * state.omega_f + (1.0 - tq.filter_alpha) * w_meas)
        dw = jnp.where(first, 0.0, (w_f - state.omega_f) / self.dt)
        dw_f = p.alpha_d * state.domega_f + (1.0 - p.alpha_d) * dw
        beta_prev = jnp.where(first, beta_meas, state.pitch_cmd)
        integ = jnp.where(first, jnp.clip(beta_meas, tq.pitch_min, tq.pitch_max), state.integ)
        beta_f = jnp.where(first, beta_meas, p.alpha_mean * state.pitch_f + (1.0 - p.alpha_mean) * beta_meas)
        v_m = _lerp(p.wind_of_pitch, p.pitch0, p.dpitch, beta_f)
        kp = _lerp(p.kp, p.wind0, p.dwind, v_m)
        ki = _lerp(p.ki, p.wind0, p.dwind, v_m)
        kd = _lerp(p.kd, p.wind0, p.dwind, v_m)
        e = w_f - tq.omega_rated
        integ = jnp.clip(integ + ki * e * self.dt, tq.pitch_min, tq.pitch_max)
        beta = jnp.clip(kp * e + integ + kd * dw_f, tq.pitch_min, tq.pitch_max)
        dbeta = tq.pitch_rate * self.dt
        beta = beta_prev + jnp.clip(beta - beta_prev, -dbeta, dbeta)
        q = torque_law(tq, w_f, beta_prev)
        dq = tq.torque_rate * self.dt
        q_prev = jnp.where(first, q, state.torque_cmd)
        q = q_prev + jnp.clip(q - q_prev, -dq, dq)
        new = PIDState(w_f, dw_f, integ, beta_f, beta, q, jnp.ones((), dtype=jnp.float64))
        return new, jnp.stack([q, beta])

    def initial_plant_state(self, plant: Any, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """Steady initial state and inputs of ``plant`` at ``wind`` [m/s] (the baseline torque law's trim, without
        the baseline's peak shaving, which this pitch loop does not have)."""
        return self.baseline.initial_plant_state(plant, wind, peak_shaving=False)


def wind_scheduled_pid(turbine: Any, gains: PIDGains | None = None, *, dt: float = 0.01,
                       schedule: OperatingSchedule | None = None, omega_n: float = 0.6, zeta: float = 0.7,
                       mean_wind_tau: float = 10.0, derivative_tau: float = 0.25, n_grid: int = 40) -> WindScheduledPID:
    """Build the wind-scheduled PID (default gains: the pole-placement PI of ``omega_n``, ``zeta``).

    Parameters
    ----------
    turbine : Turbine
    gains : PIDGains, optional   gain table vs mean wind (strictly increasing winds)
    dt : controller sample time [s]
    schedule : OperatingSchedule, optional   (default: :func:`operating_schedule` of the turbine)
    omega_n [rad/s], zeta [-] : pole-placement settings for the default gains
    mean_wind_tau : time constant of the pitch filter behind the mean-wind estimate [s]
    derivative_tau : time constant of the speed-derivative filter [s]
    n_grid : points of the uniform wind grid of the tables [-]

    Raises
    ------
    ConfigError   invalid times, or a gain table that is not strictly increasing in wind
    DesignError   from the operating schedule or the pole placement
    """
    for name, v in (("dt", dt), ("mean_wind_tau", mean_wind_tau), ("derivative_tau", derivative_tau)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{name}: expected a positive time [s], found {v!r}")
    if not (isinstance(n_grid, int) and n_grid >= 2):
        raise ConfigError(f"n_grid: expected an integer >= 2, found {n_grid!r}")
    sched = schedule if schedule is not None else operating_schedule(turbine)
    pi = pole_placement_pi(sched, omega_n, zeta)
    g = gains if gains is not None else pi
    base = baseline_controller(turbine, dt=dt)
    m = sched.above_rated()
    pitch3 = np.concatenate([[turbine.params.pitch_fine], sched.pitch[m]])
    wind3 = np.concatenate([[sched.wind_rated], sched.wind[m]])
    pgrid = np.linspace(pitch3[0], pitch3[-1], 60)
    wop = np.interp(pgrid, pitch3, wind3)
    wgrid = np.linspace(g.wind[0], g.wind[-1], n_grid)
    kp, ki, kd = g.at(wgrid)
    params = PIDParams(base.params, wgrid[0], wgrid[1] - wgrid[0], kp, ki, kd, pgrid[0], pgrid[1] - pgrid[0], wop,
                       math.exp(-dt / mean_wind_tau), math.exp(-dt / derivative_tau))
    params = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=jnp.float64), params)
    return WindScheduledPID(float(dt), params, g, base, n_grid)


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
    from windcontrol.sim.core import rollout as core_rollout  # the simulator is a layer above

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
    from windcontrol.models import wind as W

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
    pop_n = de_popsize * 3
    results, stages = [], []

    for j, vm in enumerate(v):
        ws = W.kaimal_batch(float(vm), duration + discard, dt, seeds, hub_height=turbine.hub_height,
                            turbulence_class=turbulence_class).values
        ws = np.concatenate([ws, ws[:, -1:]], axis=1)[:, : n_total + 1]
        x0, u0 = (jnp.asarray(a) for a in ctrl.initial_plant_state(plant, float(ws[0, 0])))
        S = len(seeds)
        w_rep = jnp.asarray(np.tile(ws, (pop_n, 1)))

        def eval_pop(thetas, w_rep=w_rep, x0=x0, u0=u0, S=S):
            th = np.asarray(thetas, dtype=float).reshape(-1, 3)
            k = th.shape[0]
            n_chunks = -(-k // pop_n)
            pad = np.concatenate([th, np.repeat(th[-1:], n_chunks * pop_n - k, axis=0)])
            out = [np.asarray(batched(jnp.asarray(np.repeat(pad[c * pop_n:(c + 1) * pop_n], S, axis=0)), x0, u0,
                                      w_rep)).reshape(pop_n, S, 5) for c in range(n_chunks)]
            return np.concatenate(out)[:k]

        theta0 = np.array([1.0, 1.0, 0.0])
        raw0 = eval_pop(theta0[None])[0]          # (S, 5)
        scale = jnp.asarray(np.mean(raw0, axis=0))

        def cost_np(thetas, scale=scale):
            raw = eval_pop(thetas)                 # (k, S, 5)
            return np.mean(np.sum(raw / np.asarray(scale) * np.asarray(wvec), axis=-1), axis=-1)

        def cost_j(theta, scale=scale, x0=x0, u0=u0, ws=jnp.asarray(ws)):
            raw = jax.vmap(terms, in_axes=(None, None, None, 0))(theta, x0, u0, ws)
            return jnp.mean(jnp.sum(raw / scale * wvec, axis=-1))

        vg = jax.jit(jax.value_and_grad(cost_j))
        st: dict[str, Any] = {"wind": float(vm)}
        if progress is not None:
            progress(j, len(v), "global")
        t0 = time.perf_counter()
        n_eval = [0]

        def de_fun(x, n_eval=n_eval, cost_np=cost_np):
            n_eval[0] += x.shape[1]
            return cost_np(x.T)

        de = scipy.optimize.differential_evolution(de_fun, _BOUNDS, popsize=de_popsize, maxiter=de_maxiter,
                                                   seed=de_seed, vectorized=True, polish=False, updating="deferred",
                                                   x0=theta0)
        st["global"] = {"theta": de.x.tolist(), "cost": float(de.fun), "seconds": time.perf_counter() - t0,
                        "evaluations": n_eval[0]}
        if progress is not None:
            progress(j, len(v), "gradient")
        t0 = time.perf_counter()
        vg(jnp.asarray(theta0))[0].block_until_ready()   # compile outside the timed refinement
        st["gradient_compile_seconds"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        n_g = [0]

        def fg(x, n_g=n_g, vg=vg):
            n_g[0] += 1
            val, g = vg(jnp.asarray(x))
            return float(val), np.asarray(g, dtype=float)

        lb = scipy.optimize.minimize(fg, de.x, jac=True, method="L-BFGS-B", bounds=_BOUNDS,
                                     options={"maxiter": local_maxiter})
        st["gradient"] = {"theta": lb.x.tolist(), "cost": float(lb.fun), "seconds": time.perf_counter() - t0,
                          "evaluations": n_g[0]}
        best_x, best_f = (lb.x, float(lb.fun)) if lb.fun < de.fun else (de.x, float(de.fun))
        if compare_local:
            if progress is not None:
                progress(j, len(v), "derivative-free")
            t0 = time.perf_counter()
            n_nm = [0]

            def fn(x, n_nm=n_nm, cost_np=cost_np):
                n_nm[0] += 1
                return float(cost_np(np.clip(x, [b[0] for b in _BOUNDS], [b[1] for b in _BOUNDS])[None])[0])

            nm = scipy.optimize.minimize(fn, de.x, method="Nelder-Mead", bounds=_BOUNDS,
                                         options={"maxfev": 4 * local_maxiter, "xatol": 1e-3, "fatol": 1e-4})
            st["derivative_free"] = {"theta": nm.x.tolist(), "cost": float(nm.fun),
                                     "seconds": time.perf_counter() - t0, "evaluations": n_nm[0]}
            if nm.fun < best_f:
                best_x, best_f = nm.x, float(nm.fun)
        st["reference_cost"] = float(np.sum(np.asarray(wvec)))
        stages.append(st)
        results.append((np.asarray(best_x, dtype=float), best_f))
    factors = np.stack([r[0] for r in results])
    cost = np.array([r[1] for r in results])
    fi = [np.interp(ref.wind, v, factors[:, i]) for i in range(3)]
    gains = replace(ref, kp=fi[0] * ref.kp, ki=fi[1] * ref.ki, kd=fi[2] * ref.kp * 1.0)
    return PIDOptimisation(gains, ref, v, factors, np.full(v.size, float(np.sum(np.asarray(wvec)))), cost, stages,
                           seeds, float(duration), weights)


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
    from windcontrol.analysis.fatigue import damage_equivalent_load
    from windcontrol.models import wind as W
    from windcontrol.sim import ActuatorLimits, simulate_batch  # evaluation only (the simulator is a layer above)

    check_winds(turbine, [wind], "wind")
    seeds = [int(s) for s in seeds]
    labels = list(gain_tables)
    ctrl = wind_scheduled_pid(turbine, gain_tables[labels[0]], dt=dt)
    plist = [ctrl.params_for(gain_tables[k]) for k in labels]
    ws = W.kaimal_batch(float(wind), duration + discard, dt, seeds, hub_height=turbine.hub_height,
                        turbulence_class=turbulence_class).values
    res = simulate_batch(turbine.plant("full"), ctrl, list(ws), duration=duration + discard, dt_plant=dt, seeds=seeds,
                         controller_params=plist, common_random_numbers=True,
                         actuators=ActuatorLimits.for_turbine(turbine), log=list(LOAD_SIGNALS),
                         decimation=round(ctrl.dt / dt))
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
