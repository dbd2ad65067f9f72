"""Collective-pitch control over the full range: pole-placement PI gains on the model's linearisation and Bottasso's
wind-scheduled PID (SPEC §4.3).

Pole placement. At each region-3 trim of :func:`~windcontrol.linear.operating.operating_schedule` the rigid rotor
J Ω̇ = Q_A(Ω, β, V) − P/(η Ω) linearises to δΩ̇ = a δΩ + b δβ with a = (∂Q_A/∂Ω + P_mech/Ω²)/J, b = (∂Q_A/∂β)/J
(∂Q_A from the full plant's output Jacobian). The PI δβ = K_p e + K_i ∫e places the poles of s² − (a + b K_p) s −
b K_i at s² + 2ζω_n s + ω_n²: K_p = −(2ζω_n + a)/b [s], K_i = −ω_n²/b [-].

Wind-scheduled PID (Bottasso): β_c = K_p(V_m) e + K_i(V_m) ∫e + K_d(V_m) Ω̇ with e = Ω − Ω_rated on the low-pass
filtered generator speed, gains tabulated on a uniform grid of mean wind V_m (index arithmetic in the loop). V_m is
estimated without an anemometer: the pitch, low-pass filtered with ``mean_wind_tau``, is mapped through the inverse
of the trim pitch schedule β*(V). The generator torque is the baseline's tabulated law Q_E(Ω) (reused from
:mod:`windcontrol.control.baseline`), blended to constant power above fine pitch.

Its design by simulation — the gain optimisation on fatigue (DEL) and weighted errors, the comparison of gain
tables on turbulent winds — is in :mod:`windcontrol.tuning.pid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.control.baseline import BaselineController, BaselineParams, baseline_controller, torque_law
from windcontrol.errors import ConfigError, DesignError
from windcontrol.linear.operating import OperatingSchedule, operating_schedule
from windcontrol.linear.operating import lerp_uniform as _lerp

__all__ = ["PIDGains", "pole_placement_pi", "PIDParams", "PIDState", "WindScheduledPID", "wind_scheduled_pid"]

Array = jax.Array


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
