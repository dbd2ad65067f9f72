"""Non-linear model-predictive control on the reduced collective-pitch model (SPEC §4.3, Bottasso).

The reduced six-state model, the tracking weights, the input bounds and the wind-scheduled reference LQR live in
:mod:`windcontrol.control.reduced`; the reference-augmented predictive controller in :mod:`windcontrol.control.rapc`.
Both are re-exported here (``mpc.reference_lqr``, ``mpc.rapc``, … keep working).

:func:`nmpc` — non-linear MPC: prediction window ``Tp``, steering window ``Ts`` (activation period; the plan is
applied open loop in between), quadratic tracking cost on the goal outputs (rotor-speed error, tower velocity) and the
control deviations from trim — the same weights as the reference LQR's — plus the LQR's DARE solution as terminal
weight. Each activation runs a fixed number of projected Gauss–Newton (Levenberg–Marquardt) iterations from the
shifted previous plan; the residual Jacobian comes from ``jax.jacfwd`` through the rollout (the adjoint of SPEC §4.3
without writing it by hand). After each step the plan is mapped onto the feasible set by a sequential clip (each move
inside the rate bound of the previous command, then inside the position bounds), so input and rate bounds hold
exactly; a step is kept only if it lowers the cost.

The prediction holds the measured hub wind constant over the window (no preview of future wind). A linear
extrapolation of the wind with its measured rate was tried on the EOG and made the cost 2–20 times worse (the
gust's Mexican-hat shape reverses within the window), so it is not offered.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.control.rapc import (
    RAPCController,
    RAPCParams,
    RAPCSettings,
    RAPCState,
    rapc,
)
from windcontrol.control.reduced import (
    GOAL_STATES,
    MEASUREMENTS,
    REDUCED_STATES,
    InputBounds,
    LQRParams,
    ReferenceLQR,
    TrackingWeights,
    _multiple,
    _pos,
    bound_command,
    lqr_law,
    reduced_plant,
    reference_lqr,
    rk4,
    rollout,
    stage_residuals,
    terminal_error,
    tracking_cost,
)
from windcontrol.errors import ConfigError
from windcontrol.models.plant import Plant

__all__ = ["REDUCED_STATES", "MEASUREMENTS", "GOAL_STATES", "TrackingWeights", "InputBounds", "reduced_plant",
           "ReferenceLQR", "LQRParams", "reference_lqr", "NMPCSettings", "NMPCController", "NMPCParams", "NMPCState",
           "nmpc", "RAPCSettings", "RAPCController", "RAPCParams", "RAPCState", "rapc", "tracking_cost"]

Array = jax.Array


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


def _residuals(S: NMPCSettings, p: NMPCParams, U: Array, x0: Array, V: Array) -> Array:
    """Residual vector (stage + terminal) of the open-loop plan ``U`` (n, 2) under the predicted winds ``V`` (n,)."""
    h = S.dt / S.n_sub
    xN, X, U = rollout(lambda x, u, s: rk4(p.plant, x, u, s[1], h, S.n_sub), lambda x, up, s: s[0], x0, U[0],
                       (U, V))
    r = stage_residuals(p.lqr, p.qx, p.ru, X, U, V, S.dt).reshape(-1)
    if S.terminal > 0:
        e, Sx = terminal_error(p.lqr, xN, V[-1])
        L = jnp.linalg.cholesky(S.terminal * Sx + 1e-12 * jnp.eye(6))
        return jnp.concatenate([r, L.T @ e])
    return r


def _solve(S: NMPCSettings, p: NMPCParams, plan: Array, x0: Array, V: Array, u_prev: Array) -> tuple[Array, Array]:
    lqr = p.lqr
    proj = lambda U: _project(lqr.lower, lqr.upper, lqr.rate * S.dt, U, u_prev)  # noqa: E731
    res_z = lambda z: _residuals(S, p, z.reshape(-1, 2) * p.u_scale, x0, V)  # noqa: E731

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
        V = jnp.full(S.n_pred, v)  # wind held over the window
        u_ref = lqr_law(params.lqr, x, v)
        u_prev = jnp.where(first, jnp.clip(u_ref, params.lqr.lower, params.lqr.upper), state.u_last)
        # warm start: the previous plan shifted by the steering window; LQR command held on the first call
        shifted = jnp.concatenate([state.plan[S.n_steer:], jnp.repeat(state.plan[-1:], S.n_steer, axis=0)])
        plan0 = jnp.where(first, jnp.broadcast_to(u_ref, state.plan.shape), shifted)
        activate = (state.k % S.n_steer) == 0
        plan, cost = jax.lax.cond(activate, lambda: _solve(S, params, plan0, x, V, u_prev),
                                  lambda: (state.plan, state.cost))
        j = state.k % S.n_steer
        u = bound_command(params.lqr, plan[j], u_prev, S.dt)  # a no-op for a feasible plan; guards the steering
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
