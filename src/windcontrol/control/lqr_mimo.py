"""Bottasso's wind-scheduled MIMO LQR on the reduced model, with Kalman-estimated states and wind (SPEC §3, §4.3).

Reduced model (rigid drive train J = J_t + J_g): x = (d, ḋ, Ω, β_e, β̇_e, T_e), u = (β_c, T_c), wind V_w:

    J Ω̇ = Q_A(Ω, β_e, V_w − ḋ) − T_e,   M_T d̈ + C_T ḋ + K_T d = F_A(Ω, β_e, V_w − ḋ),
    β̈_e + 2ξω β̇_e + ω²(β_e − β_c) = 0,   Ṫ_e = (T_c − T_e)/τ.

At each mean wind V_m of a uniform grid the trim x*(V_m), u*(V_m) of the operating schedule (regions 1½–3, so the
2–3 transition is part of the schedule) is linearised by ``jax.jacfwd``; the LQR adds an integral of the speed error
(active above rated, leaking below) and uses Bryson weights, with a large pitch penalty below rated so the blades stay
at fine pitch there: u = u*(V_m) − K(V_m) [x̂ − x*(V_m); ∫ΔΩ]. The estimator is a constant-gain extended Kalman
filter on z = (x, V_w) with a random-walk wind: prediction by one RK4 step of the nonlinear reduced model, correction
with the stationary Kalman gain of the linearisation at V_m (``dlqe``), from the measurements ω_g, β, T_e and the
tower-top displacement d (strain gauges). V_m is the estimated wind through a first-order filter (``mean_wind_tau``).
All tables are linearly interpolated on the uniform wind grid (index arithmetic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.control.lq import dlqe, lqr
from windcontrol.errors import ConfigError, DesignError
from windcontrol.linear.operating import OperatingSchedule, check_winds, operating_schedule
from windcontrol.linear.operating import lerp_uniform as _lerp
from windcontrol.models import aero
from windcontrol.models.plant import rk4

__all__ = ["MIMOLQRSettings", "MIMOLQRParams", "MIMOLQRState", "MIMOLQR", "mimo_lqr", "reduced_derivatives"]

Array = jax.Array
STATES = ("tower_x", "tower_v", "omega_r", "pitch", "pitch_rate", "torque_gen")


class _RP(NamedTuple):
    cp_model: Any
    radius: Any
    rho: Any
    J: Any
    m_t: Any
    c_t: Any
    k_t: Any
    w_p: Any
    z_p: Any
    tau: Any


def reduced_derivatives(x: Array, u: Array, v: Array, p: _RP) -> Array:
    """dx/dt of the reduced model (module docstring) [state units/s]; ``v`` the wind [m/s]."""
    w_eff = v - x[1]
    qa = aero.torque_aero(p.cp_model, x[2], w_eff, x[3], p.radius, p.rho)
    lam = aero.tip_speed_ratio(x[2], w_eff, p.radius)
    fa = 0.5 * p.rho * math.pi * p.radius**2 * p.cp_model.ct(lam, x[3]) * w_eff**2
    return jnp.stack([x[1], (fa - p.c_t * x[1] - p.k_t * x[0]) / p.m_t, (qa - x[5]) / p.J, x[4],
                      -2 * p.z_p * p.w_p * x[4] - p.w_p**2 * (x[3] - u[0]), (u[1] - x[5]) / p.tau])


def _f7(z: Array, u: Array, p: _RP) -> Array:
    return jnp.concatenate([reduced_derivatives(z[:6], u, z[6], p), jnp.zeros(1)])


def _rk4(z: Array, u: Array, p: _RP, dt: float) -> Array:
    return rk4(lambda c, x: _f7(x, u, p), z, dt)


@dataclass(frozen=True)
class MIMOLQRSettings:
    """Design settings (SI). Bryson scales: ``x_max`` for (d, ḋ, Ω, β, β̇, T_e) and the speed integral, ``u_max``
    for (β_c, T_c); ``pitch_penalty_below_rated`` multiplies the pitch weight below rated [-]; noise: wind random
    walk [(m/s)²/s], process noise on the states (fraction of ``x_max``), measurement std of (ω_g [rad/s],
    β [rad], T_e [N m], d [m]); ``mean_wind_tau`` [s]; ``integral_leak`` time constant below rated [s]."""

    x_max: tuple[float, ...] = (0.3, 0.3, 0.05, 0.05, 0.1, 4e5, 0.05)
    u_max: tuple[float, float] = (0.05, 5e5)
    pitch_penalty_below_rated: float = 1e4
    q_wind: float = 1.0
    process_fraction: float = 0.01
    meas_std: tuple[float, float, float, float] = (0.002, 0.002, 1e3, 0.005)
    mean_wind_tau: float = 5.0
    integral_leak: float = 5.0
    n_grid: int = 41

    def __post_init__(self) -> None:
        for name, n in (("x_max", 7), ("u_max", 2), ("meas_std", 4)):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (n,) or not np.all(np.isfinite(v) & (v > 0)):
                raise ConfigError(f"lqr.{name}: expected {n} positive scales, found {getattr(self, name)!r}")
        for name in ("pitch_penalty_below_rated", "q_wind", "process_fraction", "mean_wind_tau", "integral_leak"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"lqr.{name}: expected a positive finite number, found {v!r}")
        if not (isinstance(self.n_grid, int) and self.n_grid >= 2):
            raise ConfigError(f"lqr.n_grid: expected an integer >= 2, found {self.n_grid!r}")


class MIMOLQRParams(NamedTuple):
    """Tables on the uniform wind grid and limits (pytree)."""

    model: _RP
    wind0: Any
    dwind: Any
    x_star: Any     # (n, 6)
    u_star: Any     # (n, 2)
    K: Any          # (n, 2, 7)
    L: Any          # (n, 7, 4)  filter gain
    region3: Any    # (n,) 1 above rated, 0 below (smooth between grid points)
    alpha_m: Any
    leak: Any
    u_lo: Any
    u_hi: Any
    wind_lo: Any
    wind_hi: Any
    inv_pitch: Any   # (n,) uniform pitch grid of the region-3 trims [rad]
    inv_pitch_wind: Any
    inv_omega: Any   # (n,) uniform speed grid of the region-2 trims [rad/s]
    inv_omega_wind: Any


class MIMOLQRState(NamedTuple):
    """Estimate z = (x, V_w), mean wind [m/s], speed integral [rad], last command, started flag."""

    z: Array
    v_m: Array
    xi: Array
    u: Array
    started: Array


@dataclass(frozen=True, eq=False)
class MIMOLQR:
    """Wind-scheduled MIMO LQR with the constant-gain EKF (DiscreteController protocol). Build with :func:`mimo_lqr`.

    Measurements ``omega_g`` [rad/s], ``pitch`` [rad], ``torque_gen`` [N m], ``tower_x`` [m]; commands
    ``torque_gen_cmd`` [N m], ``pitch_cmd`` [rad].
    """

    dt: float
    params: MIMOLQRParams
    settings: MIMOLQRSettings
    schedule: OperatingSchedule = field(repr=False)
    design_poles: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    measurement_names: tuple[str, ...] = ("omega_g", "pitch", "torque_gen", "tower_x")
    command_names: tuple[str, ...] = ("torque_gen_cmd", "pitch_cmd")

    @property
    def description(self) -> str:
        return f"wind-scheduled MIMO LQR with constant-gain EKF of states and wind (dt = {self.dt:g} s)"

    def init(self, params: MIMOLQRParams) -> MIMOLQRState:
        z = jnp.zeros((), dtype=jnp.float64)
        return MIMOLQRState(jnp.zeros(7), z, z, jnp.zeros(2), z)

    def step(self, params: MIMOLQRParams, state: MIMOLQRState, measurement: Array,
             t: Array) -> tuple[MIMOLQRState, Array]:
        p = params
        first = state.started == 0
        y = measurement
        # first sample: start the estimate at the trim whose pitch/speed match the measurement
        v0 = jnp.where(y[1] > p.inv_pitch[0] + 0.005, jnp.interp(y[1], p.inv_pitch, p.inv_pitch_wind),
                       jnp.interp(y[0], p.inv_omega, p.inv_omega_wind))
        v_guess = jnp.where(first, v0, jnp.clip(state.v_m, p.wind_lo, p.wind_hi))
        x_g = _lerp(p.x_star, p.wind0, p.dwind, v_guess)
        z_init = jnp.concatenate([x_g.at[2].set(y[0]).at[3].set(y[1]).at[5].set(y[2]).at[0].set(y[3]),
                                  v_guess[None]])
        z_pred = jnp.where(first, z_init, _rk4(state.z, state.u, p.model, self.dt))
        v_m0 = jnp.where(first, v_guess, state.v_m)
        L = _lerp(p.L, p.wind0, p.dwind, v_m0)
        innov = y - jnp.stack([z_pred[2], z_pred[3], z_pred[5], z_pred[0]])
        z = z_pred + L @ innov
        z = z.at[6].set(jnp.clip(z[6], p.wind_lo, p.wind_hi))
        v_m = jnp.where(first, v_guess, p.alpha_m * state.v_m + (1 - p.alpha_m) * z[6])
        xs = _lerp(p.x_star, p.wind0, p.dwind, v_m)
        us = _lerp(p.u_star, p.wind0, p.dwind, v_m)
        K = _lerp(p.K, p.wind0, p.dwind, v_m)
        r3 = _lerp(p.region3, p.wind0, p.dwind, v_m)
        e = z[2] - xs[2]
        xi = state.xi + self.dt * (r3 * e - (1 - r3) * state.xi * p.leak)
        dx = jnp.concatenate([z[:6] - xs, xi[None]])
        u_raw = us - K @ dx
        u = jnp.clip(u_raw, p.u_lo, p.u_hi)
        # anti-windup: freeze the integral while the pitch command saturates in the direction it pushes
        sat = (u_raw[0] != u[0]) & (jnp.sign(K[0, 6] * (xi - state.xi)) != jnp.sign(u[0] - u_raw[0]))
        xi = jnp.where(sat, state.xi, xi)
        new = MIMOLQRState(z, v_m, xi, u, jnp.ones((), dtype=jnp.float64))
        return new, jnp.stack([u[1], u[0]])

    def initial_plant_state(self, plant: Any, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """Trim of the full plant at ``wind`` [m/s] (interpolated on the operating schedule)."""
        s = self.schedule
        x0 = np.array([np.interp(wind, s.wind, s.x[:, i]) for i in range(s.x.shape[1])])
        u0 = np.array([np.interp(wind, s.wind, s.u[:, i]) for i in range(s.u.shape[1])])
        return x0, u0


@jax.jit
def _jac(x, u, v, p):
    A, B = jax.jacfwd(reduced_derivatives, argnums=(0, 1))(x, u, v, p)
    Gv = jax.jacfwd(reduced_derivatives, argnums=2)(x, u, v, p)
    return A, B, Gv


#: measured (omega_g, pitch, torque_gen, tower_x) from the estimate z = (tower_x, tower_v, Ω, β, β̇, T_e, V_w)
_C_MEAS = np.zeros((4, 7))
_C_MEAS[0, 2] = _C_MEAS[1, 3] = _C_MEAS[2, 5] = _C_MEAS[3, 0] = 1.0


def _regulator_at(A: np.ndarray, B: np.ndarray, s: MIMOLQRSettings, region3: bool,
                  v: float) -> tuple[np.ndarray, np.ndarray]:
    """LQR gain (2, 7) on (x, speed integral) and its poles at one grid wind ``v`` [m/s], Bryson-weighted."""
    xmax, umax = np.asarray(s.x_max, float), np.asarray(s.u_max, float)
    Aa = np.zeros((7, 7))
    Aa[:6, :6] = A
    Aa[6, 2] = 1.0
    Ba = np.vstack([B, np.zeros((1, 2))])
    # Bryson weights in scaled variables x/x_max, u/u_max (well conditioned): Q = I, R = I
    Dx, Du = np.diag(xmax), np.diag(umax)
    As = np.linalg.solve(Dx, Aa @ Dx)
    Bs = np.linalg.solve(Dx, Ba @ Du)
    Q = np.eye(7)
    R = np.eye(2)
    if not region3:
        Q[6, 6] = 1e-6
        R[0, 0] = s.pitch_penalty_below_rated
    try:
        res = lqr(As, Bs, Q, R)
    except DesignError as exc:
        raise DesignError(f"MIMO LQR at {v:g} m/s: {exc}") from exc
    return Du @ res.K @ np.linalg.inv(Dx), res.poles


def _estimator_at(A: np.ndarray, Gv: np.ndarray, s: MIMOLQRSettings, dt: float, v: float) -> np.ndarray:
    """Filter gain (7, 4) of the constant-gain EKF on z = (x, V_w) at one grid wind ``v`` [m/s]: the continuous
    model discretised by the matrix exponential, noise per sample."""
    import scipy.linalg  # here, not at import: the controller registry imports this module (CLI start-up, #20)

    xmax = np.asarray(s.x_max, float)
    Ae = np.zeros((7, 7))
    Ae[:6, :6] = A
    Ae[:6, 6] = Gv
    Phi = scipy.linalg.expm(Ae * dt)
    Dz = np.diag(np.concatenate([xmax[:6], [1.0]]))
    Dy = np.diag(np.asarray(s.meas_std, float))
    QN = np.diag(np.concatenate([np.full(6, s.process_fraction**2 * dt), [s.q_wind * dt]]))
    try:
        est = dlqe(np.linalg.solve(Dz, Phi @ Dz), np.eye(7), np.linalg.solve(Dy, _C_MEAS @ Dz), QN, np.eye(4))
    except DesignError as exc:
        raise DesignError(f"MIMO LQR estimator at {v:g} m/s: {exc}") from exc
    return Dz @ est.M @ np.linalg.inv(Dy)


def _inverse_tables(sched: OperatingSchedule, grid: np.ndarray, n: int, lo: float,
                    hi: float) -> tuple[np.ndarray, ...]:
    """(pitch grid, its wind, speed grid, its wind): the region-3 trims' wind by pitch and the region-2 trims' wind
    by rotor speed, on uniform grids of ``n`` points (the first sample's wind guess)."""
    m3 = np.array([r == "3" for r in sched.region])
    m2 = np.array([r == "2" for r in sched.region])
    if m3.sum() < 2 or m2.sum() < 2:
        raise DesignError(f"MIMO LQR: expected at least 2 region-2 and 2 region-3 grid winds in {lo:g}…{hi:g} m/s, "
                          f"found {int(m2.sum())} and {int(m3.sum())}")
    pg = np.linspace(sched.pitch[m3][0], sched.pitch[m3][-1], n)
    og = np.linspace(sched.omega_r[m2][0], sched.omega_r[m2][-1], n)
    return pg, np.interp(pg, sched.pitch[m3], grid[m3]), og, np.interp(og, sched.omega_r[m2], grid[m2])


def mimo_lqr(turbine: Any, *, dt: float = 0.01, winds: Any = None, settings: MIMOLQRSettings | None = None,
             torque_max_factor: float = 1.2) -> MIMOLQR:
    """Design the wind-scheduled MIMO LQR and its estimator on a uniform wind grid.

    Parameters
    ----------
    turbine : Turbine;  dt : controller sample time [s]
    winds : (lo, hi) range of the schedule [m/s] (default cut-in … cut-out); inside cut-in/cut-out
    settings : MIMOLQRSettings;  torque_max_factor : torque command limit × rated torque [-]

    Raises
    ------
    ConfigError   wind range outside cut-in/cut-out, invalid settings
    DesignError   an LQR or Kalman design fails at a grid wind (the message names it)
    """
    s = settings or MIMOLQRSettings()
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt: expected a positive sample time [s], found {dt!r}")
    op, tp = turbine.operation, turbine.params
    lo, hi = (op.wind_cut_in, op.wind_cut_out) if winds is None else tuple(float(w) for w in winds)
    grid = check_winds(turbine, np.linspace(lo, hi, s.n_grid), "winds")
    sched = operating_schedule(turbine, grid)
    p = _RP(tp.cp_model, tp.radius, tp.rho, tp.J_t + tp.J_g, tp.tower_mass, tp.tower_damping, tp.tower_stiffness,
            tp.pitch_omega, tp.pitch_zeta, tp.gen_tau)
    pj = jax.tree_util.tree_map(jnp.asarray, p)
    Ks, Ls, poles = [], [], []
    r3 = np.array([1.0 if r == "3" else 0.0 for r in sched.region])
    for i, v in enumerate(grid):
        x = np.array([sched.x[i, 6], 0.0, sched.omega_r[i], sched.pitch[i], 0.0, sched.torque_gen[i]])
        u = np.array([sched.pitch[i], sched.torque_gen[i]])
        A, B, Gv = (np.asarray(a) for a in _jac(jnp.asarray(x), jnp.asarray(u), jnp.float64(v), pj))
        K, pl = _regulator_at(A, B, s, r3[i] != 0, v)
        Ks.append(K)
        poles.append(pl)
        Ls.append(_estimator_at(A, Gv, s, dt, v))
    u_lo = np.array([tp.pitch_min, 0.0])
    u_hi = np.array([tp.pitch_max, torque_max_factor * turbine.rated_torque])
    x_star = np.stack([sched.x[:, 6], np.zeros(grid.size), sched.omega_r, sched.pitch, np.zeros(grid.size),
                       sched.torque_gen], axis=1)
    pg, pg_wind, og, og_wind = _inverse_tables(sched, grid, s.n_grid, lo, hi)
    params = MIMOLQRParams(pj, grid[0], grid[1] - grid[0], x_star, sched.u[:, ::-1].copy(), np.stack(Ks),
                           np.stack(Ls), r3, math.exp(-dt / s.mean_wind_tau), 1.0 / s.integral_leak, u_lo, u_hi,
                           float(grid[0]), float(grid[-1]), pg, pg_wind, og, og_wind)
    params = params._replace(**{k: jnp.asarray(getattr(params, k), dtype=jnp.float64)
                                for k in MIMOLQRParams._fields if k != "model"})
    return MIMOLQR(float(dt), params, s, sched, np.stack(poles))
