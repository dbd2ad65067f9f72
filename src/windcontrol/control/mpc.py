"""Model-predictive and adaptive control on the reduced collective-pitch model (SPEC §4.3, Bottasso).

Reduced prediction model (Bottasso's six states, rigid drive train)::

    x = [omega_r, pitch, pitch_rate, torque_gen, tower_x, tower_v],  u = [torque_gen_cmd, pitch_cmd],  d = [wind]
    (J_t + J_g) ω̇ = Q_A(ω, β, V − ẋ_T) − T_g;  β̈ = ω_β²(β_c − β) − 2ζω_β β̇;  Ṫ_g = (T_c − T_g)/τ;
    M_T ẍ_T + C_T ẋ_T + K_T x_T = F_A(ω, β, V − ẋ_T)

with the turbine's cp/ct table. It is discretised by RK4 with ``n_sub`` sub-steps per controller sample.

* :func:`reference_lqr` — the reference law: a wind-scheduled discrete LQR ``u = u*(V) − K(V)(x − x*(V))`` on the
  reduced model, trims from :func:`~windcontrol.linear.operating.operating_schedule`, one ``dlqr`` per wind of the
  grid, trims/gains interpolated linearly on the measured wind by index arithmetic.
* :func:`nmpc` — non-linear MPC: prediction window ``Tp``, steering window ``Ts`` (activation period; the plan is
  applied open loop in between), quadratic tracking cost on the goal outputs (rotor-speed error, tower velocity) and
  the control deviations from trim, plus the LQR's DARE solution as terminal weight. Each activation runs a fixed
  number of projected Gauss–Newton (Levenberg–Marquardt) iterations from the shifted previous plan; the residual
  Jacobian comes from ``jax.jacfwd`` through the rollout (the adjoint of SPEC §4.3 without writing it by hand).
  After each step the plan is mapped onto the feasible set by a sequential clip (each move inside the rate bound of
  the previous command, then inside the position bounds), so input and rate bounds hold exactly; a step is kept only
  if it lowers the cost.
* :func:`rapc` — reference-augmented predictive control: the reduced model plus a single-hidden-layer sigmoid
  network ``d(x, u, V; p_m)`` on the rotor and tower accelerations whose weights are identified online by an EKF
  (:mod:`windcontrol.estimation.ekf`) from the one-step prediction error; the control is the reference LQR plus a
  correction ``δu(τ) = Σ_k N_k(τ) p_k`` (linear shape functions over the prediction window) whose nodal values are
  the output of a second sigmoid network of (x₀, V); its weights ``p_c`` take one Adam step per sample along the
  gradient of the predicted cost (the transversality residual ∫ (L_u + λᵀ f_u) u_{,p_c} dt, here by ``jax.grad``).

Measurements (all controllers): ``omega_r, pitch, pitch_rate, torque_gen, tower_x, tower_v, wind`` of
``Turbine.plant("full")`` — full-state feedback with the hub wind taken as known (in practice from the wind observer
of SPEC §3; the prediction holds it constant over the window). Commands: ``torque_gen_cmd`` [N m, low-speed side],
``pitch_cmd`` [rad].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from windcontrol.control.lq import dlqr
from windcontrol.errors import ConfigError, DesignError
from windcontrol.estimation.ekf import EKFParams, EKFState, ekf_init, ekf_params, ekf_step
from windcontrol.linear.operating import operating_schedule
from windcontrol.models import aero, generator, pitch, tower
from windcontrol.models.plant import Plant

__all__ = ["REDUCED_STATES", "MEASUREMENTS", "TrackingWeights", "InputBounds", "reduced_plant", "ReferenceLQR",
           "LQRParams", "reference_lqr", "NMPCSettings", "NMPCController", "NMPCParams", "NMPCState", "nmpc",
           "RAPCSettings", "RAPCController", "RAPCParams", "RAPCState", "rapc", "tracking_cost"]

Array = jax.Array
REDUCED_STATES = ("omega_r", "pitch", "pitch_rate", "torque_gen", "tower_x", "tower_v")
MEASUREMENTS = REDUCED_STATES + ("wind",)
_FULL_IDX = (0, 3, 4, 5, 6, 7)  # reduced states inside the full plant's 8 states


# ------------------------------------------------------------------------------------------------------
# Validation helpers
# ------------------------------------------------------------------------------------------------------
def _pos(name: str, v: Any, unit: str) -> float:
    if not (isinstance(v, int | float | np.floating) and math.isfinite(v) and v > 0):
        raise ConfigError(f"{name}: expected a positive finite value [{unit}], found {v!r}")
    return float(v)


def _multiple(name: str, v: float, base: float, base_name: str) -> int:
    n = round(v / base)
    if n < 1 or abs(n * base - v) > 1e-9 * max(v, base):
        raise ConfigError(f"{name}: expected an integer multiple of {base_name} = {base:g} s, found {v:g} s "
                          f"(ratio {v / base:.6g})")
    return n


@dataclass(frozen=True)
class TrackingWeights:
    """Scales of the quadratic tracking cost L = Σ (deviation/scale)² (SI units, Bryson-style).

    Parameters
    ----------
    omega : rotor-speed error scale [rad/s];  tower_v : tower-top velocity scale [m/s]
    torque_gen : generator-torque deviation scale [N m];  pitch : pitch deviation scale [rad]
    """

    omega: float = 0.05
    tower_v: float = 0.1
    torque_gen: float = 4.0e5
    pitch: float = math.radians(3.0)

    def __post_init__(self) -> None:
        for n in ("omega", "tower_v", "torque_gen", "pitch"):
            _pos(f"weights.{n}", getattr(self, n), {"omega": "rad/s", "tower_v": "m/s", "torque_gen": "N m",
                                                       "pitch": "rad"}[n])

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(state weights (6,) [1/state units²], input weights (2,) [1/input units²])."""
        qx = np.array([self.omega**-2, 0.0, 0.0, 0.0, 0.0, self.tower_v**-2])
        ru = np.array([self.torque_gen**-2, self.pitch**-2])
        return qx, ru


