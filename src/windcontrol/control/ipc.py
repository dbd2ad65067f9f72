"""Cyclic (individual) pitch LQR on an azimuth-periodic reduced model, and the rotor as a wind sensor (SPEC §3, §4.3,
Bottasso).

Individual-pitch reduced model (assumptions, all documented here)
-----------------------------------------------------------------
States ``x = [azimuth ψ, ω, β_1..3, q_1..3, q̇_1..3]``: rigid drive train with constant generator torque (region 3,
rated torque), first-order pitch actuators ``β̇_i = (β_ci − β_i)/τ_β`` with τ_β = 2ζ/ω_β of the turbine's actuator, one
flap mode per blade ``m_f q̈_i + c_f q̇_i + k_f q_i = F_i`` (q_i the flap deflection at the aerodynamic centre r_c,
frequency ``flap_frequency``, modal mass ``flap_mass``). Blade i sits at ψ_i = ψ + 2π(i−1)/3 (ψ = 0: blade 1 up).
Local (horizontal) free-stream wind at r_c (power-law vertical shear α, linear horizontal shear κ, Gaussian
tower-shadow dip below the hub)::

    U_i = V [((H + r_c cos θ_t cos ψ_i)/H)^α + κ r_c sin ψ_i / R] · (1 − s exp(−(wrap(ψ_i − π)/w)²))

Rotor up-tilt (shaft tilt θ_t, ``tilt``; the hub raised, the rotor plane leaning back): U_i splits into the
out-of-plane component U_i cos θ_t and the in-plane component U_i sin θ_t, which points up along the rotor plane.
ψ is counted in the direction of rotation from blade up, so a blade at ψ_i moves along (cos ψ_i, −sin ψ_i) in
(side, up) coordinates and the upward in-plane wind adds U_i sin θ_t sin ψ_i to its tangential relative speed
(advancing blade going down at ψ_i = π/2, retreating going up at 3π/2). With the single-station collapse::

    V_n,i = U_i cos θ_t − q̇_i,    λ_i = (ω r_c + U_i sin θ_t sin ψ_i) R / (r_c V_n,i)

so each blade's tip-speed ratio and inflow vary as 1P. ``tilt = 0`` is the untilted model exactly (V_n,i = U_i −
q̇_i, λ_i = ωR/V_n,i). The default θ_t is the turbine file's shaft tilt where it has one (an attribute
``shaft_tilt`` [rad] of the rotor section) and otherwise 5° (the NREL 5-MW's shaft tilt; the current turbine
files carry none).

Per-blade aerodynamics: each blade carries one third of the rotor's thrust and torque evaluated with the turbine's
cp/ct table at its own inflow, tip-speed ratio and pitch (blade-element momentum collapsed onto one station):
``F_i = ⅓ ½ρπR² c_T(λ_i, β_i) V_n,i²`` (along the shaft), ``Q_i = ⅓ ½ρπR³ c_P(λ_i, β_i)/λ_i V_n,i²``.
Out-of-plane blade-root moment ``M_i = r_c k_f q_i`` [N m]; the output ``wind_blade_i`` is the out-of-plane local
wind U_i cos θ_t. Gravity, edgewise and tower motion and the tilt's effect on the tower shadow (blade-tower
clearance) are left out.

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

What the designs optimise, and what the numbers say
---------------------------------------------------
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

NREL 5-MW at 16 m/s, the source's conditions (steady wind, shear, tower shadow, 5° rotor up-tilt; plant and
design model both tilted): A(ψ) varies by ~5 % of its largest entry (~3 % without tilt). Feedback only, (b) is
0.06 % and (c) 1.4 % worse than (a) on the transient criterion, collective 43 %, and all cyclic designs cut the
1P root-moment p2p to ~0.39x collective at ~2.9x the pitch duty. With the closed-loop feed-forward the 1P p2p is
~0.045x collective at ~3.7x the duty; on the orbit cost (b) is 0.12 % and (c) 0.10 % above (a); (a) and (b) are
~1 % apart in 1P p2p; (c), more aggressive at equal weights, has ~4.5 % lower 1P p2p at 0.5 % more duty, and at
*equal duty* (on (a)'s traced load/duty trade-off) +0.5 % (sign not robust: +0.3 % without tilt, −0.3 % at half
the shear). The source found (c) slightly worse; here all three are within ~1 % by every measure, because the
model's periodic content is small. In turbulent sheared wind
(:func:`windcontrol.tuning.cyclic.turbulent_loads`, Kaimal records uniform over the rotor), where the feedback
gains matter, the source's feedback-only designs order (a) < (b) < (c) on the RMS root moment and on the
criterion (a few tenths of a per cent, at equal duty for (c); the m = 10 DEL mostly too, but not on every set of
records); with the feed-forward, (c)'s RMS root moment is above (a)'s and (b)'s
within a fraction of it, but (c)'s DEL (m = 10) is lower (it attenuates the deterministic 1P a little more).
Consistent over records only for long ones (200 s). At the 16 m/s trim pitch (~11.6°) the table's c_T falls
with λ, so the tilted rotor's advancing blade (ψ_i = π/2) carries *less* thrust: the tilt's 1P partly offsets
that of the horizontal shear κ > 0 (collective 1P p2p 4.18 MN m with tilt, 4.29 without).
:func:`estimate_shear` reconstructs V_s, V_c of V(t, ψ) = V_0 + V_s sin ψ + V_c cos ψ from the blade-root moments;
:func:`fit_shear` turns them into a design model (α, κ) for the cyclic law.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.control.lq import lqr
from windcontrol.errors import ConfigError, DataError, DesignError
from windcontrol.linear.operating import operating_schedule
from windcontrol.models.plant import Plant, rk4

__all__ = ["IPCParams", "ipc_plant", "IPCDesign", "PeriodicGainController", "linear_periodic", "periodic_lqr",
           "sampled_lqr", "averaged_lqr", "collective_lqr", "blade_load_metrics", "estimate_shear",
           "wind_harmonics", "fit_shear", "linear_lq_cost", "forced_lq_cost", "orbit_metrics", "lq_weights",
           "stage_cost", "check_inflow", "check_feedforward", "periodic_trim", "IPC_WEIGHTS", "DEFAULT_TILT",
           "STATE_NAMES", "INPUT_NAMES", "OUTPUT_NAMES"]

Array = jax.Array
_log = logging.getLogger(__name__)
_TWO_PI = 2.0 * math.pi
STATE_NAMES = ("azimuth", "omega_r", "pitch_1", "pitch_2", "pitch_3", "flap_1", "flap_2", "flap_3", "flap_rate_1",
               "flap_rate_2", "flap_rate_3")
INPUT_NAMES = ("pitch_cmd_1", "pitch_cmd_2", "pitch_cmd_3")
OUTPUT_NAMES = ("omega_r", "root_moment_1", "root_moment_2", "root_moment_3", "wind_blade_1", "wind_blade_2",
                "wind_blade_3")
IPC_WEIGHTS = {"omega": 0.05, "moment": 2.0e5, "pitch": math.radians(1.0)}


@dataclass(frozen=True)
class IPCParams:
    """Parameters of the individual-pitch model (pytree; SI units).

    cp_model; radius R [m]; rho [kg/m³]; inertia J_t + J_g [kg m²]; torque_gen constant generator torque [N m]
    (low-speed side); pitch_tau [s]; pitch_min, pitch_max [rad]; flap_mass [kg]; flap_stiffness [N/m]; flap_damping
    [N s/m]; r_c aerodynamic centre [m]; hub_height H [m]; shear α [-]; shear_h κ [-]; shadow depth s [-];
    shadow_width w [rad]; tilt θ_t shaft up-tilt [rad].
    """

    cp_model: Any
    radius: float
    rho: float
    inertia: float
    torque_gen: float
    pitch_tau: float
    pitch_min: float
    pitch_max: float
    flap_mass: float
    flap_stiffness: float
    flap_damping: float
    r_c: float
    hub_height: float
    shear: float
    shear_h: float
    shadow: float
    shadow_width: float
    tilt: float = 0.0


jax.tree_util.register_dataclass(IPCParams, data_fields=list(IPCParams.__dataclass_fields__), meta_fields=[])


def _blade_wind(psi_i: Array, v: Array, p: IPCParams) -> Array:
    """The local horizontal free-stream wind U_i at the blade's aerodynamic centre [m/s] (before the tilt
    projection)."""
    z = (p.hub_height + p.r_c * jnp.cos(p.tilt) * jnp.cos(psi_i)) / p.hub_height
    dpsi = jnp.mod(psi_i - math.pi + math.pi, _TWO_PI) - math.pi
    shadow = 1.0 - p.shadow * jnp.exp(-((dpsi / p.shadow_width) ** 2))
    return v * (z**p.shear + p.shear_h * p.r_c * jnp.sin(psi_i) / p.radius) * shadow


def _loads(x: Array, v: Array, p: IPCParams) -> tuple[Array, Array, Array]:
    psi_i = x[0] + jnp.array([0.0, _TWO_PI / 3, 2 * _TWO_PI / 3])
    ui = _blade_wind(psi_i, v, p)
    vi = ui * jnp.cos(p.tilt) - x[8:11]
    lam = (x[1] + ui * jnp.sin(p.tilt) * jnp.sin(psi_i) / p.r_c) * p.radius / vi  # bit-exact old λ at tilt 0
    beta = x[2:5]
    cp = jax.vmap(p.cp_model.cp)(lam, beta)
    ct = jax.vmap(p.cp_model.ct)(lam, beta)
    q = 0.5 * p.rho * math.pi * p.radius**3 * cp / lam * vi**2 / 3.0
    f = 0.5 * p.rho * math.pi * p.radius**2 * ct * vi**2 / 3.0
    return q, f, vi


def _ipc_f(x, u, d, p: IPCParams):
    q, f, _ = _loads(x, d[0], p)
    dw = (jnp.sum(q) - p.torque_gen) / p.inertia
    db = (jnp.clip(u, p.pitch_min, p.pitch_max) - x[2:5]) / p.pitch_tau
    acc = (f - p.flap_damping * x[8:11] - p.flap_stiffness * x[5:8]) / p.flap_mass
    return jnp.concatenate([x[1:2], dw[None], db, x[8:11], acc])


def _ipc_h(x, u, d, p: IPCParams):
    _, _, vi = _loads(x, d[0], p)
    return jnp.concatenate([x[1:2], p.r_c * p.flap_stiffness * x[5:8], vi + x[8:11]])


DEFAULT_TILT = math.radians(5.0)  # NREL 5-MW shaft tilt (Jonkman et al. 2009) [rad]


def _turbine_tilt(turbine: Any) -> float:
    """The turbine file's shaft tilt [rad] (``spec.rotor.shaft_tilt``) where it has one, else :data:`DEFAULT_TILT`."""
    rotor = getattr(getattr(turbine, "spec", None), "rotor", None)
    t = getattr(rotor, "shaft_tilt", None)
    return DEFAULT_TILT if t is None else float(t)


