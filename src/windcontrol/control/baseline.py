"""Baseline variable-speed, variable-pitch controller (SPEC §4.1; the structure of Jonkman's NREL 5-MW baseline,
gains by ROSCO-style pole placement).

Generator torque (low-speed side), from the low-pass filtered generator speed ω:

* region 1 (ω < ω_min): no torque;
* region 1½ (ω_min ≤ ω < ω_1½ = r₁½ ω_min): a straight line from 0 up to K ω_1½²;
* region 2: K ω² with K = ½ρπR⁵ cp_max/λ_opt³ of the turbine;
* region 2½: the line of an induction machine with ``slip`` through the rated point at ω_99 = 0.99 ω_rated,
  starting where it meets K ω², capped by the constant-power curve;
* region 3: constant power Q = P_rated/(η ω).

The 2–3 transition is smooth: the torque blends from the below-rated curve to the constant-power curve as the
previous pitch command rises from the minimum pitch over ``pitch_switch``.

Blade pitch: a PI on the filtered generator-speed error ω − ω_rated, gains scheduled on the pitch angle. At each
above-rated wind w the rigid rotor (J_t + J_g) ω̇ = Q_A(ω, β, w) − Q_E(ω) with constant-power Q_E is linearised at
ω_rated and the trim pitch β*(w) (``jax.jacfwd`` on the aerodynamic torque gives ∂Q_A/∂ω and ∂Q_A/∂β):
δω̇ = a δω + b δβ; the PI δβ = K_p e + K_i ∫e places the poles at s² + 2ζω_n s + ω_n² (K_p = −(2ζω_n + a)/b,
K_i = −ω_n²/b). The gains are tabulated on a uniform pitch grid (index arithmetic in the loop). The integrator
is clamped to the pitch limits (anti-windup), starts at the measured pitch (bumpless start), and the commands
obey the torque and pitch rate limits and the minimum pitch.

Measurements: ``omega_g`` [rad/s] (low-speed side), ``pitch`` [rad]. Commands: ``torque_gen_cmd`` [N m]
(low-speed side), ``pitch_cmd`` [rad] — the inputs of ``Turbine.plant("full")``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError, DesignError
from windcontrol.linear.operating import bisect
from windcontrol.models import aero

__all__ = ["BaselineSettings", "BaselineParams", "BaselineState", "BaselineController", "baseline_controller"]

Array = jax.Array


@dataclass(frozen=True)
class BaselineSettings:
    """Tuning settings of the baseline controller (SI units).

    Parameters
    ----------
    omega_n : float
        Natural frequency of the closed speed loop in region 3 [rad/s].
    zeta : float
        Its damping ratio [-].
    filter_corner : float
        Corner frequency of the first-order low-pass on the generator speed [rad/s].
    region15_ratio : float
        End of region 1½ as a multiple of the minimum rotor speed [-].
    slip : float
        Slip of the region-2½ induction-machine line [-] (0.1 = 10 %).
    pitch_switch : float
        Pitch above minimum over which the torque blends to constant power [rad].
    torque_max_factor : float
        Torque limit as a multiple of the rated torque [-].
    n_schedule : int
        Points of the uniform pitch grid of the gain schedule [-].
    wind_max : float or None
        Highest wind of the schedule [m/s] (default: the turbine's cut-out).
    """

    omega_n: float = 0.6
    zeta: float = 0.7
    filter_corner: float = 2 * math.pi * 0.25
    region15_ratio: float = 1.3
    slip: float = 0.1
    pitch_switch: float = math.radians(1.0)
    torque_max_factor: float = 1.1
    n_schedule: int = 40
    wind_max: float | None = None

    def __post_init__(self) -> None:
        for name in ("omega_n", "zeta", "filter_corner", "slip", "pitch_switch", "torque_max_factor"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"baseline.{name}: expected a positive finite number, found {v!r}")
        if not self.region15_ratio >= 1.0:
            raise ConfigError(f"baseline.region15_ratio: expected >= 1, found {self.region15_ratio!r}")
        if not (isinstance(self.n_schedule, int) and self.n_schedule >= 2):
            raise ConfigError(f"baseline.n_schedule: expected an integer >= 2, found {self.n_schedule!r}")


class BaselineParams(NamedTuple):
    """Controller parameters (a pytree of scalars and the schedule tables; SI, low-speed side)."""

    k_opt: Any          # region-2 gain [N m s²/rad²]
    omega_min: Any      # region 1 / 1½ boundary [rad/s]
    omega_15: Any       # region 1½ / 2 boundary [rad/s]
    omega_25: Any       # region 2 / 2½ boundary [rad/s]
    omega_sync: Any     # zero-torque speed of the region-2½ line [rad/s]
    slope_25: Any       # slope of the region-2½ line [N m s/rad]
    omega_rated: Any    # speed set point [rad/s]
    power_mech: Any     # rated mechanical power P_rated/η [W]
    torque_max: Any     # [N m]
    torque_rate: Any    # [N m/s]
    pitch_min: Any      # [rad]
    pitch_max: Any      # [rad]
    pitch_rate: Any     # [rad/s]
    pitch_switch: Any   # [rad]
    filter_alpha: Any   # exp(−ω_c dt) [-]
    sched_pitch0: Any   # first pitch of the schedule grid [rad]
    sched_dpitch: Any   # its step [rad]
    kp: Any             # (n,) proportional gains [rad per rad/s]
    ki: Any             # (n,) integral gains [rad per rad]


class BaselineState(NamedTuple):
    """Controller state: filtered speed [rad/s], integrator [rad], last commands [rad], [N m], started flag."""

    omega_f: Array
    integ: Array
    pitch_cmd: Array
    torque_cmd: Array
    started: Array


@dataclass(frozen=True, eq=False)
class BaselineController:
    """The baseline controller (DiscreteController protocol). Build it with :func:`baseline_controller`.

    Attributes
    ----------
    dt : float  sample time [s];  params : BaselineParams;  settings : BaselineSettings
    schedule : dict  the design points (wind [m/s], trim pitch [rad], a [1/s], b [rad/s² per rad], kp, ki)
    turbine_name : str;  wind_rated_model : float  the rated wind of the model [m/s]
    """

    dt: float
    params: BaselineParams
    settings: BaselineSettings
    schedule: dict[str, np.ndarray]
    turbine_name: str
    wind_rated_model: float
    cp_model: Any = field(repr=False, default=None)
    radius: float = 0.0
    rho: float = 0.0
    K_s: float = 0.0
    tower_stiffness: float = 0.0
    measurement_names: tuple[str, ...] = ("omega_g", "pitch")
    command_names: tuple[str, ...] = ("torque_gen_cmd", "pitch_cmd")

    @property
    def description(self) -> str:
        s = self.settings
        return (f"baseline K·ω² / constant power / gain-scheduled pitch PI (ωn = {s.omega_n:g} rad/s, "
                f"ζ = {s.zeta:g}, dt = {self.dt:g} s) for {self.turbine_name}")

    # -- protocol ----------------------------------------------------------------------------------------
    def init(self, params: BaselineParams) -> BaselineState:
        z = jnp.zeros((), dtype=jnp.float64)
        return BaselineState(z + params.omega_rated, z + params.pitch_min, z + params.pitch_min, z, z)

    def step(self, params: BaselineParams, state: BaselineState, measurement: Array,
             t: Array) -> tuple[BaselineState, Array]:
        p = params
        w_meas, beta_meas = measurement[0], measurement[1]
        first = state.started == 0
        w_f = jnp.where(first, w_meas, p.filter_alpha * state.omega_f + (1.0 - p.filter_alpha) * w_meas)
        beta_prev = jnp.where(first, beta_meas, state.pitch_cmd)
        integ = jnp.where(first, jnp.clip(beta_meas, p.pitch_min, p.pitch_max), state.integ)
        # pitch PI, gains scheduled on the previous pitch command
        kp, ki = _schedule(p, beta_prev)
        e = w_f - p.omega_rated
        integ = jnp.clip(integ + ki * e * self.dt, p.pitch_min, p.pitch_max)
        beta = jnp.clip(kp * e + integ, p.pitch_min, p.pitch_max)
        dbeta = p.pitch_rate * self.dt
        beta = beta_prev + jnp.clip(beta - beta_prev, -dbeta, dbeta)
        # torque: below-rated curve blended into constant power above the minimum pitch
        q = torque_law(p, w_f, beta_prev)
        dq = p.torque_rate * self.dt
        q_prev = jnp.where(first, q, state.torque_cmd)
        q = q_prev + jnp.clip(q - q_prev, -dq, dq)
        new = BaselineState(w_f, integ, beta, q, jnp.ones((), dtype=jnp.float64))
        return new, jnp.stack([q, beta])

    # -- helpers -----------------------------------------------------------------------------------------
    def operating_point(self, wind: float) -> tuple[float, float, float]:
        """Steady (rotor speed [rad/s], pitch [rad], generator torque [N m]) of this controller at ``wind`` [m/s]
        on the rigid rotor (no tower motion)."""
        w, b, q = _operating_point(self.cp_model, self.params, jnp.float64(wind), jnp.float64(self.wind_rated_model),
                                   self.radius, self.rho)
        return float(w), float(b), float(q)

    def initial_plant_state(self, plant: Any, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """Initial state and inputs of ``plant`` in this controller's steady operating point at ``wind`` [m/s]."""
        w, beta, q = self.operating_point(wind)
        qa = float(aero.torque_aero(self.cp_model, w, wind, beta, self.radius, self.rho))
        th = 0.0
        if self.cp_model.has_ct:
            lam = w * self.radius / max(wind, 0.1)
            th = 0.5 * self.rho * math.pi * self.radius**2 * float(self.cp_model.ct(lam, beta)) * wind**2
        values = {"omega_r": w, "omega_g": w, "theta_s": qa / self.K_s if self.K_s else 0.0, "pitch": beta,
                  "pitch_rate": 0.0, "torque_gen": q, "tower_x": th / self.tower_stiffness if self.tower_stiffness
                  else 0.0, "tower_v": 0.0, "torque_gen_cmd": q, "pitch_cmd": beta}
        x0 = np.array([values.get(n, 0.0) for n in plant.state_names], float)
        u0 = np.array([values.get(n, 0.0) for n in plant.input_names], float)
        return x0, u0


def _schedule(p: BaselineParams, beta: Array) -> tuple[Array, Array]:
    """Linear interpolation of the gains on the uniform pitch grid (clamped at its ends)."""
    n = p.kp.shape[0]
    s = jnp.clip((beta - p.sched_pitch0) / p.sched_dpitch, 0.0, n - 1.0)
    i = jnp.minimum(jnp.floor(s).astype(jnp.int32), n - 2)
    w = s - i
    kp = jax.lax.dynamic_slice(p.kp, (i,), (2,))
    ki = jax.lax.dynamic_slice(p.ki, (i,), (2,))
    return kp[0] + w * (kp[1] - kp[0]), ki[0] + w * (ki[1] - ki[0])


def torque_law(p: BaselineParams, omega: Array, beta_prev: Array) -> Array:
    """Generator torque command [N m] at filtered generator speed ``omega`` [rad/s] (low-speed side), blended to
    constant power as the previous pitch command ``beta_prev`` [rad] rises above the minimum pitch."""
    w = jnp.maximum(omega, 1e-6)
    q_cp = p.power_mech / w
    q15 = p.k_opt * p.omega_15**2 * (w - p.omega_min) / jnp.maximum(p.omega_15 - p.omega_min, 1e-9)
    q2 = p.k_opt * w * w
    q25 = jnp.minimum(p.slope_25 * (w - p.omega_sync), q_cp)
    below = jnp.where(w < p.omega_min, 0.0, jnp.where(w < p.omega_15, q15, jnp.where(w < p.omega_25, q2, q25)))
    s = jnp.clip((beta_prev - p.pitch_min) / p.pitch_switch, 0.0, 1.0)
    q = (1.0 - s) * below + s * q_cp
    return jnp.clip(q, 0.0, p.torque_max)


def _bisect(f, lo: Array, hi: Array) -> Array:
    return bisect(f, lo, hi, n=60)


@jax.jit
def _operating_point(cp_model: Any, p: BaselineParams, wind: Array, wind_rated: Array, radius: Array,
                     rho: Array) -> tuple[Array, Array, Array]:
    w_r, q_r = p.omega_rated, p.power_mech / p.omega_rated
    beta3 = _bisect(lambda b: aero.torque_aero(cp_model, w_r, wind, b, radius, rho) - q_r, p.pitch_min, p.pitch_max)

    def g(w):
        return aero.torque_aero(cp_model, w, wind, p.pitch_min, radius, rho) - torque_law(p, w, p.pitch_min)

    w2 = jnp.where(g(w_r) >= 0, w_r, _bisect(g, 1e-3 * w_r, w_r))
    above = wind > wind_rated
    w = jnp.where(above, w_r, w2)
    beta = jnp.where(above, beta3, p.pitch_min)
    q = jnp.where(above, q_r, torque_law(p, w2, p.pitch_min))
    return w, beta, q


@jax.jit
def _design_points(cp_model: Any, w_r: Array, q_r: Array, p_mech: Array, J: Array, pitch_min: Array,
                   beta_hi: Array, v_lo: Array, v_hi: Array, radius: Array, rho: Array):
    """Rated wind of the model, then at 60 winds from it to ``v_hi``: trim pitch, a, b (rigid rotor)."""
    def qa(w, b, v):
        return aero.torque_aero(cp_model, w, v, b, radius, rho)

    v_r = _bisect(lambda v: q_r - qa(w_r, pitch_min, v), v_lo, v_hi)
    winds = v_r + (v_hi - v_r) * jnp.linspace(0.0, 1.0, 60)
    qa_v = jax.vmap(qa, in_axes=(None, 0, 0))
    betas = _bisect(lambda b: qa_v(w_r, b, winds) - q_r, jnp.full(60, pitch_min), jnp.full(60, beta_hi))
    d = jax.vmap(jax.jacfwd(lambda z, v: qa(z[0], z[1], v)))(jnp.stack([jnp.full(60, w_r), betas], axis=1), winds)
    a = (d[:, 0] + p_mech / w_r**2) / J
    return v_r, winds, betas, a, d[:, 1] / J, d[:, 1]


def baseline_controller(turbine: Any, dt: float = 0.01, settings: BaselineSettings | None = None) -> BaselineController:
    """Design the baseline controller for a turbine (see the module docstring).

    Parameters
    ----------
    turbine : Turbine
        From :func:`~windcontrol.models.turbine.load_turbine`; needs a pitch-dependent cp model.
    dt : float
        Controller sample time [s].
    settings : BaselineSettings, optional
        Tuning (default ω_n = 0.6 rad/s, ζ = 0.7).

    Returns
    -------
    BaselineController

    Raises
    ------
    ConfigError
        Invalid dt or settings.
    DesignError
        The turbine cannot reach rated torque below cut-out, or the pitch sensitivity is not negative.
    """
    s = settings or BaselineSettings()
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt: expected a positive sample time [s], found {dt!r}")
    tp, op = turbine.params, turbine.operation
    cp_model, R, rho = tp.cp_model, tp.radius, tp.rho
    eta = tp.gen_efficiency
    w_r = op.rated_rotor_speed
    p_mech = op.rated_power / eta
    q_r = p_mech / w_r
    J = tp.J_t + tp.J_g
    k = turbine.k_opt
    # region boundaries
    w_min = op.min_rotor_speed
    w_15 = s.region15_ratio * w_min
    w_99 = 0.99 * w_r
    w_sync = w_99 / (1.0 + s.slip)
    slope = (p_mech / w_99) / (w_99 - w_sync)
    disc = slope**2 - 4.0 * k * slope * w_sync
    w_25 = (slope - math.sqrt(disc)) / (2.0 * k) if disc > 0 else w_99
    w_25 = min(max(w_25, w_15), w_99)
    # rated wind of the model and the trim pitch over the above-rated winds
    v_hi = float(s.wind_max if s.wind_max is not None else op.wind_cut_out)
    beta_hi = min(tp.pitch_max, math.radians(45.0))
    out = _design_points(cp_model, w_r, q_r, p_mech, J, tp.pitch_min, beta_hi, float(op.wind_cut_in), v_hi, R, rho)
    v_r, winds, betas, a, b, dqdb = (np.asarray(v) for v in out)
    v_r = float(v_r)
    if not v_r < v_hi - 0.1:
        raise DesignError(f"{turbine.name}: expected rated torque {q_r:.4g} N m at rated speed below "
                          f"{v_hi:g} m/s, found it only at {v_r:.3g} m/s")
    if np.any(b >= 0):
        i = int(np.argmax(b >= 0))
        raise DesignError(f"{turbine.name}: expected ∂QA/∂β < 0 above rated, found {dqdb[i]:.4g} N m/rad at "
                          f"{winds[i]:.3g} m/s")
    kp = -(2.0 * s.zeta * s.omega_n + a) / b
    ki = -(s.omega_n**2) / b
    # resample on a uniform pitch grid (trim pitch increases with wind)
    order = np.argsort(betas)
    grid = np.linspace(betas[order][0], betas[order][-1], s.n_schedule)
    kp_g = np.interp(grid, betas[order], kp[order])
    ki_g = np.interp(grid, betas[order], ki[order])
    params = BaselineParams(
        k_opt=k, omega_min=w_min, omega_15=w_15, omega_25=w_25, omega_sync=w_sync, slope_25=slope,
        omega_rated=w_r, power_mech=p_mech, torque_max=s.torque_max_factor * turbine.rated_torque,
        torque_rate=op.torque_rate_max if op.torque_rate_max is not None else math.inf,
        pitch_min=tp.pitch_min, pitch_max=tp.pitch_max, pitch_rate=tp.pitch_rate_max, pitch_switch=s.pitch_switch,
        filter_alpha=math.exp(-s.filter_corner * dt), sched_pitch0=float(grid[0]),
        sched_dpitch=float(max(grid[1] - grid[0], 1e-9)), kp=jnp.asarray(kp_g), ki=jnp.asarray(ki_g))
    params = BaselineParams(*[jnp.asarray(v, dtype=jnp.float64) for v in params])
    sched = {"wind": winds, "pitch": betas, "a": a, "b": b, "kp": kp, "ki": ki}
    k_tw = tp.tower_stiffness if turbine.spec.tower is not None else 0.0
    return BaselineController(float(dt), params, s, sched, turbine.name, v_r, cp_model, R, rho, tp.K_s, k_tw)