@dataclass(frozen=True)
class InputBounds:
    """Bounds on the commands [torque_gen_cmd, pitch_cmd].

    Parameters
    ----------
    lower, upper : (2,) [N m, rad];  rate : (2,) positive rate limits [N m/s, rad/s]
    """

    lower: tuple[float, float]
    upper: tuple[float, float]
    rate: tuple[float, float]

    def __post_init__(self) -> None:
        for n in ("lower", "upper", "rate"):
            v = np.asarray(getattr(self, n), dtype=float)
            if v.shape != (2,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"bounds.{n}: expected 2 finite values [N m, rad], found {getattr(self, n)!r}")
        if np.any(np.asarray(self.rate) <= 0):
            raise ConfigError(f"bounds.rate: expected positive rate limits [N m/s, rad/s], found {self.rate!r}")
        if np.any(np.asarray(self.lower) >= np.asarray(self.upper)):
            raise ConfigError(f"bounds: expected lower < upper, found lower={self.lower!r}, upper={self.upper!r}")

    @classmethod
    def for_turbine(cls, turbine: Any, torque_max_factor: float = 1.2) -> InputBounds:
        """The turbine's limits (the same as ``ActuatorLimits.for_turbine``)."""
        p, op = turbine.params, turbine.operation
        rate_q = op.torque_rate_max if op.torque_rate_max is not None else 10.0 * turbine.rated_torque
        return cls((0.0, p.pitch_min), (torque_max_factor * turbine.rated_torque, p.pitch_max),
                   (rate_q, p.pitch_rate_max))


# ------------------------------------------------------------------------------------------------------
# Reduced model
# ------------------------------------------------------------------------------------------------------
def _reduced_f(x, u, d, p):
    wind_eff = d[0] - x[5]
    qa = aero.torque_aero(p.cp_model, x[0], wind_eff, x[1], p.radius, p.rho)
    lam = aero.tip_speed_ratio(x[0], wind_eff, p.radius)
    th = 0.5 * p.rho * math.pi * p.radius**2 * p.cp_model.ct(lam, x[1]) * wind_eff**2
    dw = (qa - x[3]) / (p.J_t + p.J_g)
    db, dbr = pitch.pitch_actuator_derivatives(x[1], x[2], u[1], p.pitch_omega, p.pitch_zeta, p.pitch_rate_max,
                                               p.pitch_min, p.pitch_max)
    dq = generator.converter_torque_derivative(x[3], u[0], p.gen_tau)
    dx, dv = tower.tower_derivatives(x[4], x[5], th, p.tower_mass, p.tower_damping, p.tower_stiffness)
    return jnp.stack([dw, db, dbr, dq, dx, dv])


def _reduced_h(x, u, d, p):
    wind_eff = d[0] - x[5]
    qa = aero.torque_aero(p.cp_model, x[0], wind_eff, x[1], p.radius, p.rho)
    return jnp.stack([x[0], x[1], x[3], x[4], x[5], qa, x[3] * x[0] * p.gen_efficiency])


def reduced_plant(turbine: Any) -> Plant:
    """The six-state reduced model of ``turbine`` (see the module docstring) as a :class:`Plant`."""
    if turbine.spec.tower is None:
        raise ConfigError(f"{turbine.name}: field 'tower': expected a [tower] section for the reduced model, "
                          "found none")
    return Plant(f"{turbine.name}/reduced6", turbine.params, _reduced_f, _reduced_h, REDUCED_STATES,
                 ("torque_gen_cmd", "pitch_cmd"), ("wind",),
                 ("omega_r", "pitch", "torque_gen", "tower_x", "tower_v", "torque_aero", "power"),
                 ("rad/s", "rad", "rad/s", "N m", "m", "m/s"), ("N m", "rad"), ("m/s",),
                 ("rad/s", "rad", "N m", "m", "m/s", "N m", "W"))


def _rk4(p: Any, x: Array, u: Array, v: Array, h: float, n_sub: int) -> Array:
    d = jnp.reshape(v, (1,))

    def sub(_, xc):
        k1 = _reduced_f(xc, u, d, p)
        k2 = _reduced_f(xc + 0.5 * h * k1, u, d, p)
        k3 = _reduced_f(xc + 0.5 * h * k2, u, d, p)
        k4 = _reduced_f(xc + h * k3, u, d, p)
        return xc + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    return sub(0, x) if n_sub == 1 else jax.lax.fori_loop(0, n_sub, sub, x)


