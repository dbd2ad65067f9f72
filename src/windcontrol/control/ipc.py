"""Cyclic (individual) pitch LQR on the azimuth-periodic rotor model (SPEC §4.3, Bottasso): the designs and the
controller. The model is :mod:`windcontrol.models.rotor` (``ipc_plant``), its periodic trim, linearisation and the
periodic Riccati equation :mod:`windcontrol.linear.periodic`, the rotor as a wind sensor
:mod:`windcontrol.estimation.shear`, and the evaluations of the designs (linear, orbit and simulated criteria)
:mod:`windcontrol.tuning.cyclic`.

Design model (:func:`linear_periodic`, ``inflow``)
--------------------------------------------------
``inflow="sheared"`` (default; Bottasso's A(ψ, x*, u*, p), B(ψ, x*, u*, p)): the linearisation about the
*periodic trim in the sheared, shadowed inflow* — :func:`periodic_trim` finds by Newton shooting the collective
pitch β* and the 2π-periodic motion x̄*(ψ) (rotor speed with 3P ripple, flap deflection and rate with 1P/3P
content) whose azimuth-mean speed is rated; A(ψ_j) = ∂f̄/∂x̄ at (ψ_j, x̄*(ψ_j), β*), so every blade's
∂F_i/∂q̇_i, ∂F_i/∂β_i, ∂Q_i/∂ω … is evaluated at its own local wind *and* flap rate. B(ψ) = ∂f̄/∂u is the pitch
actuator's 1/τ_β and constant in either model: the azimuth-dependent pitch sensitivities are A's pitch columns.
The regulation set point x̄_ref is the trim's azimuth mean (rated speed, β*, the mean flap deflection): the 1P/3P
part of the trim, x̄*(ψ) − x̄_ref, is what cyclic pitch is to remove. ``inflow="uniform"`` (kept for comparison; the
earlier design model): one constant trim, that of uniform, untilted wind V (q̇* = 0, the uniform-wind β*), with
the Jacobians taken there at the blade-local winds V_i(ψ) and the model's tilt.

Gains (u = u* + u_ff(ψ) − K(ψ)(x̄ − x̄_ref), x̄ = x without ψ): (a) :func:`periodic_lqr` integrates the Riccati
differential equation backward over revolutions until its solution is periodic; (b) :func:`sampled_lqr` solves the
steady Riccati equation at azimuth samples and interpolates the gains; (c) :func:`averaged_lqr` solves it once for
the matrices averaged over a revolution; :func:`collective_lqr` is the collective reference (one pitch command for
all blades).

What the designs optimise
-------------------------
The Riccati gains minimise the LQ criterion ∫ (x̄ᵀQx̄ + uᵀRu) dt of the linear periodic model of deviations —
the transient from an initial deviation (:func:`linear_lq_cost`); on it (a) is optimal among all feedback laws.
The 1P loads, however, answer a *deterministic* periodic forcing: the offset r(ψ) = x̄*(ψ) − x̄_ref of the trim from
the set point. The optimum of that forced problem adds a periodic feed-forward from the periodic costate
(``feedforward``, see :func:`periodic_lqr`): ``"none"`` — feedback only (the source's plain designs);
``"trim"`` — linearised about the constant-pitch trim, (a) then reaches the optimum of :func:`forced_lq_cost`;
``"closed-loop"`` (default) — each design re-linearised about its own non-linear closed-loop periodic orbit until
its feed-forward settles, where (a) meets the first-order conditions of the non-linear periodic problem
(:func:`orbit_metrics` evaluates that orbit). (b) keeps its frozen-azimuth approximation (the exosystem of the
forcing rotates, the plant is frozen), (c) the averaged plant.

The figures of the designs on the NREL 5-MW (steady sheared and turbulent wind, with and without tilt) are in
BENCHMARKS.md ("Cyclic pitch …", ``benchmarks/bench_cyclic.py``) and in the predictive study's report.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.control.lq import lqr
from windcontrol.errors import ConfigError, DesignError
from windcontrol.linear.periodic import (
    N_ORBIT,
    check_inflow,
    check_samples,
    closed_loop_orbit,
    jacobians_on_grid,
    lti_costate,
    periodic_cell,
    periodic_law,
    periodic_orbit,
    periodic_resample,
    periodic_riccati,
    uniform_trim,
)
from windcontrol.models.plant import Plant
from windcontrol.models.rotor import INPUT_NAMES, STATE_NAMES, XB_FLAP, XB_OMEGA, XB_PITCH, IPCParams

__all__ = ["IPCDesign", "PeriodicGainController", "periodic_lqr", "sampled_lqr", "averaged_lqr", "collective_lqr",
           "lq_weights", "check_feedforward", "IPC_WEIGHTS"]

Array = jax.Array
_log = logging.getLogger(__name__)
IPC_WEIGHTS = {"omega": 0.05, "moment": 2.0e5, "pitch": math.radians(1.0)}


# ------------------------------------------------------------------------------------------------------
# Designs
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class IPCDesign:
    """Azimuth-scheduled gains ``K[j]`` (n_psi, 3, 10) [rad per state unit] on ψ_j = 2πj/n_psi, the set point
    ``x_trim`` (10,) and trim input ``u_trim`` (3,) [SI], the rotor speed [rad/s], wind [m/s], the method, its
    Riccati solutions, the design model's ``inflow`` ("sheared" or "uniform", see :func:`linear_periodic`), the
    periodic feed-forward ``u_ff`` (n_psi, 3) [rad] on the same grid (zeros without one), its variant
    ``feedforward`` and the closed-loop iterations it took (see :func:`periodic_lqr`): the law is
    u = u* + u_ff(ψ) − K(ψ)(x̄ − x̄_trim)."""

    K: np.ndarray
    x_trim: np.ndarray
    u_trim: np.ndarray
    omega: float
    wind: float
    method: str
    P: np.ndarray = field(repr=False, default=None)
    iterations: int = 0
    inflow: str = "sheared"
    u_ff: np.ndarray = field(repr=False, default=None)
    feedforward: str = "none"
    ff_iterations: int = 0

    def __post_init__(self) -> None:
        if self.u_ff is None:
            object.__setattr__(self, "u_ff", np.zeros((self.K.shape[0], self.K.shape[1])))


def lq_weights(plant: Plant, weights: dict[str, float] | None) -> tuple[np.ndarray, np.ndarray]:
    """The design weights Q (10, 10), R (3, 3) of the criterion (x̄ − x̄_ref)ᵀQ(x̄ − x̄_ref) + (u − β*)ᵀR(u − β*):
    inverse squares of the acceptable rotor-speed deviation [rad/s], root moment [N m] and pitch [rad] of
    :data:`IPC_WEIGHTS`, overridden by ``weights`` (keys among those; positive finite values).

    Raises
    ------
    ConfigError
        An unknown key or a non-positive value (named).
    """
    w = dict(IPC_WEIGHTS)
    for k, v in (weights or {}).items():
        if k not in w:
            raise ConfigError(f"weights: expected keys among {sorted(w)}, found {k!r}")
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ConfigError(f"weights[{k!r}]: expected a positive finite scale, found {v!r}")
        w[k] = float(v)
    kq = plant.params.r_c * plant.params.flap_stiffness
    q = np.zeros(10)
    q[XB_OMEGA] = w["omega"] ** -2
    q[XB_FLAP] = (kq / w["moment"]) ** 2
    q[XB_PITCH] = 1e-3 * w["pitch"] ** -2
    return np.diag(q), np.eye(3) * w["pitch"] ** -2


_FEEDFORWARDS = ("none", "trim", "closed-loop")


def check_feedforward(feedforward: str, inflow: str) -> str:
    """``feedforward`` if it is a variant ("none", "trim", "closed-loop") the ``inflow`` model allows, else
    ConfigError."""
    if feedforward not in _FEEDFORWARDS:
        raise ConfigError(f"feedforward: expected one of {_FEEDFORWARDS}, found {feedforward!r}")
    if feedforward != "none" and inflow != "sheared":
        raise ConfigError(f"feedforward: the periodic feed-forward is designed on the sheared design model "
                          f"(inflow='sheared'), found inflow={inflow!r} with feedforward={feedforward!r}; pass "
                          f"feedforward='none'")
    return feedforward


@dataclass
class _Settings:
    n_psi: int
    n_samples: int = 12
    substeps: int = 4
    tol: float = 1e-8
    max_revolutions: int = 200


@dataclass(frozen=True)
class _Problem:
    """What every pass of one design shares: the model parameters, hub wind [m/s], rotor speed Ω [rad/s], the
    weights Q, R, the set point x̄_ref (10,) [SI], the trim pitch β* [rad] and the settings."""

    p: IPCParams
    wind: float
    omega: float
    Q: np.ndarray
    R: np.ndarray
    xref: np.ndarray
    beta: float
    st: _Settings


def _solve_law(method: str, pb: _Problem, X: np.ndarray, U: np.ndarray, *, forced: bool, warm: Any
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, Any]:
    """One design by ``method`` of problem ``pb`` on the linearisation along the orbit (X, U) (``N_ORBIT`` samples).

    In deviations δ = x̄ − X(ψ), v = u − U(ψ) the linear model is δ̇ = A(ψ)δ + B(ψ)v; with ``forced`` the
    criterion is ∫ (δ + r)ᵀQ(δ + r) + (v + s)ᵀR(v + s) dt, r = X − x̄_ref, s = U − β*, whose optimum is
    v = −s − K(ψ)δ − R⁻¹Bᵀλ, −λ̇ = (A − BK)ᵀλ + Q r − P B s (λ periodic; p = Pδ + λ), i.e.
    u = β* + u_ff(ψ) − K(ψ)(x̄ − x̄_ref) with u_ff = K r − R⁻¹Bᵀλ. Without ``forced``, u_ff = 0.
    Returns K (n_psi, 3, 10), u_ff (n_psi, 3), the Riccati solution(s), the revolutions (periodic) and a warm start.
    """
    p, wind, w, Q, R, xref, beta, st = pb.p, pb.wind, pb.omega, pb.Q, pb.R, pb.xref, pb.beta, pb.st
    n_psi = st.n_psi
    ng = {"periodic": n_psi * 2 * st.substeps, "sampled": st.n_samples}.get(method, n_psi)
    Xg, Ug = periodic_resample(X, ng), periodic_resample(U, ng)
    A, B = jacobians_on_grid(p, wind, Xg, Ug)
    r = periodic_resample(X, n_psi) - xref[None]
    s = periodic_resample(U, n_psi) - beta
    if not forced:
        r, s = np.zeros_like(r), np.zeros_like(s)
    Ri = np.linalg.inv(R)
    if method == "periodic":
        rg, sg = (Xg - xref[None], Ug - beta) if forced else (np.zeros_like(Xg), np.zeros_like(Ug))
        Ps, lams, rev = periodic_riccati(A, B, Q, R, w, rg @ Q, np.einsum("kij,kj->ki", B, sg), n_psi=n_psi,
                                         substeps=st.substeps, tol=st.tol, max_revolutions=st.max_revolutions,
                                         P_mean=lqr(A.mean(0), B.mean(0), Q, R).S, warm=warm)
        Bs = B[:: 2 * st.substeps]
        K = np.einsum("ij,kmj,kml->kil", Ri, Bs, Ps)
        uff = np.einsum("kij,kj->ki", K, r) - np.einsum("ij,kmj,km->ki", Ri, Bs, lams)
        return K, uff, Ps, rev, (Ps[0], lams[0])
    if method == "sampled":
        Ks, Ss = [], []
        for i in range(ng):
            res = lqr(A[i], B[i], Q, R)
            Ks.append(res.K)
            Ss.append(res.S)
        Ks, Ss = np.array(Ks), np.array(Ss)
        i0, i1, a = periodic_cell(np.arange(n_psi) * ng / n_psi, ng)
        a = a[:, None]
        K = Ks[i0] * (1 - a[:, :, None]) + Ks[i1] * a[:, :, None]
        if not forced:
            return K, np.zeros((n_psi, 3)), Ss, 0, None
        Bi = B[i0] * (1 - a[:, :, None]) + B[i1] * a[:, :, None]
        lam = np.array([lti_costate(A[i] - B[i] @ Ks[i], r @ Q - (s @ B[i].T) @ Ss[i], w) for i in range(ng)])
        j = np.arange(n_psi)
        lam_psi = lam[i0, j] * (1 - a) + lam[i1, j] * a
        uff = np.einsum("kij,kj->ki", K, r) - np.einsum("ij,kmj,km->ki", Ri, Bi, lam_psi)
        return K, uff, Ss, 0, None
    Ab, Bb = A.mean(0), B.mean(0)
    G = np.eye(3) if method == "averaged" else np.ones((3, 1))
    Bc, Rc = Bb @ G, G.T @ R @ G
    sc = s @ np.linalg.pinv(G).T
    res = lqr(Ab, Bc, Q, Rc)
    K = np.repeat((G @ res.K)[None], n_psi, axis=0)
    if not forced:
        return K, np.zeros((n_psi, 3)), res.S[None], 0, None
    lam = lti_costate(Ab - Bc @ res.K, r @ Q - (sc @ Bc.T) @ res.S, w)
    uff = (r @ res.K.T - lam @ (Bc @ np.linalg.inv(Rc))) @ G.T
    return K, uff, res.S[None], 0, None


def _design(method: str, plant: Plant, turbine: Any, wind: float, weights: dict[str, float] | None, inflow: str,
            feedforward: str, st: _Settings, ff_tol: float = 1e-7, max_iterations: int = 40) -> IPCDesign:
    """The design by ``method`` with the ``feedforward`` variant (see :func:`periodic_lqr`)."""
    check_samples(st.n_psi)
    check_samples(st.n_samples, "n_samples")
    ff = check_feedforward(feedforward, check_inflow(inflow))
    Q, R = lq_weights(plant, weights)
    p = plant.params
    if inflow == "uniform":
        xref, u, w = uniform_trim(plant, turbine, wind)
        beta = float(u[0])
        X, U = np.repeat(xref[None], N_ORBIT, axis=0), np.full((N_ORBIT, 3), beta)
    else:
        X, beta, w = periodic_orbit(plant, turbine, wind)
        xref, U = X.mean(0), np.full((N_ORBIT, 3), beta)
    pb = _Problem(p, wind, w, Q, R, xref, beta, st)
    K, uff, P, rev, warm = _solve_law(method, pb, X, U, forced=ff != "none", warm=None)
    it = 0
    if ff == "closed-loop":
        for it in range(1, max_iterations + 1):  # noqa: B007
            X, U = closed_loop_orbit(p, wind, X[0], (K, uff, xref, np.full(3, beta)))
            K, uff_new, P, rev, warm = _solve_law(method, pb, X, U, forced=True, warm=warm)
            change = float(np.max(np.abs(uff_new - uff)))
            uff = uff_new
            _log.debug("%s feed-forward iteration %d: max|Δu_ff| = %.3g rad", method, it, change)
            if change <= ff_tol:
                break
        else:
            raise DesignError(f"feedforward: expected the closed-loop linearisation of the {method} design to settle "
                              f"within {max_iterations} iterations, found max|Δu_ff| = {change:.3g} rad")
    return IPCDesign(K, xref, np.full(3, beta), w, float(wind), method, P, rev, inflow, uff, ff, it)


def averaged_lqr(plant: Plant, turbine: Any, wind: float, *, weights: dict[str, float] | None = None,
                 n_psi: int = 72, inflow: str = "sheared", feedforward: str = "closed-loop") -> IPCDesign:
    """(c) One steady LQR on A, B averaged over a revolution (gain independent of ψ); ``inflow`` selects the design
    model (:func:`linear_periodic`). The feed-forward (``feedforward``, see :func:`periodic_lqr`) is that of the
    averaged, time-invariant model driven by the periodic offset (the forcing is kept, the plant's periodicity is
    averaged out)."""
    return _design("averaged", plant, turbine, wind, weights, inflow, feedforward, _Settings(n_psi))


def collective_lqr(plant: Plant, turbine: Any, wind: float, *, weights: dict[str, float] | None = None,
                   n_psi: int = 72, inflow: str = "sheared", feedforward: str = "closed-loop") -> IPCDesign:
    """Collective reference: an LQR with one pitch command for all blades on the averaged matrices, with the
    collective feed-forward of the averaged model as in :func:`averaged_lqr`."""
    return _design("collective", plant, turbine, wind, weights, inflow, feedforward, _Settings(n_psi))


def sampled_lqr(plant: Plant, turbine: Any, wind: float, *, weights: dict[str, float] | None = None,
                n_samples: int = 12, n_psi: int = 72, inflow: str = "sheared", feedforward: str = "closed-loop"
                ) -> IPCDesign:
    """(b) Steady LQR at ``n_samples`` azimuths ψ_i, gains interpolated linearly (periodically) onto ``n_psi``.

    The feed-forward (``feedforward``, see :func:`periodic_lqr`): each frozen model (A(ψ_i), B(ψ_i)) gets the
    feed-forward gain of the steady Riccati equation of the model augmented by the exosystem that generates the
    forcing (its costate λ_i(ψ) = P_xw,i w(ψ), w the harmonics of ψ); the gains P_xw,i are interpolated like K and
    w(ψ) is evaluated at the azimuth itself.
    """
    return _design("sampled", plant, turbine, wind, weights, inflow, feedforward, _Settings(n_psi, n_samples))


def periodic_lqr(plant: Plant, turbine: Any, wind: float, *, weights: dict[str, float] | None = None,
                 n_psi: int = 72, substeps: int = 4, tol: float = 1e-8, max_revolutions: int = 200,
                 inflow: str = "sheared", feedforward: str = "closed-loop") -> IPCDesign:
    """(a) Integrate −Ṗ = AᵀP + PA − PBR⁻¹BᵀP + Q backward in time (ψ = Ω t) by RK4 until P(ψ) is periodic.

    The feed-forward. The loads in steady sheared wind answer a deterministic periodic forcing: in deviations
    δ = x̄ − X(ψ), v = u − U(ψ) from a periodic orbit (X, U) the linear model is δ̇ = A(ψ)δ + B(ψ)v and the
    criterion ∫ (x̄ − x̄_ref)ᵀQ(x̄ − x̄_ref) + (u − β*)ᵀR(u − β*) dt has the periodic offsets r = X − x̄_ref,
    s = U − β* in it. Its optimum is v = −s − K(ψ)δ − R⁻¹Bᵀλ with the periodic costate −λ̇ = (A − BK)ᵀλ + Q r −
    P B s (the costate p = Pδ + λ of the Hamiltonian), i.e. u = β* + u_ff(ψ) − K(ψ)(x̄ − x̄_ref),
    u_ff = K r − R⁻¹Bᵀλ; λ is integrated backward with P.

    ``feedforward``: ``"none"`` — feedback only, u = β* − K(ψ)(x̄ − x̄_ref), the LQ optimum for transients
    (:func:`linear_lq_cost`) but not for the forcing; ``"trim"`` — the feed-forward of the linearisation about the
    constant-pitch periodic trim (X = x̄*, U = β*: one shot; the optimum of :func:`forced_lq_cost`);
    ``"closed-loop"`` (default) — linearised about the design's *own* closed-loop periodic orbit (Newton shooting
    of the non-linear model under the law), re-designed, repeated until u_ff settles (max|Δu_ff| ≤ 1e-7 rad). At
    that fixed point s = −R⁻¹Bᵀλ and −λ̇ = Aᵀλ + Q r along the orbit: the first-order (Pontryagin) conditions of
    the non-linear periodic problem, so (a) is then a stationary point of the orbit cost (:func:`orbit_metrics`);
    (b) and (c) settle on their own approximations. The feed-forward needs ``inflow="sheared"``.

    Parameters
    ----------
    n_psi : azimuth samples of the gain table [-];  substeps : RK4 steps between samples [-]
    inflow : design model, "sheared" (periodic trim) or "uniform" (:func:`linear_periodic`)
    tol : convergence on max|P(0) − P(0 one revolution later)| / max|P| (and the same for λ) [-]
    max_revolutions : [-];  feedforward : "none", "trim" or "closed-loop"

    Raises
    ------
    ConfigError
        An RK4 step too long for the Riccati equation (named ``substeps``); bad ``feedforward``/``inflow``.
    DesignError
        No periodic solution within ``max_revolutions``; the closed-loop iteration does not settle.
    """
    return _design("periodic", plant, turbine, wind, weights, inflow, feedforward,
                   _Settings(n_psi, substeps=substeps, tol=tol, max_revolutions=max_revolutions))


# ------------------------------------------------------------------------------------------------------
# Controller
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PeriodicGainController:
    """u = β* + u_ff(ψ) − K(ψ)(x̄ − x̄*) with K and u_ff interpolated on the azimuth grid (DiscreteController
    protocol), clipped to the pitch limits and rate-limited. Measures all model states (full-state feedback; the
    azimuth is one of them, so the periodic feed-forward is state feedback as well)."""

    dt: float
    params: tuple[Array, Array, Array, Array, Array]  # K table, x trim, u trim, (pitch_min, pitch_max, rate), u_ff
    design: IPCDesign = field(repr=False)
    measurement_names: tuple[str, ...] = STATE_NAMES
    command_names: tuple[str, ...] = INPUT_NAMES

    @classmethod
    def from_design(cls, design: IPCDesign, plant: Plant, dt: float = 0.01, rate_max: float = math.radians(10.0)
                    ) -> PeriodicGainController:
        """Wrap a design; ``dt`` [s], pitch ``rate_max`` [rad/s]."""
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt: expected a positive sample time [s], found {dt!r}")
        p = plant.params
        lim = jnp.array([p.pitch_min, p.pitch_max, rate_max])
        return cls(float(dt), (jnp.asarray(design.K), jnp.asarray(design.x_trim), jnp.asarray(design.u_trim), lim,
                               jnp.asarray(design.u_ff)), design)

    @property
    def description(self) -> str:
        return f"{self.design.method} pitch LQR (dt = {self.dt:g} s)"

    def init(self, params: Any) -> tuple[Array, Array]:
        return params[2], jnp.zeros(())

    def step(self, params: Any, state: Any, measurement: Array, t: Array) -> tuple[Any, Array]:
        K, xs, us, lim, uff = params
        u = jnp.clip(periodic_law(measurement[0], measurement[1:], (K, uff, xs, us)), lim[0], lim[1])
        u_prev = jnp.where(state[1] > 0, state[0], u)
        u = u_prev + jnp.clip(u - u_prev, -lim[2] * self.dt, lim[2] * self.dt)
        return (u, jnp.ones(())), u

    def initial_plant_state(self, plant: Plant, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """The design trim (ψ = 0)."""
        return np.concatenate([[0.0], self.design.x_trim]), self.design.u_trim.copy()