def ipc_plant(turbine: Any, *, shear: float = 0.2, shear_h: float = 0.05, shadow: float = 0.1,
              shadow_width: float = 0.25, flap_frequency: float = 2 * math.pi * 0.7, flap_mass: float = 4000.0,
              flap_zeta: float = 0.005, r_c_ratio: float = 0.7, tilt: float | None = None) -> Plant:
    """The individual-pitch model of ``turbine`` (see the module docstring) as a :class:`Plant`.

    Parameters
    ----------
    turbine : Turbine  with a cp/ct table
    shear : vertical power-law exponent α [-];  shear_h : horizontal linear shear κ (across the radius) [-]
    shadow : tower-shadow depth [-];  shadow_width : its azimuthal half-width [rad]
    flap_frequency : first flap frequency [rad/s];  flap_mass : its modal mass [kg];  flap_zeta : structural damping
    r_c_ratio : aerodynamic centre / radius [-]
    tilt : shaft up-tilt θ_t [rad]; None: the turbine's ``shaft_tilt`` where its rotor section has one, else
        :data:`DEFAULT_TILT` (5°, NREL 5-MW); 0 gives the untilted model

    Raises
    ------
    ConfigError
        Non-finite or out-of-range values (named).
    """
    for name, v, lo in (("shear", shear, 0.0), ("shadow", shadow, 0.0), ("flap_zeta", flap_zeta, 0.0)):
        if not (math.isfinite(v) and v >= lo):
            raise ConfigError(f"{name}: expected a finite value >= {lo:g} [-], found {v!r}")
    for name, v in (("shadow_width", shadow_width), ("flap_frequency", flap_frequency), ("flap_mass", flap_mass),
                    ("r_c_ratio", r_c_ratio)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{name}: expected a positive finite value, found {v!r}")
    if not math.isfinite(shear_h) or shadow >= 1.0 or r_c_ratio > 1.0:
        raise ConfigError(f"shear_h/shadow/r_c_ratio: expected finite κ, depth < 1 and r_c ≤ R, found "
                          f"{shear_h!r}/{shadow!r}/{r_c_ratio!r}")
    if tilt is None:
        tilt = _turbine_tilt(turbine)
    if not (isinstance(tilt, int | float) and math.isfinite(tilt) and abs(tilt) < 0.5 * math.pi):
        raise ConfigError(f"tilt: expected a finite shaft tilt with |tilt| < π/2 [rad], found {tilt!r}")
    tp = turbine.params
    k = flap_mass * flap_frequency**2
    p = IPCParams(tp.cp_model, tp.radius, tp.rho, tp.J_t + tp.J_g, turbine.rated_torque,
                  2 * tp.pitch_zeta / tp.pitch_omega, tp.pitch_min, tp.pitch_max, flap_mass, k,
                  2 * flap_zeta * math.sqrt(k * flap_mass), r_c_ratio * tp.radius, turbine.hub_height, shear, shear_h,
                  shadow, shadow_width, float(tilt))
    su = ("rad", "rad/s", "rad", "rad", "rad", "m", "m", "m", "m/s", "m/s", "m/s")
    return Plant(f"{turbine.name}/ipc", p, _ipc_f, _ipc_h, STATE_NAMES, INPUT_NAMES, ("wind",), OUTPUT_NAMES, su,
                 ("rad",) * 3, ("m/s",), ("rad/s", "N m", "N m", "N m", "m/s", "m/s", "m/s"))


# ------------------------------------------------------------------------------------------------------
# Periodic linearisation and the three gain designs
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


@jax.jit
def _jac_psi(p: IPCParams, xbars: Array, us: Array, v: Array, psis: Array) -> tuple[Array, Array]:
    """A(ψ_j), B(ψ_j) at the states ``xbars`` (n, 10) and inputs ``us`` (n, 3) along an orbit."""
    def one(psi, xbar, u):
        f = lambda xb, uu: _ipc_f(jnp.concatenate([psi[None], xb]), uu, v[None], p)[1:]  # noqa: E731
        return jax.jacfwd(f, argnums=(0, 1))(xbar, u)

    return jax.vmap(one)(psis, xbars, us)


_N_ORBIT = 1152  # RK4 steps per revolution of the periodic trim (divisible by 4, 8, 12, 72, 144, 288, 576)


def _law(psi: Array, xb: Array, law: tuple[Array, Array, Array, Array]) -> Array:
    """u = β* + u_ff(ψ) − K(ψ)(x̄ − x̄_ref), the tables interpolated linearly in ψ as in the controller."""
    K, uff, xref, beta = law
    n = K.shape[0]
    s = jnp.mod(psi, _TWO_PI) * n / _TWO_PI
    i = jnp.floor(s).astype(jnp.int32) % n
    a = s - jnp.floor(s)
    return (beta + uff[i] * (1 - a) + uff[(i + 1) % n] * a
            - (K[i] * (1 - a) + K[(i + 1) % n] * a) @ (xb - xref))


def _law_orbit(p: IPCParams, v: Array, x0: Array, law: tuple[Array, Array, Array, Array]
               ) -> tuple[Array, tuple[Array, Array]]:
    """One revolution of the non-linear model under the (continuous, unclipped) ``law``, integrated in the azimuth
    domain (dx̄/dψ = f̄/ω, RK4, ``_N_ORBIT`` steps) from x̄(0) = x0; returns x̄(2π) and (x̄(ψ_j), u(ψ_j))."""
    h = _TWO_PI / _N_ORBIT

    def g(psi, xb):
        return _ipc_f(jnp.concatenate([psi[None], xb]), _law(psi, xb, law), v[None], p)[1:] / xb[0]

    def step(xb, j):
        psi = h * j
        return rk4(lambda c, x: g(psi + c * h, x), xb, h), (xb, _law(psi, xb, law))

    return jax.lax.scan(step, x0, jnp.arange(_N_ORBIT, dtype=jnp.float64))


def _orbit(p: IPCParams, v: Array, z: Array) -> tuple[Array, Array]:
    """One revolution at constant collective pitch β = z[7] from z = [ω, q_1..3, q̇_1..3, β] at ψ = 0; returns
    x̄(2π) and x̄(ψ_j)."""
    beta = z[7] * jnp.ones(3)
    x0 = jnp.concatenate([z[:1], beta, z[1:7]])
    x_end, (traj, _) = _law_orbit(p, v, x0, (jnp.zeros((1, 3, 10)), jnp.zeros((1, 3)), x0, beta))
    return x_end, traj


#: the orbits evaluated outside a Newton step (compiled once per shape, not re-traced per call)
_law_orbit_jit = jax.jit(_law_orbit)
_orbit_jit = jax.jit(_orbit)


@jax.jit
def _law_orbit_newton_step(p: IPCParams, v: Array, x0: Array, law: tuple[Array, Array, Array, Array]
                           ) -> tuple[Array, Array]:
    """One Newton step on the periodicity residual x̄(2π) − x̄(0) of the closed loop (forward-difference Jacobian,
    one vmapped pass over x0 and its 10 perturbations)."""
    dx = 1e-7 * jnp.maximum(jnp.abs(x0), 1e-3)
    Z = jnp.concatenate([x0[None], x0[None] + jnp.diag(dx)])
    R = jax.vmap(lambda z: _law_orbit(p, v, z, law)[0] - z)(Z)
    J = ((R[1:] - R[0]) / dx[:, None]).T
    return x0 - jnp.linalg.solve(J, R[0]), R[0]


def _closed_loop_orbit(p: IPCParams, wind: float, x0: np.ndarray, law: tuple[Any, Any, Any, Any], *,
                       tol: float = 1e-10, max_iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """The 2π-periodic motion x̄_c(ψ), u_c(ψ) (``_N_ORBIT`` samples) of the non-linear model closed by ``law`` (see
    :func:`_law`), by Newton shooting from ``x0``. Raises DesignError without convergence."""
    law = tuple(jnp.asarray(a) for a in law)
    z, r = jnp.asarray(x0), np.full(10, np.inf)
    for _ in range(max_iterations):
        z, r = _law_orbit_newton_step(p, jnp.float64(wind), z, law)
        if not np.all(np.isfinite(np.asarray(z))):
            break
        if np.max(np.abs(np.asarray(r)) / np.maximum(np.abs(np.asarray(z)), 1.0)) <= tol:
            _, (traj, us) = _law_orbit_jit(p, jnp.float64(wind), z, law)
            return np.asarray(traj), np.asarray(us)
    raise DesignError(f"feedforward: expected a periodic closed-loop orbit within {max_iterations} Newton steps, "
                      f"found a residual of {np.max(np.abs(np.asarray(r))):.3g}")


_FREE = np.array([0, 4, 5, 6, 7, 8, 9])  # x̄ entries solved for periodicity (the pitch states equal β)


@jax.jit
def _orbit_newton_step(p: IPCParams, v: Array, w_ref: Array, z: Array) -> tuple[Array, Array]:
    """One Newton step on the periodicity residual; the Jacobian by forward differences (one vmapped pass of the
    orbit over z and its 8 perturbations — a fraction of the compile time of ``jax.jacfwd`` through the scan; the
    Newton iteration only needs it approximately)."""
    dz = 1e-7 * jnp.maximum(jnp.abs(z), 1e-3)
    Z = jnp.concatenate([z[None], z[None] + jnp.diag(dz)])

    def residual(zz):
        x_end, traj = _orbit(p, v, zz)
        return jnp.concatenate([(x_end - traj[0])[_FREE], jnp.mean(traj[:, 0], keepdims=True) - w_ref])

    R = jax.vmap(residual)(Z)
    J = ((R[1:] - R[0]) / dz[:, None]).T
    return z - jnp.linalg.solve(J, R[0]), R[0]


def periodic_trim(plant: Plant, turbine: Any, wind: float, n_psi: int = 72, *, tol: float = 1e-10,
                  max_iterations: int = 30) -> tuple[np.ndarray, float, float]:
    """The periodic trim of the individual-pitch model in its own (sheared, shadowed) inflow.

    The collective pitch β* and the initial state are found by Newton shooting (one revolution integrated in the
    azimuth domain, RK4 with 1152 steps; forward-difference Jacobian) such that the motion at constant pitch
    β* is 2π-periodic in ψ and its azimuth-mean rotor speed is the rated speed of the operating schedule. The
    solution is cached per (params object, turbine object, wind, settings).

    Parameters
    ----------
    n_psi : azimuth samples of the returned trim [-];  tol : Newton tolerance on the periodicity residual [SI]
    max_iterations : Newton steps [-]

    Returns
    -------
    X (n_psi, 10) : the trim x̄*(ψ_j) on ψ_j = 2πj/n_psi [SI] (linear periodic interpolation where n_psi does not
    divide 1152); β* [rad]; the rated rotor speed [rad/s].

    Raises
    ------
    DesignError
        Below-rated wind (named), or no convergence within ``max_iterations``.
    """
    _check_n(n_psi)
    traj, beta, w = _orbit_solution(plant, turbine, wind, tol, max_iterations)
    return _sample(traj, n_psi), beta, w


_ORBIT_CACHE: dict[tuple[int, int, float, float, int], tuple[Any, Any, tuple[np.ndarray, float, float]]] = {}


def _orbit_solution(plant: Plant, turbine: Any, wind: float, tol: float = 1e-10, max_iterations: int = 30
                    ) -> tuple[np.ndarray, float, float]:
    """Cached (per params object, turbine object, wind and settings: the designs ask for it many times)."""
    key = (id(plant.params), id(turbine), float(wind), float(tol), int(max_iterations))
    hit = _ORBIT_CACHE.get(key)
    if hit is not None and hit[0] is plant.params and hit[1] is turbine:
        return hit[2]
    res = _solve_orbit(plant, turbine, wind, tol, max_iterations)
    if len(_ORBIT_CACHE) >= 16:
        _ORBIT_CACHE.pop(next(iter(_ORBIT_CACHE)))
    _ORBIT_CACHE[key] = (plant.params, turbine, res)
    return res


def _solve_orbit(plant: Plant, turbine: Any, wind: float, tol: float, max_iterations: int
                 ) -> tuple[np.ndarray, float, float]:
    xb, u, w = _trim(plant, turbine, wind)
    p = plant.params
    z = jnp.asarray(np.concatenate([[w], xb[4:10], [u[0]]]))
    r = np.full(8, np.inf)
    for it in range(max_iterations):
        z, r = _orbit_newton_step(p, jnp.float64(wind), jnp.float64(w), z)
        if not np.all(np.isfinite(np.asarray(z))):
            raise DesignError("periodic_trim: the Newton shooting for the periodic trim diverged")
        if np.max(np.abs(np.asarray(r))) <= tol:
            _log.debug("periodic trim: residual %.3g after %d Newton steps", float(np.max(np.abs(r))), it + 1)
            break
    else:
        raise DesignError(f"periodic_trim: expected a periodic trim within {max_iterations} Newton steps, found a "
                          f"residual of {np.max(np.abs(np.asarray(r))):.3g}")
    _, traj = _orbit_jit(p, jnp.float64(wind), z)
    return np.asarray(traj), float(z[7]), w


def _trim(plant: Plant, turbine: Any, wind: float) -> tuple[np.ndarray, np.ndarray, float]:
    sch = operating_schedule(turbine, [wind])
    if sch.region[0] != "3":
        raise DesignError(f"wind: expected an above-rated wind for the cyclic-pitch model, found {wind:g} m/s "
                          f"(region {sch.region[0]})")
    w, beta = float(sch.omega_r[0]), float(sch.pitch[0])
    p = plant.params
    uniform = replace(p, shear=0.0, shear_h=0.0, shadow=0.0, tilt=0.0)
    x = np.zeros(11)
    x[1], x[2:5] = w, beta
    _, f, _ = _loads(jnp.asarray(x), jnp.float64(wind), uniform)
    x[5:8] = np.asarray(f) / p.flap_stiffness
    return x[1:], np.full(3, beta), w


_INFLOWS = ("uniform", "sheared")


def check_inflow(inflow: str) -> str:
    """``inflow`` if it names a design model ("uniform" or "sheared"), else ConfigError."""
    if inflow not in _INFLOWS:
        raise ConfigError(f"inflow: expected one of {_INFLOWS}, found {inflow!r}")
    return inflow


def linear_periodic(plant: Plant, turbine: Any, wind: float, n_psi: int, inflow: str = "sheared"
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """A(ψ_j) (n_psi, 10, 10), B(ψ_j) (n_psi, 10, 3) at ψ_j = 2πj/n_psi, plus the regulation set point x̄_ref (10,),
    the trim input u* (3,) [rad] and the rotor speed Ω [rad/s].

    ``inflow="sheared"`` (the design model): Jacobians along the periodic trim x̄*(ψ), β* of :func:`periodic_trim`
    in the model's sheared, shadowed inflow; x̄_ref is the azimuth mean of x̄*(ψ) (rated speed, β*, the mean flap
    deflection), i.e. the constant load target the 1P part of the trim is to be regulated to.
    ``inflow="uniform"`` (for comparison; the earlier design model): one constant trim, that of uniform, untilted
    wind V, with the Jacobians evaluated there (the blade-local winds V_i(ψ) and the tilt enter, the state does not
    vary with ψ). The periodic trim includes the tilt.
    """
    check_inflow(inflow)
    if inflow == "uniform":
        xbar, u, w = _trim(plant, turbine, wind)
        X = np.repeat(xbar[None], n_psi, axis=0)
    else:
        X, beta, w = periodic_trim(plant, turbine, wind, n_psi)
        u = np.full(3, beta)
        xbar = _orbit_solution(plant, turbine, wind)[0].mean(0)
    A, B = _jacobians_on_grid(plant.params, wind, X, np.broadcast_to(u, (n_psi, 3)))
    return A, B, xbar, u, w


def _jacobians_on_grid(p: IPCParams, wind: float, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A(ψ_j), B(ψ_j) at the orbit samples X (n, 10), U (n, 3) on ψ_j = 2πj/n."""
    n = X.shape[0]
    A, B = _jac_psi(p, jnp.asarray(X), jnp.asarray(U), jnp.float64(wind), jnp.asarray(_TWO_PI * np.arange(n) / n))
    return np.asarray(A), np.asarray(B)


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
    q[0] = w["omega"] ** -2
    q[4:7] = (kq / w["moment"]) ** 2
    q[1:4] = 1e-3 * w["pitch"] ** -2
    return np.diag(q), np.eye(3) * w["pitch"] ** -2


def _check_n(n_psi: int, name: str = "n_psi") -> int:
    if not (isinstance(n_psi, int) and n_psi >= 4):
        raise ConfigError(f"{name}: expected an integer >= 4 azimuth samples, found {n_psi!r}")
    return n_psi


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


def _sample(traj: np.ndarray, n: int) -> np.ndarray:
    """A ``_N_ORBIT``-sample periodic orbit (N, ...) on ψ_j = 2πj/n (linear periodic interpolation where n does not
    divide it)."""
    s = np.arange(n) * _N_ORBIT / n
    i0 = np.floor(s).astype(int) % _N_ORBIT
    a = (s - np.floor(s)).reshape((-1,) + (1,) * (traj.ndim - 1))
    return traj[i0] * (1 - a) + traj[(i0 + 1) % _N_ORBIT] * a


def _lti_costate(Acl: np.ndarray, g: np.ndarray, omega: float) -> np.ndarray:
    """The periodic costate λ(ψ_j) (n, 10) of −λ̇ = A_clᵀλ + g(ψ), ψ = Ω t, for a *constant* (stable) closed loop
    A_cl and the periodic forcing g sampled on ψ_j = 2πj/n, harmonic by harmonic: λ_k = −(A_clᵀ + jkΩ I)⁻¹ g_k
    (all harmonics of the grid; the Nyquist one taken as real)."""
    n = g.shape[0]
    G = np.fft.fft(g, axis=0)
    k = np.fft.fftfreq(n, 1.0 / n)
    eye = np.eye(Acl.shape[0])
    L = np.stack([-np.linalg.solve(Acl.T + 1j * kk * omega * eye, Gk) for kk, Gk in zip(k, G, strict=True)])
    return np.real(np.fft.ifft(L, axis=0))


@dataclass
class _Settings:
    n_psi: int
    n_samples: int = 12
    substeps: int = 4
    tol: float = 1e-8
    max_revolutions: int = 200


def _solve_law(method: str, p: IPCParams, wind: float, w: float, Q: np.ndarray, R: np.ndarray, X: np.ndarray,
               U: np.ndarray, xref: np.ndarray, beta: float, forced: bool, st: _Settings, warm: Any
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, Any]:
    """One design by ``method`` on the linearisation along the orbit (X, U) (``_N_ORBIT`` samples).

    In deviations δ = x̄ − X(ψ), v = u − U(ψ) the linear model is δ̇ = A(ψ)δ + B(ψ)v; with ``forced`` the
    criterion is ∫ (δ + r)ᵀQ(δ + r) + (v + s)ᵀR(v + s) dt, r = X − x̄_ref, s = U − β*, whose optimum is
    v = −s − K(ψ)δ − R⁻¹Bᵀλ, −λ̇ = (A − BK)ᵀλ + Q r − P B s (λ periodic; p = Pδ + λ), i.e.
    u = β* + u_ff(ψ) − K(ψ)(x̄ − x̄_ref) with u_ff = K r − R⁻¹Bᵀλ. Without ``forced``, u_ff = 0.
    Returns K (n_psi, 3, 10), u_ff (n_psi, 3), the Riccati solution(s), the revolutions (periodic) and a warm start.
    """
    n_psi = st.n_psi
    ng = {"periodic": n_psi * 2 * st.substeps, "sampled": st.n_samples}.get(method, n_psi)
    Xg, Ug = _sample(X, ng), _sample(U, ng)
    A, B = _jacobians_on_grid(p, wind, Xg, Ug)
    r = _sample(X, n_psi) - xref[None]
    s = _sample(U, n_psi) - beta
    if not forced:
        r, s = np.zeros_like(r), np.zeros_like(s)
    Ri = np.linalg.inv(R)
    if method == "periodic":
        rg, sg = (Xg - xref[None], Ug - beta) if forced else (np.zeros_like(Xg), np.zeros_like(Ug))
        Ps, lams, rev = _periodic_riccati(A, B, Q, R, w, rg @ Q, np.einsum("kij,kj->ki", B, sg), st, warm)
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
        sgrid = np.arange(n_psi) * ng / n_psi
        i0 = np.floor(sgrid).astype(int) % ng
        i1 = (i0 + 1) % ng
        a = (sgrid - np.floor(sgrid))[:, None]
        K = Ks[i0] * (1 - a[:, :, None]) + Ks[i1] * a[:, :, None]
        if not forced:
            return K, np.zeros((n_psi, 3)), Ss, 0, None
        Bi = B[i0] * (1 - a[:, :, None]) + B[i1] * a[:, :, None]
        lam = np.array([_lti_costate(A[i] - B[i] @ Ks[i], r @ Q - (s @ B[i].T) @ Ss[i], w) for i in range(ng)])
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
    lam = _lti_costate(Ab - Bc @ res.K, r @ Q - (sc @ Bc.T) @ res.S, w)
    uff = (r @ res.K.T - lam @ (Bc @ np.linalg.inv(Rc))) @ G.T
    return K, uff, res.S[None], 0, None


@partial(jax.jit, static_argnums=4)
def _riccati_revolution(coeffs: tuple[Array, ...], P: Array, lam: Array, h: Array, substeps: int
                        ) -> tuple[Array, Array, Array, Array]:
    """One revolution of :func:`_periodic_riccati`'s backward RK4 (``lax.scan`` over the steps j = N … 1, fine
    index 2j ~ ψ at step j, nodes 2j, 2j − 1, 2j − 2); returns P, λ at ψ = 0 and P(ψ_i), λ(ψ_i) on the n_psi grid."""
    A, BRB, Q, Qr, Bs = coeffs
    n_fine = A.shape[0]
    n_steps = n_fine // 2

    def rhs(P, lam, k):  # d(P, λ)/d(−t)
        return (A[k].T @ P + P @ A[k] - P @ BRB[k] @ P + Q,
                (A[k] - BRB[k] @ P).T @ lam + Qr[k] - P @ Bs[k])

    def step(z, j):
        idx = {0.0: (2 * j) % n_fine, 0.5: 2 * j - 1, 1.0: 2 * j - 2}  # fine index of each RK4 stage node
        P, lam = rk4(lambda c, zz: rhs(zz[0], zz[1], idx[c]), z, h)
        P = 0.5 * (P + P.T)
        return (P, lam), (P, lam)

    (P, lam), (Pj, lamj) = jax.lax.scan(step, (P, lam), jnp.arange(n_steps, 0, -1))
    # step j's result is ψ sample (j − 1)/substeps when (j − 1) % substeps == 0: rows N−1−(j−1) of the scan output
    keep = jnp.arange(0, n_steps, substeps)  # j − 1 = 0, substeps, …
    return P, lam, Pj[n_steps - 1 - keep], lamj[n_steps - 1 - keep]


def _periodic_riccati(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, w: float, Qr: np.ndarray,
                      Bs: np.ndarray, st: _Settings, warm: Any) -> tuple[np.ndarray, np.ndarray, int]:
    """Backward RK4 of −Ṗ = AᵀP + PA − PBR⁻¹BᵀP + Q and −λ̇ = (A − BR⁻¹BᵀP)ᵀλ + Q r − P B s on the fine grid
    (index 2j at step j) until both are periodic; P(ψ_j), λ(ψ_j) on the n_psi grid and the revolutions."""
    n_psi, substeps = st.n_psi, st.substeps
    Ri = np.linalg.inv(R)
    BRB = np.einsum("kij,jl,kml->kim", B, Ri, B)
    h = (_TWO_PI / w) / (n_psi * substeps)  # time per RK4 step [s]
    P0 = lqr(A.mean(0), B.mean(0), Q, R).S
    rate = 2.0 * np.max(np.abs(np.linalg.eigvals(A.mean(0) - B.mean(0) @ Ri @ B.mean(0).T @ P0)))
    if h * rate > 2.5:  # RK4's real stability limit is 2.79; P evolves at twice the closed loop's fastest rate
        raise ConfigError(f"substeps: expected RK4 steps short enough for the Riccati equation (h·2|λ_max| <= 2.5), "
                          f"found h = {h:.3g} s with |λ_max| = {rate / 2:.3g} 1/s (n_psi={n_psi}, "
                          f"substeps={substeps}); raise substeps or n_psi")
    forced = bool(np.any(Qr != 0.0) or np.any(Bs != 0.0))

    P, lam = (P0, np.zeros(10)) if warm is None else (warm[0].copy(), warm[1].copy())
    coeffs = tuple(jnp.asarray(a) for a in (A, BRB, Q, Qr, Bs))
    for revolution in range(1, st.max_revolutions + 1):
        P_start, lam_start = P, lam
        P, lam, Ps, lams = (np.asarray(a) for a in _riccati_revolution(coeffs, jnp.asarray(P), jnp.asarray(lam),
                                                                      jnp.float64(h), substeps))
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(lam))):
            raise DesignError("periodic_lqr: the Riccati differential equation diverged")
        # λ ~ P r: changes below 1e-9 of max|P| (per unit offset) are round-off of a (near) zero forcing
        dlam = np.max(np.abs(lam - lam_start)) / max(np.max(np.abs(lam)), 1e-9 * np.max(np.abs(P)))
        if np.max(np.abs(P - P_start)) <= st.tol * np.max(np.abs(P)) and (not forced or dlam <= st.tol):
            return Ps, lams, revolution
    raise DesignError(f"periodic_lqr: expected a periodic Riccati solution within {st.max_revolutions} revolutions, "
                      f"found a change of {np.max(np.abs(P - P_start)) / np.max(np.abs(P)):.3g}")


def _design(method: str, plant: Plant, turbine: Any, wind: float, weights: dict[str, float] | None, inflow: str,
            feedforward: str, st: _Settings, ff_tol: float = 1e-7, max_iterations: int = 40) -> IPCDesign:
    """The design by ``method`` with the ``feedforward`` variant (see :func:`periodic_lqr`)."""
    _check_n(st.n_psi)
    _check_n(st.n_samples, "n_samples")
    ff = check_feedforward(feedforward, check_inflow(inflow))
    Q, R = lq_weights(plant, weights)
    p = plant.params
    if inflow == "uniform":
        xref, u, w = _trim(plant, turbine, wind)
        beta = float(u[0])
        X, U = np.repeat(xref[None], _N_ORBIT, axis=0), np.full((_N_ORBIT, 3), beta)
    else:
        X, beta, w = _orbit_solution(plant, turbine, wind)
        xref, U = X.mean(0), np.full((_N_ORBIT, 3), beta)
    K, uff, P, rev, warm = _solve_law(method, p, wind, w, Q, R, X, U, xref, beta, ff != "none", st, None)
    it = 0
    if ff == "closed-loop":
        for it in range(1, max_iterations + 1):  # noqa: B007
            X, U = _closed_loop_orbit(p, wind, X[0], (K, uff, xref, np.full(3, beta)))
            K, uff_new, P, rev, warm = _solve_law(method, p, wind, w, Q, R, X, U, xref, beta, True, st, warm)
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
    the non-linear periodic problem, so (a) is then a stationary point of :func:`nonlinear_forced_cost`; (b) and (c)
    settle on their own approximations. The feed-forward needs ``inflow="sheared"``.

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
        u = jnp.clip(_law(measurement[0], measurement[1:], (K, uff, xs, us)), lim[0], lim[1])
        u_prev = jnp.where(state[1] > 0, state[0], u)
        u = u_prev + jnp.clip(u - u_prev, -lim[2] * self.dt, lim[2] * self.dt)
        return (u, jnp.ones(())), u

    def initial_plant_state(self, plant: Plant, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """The design trim (ψ = 0)."""
        return np.concatenate([[0.0], self.design.x_trim]), self.design.u_trim.copy()


# ------------------------------------------------------------------------------------------------------
# Metrics, the rotor as a sensor, comparison
# ------------------------------------------------------------------------------------------------------
def _p2p_1p(m: np.ndarray, psi_i: np.ndarray, wt: np.ndarray | None = None) -> float:
    """Peak-to-peak [N m] of the 1P harmonic of a blade's moment ``m`` over its azimuth ``psi_i`` [rad] (time
    weights ``wt`` summing to 1; default uniform)."""
    wt = np.full(m.size, 1.0 / m.size) if wt is None else wt
    return 2.0 * abs(2.0 * np.sum(wt * (m - np.sum(wt * m)) * np.exp(-1j * psi_i)))


def blade_load_metrics(result: Any, t_from: float) -> dict[str, float]:
    """1P and total peak-to-peak of the out-of-plane root moments [N m] and pitch duty (mean |β̇|) [rad/s] for
    ``t ≥ t_from`` [s] (averaged over the blades)."""
    sel = np.asarray(result.time) >= t_from
    psi = np.asarray(result["azimuth"])[sel]
    dt = float(np.diff(result.time[:2])[0])
    p2p, amp1, duty = [], [], []
    for i in range(3):
        m = np.asarray(result[f"root_moment_{i + 1}"])[sel]
        amp1.append(_p2p_1p(m, psi + _TWO_PI * i / 3))
        p2p.append(float(m.max() - m.min()))
        duty.append(float(np.mean(np.abs(np.diff(np.asarray(result[f"pitch_{i + 1}"])[sel]))) / dt))
    return {"p2p_1p": float(np.mean(amp1)), "p2p": float(np.mean(p2p)), "pitch_duty": float(np.mean(duty))}


def wind_harmonics(plant: Plant, wind: float, n: int = 3600) -> tuple[float, float, float]:
    """V_0, V_s, V_c [m/s]: the mean and the 1P Fourier coefficients of the blade-local wind V(ψ) of the model."""
    psi = _TWO_PI * np.arange(n) / n
    v = np.asarray(jax.vmap(lambda s: _blade_wind(s, jnp.float64(wind), plant.params))(jnp.asarray(psi)))
    return float(v.mean()), float(2 * np.mean(v * np.sin(psi))), float(2 * np.mean(v * np.cos(psi)))


def fit_shear(plant: Plant, wind: float, vs: float, vc: float, *, tol: float = 1e-9, max_iterations: int = 30
              ) -> Plant:
    """The rotor as a sensor, closed: a copy of ``plant`` whose vertical shear exponent α and horizontal shear κ
    reproduce the 1P coefficients V_s, V_c [m/s] of the blade-local wind at ``wind`` [m/s] (e.g. from
    :func:`estimate_shear`), tower shadow, tilt and everything else kept — the design model for a cyclic-pitch
    law when the shear is measured rather than known. Newton on (α, κ) with a forward-difference Jacobian (the map
    is smooth and nearly diagonal: V_s ∝ κ, V_c grows with α).

    Parameters
    ----------
    wind : hub wind [m/s];  vs, vc : target V_s, V_c [m/s];  tol : on |V(α, κ) − target| [m/s]

    Raises
    ------
    DataError
        Non-finite targets; a fit outside the model's range (α < 0); no convergence within ``max_iterations``.
    """
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in (wind, vs, vc)) or wind <= 0:
        raise DataError(f"wind, vs, vc: expected a positive wind and finite shear terms [m/s], found "
                        f"{wind!r}, {vs!r}, {vc!r}")
    target = np.array([vs, vc], dtype=float)

    def harmonics(z):
        q = replace(plant, params=replace(plant.params, shear=float(z[0]), shear_h=float(z[1])))
        return np.array(wind_harmonics(q, wind)[1:]), q

    z = np.array([plant.params.shear, plant.params.shear_h], dtype=float)
    for _ in range(max_iterations):
        h, q = harmonics(z)
        r = h - target
        if np.max(np.abs(r)) <= tol:
            if z[0] < 0:
                raise DataError(f"vc: expected a vertical 1P term that a shear exponent >= 0 explains, found "
                                f"{vc:.4g} m/s (fitted α = {z[0]:.3g})")
            return q
        J = np.column_stack([(harmonics(z + dz)[0] - h) / dz[k] for k, dz in
                             enumerate(np.diag([1e-6, 1e-6]))])
        z = z - np.linalg.solve(J, r)
    raise DataError(f"vs, vc: expected shear terms the model can reproduce within {max_iterations} Newton steps, "
                    f"found a residual of {np.max(np.abs(r)):.3g} m/s")


def estimate_shear(result: Any, plant: Plant, turbine: Any, wind: float, t_from: float) -> tuple[float, float]:
    """The rotor as a sensor: V_s, V_c [m/s] from the blade-root moments (and the pitch angles).

    The multi-blade (Coleman) transform of the root moments, ``(2/3) Σ_i M_i e^{−jψ_i}``, averaged over ``t ≥
    t_from``, is the 1P phasor of the moment response; removing the measured pitch's contribution and dividing by
    the frequency response G(jΩ) of one blade's linearised flap dynamics from its local wind to its root moment
    (with aerodynamic damping, from ``jax.jacfwd`` of the model) gives the wind phasor ``V_c − j V_s``. With rotor
    up-tilt the known 1P of the tangential speed (U_0 sin θ_t sin ψ_i, U_0 the mean local wind) is removed first
    through the linearised ∂q̈/∂(ω r_c), and the out-of-plane phasor is divided by cos θ_t.

    Raises
    ------
    DataError
        Fewer than one revolution after ``t_from``.
    """
    sel = np.asarray(result.time) >= t_from
    psi = np.asarray(result["azimuth"])[sel]
    if psi.size < 2 or psi[-1] - psi[0] < _TWO_PI:
        raise DataError(f"t_from: expected at least one revolution of data after {t_from:g} s, found "
                        f"{(psi[-1] - psi[0]) if psi.size else 0.0:.3g} rad")
    A, B, xb, u, w = linear_periodic(replace(plant, params=replace(plant.params, shear=0.0, shear_h=0.0,
                                                                      shadow=0.0, tilt=0.0)), turbine, wind, 4,
                                     "uniform")
    # one blade: states (q, q̇) driven by its wind (through the q̇ column, since V_eff = V − q̇) and its pitch
    Ab = A[0][np.ix_([4, 7], [4, 7])]
    g_v = -A[0][7, 7] - plant.params.flap_damping / plant.params.flap_mass  # ∂q̈/∂V = −∂q̈/∂q̇ (aero part)
    g_b = A[0][7, 1]  # ∂q̈/∂β_1
    kq = plant.params.r_c * plant.params.flap_stiffness
    H = kq * np.linalg.solve(1j * w * np.eye(2) - Ab, np.array([0.0, 1.0]))[0]  # M per unit q̈ forcing
    phasor_m, phasor_b = 0j, 0j
    for i in range(3):
        e = np.exp(-1j * (psi + _TWO_PI * i / 3))
        phasor_m += np.mean(np.asarray(result[f"root_moment_{i + 1}"])[sel] * e)
        phasor_b += np.mean(np.asarray(result[f"pitch_{i + 1}"])[sel] * e)
    phasor_m *= 2.0 / 3.0
    phasor_b *= 2.0 / 3.0
    # known rotor up-tilt: the in-plane wind U_0 sin θ_t sin ψ_i adds to the tangential speed ω r_c (phasor
    # −j U_0 sin θ_t), acting through ∂q̈/∂(ω r_c); the rest is the out-of-plane wind U cos θ_t
    tilt = plant.params.tilt
    g_t = A[0][7, 0] / plant.params.r_c
    tilt_ph = -1j * wind_harmonics(plant, wind)[0] * math.sin(tilt) if tilt != 0.0 else 0.0
    v_ph = (phasor_m / H - g_b * phasor_b - g_t * tilt_ph) / g_v / math.cos(tilt)
    return float(-v_ph.imag), float(v_ph.real)


def linear_lq_cost(design: IPCDesign, plant: Plant, turbine: Any, x0: Any, *,
                   weights: dict[str, float] | None = None, revolutions: int = 15, n_fine: int = 576,
                   inflow: str | None = None) -> np.ndarray:
    """LQ cost ∫₀^{T_end} (x̄ᵀQx̄ + uᵀRu) dt of the linear periodic closed loop ẋ̄ = (A(ψ) − B(ψ)K(ψ)) x̄ from each
    initial deviation ``x0`` (n, 10) [SI], ψ = Ω t, with ``design``'s gain table interpolated as in
    :class:`PeriodicGainController` (no saturation, no forcing) and the design weights Q, R. A(ψ), B(ψ) are those
    of ``inflow`` (default: the design's own model; pass the other to evaluate a design on it).

    This is the criterion the three cyclic designs minimise (for the periodic design its exact value is
    x̄₀ᵀP(0)x̄₀). Integrated by RK4 with step 2T/``n_fine`` (T one revolution) over ``revolutions`` revolutions.

    Returns
    -------
    (n,) costs [-].

    Raises
    ------
    ConfigError
        ``x0`` not of shape (n, 10); ``n_fine`` not an even integer >= 8; ``revolutions`` < 1.
    """
    X = np.atleast_2d(np.asarray(x0, dtype=float))
    if X.ndim != 2 or X.shape[1] != 10 or not np.all(np.isfinite(X)):
        raise ConfigError(f"x0: expected finite initial deviations of shape (n, 10), found shape {X.shape}")
    if not (isinstance(n_fine, int) and n_fine >= 8 and n_fine % 2 == 0):
        raise ConfigError(f"n_fine: expected an even integer >= 8, found {n_fine!r}")
    if not (isinstance(revolutions, int) and revolutions >= 1):
        raise ConfigError(f"revolutions: expected an integer >= 1, found {revolutions!r}")
    A, B, _, _, w = linear_periodic(plant, turbine, design.wind, n_fine, design.inflow if inflow is None else inflow)
    Q, R = lq_weights(plant, weights)
    K = _gains_on_grid(design, n_fine)
    Acl = A - np.einsum("kij,kjl->kil", B, K)
    L = Q + np.einsum("kji,jl,klm->kim", K, R, K)
    h2 = 2.0 * (_TWO_PI / w) / n_fine  # RK4 step [s]; samples k, k+1, k+2 are its start, midpoint and end
    Xc, J = X.copy(), np.zeros(X.shape[0])
    cost = lambda xx, k: np.einsum("ni,ij,nj->n", xx, L[k % n_fine], xx)  # noqa: E731
    for _ in range(revolutions):
        for k in range(0, n_fine, 2):
            idx = {0.0: k, 0.5: (k + 1) % n_fine, 1.0: (k + 2) % n_fine}  # sample of each RK4 stage node
            # the cost integral rides along as a state (its rate does not depend on it): the stage quadrature
            Xc, J = rk4(lambda c, s, idx=idx: (s[0] @ Acl[idx[c]].T, cost(s[0], idx[c])), (Xc, J), h2)
    return J


def _table_on_grid(table: np.ndarray, n_fine: int) -> np.ndarray:
    """An azimuth table (n, ...) linearly interpolated (periodically, as the controller does) onto ψ_k = 2πk/n_fine."""
    n = table.shape[0]
    s = np.arange(n_fine) * n / n_fine
    i0 = np.floor(s).astype(int) % n
    a = (s - np.floor(s)).reshape((-1,) + (1,) * (table.ndim - 1))
    return table[i0] * (1 - a) + table[(i0 + 1) % n] * a


def _gains_on_grid(design: IPCDesign, n_fine: int) -> np.ndarray:
    """The design's gains on ψ_k = 2πk/n_fine, shape (n_fine, 3, 10)."""
    return _table_on_grid(design.K, n_fine)


def forced_lq_cost(design: IPCDesign, plant: Plant, turbine: Any, *, weights: dict[str, float] | None = None,
                   n_fine: int = 576) -> float:
    """Mean LQ cost rate [1/s] of the periodic steady state of the *forced* linear problem: the linear model about the
    periodic trim x̄*(ψ), β* in the sheared inflow (:func:`periodic_trim`), closed by ``design``'s law
    u = u_d + u_ff(ψ) − K(ψ)(x̄ − x̄_d), with the cost (x̄ − x̄_ref)ᵀQ(x̄ − x̄_ref) + (u − β*)ᵀR(u − β*) about the
    constant set point x̄_ref (the trim's azimuth mean). The 1P/3P part of the trim, x̄*(ψ) − x̄_ref, is the
    forcing: this is the linear counterpart of the loads in the non-linear sheared-wind run. The Riccati gains alone
    do not minimise it (they minimise :func:`linear_lq_cost`); (a) with ``feedforward="trim"`` does (the
    closed-loop variant minimises the non-linear counterpart, :func:`orbit_metrics`). RK4 with step 2T/``n_fine``;
    the periodic state from the monodromy matrix.

    Raises
    ------
    ConfigError
        ``n_fine`` not an even integer >= 8.
    """
    if not (isinstance(n_fine, int) and n_fine >= 8 and n_fine % 2 == 0):
        raise ConfigError(f"n_fine: expected an even integer >= 8, found {n_fine!r}")
    A, B, x_ref, u_ref, w = linear_periodic(plant, turbine, design.wind, n_fine, "sheared")
    X = periodic_trim(plant, turbine, design.wind, n_fine)[0]
    Q, R = lq_weights(plant, weights)
    K = _gains_on_grid(design, n_fine)
    # δ = x̄ − x̄*(ψ): δ̇ = (A − BK) δ + B v(ψ),  v = u_d − β* − K (x̄* − x̄_d);  y = δ + x̄* − x̄_ref,  u − β* = v − Kδ
    v = ((design.u_trim - u_ref)[None] + _table_on_grid(design.u_ff, n_fine)
         - np.einsum("kij,kj->ki", K, X - design.x_trim[None]))
    M = np.zeros((n_fine, 11, 11))  # augmented [δ; 1]
    M[:, :10, :10] = A - np.einsum("kij,kjl->kil", B, K)
    M[:, :10, 10] = np.einsum("kij,kj->ki", B, v)
    h2 = 2.0 * (_TWO_PI / w) / n_fine

    def sweep(z0, with_cost):
        z, J = z0, 0.0
        for k in range(0, n_fine, 2):
            idx = {0.0: k, 0.5: k + 1, 1.0: (k + 2) % n_fine}  # sample of each RK4 stage node
            # the cost integral rides along as a state (its rate does not depend on it): the stage quadrature
            z, J = rk4(lambda c, s, idx=idx: (M[idx[c]] @ s[0], _stage(s[0], idx[c]) if with_cost else 0.0),
                       (z, J), h2)
        return z, J

    def _stage(z, k):
        y = z[:10] + X[k] - x_ref
        du = v[k] - K[k] @ z[:10]
        return float(y @ Q @ y + du @ R @ du)

    Phi, _ = sweep(np.eye(11), False)  # monodromy of the augmented system
    d0 = np.linalg.solve(np.eye(10) - Phi[:10, :10], Phi[:10, 10])
    _, J = sweep(np.concatenate([d0, [1.0]]), True)
    return float(J / (_TWO_PI / w))


def orbit_metrics(design: IPCDesign, plant: Plant, turbine: Any, *, weights: dict[str, float] | None = None
                  ) -> dict[str, float]:
    """Loads and cost of the *periodic steady state* of the non-linear model in steady wind under ``design``'s law
    (continuous in time, unclipped, no rate limit): the closed-loop periodic orbit by Newton shooting (RK4 in
    azimuth, 1152 steps a revolution), then the metrics of :func:`blade_load_metrics` — 1P and total p2p of the
    root moments [N m], pitch duty mean|β̇| [rad/s] — and ``cost``, the time-mean of the design criterion
    (x̄ − x̄_ref)ᵀQ(x̄ − x̄_ref) + (u − β*)ᵀR(u − β*) with ``weights`` [1/s] (the non-linear counterpart of
    :func:`forced_lq_cost`; (a) with ``feedforward="closed-loop"`` is a stationary point of it). Deterministic:
    no transient, no sampling; the discrete controller of :func:`windcontrol.tuning.cyclic.compare_cyclic` comes
    within ~1 % of it.

    Raises
    ------
    DesignError
        No periodic closed-loop orbit (the law does not stabilise the non-linear model).
    """
    p = plant.params
    x0 = design.x_trim if design.inflow == "uniform" else _orbit_solution(plant, turbine, design.wind)[0][0]
    X, U = _closed_loop_orbit(p, design.wind, x0, (design.K, design.u_ff, design.x_trim, design.u_trim))
    wt = 1.0 / X[:, 0]  # dt = dψ/ω
    wt = wt / wt.sum()
    psi = _TWO_PI * np.arange(_N_ORBIT) / _N_ORBIT
    m = p.r_c * p.flap_stiffness * X[:, 4:7]
    amp, p2p, duty = [], [], []
    for i in range(3):
        amp.append(_p2p_1p(m[:, i], psi + _TWO_PI * i / 3, wt))
        p2p.append(float(m[:, i].max() - m[:, i].min()))
        duty.append(float(np.sum(wt * np.abs(U[:, i] - X[:, 1 + i])) / p.pitch_tau))
    Q, R = lq_weights(plant, weights)
    cost = float(np.sum(wt * stage_cost(X - design.x_trim[None], U - design.u_trim[None], Q, R)))
    return {"p2p_1p": float(np.mean(amp)), "p2p": float(np.mean(p2p)), "pitch_duty": float(np.mean(duty)),
            "cost": cost}


def stage_cost(y: np.ndarray, v: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """yᵀQy + vᵀRv per sample of state deviations ``y`` (..., 10) and input deviations ``v`` (..., 3)."""
    return np.einsum("...i,ij,...j->...", y, Q, y) + np.einsum("...i,ij,...j->...", v, R, v)