# ------------------------------------------------------------------------------------------------------
# Reference LQR (wind scheduled)
# ------------------------------------------------------------------------------------------------------
class LQRParams(NamedTuple):
    """Schedule tables on a uniform wind grid (pytree): first wind ``v0`` and step ``dv`` [m/s], trims ``x``
    (n, 6) [SI], ``u`` (n, 2) [N m, rad], gains ``K`` (n, 2, 6), DARE solutions ``S`` (n, 6, 6), bounds (2,)."""

    v0: Array
    dv: Array
    x: Array
    u: Array
    K: Array
    S: Array
    lower: Array
    upper: Array
    rate: Array


def _interp(p: LQRParams, v: Array) -> tuple[Array, Array, Array, Array]:
    n = p.x.shape[0]
    s = (v - p.v0) / p.dv
    i = jnp.clip(jnp.floor(s), 0, n - 2).astype(jnp.int32)
    w = jnp.clip(s - i, 0.0, 1.0)
    lerp = lambda t: t[i] * (1.0 - w) + t[i + 1] * w  # noqa: E731
    return lerp(p.x), lerp(p.u), lerp(p.K), lerp(p.S)


def _lqr_law(p: LQRParams, x: Array, v: Array) -> Array:
    xs, us, K, _ = _interp(p, v)
    return us - K @ (x - xs)


def _bound(p: LQRParams, u: Array, u_prev: Array, dt: float) -> Array:
    lo = jnp.maximum(p.lower, u_prev - p.rate * dt)
    hi = jnp.minimum(p.upper, u_prev + p.rate * dt)
    return jnp.clip(u, lo, hi)


