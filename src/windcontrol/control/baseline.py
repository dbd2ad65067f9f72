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

Near-rated robustness (ROSCO practice; Abbas, Zalkind, Pao & Wright 2022, "A reference open-source controller
for fixed and floating offshore wind turbines", Wind Energ. Sci. 7, 53–73, and the ROSCO toolbox):

* **Gain cap.** At fine pitch the rotor sits at its cp optimum, so ∂Q_A/∂β → 0 and the pole-placement gains
  (∝ 1/b) explode (K_p ≈ 14 s on the NREL 5-MW against ≈ 1.7 s at 6°). When a gust then moves the pitch to where
  |b| is large, the loop is grossly over-gained; with the gains scheduled on pitch this drove a 0 ↔ 25° pitch
  limit cycle at 25 m/s (rotor speed peaks of 140–150 % of rated). Below ``gain_pitch_floor`` the design
  therefore uses a, b of the design point at that pitch (the sensitivity is floored, K_p, K_i are capped).
  ROSCO gets the same effect by designing on the peak-shaved operating points and dropping the rated point;
  Jonkman's 5-MW baseline by extrapolating ∂P/∂θ linearly to θ = 0 (θ_K = 6.3°).
* **Peak shaving with a wind-speed estimate.** An immersion-and-invariance rotor-effective wind estimator
  (ROSCO ``WE_Mode = 1``; Ortega, Mancilla-David & Jaramillo 2013): v̂ = v_I + γ ω,
  v̇_I = (γ/J)(Q_E − Q_A(ω, β, v̂)), so dv̂/dt = (γ/J)(Q_A(v) − Q_A(v̂)) → v̂ → v (∂Q_A/∂v > 0); γ is chosen from
  ``wse_bandwidth`` and the largest ∂Q_A/∂v of the design points. v̂ is low-passed (``wind_filter_corner``) and
  mapped through a minimum-pitch table β_ps(v) (ROSCO ``PS_Mode``): the smallest pitch at which the steady thrust at
  this controller's operating point is ≤ ``ps_percent`` × the largest unshaved steady thrust. The effective
  minimum pitch max(β_min, β_ps(v̂_f)) clamps the integrator and the command, and the torque blend measures the
  pitch from it. Besides shaving the thrust peak near rated, it keeps the pitch from falling to fine pitch in a
  lull at high mean wind, the other half of the over-speed mechanism above (at 25 m/s the table's minimum pitch
  is ≈ 17° (trim 23°) for any limit near 1, because the unshaved thrust there at fine pitch is several times the peak).
  The default limit 0.95 keeps that protection at a smaller near-rated power cost than ROSCO's load-oriented 0.8.
* **Non-linear gain** (as in the DTU Wind Energy basic controller, Hansen & Henriksen 2013, DTU Wind Energy
  E-0028): the PI gains are multiplied by 1 + (e/((r_nl − 1) ω_rated))², doubled at the relative speed
  r_nl = ``nl_gain_speed``, so large over-speeds get a stronger pitch response without changing the small-signal
  design.

No set-point smoother (ROSCO ``SS_Mode``) is used: here the torque law already reaches the constant-power curve at
0.99 ω_rated, below the pitch set point, so the loops are separated; a smoother that raised the pitch reference by
up to 10 % of the power deficit was tried and changed the pitch travel by < 4 % (NREL 5-MW, 11 m/s turbulence).

Measurements: ``omega_g`` [rad/s] (low-speed side), ``pitch`` [rad]. Commands: ``torque_gen_cmd`` [N m]
(low-speed side), ``pitch_cmd`` [rad] — the inputs of ``Turbine.plant("full")``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError, DesignError
from windcontrol.linear.operating import bisect, lerp_uniform
from windcontrol.models import aero

__all__ = ["BaselineSettings", "BaselineParams", "BaselineState", "BaselineController", "baseline_controller"]

Array = jax.Array
_log = logging.getLogger(__name__)
_N_PS = 64   # points of the peak-shaving table [-]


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
    gain_pitch_floor : float
        Pitch below which the pitch-loop design uses the linearisation at this pitch (gain cap) [rad]; 0: no cap.
    ps_percent : float
        Peak-shaving thrust limit as a fraction of the largest unshaved steady thrust [-]; >= 1: no peak shaving.
    wse_bandwidth : float
        Largest convergence rate of the wind-speed estimator over the design points [rad/s].
    wind_filter_corner : float
        Corner of the low-pass on the wind estimate used by peak shaving [rad/s].
    nl_gain_speed : float
        Relative rotor speed ω/ω_rated at which the non-linear gain doubles the pitch PI gains [-] (inf: off).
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
    gain_pitch_floor: float = math.radians(4.0)
    ps_percent: float = 0.95
    wse_bandwidth: float = 1.0
    wind_filter_corner: float = 0.21
    nl_gain_speed: float = 1.2

    def __post_init__(self) -> None:
        for name in ("omega_n", "zeta", "filter_corner", "slip", "pitch_switch", "torque_max_factor", "ps_percent",
                     "wse_bandwidth", "wind_filter_corner"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"baseline.{name}: expected a positive finite number, found {v!r}")
        if not (isinstance(self.nl_gain_speed, int | float) and self.nl_gain_speed > 1.0):
            raise ConfigError(f"baseline.nl_gain_speed: expected a relative speed > 1 (inf: off), found "
                              f"{self.nl_gain_speed!r}")
        v = self.gain_pitch_floor
        if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
            raise ConfigError(f"baseline.gain_pitch_floor: expected a non-negative finite pitch [rad], found {v!r}")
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
    ps_wind0: Any = 0.0         # first wind of the peak-shaving table [m/s]
    ps_dwind: Any = 1.0         # its step [m/s]
    ps_pitch: Any = None        # (m,) minimum pitch vs estimated wind [rad] (None: no peak shaving)
    wse_gamma: Any = 0.0        # I&I estimator gain γ [m/s per rad/s]
    inertia: Any = 1.0          # rotor + generator inertia J, low-speed side [kg m²]
    radius: Any = 1.0           # rotor radius [m]
    rho: Any = 1.225            # air density [kg/m³]
    tsr_opt: Any = 7.0          # optimal tip-speed ratio (start of the wind estimate) [-]
    wind_alpha: Any = 0.0       # exp(−ω_c dt) of the wind-estimate low-pass [-]
    nl_gain: Any = 0.0          # 1/((r_nl − 1) ω_rated) of the non-linear gain [s/rad]


class BaselineState(NamedTuple):
    """Controller state: filtered speed [rad/s], integrator [rad], last commands [rad], [N m], started flag, wind
    estimator integrator v_I [m/s], filtered wind estimate [m/s]."""

    omega_f: Array
    integ: Array
    pitch_cmd: Array
    torque_cmd: Array
    started: Array
    wind_i: Array
    wind_f: Array


@dataclass(frozen=True, eq=False)
class BaselineController:
    """The baseline controller (DiscreteController protocol). Build it with :func:`baseline_controller`.

    Attributes
    ----------
    dt : float  sample time [s];  params : BaselineParams;  settings : BaselineSettings
    schedule : dict  the design points (wind [m/s], trim pitch [rad], a [1/s], b [rad/s² per rad] of the rigid
        rotor, a_design, b_design (after the gain cap), kp, ki, dqa_dwind [N m s/m]) and the peak-shaving table
        (ps_wind [m/s], ps_pitch [rad], ps_thrust [N] unshaved steady thrust, ps_thrust_limit [N])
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
        return BaselineState(z + params.omega_rated, z + params.pitch_min, z + params.pitch_min, z, z, z, z)

    def step(self, params: BaselineParams, state: BaselineState, measurement: Array,
             t: Array) -> tuple[BaselineState, Array]:
        p = params
        w_meas, beta_meas = measurement[0], measurement[1]
        first = state.started == 0
        w_f = jnp.where(first, w_meas, p.filter_alpha * state.omega_f + (1.0 - p.filter_alpha) * w_meas)
        beta_prev = jnp.where(first, beta_meas, state.pitch_cmd)
        # wind-speed estimate (I&I) and the peak-shaving minimum pitch
        v_i, v_f, pitch_floor = self._wind_estimate(p, state, first, w_f, beta_meas)
        integ = jnp.where(first, jnp.clip(beta_meas, pitch_floor, p.pitch_max), state.integ)
        # pitch PI, gains scheduled on the previous pitch command
        kp, ki = _schedule(p, beta_prev)
        e = w_f - p.omega_rated
        k_nl = 1.0 + (e * p.nl_gain) ** 2    # non-linear gain: doubled at the nl_gain_speed over-/under-speed
        kp, ki = k_nl * kp, k_nl * ki
        integ = jnp.clip(integ + ki * e * self.dt, pitch_floor, p.pitch_max)
        beta = jnp.clip(kp * e + integ, pitch_floor, p.pitch_max)
        dbeta = p.pitch_rate * self.dt
        beta = beta_prev + jnp.clip(beta - beta_prev, -dbeta, dbeta)
        # torque: below-rated curve blended into constant power above the (peak-shaving) minimum pitch
        q = torque_law(p, w_f, beta_prev, pitch_floor)
        dq = p.torque_rate * self.dt
        q_prev = jnp.where(first, q, state.torque_cmd)
        q = q_prev + jnp.clip(q - q_prev, -dq, dq)
        new = BaselineState(w_f, integ, beta, q, jnp.ones((), dtype=jnp.float64), v_i, v_f)
        return new, jnp.stack([q, beta])

    def _wind_estimate(self, p: BaselineParams, state: BaselineState, first: Array, w_f: Array,
                       beta: Array) -> tuple[Array, Array, Array]:
        """I&I wind estimator step: (v_I [m/s], filtered v̂ [m/s], effective minimum pitch [rad])."""
        if p.ps_pitch is None:
            z = jnp.zeros_like(w_f)
            return z, z, p.pitch_min + z
        # start from the wind of the optimal tip-speed ratio: exact in region 2, low above (then the minimum pitch
        # starts low, never high, and v̂ converges within seconds)
        v_i = jnp.where(first, w_f * (p.radius / p.tsr_opt - p.wse_gamma), state.wind_i)
        v_hat = jnp.maximum(v_i + p.wse_gamma * w_f, 0.5)
        q_a = aero.torque_aero(self.cp_model, w_f, v_hat, beta, p.radius, p.rho)
        q_e = jnp.where(first, q_a, state.torque_cmd)   # assume torque balance at the first step
        v_i = v_i + self.dt * p.wse_gamma / p.inertia * (q_e - q_a)
        v_f = jnp.where(first, v_hat, p.wind_alpha * state.wind_f + (1.0 - p.wind_alpha) * v_hat)
        return v_i, v_f, _pitch_floor(p, v_f)

    # -- helpers -----------------------------------------------------------------------------------------
    def operating_point(self, wind: float, peak_shaving: bool = True) -> tuple[float, float, float]:
        """Steady (rotor speed [rad/s], pitch [rad], generator torque [N m]) of this controller at ``wind`` [m/s]
        on the rigid rotor (no tower motion); ``peak_shaving=False``: of the same torque law without the
        peak-shaving minimum pitch (e.g. for a pitch loop that does not shave)."""
        p = self.params if peak_shaving else self.params._replace(ps_pitch=None)
        w, b, q = _operating_point(self.cp_model, p, jnp.float64(wind), jnp.float64(self.wind_rated_model),
                                   self.radius, self.rho)
        return float(w), float(b), float(q)

    def initial_plant_state(self, plant: Any, wind: float, peak_shaving: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Initial state and inputs of ``plant`` in this controller's steady operating point at ``wind`` [m/s]
        (``peak_shaving``: as in :meth:`operating_point`)."""
        w, beta, q = self.operating_point(wind, peak_shaving)
        qa, th = (float(v) for v in _steady_loads(self.cp_model, w, wind, beta, self.radius, self.rho))
        values = {"omega_r": w, "omega_g": w, "theta_s": qa / self.K_s if self.K_s else 0.0, "pitch": beta,
                  "pitch_rate": 0.0, "torque_gen": q, "tower_x": th / self.tower_stiffness if self.tower_stiffness
                  else 0.0, "tower_v": 0.0, "torque_gen_cmd": q, "pitch_cmd": beta}
        x0 = np.array([values.get(n, 0.0) for n in plant.state_names], float)
        u0 = np.array([values.get(n, 0.0) for n in plant.input_names], float)
        return x0, u0


@jax.jit
def _steady_loads(cp_model: Any, w: Array, wind: Array, beta: Array, radius: Array, rho: Array) -> tuple[Array, Array]:
    """Aerodynamic torque [N m] and thrust [N] (0 without a thrust table) at a steady point, as one jitted call
    (op-by-op dispatch of the same few operations cost ~0.3 s of a CLI start-up)."""
    qa = aero.torque_aero(cp_model, w, wind, beta, radius, rho)
    if not cp_model.has_ct:
        return qa, jnp.zeros_like(qa)
    lam = w * radius / jnp.maximum(wind, 0.1)
    return qa, 0.5 * rho * math.pi * radius**2 * cp_model.ct(lam, beta) * wind**2


def _schedule(p: BaselineParams, beta: Array) -> tuple[Array, Array]:
    """Linear interpolation of the gains on the uniform pitch grid (clamped at its ends)."""
    n = p.kp.shape[0]
    s = jnp.clip((beta - p.sched_pitch0) / p.sched_dpitch, 0.0, n - 1.0)
    i = jnp.minimum(jnp.floor(s).astype(jnp.int32), n - 2)
    w = s - i
    kp = jax.lax.dynamic_slice(p.kp, (i,), (2,))
    ki = jax.lax.dynamic_slice(p.ki, (i,), (2,))
    return kp[0] + w * (kp[1] - kp[0]), ki[0] + w * (ki[1] - ki[0])


def torque_law(p: BaselineParams, omega: Array, beta_prev: Array, pitch_floor: Array | None = None) -> Array:
    """Generator torque command [N m] at filtered generator speed ``omega`` [rad/s] (low-speed side), blended to
    constant power as the previous pitch command ``beta_prev`` [rad] rises above the minimum pitch
    ``pitch_floor`` [rad] (default ``p.pitch_min``; the baseline passes its peak-shaving minimum)."""
    w = jnp.maximum(omega, 1e-6)
    q_cp = p.power_mech / w
    q15 = p.k_opt * p.omega_15**2 * (w - p.omega_min) / jnp.maximum(p.omega_15 - p.omega_min, 1e-9)
    q2 = p.k_opt * w * w
    q25 = jnp.minimum(p.slope_25 * (w - p.omega_sync), q_cp)
    below = jnp.where(w < p.omega_min, 0.0, jnp.where(w < p.omega_15, q15, jnp.where(w < p.omega_25, q2, q25)))
    floor = p.pitch_min if pitch_floor is None else pitch_floor
    s = jnp.clip((beta_prev - floor) / p.pitch_switch, 0.0, 1.0)
    q = (1.0 - s) * below + s * q_cp
    return jnp.clip(q, 0.0, p.torque_max)


def _bisect(f, lo: Array, hi: Array) -> Array:
    return bisect(f, lo, hi, n=60)


def _pitch_floor(p: BaselineParams, wind: Array) -> Array:
    """Minimum pitch [rad] at (estimated) wind [m/s]: the peak-shaving table, at least ``p.pitch_min``."""
    if p.ps_pitch is None:
        return p.pitch_min + 0.0 * wind
    return jnp.maximum(p.pitch_min, lerp_uniform(p.ps_pitch, p.ps_wind0, p.ps_dwind, wind))


@jax.jit
def _operating_point(cp_model: Any, p: BaselineParams, wind: Array, wind_rated: Array, radius: Array,
                     rho: Array) -> tuple[Array, Array, Array]:
    """Steady (speed, pitch, torque) on the rigid rotor; in steady state the wind estimate is exact, so the
    peak-shaving minimum pitch is that of the true wind."""
    w_r, q_r = p.omega_rated, p.power_mech / p.omega_rated
    floor = _pitch_floor(p, wind)
    beta3 = _bisect(lambda b: aero.torque_aero(cp_model, w_r, wind, b, radius, rho) - q_r, p.pitch_min, p.pitch_max)

    def g(w):
        return aero.torque_aero(cp_model, w, wind, floor, radius, rho) - torque_law(p, w, floor, floor)

    w2 = jnp.where(g(w_r) >= 0, w_r, _bisect(g, 1e-3 * w_r, w_r))
    above = (wind > wind_rated) & (beta3 > floor)
    w = jnp.where(above, w_r, w2)
    beta = jnp.where(above, beta3, floor)
    q = jnp.where(above, q_r, torque_law(p, w2, floor, floor))
    return w, beta, q


@jax.jit
def _design_points(cp_model: Any, w_r: Array, q_r: Array, p_mech: Array, J: Array, pitch_min: Array,
                   beta_hi: Array, v_lo: Array, v_hi: Array, radius: Array, rho: Array):
    """Rated wind of the model, then at 60 winds from it to ``v_hi``: trim pitch, a, b (rigid rotor), ∂Q_A/∂β and
    ∂Q_A/∂v."""
    def qa(w, b, v):
        return aero.torque_aero(cp_model, w, v, b, radius, rho)

    v_r = _bisect(lambda v: q_r - qa(w_r, pitch_min, v), v_lo, v_hi)
    winds = v_r + (v_hi - v_r) * jnp.linspace(0.0, 1.0, 60)
    qa_v = jax.vmap(qa, in_axes=(None, 0, 0))
    betas = _bisect(lambda b: qa_v(w_r, b, winds) - q_r, jnp.full(60, pitch_min), jnp.full(60, beta_hi))
    z = jnp.stack([jnp.full(60, w_r), betas, winds], axis=1)
    d = jax.vmap(jax.jacfwd(lambda z: qa(z[0], z[1], z[2])))(z)
    a = (d[:, 0] + p_mech / w_r**2) / J
    return v_r, winds, betas, a, d[:, 1] / J, d[:, 1], d[:, 2]


@jax.jit
def _peak_shaving(cp_model: Any, p: BaselineParams, winds: Array, wind_rated: Array, radius: Array, rho: Array,
                  beta_hi: Array, ps_percent: Array) -> tuple[Array, Array, Array]:
    """Peak-shaving table: steady thrust of the unshaved controller at ``winds`` [N], the thrust limit [N] and the
    smallest pitch [rad] at each wind (at the unshaved operating speed) with thrust ≤ the limit."""
    w, beta, _ = jax.vmap(lambda v: _operating_point(cp_model, p, v, wind_rated, radius, rho))(winds)
    thrust = jax.vmap(lambda ww, b, v: aero.thrust(cp_model, ww, v, b, radius, rho))

    t0 = thrust(w, beta, winds)
    limit = ps_percent * jnp.max(t0)
    t_min = thrust(w, jnp.full_like(winds, p.pitch_min), winds)
    b_ps = _bisect(lambda b: thrust(w, b, winds) - limit, jnp.full_like(winds, p.pitch_min),
                   jnp.full_like(winds, beta_hi))
    return t0, limit, jnp.where(t_min <= limit, p.pitch_min, b_ps)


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
    w_min = op.min_rotor_speed
    w_15, w_25, w_sync, slope = _torque_regions(s, k, w_min, w_r, p_mech)
    # rated wind of the model and the trim pitch over the above-rated winds
    v_hi = float(s.wind_max if s.wind_max is not None else op.wind_cut_out)
    beta_hi = min(tp.pitch_max, math.radians(45.0))
    out = _design_points(cp_model, w_r, q_r, p_mech, J, tp.pitch_min, beta_hi, float(op.wind_cut_in), v_hi, R, rho)
    v_r, winds, betas, a, b, dqdb, dqdv = (np.asarray(v) for v in out)
    v_r = float(v_r)
    if not v_r < v_hi - 0.1:
        raise DesignError(f"{turbine.name}: expected rated torque {q_r:.4g} N m at rated speed below "
                          f"{v_hi:g} m/s, found it only at {v_r:.3g} m/s")
    if np.any(b >= 0):
        i = int(np.argmax(b >= 0))
        raise DesignError(f"{turbine.name}: expected ∂QA/∂β < 0 above rated, found {dqdb[i]:.4g} N m/rad at "
                          f"{winds[i]:.3g} m/s")
    a_d, b_d, kp, ki, grid, kp_g, ki_g = _pitch_gains(s, betas, a, b)
    # I&I wind-estimator gain: the fastest design point converges at wse_bandwidth
    gamma = J * s.wse_bandwidth / float(np.max(dqdv))
    params = BaselineParams(
        k_opt=k, omega_min=w_min, omega_15=w_15, omega_25=w_25, omega_sync=w_sync, slope_25=slope,
        omega_rated=w_r, power_mech=p_mech, torque_max=s.torque_max_factor * turbine.rated_torque,
        torque_rate=op.torque_rate_max if op.torque_rate_max is not None else math.inf,
        pitch_min=tp.pitch_min, pitch_max=tp.pitch_max, pitch_rate=tp.pitch_rate_max, pitch_switch=s.pitch_switch,
        filter_alpha=math.exp(-s.filter_corner * dt), sched_pitch0=float(grid[0]),
        sched_dpitch=float(max(grid[1] - grid[0], 1e-9)), kp=kp_g, ki=ki_g,
        wse_gamma=gamma, inertia=J, radius=R, rho=rho, tsr_opt=turbine.tsr_opt,
        wind_alpha=math.exp(-s.wind_filter_corner * dt),
        nl_gain=1.0 / ((s.nl_gain_speed - 1.0) * w_r))
    params = BaselineParams(*[None if v is None else jnp.asarray(v, dtype=jnp.float64) for v in params])
    ps_winds, t_ss, t_lim, ps = _peak_shaving_table(turbine, s, params, v_r, v_hi, beta_hi)
    params = params._replace(ps_wind0=jnp.float64(ps_winds[0]), ps_dwind=jnp.float64(ps_winds[1] - ps_winds[0]),
                             ps_pitch=jnp.asarray(ps, dtype=jnp.float64))
    sched = {"wind": winds, "pitch": betas, "a": a, "b": b, "a_design": a_d, "b_design": b_d, "kp": kp, "ki": ki,
             "dqa_dwind": dqdv, "ps_wind": ps_winds, "ps_pitch": ps, "ps_thrust": t_ss,
             "ps_thrust_limit": np.asarray(t_lim)}
    k_tw = tp.tower_stiffness if turbine.spec.tower is not None else 0.0
    return BaselineController(float(dt), params, s, sched, turbine.name, v_r, cp_model, R, rho, tp.K_s, k_tw)


def _torque_regions(s: BaselineSettings, k: float, w_min: float, w_r: float,
                    p_mech: float) -> tuple[float, float, float, float]:
    """Region boundaries of the torque law [rad/s]: (Ω_1½, Ω_2½, synchronous speed of the 2½ line, its slope
    [N m s/rad]); Ω_2½ is where K Ω² meets the 2½ line through 99 % of rated speed."""
    w_15 = s.region15_ratio * w_min
    w_99 = 0.99 * w_r
    w_sync = w_99 / (1.0 + s.slip)
    slope = (p_mech / w_99) / (w_99 - w_sync)
    disc = slope**2 - 4.0 * k * slope * w_sync
    w_25 = (slope - math.sqrt(disc)) / (2.0 * k) if disc > 0 else w_99
    w_25 = min(max(w_25, w_15), w_99)
    return w_15, w_25, w_sync, slope


def _pitch_gains(s: BaselineSettings, betas: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
    """Pole-placement pitch PI at the design points and on a uniform pitch grid: (a, b as designed, kp [s], ki [-],
    pitch grid [rad], kp and ki on it)."""
    # gain cap: below gain_pitch_floor the design uses the linearisation at that pitch (module docstring)
    a_d, b_d = a.copy(), b.copy()
    floor = min(s.gain_pitch_floor, float(np.max(betas)))
    low = betas < floor
    a_d[low] = np.interp(floor, betas, a)
    b_d[low] = np.interp(floor, betas, b)
    kp = -(2.0 * s.zeta * s.omega_n + a_d) / b_d
    ki = -(s.omega_n**2) / b_d
    # resample on a uniform pitch grid (trim pitch increases with wind)
    order = np.argsort(betas)
    grid = np.linspace(betas[order][0], betas[order][-1], s.n_schedule)
    kp_g = np.interp(grid, betas[order], kp[order])
    ki_g = np.interp(grid, betas[order], ki[order])
    return a_d, b_d, kp, ki, grid, kp_g, ki_g


def _peak_shaving_table(turbine: Any, s: BaselineSettings, params: BaselineParams, v_r: float, v_hi: float,
                        beta_hi: float) -> tuple[np.ndarray, Any, Any, np.ndarray]:
    """Peak shaving: (winds from cut-in to the top of the schedule [m/s], steady thrust [N], thrust limit [N],
    minimum pitch [rad]) on a uniform grid; off (fine pitch) without thrust coefficients or at ps_percent ≥ 1."""
    tp, cp_model = turbine.params, turbine.params.cp_model
    ps_winds = np.linspace(float(turbine.operation.wind_cut_in), v_hi, _N_PS)
    if cp_model.has_ct:
        t_ss, t_lim, ps = (np.asarray(v) for v in _peak_shaving(cp_model, params, jnp.asarray(ps_winds),
                                                                 jnp.float64(v_r), tp.radius, tp.rho, beta_hi,
                                                                 jnp.float64(min(s.ps_percent, 1.0))))
        if s.ps_percent >= 1.0:
            ps = np.full_like(ps_winds, tp.pitch_min)
    else:
        _log.info("%s: cp model has no thrust coefficient; peak shaving off", turbine.name)
        t_ss, t_lim, ps = np.full_like(ps_winds, np.nan), np.nan, np.full_like(ps_winds, tp.pitch_min)
    return ps_winds, t_ss, t_lim, ps
