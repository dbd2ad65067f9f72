"""Reference-augmented predictive control (RAPC) on the reduced collective-pitch model (SPEC §4.3, Bottasso).

:func:`rapc` — the reduced model of :mod:`windcontrol.control.reduced` plus a single-hidden-layer sigmoid network
``d(x, u, V; p_m)`` on the rotor and tower accelerations whose weights are identified online by an EKF
(:mod:`windcontrol.estimation.ekf`) from the one-step prediction error; the control is the reference LQR plus a
correction ``δu(τ) = Σ_k N_k(τ) p_k`` (linear shape functions over the prediction window) whose nodal values are the
output of a second sigmoid network of (x₀, V); its weights ``p_c`` take one Adam step per sample along the gradient
of the predicted cost (the transversality residual ∫ (L_u + λᵀ f_u) u_{,p_c} dt, here by ``jax.grad``). The
prediction uses the shared :func:`~windcontrol.control.reduced.rollout` and stage cost of the NMPC.

Measurements and commands: as :mod:`windcontrol.control.reduced` (full state + hub wind; torque and pitch commands).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.control.reduced import (
    MEASUREMENTS,
    InputBounds,
    LQRParams,
    ReferenceLQR,
    TrackingWeights,
    _multiple,
    _pos,
    bound_command,
    lqr_law,
    reference_lqr,
    rk4,
    rollout,
    schedule_at,
    stage_residuals,
    terminal_error,
)
from windcontrol.errors import ConfigError
from windcontrol.estimation.ekf import EKFParams, EKFState, ekf_init, ekf_params, ekf_step
from windcontrol.models.plant import Plant

__all__ = ["RAPCSettings", "RAPCController", "RAPCParams", "RAPCState", "rapc"]

Array = jax.Array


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
    xs, us, _, _ = schedule_at(p.lqr, v)
    return jnp.stack([(x[0] - xs[0]) / 0.1, (x[1] - xs[1]) / 0.1, x[5] / 0.5, (u[0] - us[0]) / 1e6,
                      (v - 12.0) / 5.0])


def _aug_step(S: RAPCSettings, p: RAPCParams, w: Array, x: Array, u: Array, v: Array) -> Array:
    xn = rk4(p.plant, x, u, v, S.dt / S.n_sub, S.n_sub)
    d = _mlp(w, _model_input(p, x, u, v), 5, S.n_hidden_model, 2) * p.defect_scale * S.dt
    return xn.at[0].add(d[0]).at[5].add(d[1])


def _correction(S: RAPCSettings, p: RAPCParams, pc: Array, x0: Array, v: Array) -> Array:
    xs, _, _, _ = schedule_at(p.lqr, v)
    ic = jnp.stack([(x0[0] - xs[0]) / 0.1, x0[5] / 0.5, (x0[1] - xs[1]) / 0.1, (v - 12.0) / 5.0])
    nodes = _mlp(pc, ic, 4, S.n_hidden_control, 2 * S.n_nodes).reshape(S.n_nodes, 2) * p.corr_scale
    n = round(S.Tp / S.dt)
    tau = jnp.linspace(0.0, S.n_nodes - 1.0, n)
    i = jnp.clip(jnp.floor(tau), 0, S.n_nodes - 2).astype(jnp.int32)
    w = (tau - i)[:, None]
    return nodes[i] * (1.0 - w) + nodes[i + 1] * w  # (n, 2)


def _predicted_cost(S: RAPCSettings, p: RAPCParams, pc: Array, w: Array, x0: Array, v: Array,
                    u_prev: Array) -> Array:
    """Predicted cost of the reference law + correction over the window on the augmented model (wind held)."""
    du = _correction(S, p, pc, x0, v)
    policy = lambda x, up, dui: bound_command(p.lqr, lqr_law(p.lqr, x, v) + dui, up, S.dt)  # noqa: E731
    xN, X, U = rollout(lambda x, u, _: _aug_step(S, p, w, x, u, v), policy, x0, u_prev, du)
    r = stage_residuals(p.lqr, p.qx, p.ru, X, U, jnp.full(du.shape[0], v), S.dt)
    e, Sx = terminal_error(p.lqr, xN, v)
    return jnp.sum(r * r) + e @ Sx @ e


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
        ref_next = rk4(p.plant, state.x_prev, state.u_prev, state.v_prev, S.dt / S.n_sub, S.n_sub)
        sel = jnp.array([0, 5])
        y = (x - ref_next)[sel] / (p.defect_scale * S.dt)
        i_prev = _model_input(p, state.x_prev, state.u_prev, state.v_prev)
        y_hat = _mlp(state.ekf.x, i_prev, 5, S.n_hidden_model, 2)
        ekf_new, _ = ekf_step(p.ekf, state.ekf, (y, i_prev))
        ekf_s = jax.tree_util.tree_map(lambda a, b: jnp.where(first, a, b), state.ekf, ekf_new)
        err_aug = jnp.where(first, 0.0, jnp.abs(y - y_hat))
        err_ref = jnp.where(first, 0.0, jnp.abs(y))
        # 2. control correction: one Adam step on the gradient of the predicted cost
        u_lqr = lqr_law(p.lqr, x, v)
        u_prev = jnp.where(first, jnp.clip(u_lqr, p.lqr.lower, p.lqr.upper), state.u_prev)
        g = jax.grad(_predicted_cost, argnums=2)(S, p, state.pc, ekf_s.x[:_n_weights(5, S.n_hidden_model, 2)],
                                                 x, v, u_prev)
        g = jnp.where(jnp.all(jnp.isfinite(g)), g, 0.0)
        kk = (state.k + 1).astype(jnp.float64)
        m = 0.9 * state.m + 0.1 * g
        s = 0.999 * state.s + 0.001 * g * g
        pc = state.pc - S.learning_rate * (m / (1 - 0.9**kk)) / (jnp.sqrt(s / (1 - 0.999**kk)) + 1e-8)
        # 3. command: reference law + the correction's first nodal value
        du = _correction(S, p, pc, x, v)[0]
        u = bound_command(p.lqr, u_lqr + du, u_prev, S.dt)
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