@dataclass(frozen=True, eq=False)
class ReferenceLQR:
    """Wind-scheduled LQR on the reduced model (DiscreteController protocol). Build with :func:`reference_lqr`.

    State: the last command (2,) [N m, rad] (for the rate bound) and a started flag.
    """

    dt: float
    params: LQRParams
    weights: TrackingWeights
    bounds: InputBounds
    x_full: np.ndarray = field(repr=False)
    winds: np.ndarray = field(repr=False)
    measurement_names: tuple[str, ...] = MEASUREMENTS
    command_names: tuple[str, ...] = ("torque_gen_cmd", "pitch_cmd")

    @property
    def description(self) -> str:
        return f"wind-scheduled LQR on the 6-state reduced model (dt = {self.dt:g} s)"

    def init(self, params: LQRParams) -> tuple[Array, Array]:
        return jnp.zeros(2), jnp.zeros(())

    def step(self, params: LQRParams, state: tuple[Array, Array], measurement: Array,
             t: Array) -> tuple[tuple[Array, Array], Array]:
        x, v = measurement[:6], measurement[6]
        u = _lqr_law(params, x, v)
        u_prev = jnp.where(state[1] > 0, state[0], jnp.clip(u, params.lower, params.upper))
        u = _bound(params, u, u_prev, self.dt)
        return (u, jnp.ones(())), u

    def trim(self, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """Reduced trim state (6,) and input (2,) at ``wind`` [m/s] (interpolated)."""
        xs, us, _, _ = _interp(self.params, jnp.float64(wind))
        return np.asarray(xs), np.asarray(us)

    def initial_plant_state(self, plant: Plant, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """Trim of the full (8 states) or reduced (6 states) plant at ``wind`` [m/s] and its inputs."""
        xf = np.array([np.interp(wind, self.winds, self.x_full[:, j]) for j in range(8)])
        _, us = self.trim(wind)
        if plant.n_states == 8:
            return xf, us
        if plant.n_states == 6:
            return xf[list(_FULL_IDX)], us
        raise ConfigError(f"plant: expected the full (8) or reduced (6-state) turbine plant, found {plant.n_states}")


@jax.jit
def _jac_all(p: Any, x: Array, u: Array, d: Array) -> tuple[Array, Array]:
    return jax.vmap(jax.jacfwd(lambda xx, uu, dd: _reduced_f(xx, uu, dd, p), argnums=(0, 1)))(x, u, d)


def reference_lqr(turbine: Any, dt: float = 0.1, *, winds: Any = None, weights: TrackingWeights | None = None,
                  bounds: InputBounds | None = None, regularization: float = 1e-4) -> ReferenceLQR:
    """Design the wind-scheduled reference LQR (see the module docstring).

    Parameters
    ----------
    turbine : Turbine
        With a tower section and a cp/ct table (as ``load_turbine("nrel5mw")``).
    dt : float
        Sample time [s].
    winds : array_like, optional
        Uniformly spaced, increasing design winds [m/s] (default 4 … 25 m/s every 0.5 m/s).
    weights : TrackingWeights, optional
        Cost scales; the state weight is diag(1/ω², 0, 0, 0, 0, 1/v²) plus ``regularization`` times the Bryson weight
        of the other states, the input weight diag(1/T², 1/β²).
    bounds : InputBounds, optional
        Command bounds (default: the turbine's).
    regularization : float
        Relative weight of the unweighted states [-] (keeps the DARE well posed).

    Raises
    ------
    ConfigError
        Non-positive dt, non-uniform winds.
    DesignError
        A trim or a DARE fails (names the wind speed).
    """
    dt = _pos("dt", dt, "s")
    w = weights or TrackingWeights()
    b = bounds or InputBounds.for_turbine(turbine)
    v = np.arange(4.0, 25.0 + 1e-9, 0.5) if winds is None else np.asarray(winds, dtype=float)
    if v.ndim != 1 or v.size < 2 or np.any(np.abs(np.diff(v) - (v[1] - v[0])) > 1e-9) or v[1] <= v[0]:
        raise ConfigError(f"winds: expected a uniformly spaced increasing grid of at least 2 wind speeds [m/s], "
                          f"found {v!r}")
    sched = operating_schedule(turbine, v)
    xr = sched.x[:, list(_FULL_IDX)]
    A, B = (np.asarray(a) for a in _jac_all(turbine.params, jnp.asarray(xr), jnp.asarray(sched.u),
                                            jnp.asarray(v[:, None])))
    qx, ru = w.arrays()
    reg = regularization * np.array([0.0, w.pitch**-2, (5 * w.pitch) ** -2, w.torque_gen**-2, 1.0, 0.0])
    Q, R = np.diag(qx + reg), np.diag(ru)
    n = A.shape[1]
    Ks, Ss = [], []
    for i in range(v.size):
        M = np.zeros((n + 2, n + 2))
        M[:n, :n], M[:n, n:] = A[i] * dt, B[i] * dt
        E = scipy.linalg.expm(M)
        try:
            res = dlqr(E[:n, :n], E[:n, n:], Q * dt, R * dt)
        except DesignError as exc:
            raise DesignError(f"reference_lqr: design at {v[i]:g} m/s failed: {exc}") from exc
        Ks.append(res.K)
        Ss.append(res.S)
    params = LQRParams(*(jnp.asarray(a, dtype=jnp.float64) for a in (
        v[0], v[1] - v[0], xr, sched.u, np.array(Ks), np.array(Ss), b.lower, b.upper, b.rate)))
    return ReferenceLQR(dt, params, w, b, sched.x, v)


def tracking_cost(result: Any, controller: ReferenceLQR | NMPCController | RAPCController,
                  t_from: float = 0.0) -> dict[str, float]:
    """Mean tracking cost of a simulation (the NMPC's stage cost, trims at the logged wind).

    Parameters
    ----------
    result : SimResult
        With ``omega_r, tower_v, torque_gen_cmd, pitch_cmd, wind`` logged.
    controller : a controller of this module (its weights and trim schedule are used).
    t_from : float
        Start of the evaluated interval [s].

    Returns
    -------
    dict with ``total``, ``speed``, ``tower``, ``torque``, ``pitch`` (mean of each term) [-] and
    ``regulation`` = speed + tower [-].
    """
    lqr = controller if isinstance(controller, ReferenceLQR) else controller.reference
    sel = np.asarray(result.time) >= t_from
    wind = np.asarray(result["wind"])[sel]
    xs, us = jax.vmap(lambda vv: _interp(lqr.params, vv)[:2])(jnp.asarray(wind))
    xs, us = np.asarray(xs), np.asarray(us)
    w = lqr.weights
    sp = ((np.asarray(result["omega_r"])[sel] - xs[:, 0]) / w.omega) ** 2
    tw = (np.asarray(result["tower_v"])[sel] / w.tower_v) ** 2
    tq = ((np.asarray(result["torque_gen_cmd"])[sel] - us[:, 0]) / w.torque_gen) ** 2
    pt = ((np.asarray(result["pitch_cmd"])[sel] - us[:, 1]) / w.pitch) ** 2
    out = {"speed": float(sp.mean()), "tower": float(tw.mean()), "torque": float(tq.mean()),
           "pitch": float(pt.mean())}
    out["total"] = sum(out.values())
    out["regulation"] = out["speed"] + out["tower"]
    return out


# ------------------------------------------------------------------------------------------------------
# NMPC
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NMPCSettings:
    """NMPC settings.

    Parameters
    ----------
    dt : controller sample time = prediction step [s]
    Tp : prediction window [s], a multiple of ``Ts``;  Ts : steering window (activation period) [s], a multiple of dt
    n_iter : Gauss–Newton iterations per activation [-];  n_sub : RK4 sub-steps per prediction step [-]
    damping : Levenberg–Marquardt damping on the normalised controls [-]
    terminal : weight of the LQR's DARE solution as terminal cost [-] (0: none)
    """

    dt: float = 0.1
    Tp: float = 2.0
    Ts: float = 0.1
    n_iter: int = 3
    n_sub: int = 2
    damping: float = 1e-3
    terminal: float = 1.0

    def __post_init__(self) -> None:
        _pos("settings.dt", self.dt, "s")
        _pos("settings.Tp", self.Tp, "s")
        _pos("settings.Ts", self.Ts, "s")
        _multiple("settings.Ts", self.Ts, self.dt, "settings.dt")
        _multiple("settings.Tp", self.Tp, self.Ts, "settings.Ts")
        for n in ("n_iter", "n_sub"):
            v = getattr(self, n)
            if not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"settings.{n}: expected an integer >= 1, found {v!r}")
        _pos("settings.damping", self.damping, "-")
        if not (math.isfinite(self.terminal) and self.terminal >= 0):
            raise ConfigError(f"settings.terminal: expected a finite non-negative weight, found {self.terminal!r}")

    @property
    def n_pred(self) -> int:
        return round(self.Tp / self.dt)

    @property
    def n_steer(self) -> int:
        return round(self.Ts / self.dt)


class NMPCParams(NamedTuple):
    """NMPC parameters (pytree): the plant parameters of the prediction model, the LQR schedule, cost scales."""

    plant: Any
    lqr: LQRParams
    qx: Array  # (6,) [1/state units²]
    ru: Array  # (2,) [1/input units²]
    u_scale: Array  # (2,) normalisation of the decision variables [N m, rad]


class NMPCState(NamedTuple):
    """Plan (n_pred, 2) [N m, rad], last command (2,), sample counter, last predicted cost [-]."""

    plan: Array
    u_last: Array
    k: Array
    cost: Array


def _project(lo: Array, hi: Array, rate_dt: Array, U: Array, u_prev: Array) -> Array:
    def body(up, u):
        un = jnp.clip(u, jnp.maximum(lo, up - rate_dt), jnp.minimum(hi, up + rate_dt))
        return un, un

    return jax.lax.scan(body, u_prev, U)[1]


def _residuals(S: NMPCSettings, p: NMPCParams, U: Array, x0: Array, v: Array) -> Array:
    xs, us, _, Sx = _interp(p.lqr, v)
    h = S.dt / S.n_sub
    sq, sr = jnp.sqrt(p.qx), jnp.sqrt(p.ru)

    def body(x, u):
        xn = _rk4(p.plant, x, u, v, h, S.n_sub)
        return xn, jnp.concatenate([sq[jnp.array([0, 5])] * (xn - xs)[jnp.array([0, 5])], sr * (u - us)])

    xN, r = jax.lax.scan(body, x0, U)
    if S.terminal > 0:
        L = jnp.linalg.cholesky(S.terminal * Sx + 1e-12 * jnp.eye(6))
        r_term = L.T @ (xN - xs)
        return jnp.concatenate([r.reshape(-1) * math.sqrt(S.dt), r_term])
    return r.reshape(-1) * math.sqrt(S.dt)


def _solve(S: NMPCSettings, p: NMPCParams, plan: Array, x0: Array, v: Array, u_prev: Array) -> tuple[Array, Array]:
    lqr = p.lqr
    proj = lambda U: _project(lqr.lower, lqr.upper, lqr.rate * S.dt, U, u_prev)  # noqa: E731
    res_z = lambda z: _residuals(S, p, z.reshape(-1, 2) * p.u_scale, x0, v)  # noqa: E731
    def res_aux(z):
        r = res_z(z)
        return r, r

    z = (proj(plan) / p.u_scale).reshape(-1)
    eye = jnp.eye(z.size)

    def gn(_, zc):
        # one projected Levenberg–Marquardt step; the cost at the current point comes with the Jacobian
        z, _c = zc
        J, r = jax.jacfwd(res_aux, has_aux=True)(z)
        cost = r @ r
        g = J.T @ r
        H = J.T @ J
        dz = -jnp.linalg.solve(H + S.damping * (jnp.trace(H) / z.size + 1.0) * eye, g)
        z_new = (proj((z + dz).reshape(-1, 2) * p.u_scale) / p.u_scale).reshape(-1)
        r_new = res_z(z_new)
        c_new = r_new @ r_new
        better = c_new < cost
        return jnp.where(better, z_new, z), jnp.where(better, c_new, cost)

    z, cost = jax.lax.fori_loop(0, S.n_iter, gn, (z, jnp.zeros(())))
    return z.reshape(-1, 2) * p.u_scale, cost


@dataclass(frozen=True, eq=False)
class NMPCController:
    """Non-linear MPC (DiscreteController protocol). Build with :func:`nmpc`."""

    settings: NMPCSettings
    params: NMPCParams
    reference: ReferenceLQR
    measurement_names: tuple[str, ...] = MEASUREMENTS
    command_names: tuple[str, ...] = ("torque_gen_cmd", "pitch_cmd")

    @property
    def dt(self) -> float:
        return self.settings.dt

    @property
    def description(self) -> str:
        s = self.settings
        return (f"NMPC on the 6-state reduced model (Tp = {s.Tp:g} s, Ts = {s.Ts:g} s, dt = {s.dt:g} s, "
                f"{s.n_iter} Gauss-Newton iterations)")

    def init(self, params: NMPCParams) -> NMPCState:
        n = self.settings.n_pred
        return NMPCState(jnp.zeros((n, 2)), jnp.zeros(2), jnp.zeros((), dtype=jnp.int32), jnp.zeros(()))

    def step(self, params: NMPCParams, state: NMPCState, measurement: Array, t: Array) -> tuple[NMPCState, Array]:
        S = self.settings
        x, v = measurement[:6], measurement[6]
        first = state.k == 0
        u_ref = _lqr_law(params.lqr, x, v)
        u_prev = jnp.where(first, jnp.clip(u_ref, params.lqr.lower, params.lqr.upper), state.u_last)
        # warm start: the previous plan shifted by the steering window; LQR rollout guess on the first call
        shifted = jnp.concatenate([state.plan[S.n_steer:], jnp.repeat(state.plan[-1:], S.n_steer, axis=0)])
        plan0 = jnp.where(first, jnp.broadcast_to(u_ref, state.plan.shape), shifted)
        activate = (state.k % S.n_steer) == 0
        plan, cost = jax.lax.cond(activate, lambda: _solve(S, params, plan0, x, v, u_prev),
                                  lambda: (state.plan, state.cost))
        j = state.k % S.n_steer
        u = _bound(params.lqr, plan[j], u_prev, S.dt)  # a no-op for a feasible plan; guards the steering window
        return NMPCState(plan, u, state.k + 1, cost), u

    def initial_plant_state(self, plant: Plant, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """Trimmed initial plant state at ``wind`` [m/s] (see :meth:`ReferenceLQR.initial_plant_state`)."""
        return self.reference.initial_plant_state(plant, wind)


def nmpc(turbine: Any, settings: NMPCSettings | None = None, *, weights: TrackingWeights | None = None,
         bounds: InputBounds | None = None, winds: Any = None, model_params: Any = None) -> NMPCController:
    """Build the NMPC for ``turbine`` (the reference LQR supplies the trims and the terminal weight).

    Parameters
    ----------
    turbine : Turbine
    settings : NMPCSettings, optional
    weights : TrackingWeights, optional
    bounds : InputBounds, optional
        Input and rate bounds (default: the turbine's).
    winds : array_like, optional
        Design winds of the schedule [m/s].
    model_params : TurbineParams, optional
        Parameters of the prediction model (default: the turbine's — a nominal model).

    Raises
    ------
    ConfigError, DesignError
    """
    S = settings or NMPCSettings()
    ref = reference_lqr(turbine, S.dt, winds=winds, weights=weights, bounds=bounds)
    qx, ru = ref.weights.arrays()
    us = np.array([ref.weights.torque_gen, ref.weights.pitch])
    p = NMPCParams(turbine.params if model_params is None else model_params, ref.params, jnp.asarray(qx),
                   jnp.asarray(ru), jnp.asarray(us))
    return NMPCController(S, p, ref)


# ------------------------------------------------------------------------------------------------------
# RAPC
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RAPCSettings:
    """RAPC settings.

    Parameters
    ----------
    dt : sample time [s];  Tp : prediction window of the correction [s] (a multiple of dt);  n_sub : RK4 sub-steps
    n_hidden_model, n_hidden_control : sigmoid neurons of the model-defect and control networks [-]
    n_nodes : nodal values of the correction over the window (linear shape functions) [-]
    learning_rate : Adam step on the control-network weights [-]
    q_model : random-walk std of the model-network weights per step [-];  p0_model : their prior std [-]
    r_model : std of the normalised one-step defect measurement [-]
    defect_scale : (2,) scales of the learned defects on ω̇ and on the tower acceleration [rad/s², m/s²]
    correction_scale : (2,) scales of the control correction [N m, rad]
    seed : seed of the initial hidden-layer weights [-]
    """

    dt: float = 0.1
    Tp: float = 2.0
    n_sub: int = 2
    n_hidden_model: int = 6
    n_hidden_control: int = 6
    n_nodes: int = 2
    learning_rate: float = 0.02
    q_model: float = 1e-3
    p0_model: float = 0.5
    r_model: float = 0.3
    defect_scale: tuple[float, float] = (0.02, 0.1)
    correction_scale: tuple[float, float] = (2.0e5, math.radians(2.0))
    seed: int = 0

    def __post_init__(self) -> None:
        _pos("settings.dt", self.dt, "s")
        _pos("settings.Tp", self.Tp, "s")
        _multiple("settings.Tp", self.Tp, self.dt, "settings.dt")
        for n in ("n_sub", "n_hidden_model", "n_hidden_control", "n_nodes"):
            v = getattr(self, n)
            if not (isinstance(v, int) and v >= (2 if n == "n_nodes" else 1)):
                raise ConfigError(f"settings.{n}: expected an integer >= {2 if n == 'n_nodes' else 1}, found {v!r}")
        for n in ("learning_rate", "q_model", "p0_model", "r_model"):
            _pos(f"settings.{n}", getattr(self, n), "-")
        for n in ("defect_scale", "correction_scale"):
            v = np.asarray(getattr(self, n), dtype=float)
            if v.shape != (2,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise ConfigError(f"settings.{n}: expected 2 positive finite scales, found {getattr(self, n)!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ConfigError(f"settings.seed: expected a non-negative integer, found {self.seed!r}")


def _mlp(w: Array, i: Array, n_in: int, n_h: int, n_out: int) -> Array:
    """Single hidden layer: Wᵀ σ(Vᵀ i + a) + b with the weights packed in ``w``."""
    a0 = n_in * n_h
    V = w[:a0].reshape(n_in, n_h)
    a = w[a0:a0 + n_h]
    W = w[a0 + n_h:a0 + n_h + n_h * n_out].reshape(n_h, n_out)
    b = w[a0 + n_h + n_h * n_out:]
    return W.T @ jax.nn.sigmoid(V.T @ i + a) + b


def _n_weights(n_in: int, n_h: int, n_out: int) -> int:
    return n_in * n_h + n_h + n_h * n_out + n_out


@dataclass(frozen=True)
class _Net:
    """Static description of the model-defect network (hashable; its ``h`` is the EKF measurement function)."""

    n_h: int

    def f(self, w: Array, u: Array, p: Any) -> Array:
        return w

    def h(self, w: Array, u: Array, p: Any) -> Array:
        return _mlp(w, u, 5, self.n_h, 2)


class RAPCParams(NamedTuple):
    """RAPC parameters (pytree): prediction-model parameters, LQR schedule, cost and normalisation scales, the
    EKF of the model network, initial control-network weights."""

    plant: Any
    lqr: LQRParams
    qx: Array
    ru: Array
    x_norm: Array  # (2, 6): centre and scale of the network inputs
    defect_scale: Array
    corr_scale: Array
    ekf: EKFParams
    pc0: Array


class RAPCState(NamedTuple):
    """Model-network EKF state, control-network weights and Adam moments, last (x, u, wind), counter, the last
    normalised one-step prediction errors of the augmented and of the reference model (2,) each [-]."""

    ekf: EKFState
    pc: Array
    m: Array
    s: Array
    x_prev: Array
    u_prev: Array
    v_prev: Array
    k: Array
    err_aug: Array
    err_ref: Array


def _model_input(p: RAPCParams, x: Array, u: Array, v: Array) -> Array:
    xs, us, _, _ = _interp(p.lqr, v)
    return jnp.stack([(x[0] - xs[0]) / 0.1, (x[1] - xs[1]) / 0.1, x[5] / 0.5, (u[0] - us[0]) / 1e6,
                      (v - 12.0) / 5.0])


def _aug_step(S: RAPCSettings, p: RAPCParams, w: Array, x: Array, u: Array, v: Array) -> Array:
    xn = _rk4(p.plant, x, u, v, S.dt / S.n_sub, S.n_sub)
    d = _mlp(w, _model_input(p, x, u, v), 5, S.n_hidden_model, 2) * p.defect_scale * S.dt
    return xn.at[0].add(d[0]).at[5].add(d[1])


def _correction(S: RAPCSettings, p: RAPCParams, pc: Array, x0: Array, v: Array) -> Array:
    xs, _, _, _ = _interp(p.lqr, v)
    ic = jnp.stack([(x0[0] - xs[0]) / 0.1, x0[5] / 0.5, (x0[1] - xs[1]) / 0.1, (v - 12.0) / 5.0])
    nodes = _mlp(pc, ic, 4, S.n_hidden_control, 2 * S.n_nodes).reshape(S.n_nodes, 2) * p.corr_scale
    n = round(S.Tp / S.dt)
    tau = jnp.linspace(0.0, S.n_nodes - 1.0, n)
    i = jnp.clip(jnp.floor(tau), 0, S.n_nodes - 2).astype(jnp.int32)
    w = (tau - i)[:, None]
    return nodes[i] * (1.0 - w) + nodes[i + 1] * w  # (n, 2)


def _predicted_cost(S: RAPCSettings, p: RAPCParams, pc: Array, w: Array, x0: Array, v: Array,
                    u_prev: Array) -> Array:
    xs, us, _, Sx = _interp(p.lqr, v)
    du = _correction(S, p, pc, x0, v)

    def body(carry, dui):
        x, up = carry
        u = _bound(p.lqr, _lqr_law(p.lqr, x, v) + dui, up, S.dt)
        xn = _aug_step(S, p, w, x, u, v)
        e = xn - xs
        return (xn, u), p.qx @ (e * e) + p.ru @ ((u - us) ** 2)

    (xN, _), L = jax.lax.scan(body, (x0, u_prev), du)
    return S.dt * jnp.sum(L) + (xN - xs) @ Sx @ (xN - xs)


@dataclass(frozen=True, eq=False)
class RAPCController:
    """Reference-augmented predictive controller (DiscreteController protocol). Build with :func:`rapc`."""

    settings: RAPCSettings
    params: RAPCParams
    reference: ReferenceLQR
    net: _Net
    measurement_names: tuple[str, ...] = MEASUREMENTS
    command_names: tuple[str, ...] = ("torque_gen_cmd", "pitch_cmd")

    @property
    def dt(self) -> float:
        return self.settings.dt

    @property
    def description(self) -> str:
        s = self.settings
        return (f"RAPC: reference LQR + neural correction (Tp = {s.Tp:g} s), reduced model + neural defect "
                f"({s.n_hidden_model} sigmoid neurons, EKF)")

    def init(self, params: RAPCParams) -> RAPCState:
        z2 = jnp.zeros(2)
        return RAPCState(ekf_init(params.ekf), params.pc0, jnp.zeros_like(params.pc0), jnp.zeros_like(params.pc0),
                         jnp.zeros(6), z2, jnp.zeros(()), jnp.zeros((), dtype=jnp.int32), z2, z2)

    def step(self, params: RAPCParams, state: RAPCState, measurement: Array, t: Array) -> tuple[RAPCState, Array]:
        S, p = self.settings, params
        x, v = measurement[:6], measurement[6]
        first = state.k == 0
        # 1. model identification: the one-step defect of the reference model, measured on ω and tower velocity
        ref_next = _rk4(p.plant, state.x_prev, state.u_prev, state.v_prev, S.dt / S.n_sub, S.n_sub)
        sel = jnp.array([0, 5])
        y = (x - ref_next)[sel] / (p.defect_scale * S.dt)
        i_prev = _model_input(p, state.x_prev, state.u_prev, state.v_prev)
        y_hat = _mlp(state.ekf.x, i_prev, 5, S.n_hidden_model, 2)
        ekf_new, _ = ekf_step(p.ekf, state.ekf, (y, i_prev))
        ekf_s = jax.tree_util.tree_map(lambda a, b: jnp.where(first, a, b), state.ekf, ekf_new)
        err_aug = jnp.where(first, 0.0, jnp.abs(y - y_hat))
        err_ref = jnp.where(first, 0.0, jnp.abs(y))
        # 2. control correction: one Adam step on the gradient of the predicted cost
        u_prev = jnp.where(first, jnp.clip(_lqr_law(p.lqr, x, v), p.lqr.lower, p.lqr.upper), state.u_prev)
        g = jax.grad(_predicted_cost, argnums=2)(S, p, state.pc, ekf_s.x[:_n_weights(5, S.n_hidden_model, 2)],
                                                 x, v, u_prev)
        g = jnp.where(jnp.all(jnp.isfinite(g)), g, 0.0)
        kk = (state.k + 1).astype(jnp.float64)
        m = 0.9 * state.m + 0.1 * g
        s = 0.999 * state.s + 0.001 * g * g
        pc = state.pc - S.learning_rate * (m / (1 - 0.9**kk)) / (jnp.sqrt(s / (1 - 0.999**kk)) + 1e-8)
        # 3. command: reference law + the correction's first nodal value
        du = _correction(S, p, pc, x, v)[0]
        u = _bound(p.lqr, _lqr_law(p.lqr, x, v) + du, u_prev, S.dt)
        new = RAPCState(ekf_s, pc, m, s, x, u, v, state.k + 1, err_aug, err_ref)
        return new, u

    def initial_plant_state(self, plant: Plant, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """Trimmed initial plant state at ``wind`` [m/s] (see :meth:`ReferenceLQR.initial_plant_state`)."""
        return self.reference.initial_plant_state(plant, wind)


def rapc(turbine: Any, settings: RAPCSettings | None = None, *, weights: TrackingWeights | None = None,
         bounds: InputBounds | None = None, winds: Any = None, reference: ReferenceLQR | None = None
         ) -> RAPCController:
    """Build the RAPC on ``turbine``'s nominal reduced model (see the module docstring).

    Parameters
    ----------
    turbine : Turbine
    settings : RAPCSettings, optional
    weights, bounds, winds
        Passed to :func:`reference_lqr` when ``reference`` is not given.
    reference : ReferenceLQR, optional
        The reference law (its ``dt`` must equal ``settings.dt``).

    Raises
    ------
    ConfigError, DesignError
    """
    S = settings or RAPCSettings()
    ref = reference or reference_lqr(turbine, S.dt, winds=winds, weights=weights, bounds=bounds)
    if abs(ref.dt - S.dt) > 1e-12:
        raise ConfigError(f"reference.dt: expected settings.dt = {S.dt:g} s, found {ref.dt:g} s")
    key_m, key_c = jax.random.split(jax.random.PRNGKey(S.seed))
    nm = _n_weights(5, S.n_hidden_model, 2)
    wm = np.zeros(nm)
    wm[:5 * S.n_hidden_model + S.n_hidden_model] = 0.5 * np.asarray(
        jax.random.normal(key_m, (6 * S.n_hidden_model,)))
    net = _Net(S.n_hidden_model)
    ekf = ekf_params(net.f, net.h, np.eye(nm) * S.q_model**2, np.eye(2) * S.r_model**2, wm,
                     np.eye(nm) * S.p0_model**2, n_inputs=5)
    nc = _n_weights(4, S.n_hidden_control, 2 * S.n_nodes)
    pc0 = np.zeros(nc)
    pc0[:5 * S.n_hidden_control] = 0.5 * np.asarray(jax.random.normal(key_c, (5 * S.n_hidden_control,)))
    qx, ru = ref.weights.arrays()
    xn = np.array([[0.0] * 6, [1.0] * 6])
    p = RAPCParams(turbine.params, ref.params, jnp.asarray(qx), jnp.asarray(ru), jnp.asarray(xn),
                   jnp.asarray(S.defect_scale, dtype=jnp.float64), jnp.asarray(S.correction_scale, dtype=jnp.float64),
                   ekf, jnp.asarray(pc0))
    return RAPCController(S, p, ref, net)
