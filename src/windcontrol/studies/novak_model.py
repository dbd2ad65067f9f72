"""Novak's normalised region-2 design model, criterion and the three linear controllers (SPEC §4.2).

Variables are deviations from an operating point (O.P.) normalised by its values: ω̄ = Δω/ω0,
Q̄ = ΔQ/Q0, w̄ = Δw/w0. States x = [ω̄T, ω̄G, θ̄, w̄] with θ̄ = Ks Δθ / Q0 (shaft spring torque):

    jT dω̄T/dt = η ω̄T + (2 − η) w̄ − Q̄,       Q̄ = θ̄ + bs (ω̄T − ω̄G)
    jG dω̄G/dt = Q̄ − Q̄E
       dθ̄/dt  = ks (ω̄T − ω̄G)
       dw̄/dt  = −w̄/Tw + n_w                    E{n_w n_w} = Rw δ(τ),  Rw = 2 I²/Tw
           y   = ω̄G + n_y                      E{n_y n_y} = R2 δ(τ)

with jT = JT ω0/Q0, jG = JG ω0/Q0 [s], ks = Ks ω0/Q0 [1/s], bs = Bs ω0/Q0 [-] ("lower-case parameters are
the upper-case ones times ω0/Q0") and η = −1 at the cp maximum.

Criterion (Novak eq. 22): J = α δP + E{Q̄²} + E{Q̄E²}, δP = kc E{(ω̄T − w̄)²} the mean normalised power loss
from the quadratic approximation cp(λ) ≈ cp_max (1 − kc (Δλ/λ0)²), kc = −λ0² cp''(λ0)/(2 cp_max).

Every linear controller is an LTI system ū = C(s) y; the closed loop is evaluated exactly from the
continuous Lyapunov equation — no simulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
import scipy.optimize

from windcontrol.errors import ConfigError, DesignError
from windcontrol.models import aero
from windcontrol.models.turbine import Turbine

__all__ = [
    "NormalizedModel",
    "normalized_model",
    "turbulence_time_constant",
    "tachometer_noise_density",
    "LTIController",
    "lp_controller",
    "hplp_controller",
    "lq_gain",
    "kalman_gain",
    "lqg_controller",
    "Evaluation",
    "evaluate",
    "evaluate_lq",
    "optimize_controller",
    "DiscreteDesign",
    "discretize",
    "discrete_lq_gain",
]


def turbulence_time_constant(hub_height: float, wind_mean: float) -> float:
    """First-order turbulence time constant Tw [s] from hub height [m] and mean wind [m/s].

    Tw = L_u / V with the IEC longitudinal integral scale L_u = 8.1 Λ1, Λ1 = 0.7 min(z, 60 m): the first-order
    spectrum 4σ²Tw/(1 + (2πfTw)²) then has the Kaimal spectrum's zero-frequency level 4σ²L_u/V.
    """
    if not (hub_height > 0 and wind_mean > 0):
        raise ConfigError(f"hub_height, wind_mean: expected positive values [m, m/s], found {hub_height}, {wind_mean}")
    lam1 = 0.7 * min(hub_height, 60.0)
    return 8.1 * lam1 / wind_mean


def tachometer_noise_density(pulses_per_rev: int, omega_hss: float, dt: float) -> float:
    """Continuous-equivalent spectral density R2 [1/Hz, normalised speed²·s] of a pulse tachometer.

    Counting pulses over ``dt`` quantises the relative speed with step q = 2π/(N ω_hss dt); uniform
    quantisation error has variance q²/12, which sampled at dt is white noise of density q² dt/12.

    Parameters
    ----------
    pulses_per_rev : pulses per revolution of the shaft it sits on [-]
    omega_hss : that shaft's speed [rad/s]
    dt : counting (sample) interval [s]
    """
    if pulses_per_rev <= 0 or omega_hss <= 0 or dt <= 0:
        raise ConfigError(f"tachometer: expected positive pulses/rev, speed [rad/s] and dt [s], found "
                          f"{pulses_per_rev}, {omega_hss}, {dt}")
    q = 2 * math.pi / (pulses_per_rev * omega_hss * dt)
    return q**2 * dt / 12.0


@dataclass(frozen=True)
class NormalizedModel:
    """The normalised 4-state model and its criterion data (see module docstring).

    Attributes
    ----------
    A, B, C, G : state, input (Q̄E), output (ω̄G) and process-noise (n_w) matrices
    Rw, R2 : process and measurement noise spectral densities [1/Hz]
    kc : power-loss curvature of the quadratic cp approximation [-]
    eta : η = λ cq'/cq at the O.P. [-]
    omega0 [rad/s], torque0 [N m], wind0 [m/s], tsr0 [-], Tw [s], intensity [-]
    jT, jG [s], ks [1/s], bs [-]
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    G: np.ndarray
    Rw: float
    R2: float
    kc: float
    eta: float
    omega0: float
    torque0: float
    wind0: float
    tsr0: float
    Tw: float
    intensity: float
    jT: float
    jG: float
    ks: float
    bs: float

    def criterion_outputs(self, alpha: float) -> np.ndarray:
        """Matrix Cz with z = [√(α kc)(ω̄T − w̄), Q̄] so that J = E{|z|²} + E{Q̄E²}."""
        a = math.sqrt(alpha * self.kc)
        return np.array([[a, 0.0, 0.0, -a], [self.bs, -self.bs, 1.0, 0.0]])


def normalized_model(turbine: Turbine, wind_mean: float = 10.5, intensity: float = 0.15,
                     hub_height: float | None = None, R2: float | None = None, pulses_per_rev: int = 5000,
                     dt_ctrl: float = 0.05) -> NormalizedModel:
    """Build Novak's normalised model at optimal λ for ``wind_mean`` [m/s].

    Parameters
    ----------
    turbine : Turbine   (two-mass data JT, JG, Ks, Bs and the cp model)
    wind_mean : O.P. wind [m/s]
    intensity : turbulence intensity σ_w/w0 [-]
    hub_height : [m] (default: the turbine's)
    R2 : measurement-noise density; default from a pulse tachometer on the generator shaft
    pulses_per_rev : tachometer pulses per generator revolution [-]
    dt_ctrl : counting interval of the tachometer [s]
    """
    if not wind_mean > 0:
        raise ConfigError(f"wind_mean: expected a positive wind speed [m/s], found {wind_mean}")
    if not 0 < intensity < 1:
        raise ConfigError(f"intensity: expected a turbulence intensity in (0, 1), found {intensity}")
    p = turbine.params
    cp_max, lam0 = turbine.cp_max, turbine.tsr_opt
    omega0 = lam0 * wind_mean / p.radius
    q0 = float(aero.torque_aero(p.cp_model, omega0, wind_mean, p.pitch_fine, p.radius, p.rho))
    eta = aero.eta(p.cp_model, lam0, p.pitch_fine)
    d2 = float(jax.grad(jax.grad(lambda x: p.cp_model.cp(x, p.pitch_fine)))(jnp.float64(lam0)))
    kc = -lam0**2 * d2 / (2.0 * cp_max)
    if not kc > 0:
        raise DesignError(f"cp curvature: expected a maximum (cp'' < 0) at λ = {lam0:.3f}, found cp'' = {d2:.3g}")
    Tw = turbulence_time_constant(hub_height or turbine.hub_height, wind_mean)
    n = omega0 / q0
    jT, jG, ks, bs = p.J_t * n, p.J_g * n, p.K_s * n, p.B_s * n
    A = np.array([
        [(eta - bs) / jT, bs / jT, -1.0 / jT, (2.0 - eta) / jT],
        [bs / jG, -bs / jG, 1.0 / jG, 0.0],
        [ks, -ks, 0.0, 0.0],
        [0.0, 0.0, 0.0, -1.0 / Tw],
    ])
    B = np.array([[0.0], [-1.0 / jG], [0.0], [0.0]])
    C = np.array([[0.0, 1.0, 0.0, 0.0]])
    G = np.array([[0.0], [0.0], [0.0], [1.0]])
    Rw = 2.0 * intensity**2 / Tw
    if R2 is None:
        R2 = tachometer_noise_density(pulses_per_rev, omega0 * p.gearbox_ratio, dt_ctrl)
    return NormalizedModel(A, B, C, G, Rw, float(R2), kc, eta, omega0, q0, wind_mean, lam0, Tw, intensity,
                           jT, jG, ks, bs)


# ------------------------------------------------------------------------------------------------------
# Controllers as LTI systems ū = C(s) y
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LTIController:
    """A continuous controller x_c' = Ac x_c + Bc y, ū = Cc x_c (strictly proper), with its design data."""

    name: str
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    params: dict[str, float]


def lp_controller(K: float, T: float) -> LTIController:
    """LP: ū = K/(1 + T s) ȳ (P-controller with a first-order low-pass), K [-], T [s]."""
    return LTIController("LP", np.array([[-1.0 / T]]), np.array([[K / T]]), np.array([[1.0]]), {"K": K, "T": T})


def hplp_controller(K: float, T1: float, T2: float) -> LTIController:
    """HPLP: ū = K (1 − T1 s)/(1 + T2 s)² ȳ (non-minimum phase), K [-], T1, T2 [s]."""
    a0, a1 = 1.0 / T2**2, 2.0 / T2
    Ac = np.array([[0.0, 1.0], [-a0, -a1]])
    Bc = np.array([[0.0], [1.0]])
    Cc = np.array([[K * a0, -K * T1 * a0]])
    return LTIController("HPLP", Ac, Bc, Cc, {"K": K, "T1": T1, "T2": T2})


def lq_gain(model: NormalizedModel, alpha: float) -> np.ndarray:
    """LQ state-feedback gain L (ū = −L x) minimising α δP + E{Q̄²} + E{Q̄E²} (continuous Riccati)."""
    Cz = model.criterion_outputs(alpha)
    S = scipy.linalg.solve_continuous_are(model.A, model.B, Cz.T @ Cz, np.eye(1))
    return model.B.T @ S


def kalman_gain(model: NormalizedModel, ltr_q2: float = 0.0) -> np.ndarray:
    """Stationary Kalman gain Kf for the 4-state model; LTR adds q² B Bᵀ to the process noise."""
    W = model.G @ model.G.T * model.Rw + ltr_q2 * (model.B @ model.B.T)
    P = scipy.linalg.solve_continuous_are(model.A.T, model.C.T, W, np.array([[model.R2]]))
    return P @ model.C.T / model.R2


def lqg_controller(model: NormalizedModel, alpha: float, ltr_q2: float = 0.0) -> LTIController:
    """LQG: LQ gain on the Kalman estimate of [ω̄T, ω̄G, θ̄, w̄] from y = ω̄G (+ optional LTR)."""
    L = lq_gain(model, alpha)
    Kf = kalman_gain(model, ltr_q2)
    Ac = model.A - model.B @ L - Kf @ model.C
    return LTIController("LQG", Ac, Kf, -L, {"alpha": alpha, "ltr_q2": ltr_q2})


# ------------------------------------------------------------------------------------------------------
# Exact evaluation from the Lyapunov equation
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Evaluation:
    """Stationary closed-loop figures: ``power_loss`` δP [-], ``torque_std`` √(E{Q̄²}+E{Q̄E²}) [-],
    ``J`` for the α used, ``stable`` and the state covariance ``P`` of the plant part."""

    power_loss: float
    torque_std: float
    J: float
    stable: bool
    P: np.ndarray


def _lyap_eval(model: NormalizedModel, Acl: np.ndarray, Bn: np.ndarray, W: np.ndarray, Cu: np.ndarray,
               alpha: float) -> Evaluation:
    ev = np.linalg.eigvals(Acl)
    if np.max(ev.real) >= -1e-9:
        return Evaluation(math.inf, math.inf, math.inf, False, np.full((4, 4), np.nan))
    P = scipy.linalg.solve_continuous_lyapunov(Acl, -Bn @ W @ Bn.T)
    Px = P[:4, :4]
    e = np.array([1.0, 0.0, 0.0, -1.0])
    dP = model.kc * float(e @ Px @ e)
    q = np.array([model.bs, -model.bs, 1.0, 0.0])
    var_q = float(q @ Px @ q)
    var_u = float((Cu @ P @ Cu.T)[0, 0])
    return Evaluation(dP, math.sqrt(var_q + var_u), alpha * dP + var_q + var_u, True, Px)


def evaluate(model: NormalizedModel, ctrl: LTIController, alpha: float = 0.0) -> Evaluation:
    """Criterion of the plant in closed loop with an LTI controller, driven by n_w and n_y."""
    A, B, C, G = model.A, model.B, model.C, model.G
    nc = ctrl.Ac.shape[0]
    Acl = np.block([[A, B @ ctrl.Cc], [ctrl.Bc @ C, ctrl.Ac]])
    Bn = np.block([[G, np.zeros((4, 1))], [np.zeros((nc, 1)), ctrl.Bc]])
    W = np.diag([model.Rw, model.R2])
    Cu = np.hstack([np.zeros((1, 4)), ctrl.Cc])
    return _lyap_eval(model, Acl, Bn, W, Cu, alpha)


def evaluate_lq(model: NormalizedModel, alpha: float) -> Evaluation:
    """The ideal noise-free LQ case: full state (wind included) known exactly, ū = −L x."""
    L = lq_gain(model, alpha)
    Acl = model.A - model.B @ L
    return _lyap_eval(model, Acl, model.G, np.array([[model.Rw]]), -L, alpha)


def optimize_controller(model: NormalizedModel, kind: str, alpha: float, starts: list[tuple[float, ...]],
                        ltr_q2: float = 0.0) -> tuple[LTIController, Evaluation]:
    """Minimise J over the parameters of ``kind`` in {"LP", "HPLP"} from several starts (Nelder–Mead on
    log-parameters; an unstable loop counts as J = ∞). Returns the best controller and its evaluation."""
    if kind not in ("LP", "HPLP"):
        raise ConfigError(f"kind: expected 'LP' or 'HPLP', found {kind!r}")
    build = lp_controller if kind == "LP" else hplp_controller

    def cost(z: np.ndarray) -> float:
        c = build(*np.exp(z))
        j = evaluate(model, c, alpha).J
        return j if math.isfinite(j) else 1e12

    best = None
    for s in starts:
        res = scipy.optimize.minimize(cost, np.log(np.asarray(s, dtype=float)), method="Nelder-Mead",
                                      options={"xatol": 1e-6, "fatol": 1e-12, "maxiter": 4000})
        if best is None or res.fun < best.fun:
            best = res
    if best is None or best.fun >= 1e12:
        raise DesignError(f"{kind}: no stabilising parameters found from {len(starts)} starts at alpha={alpha}")
    ctrl = build(*np.exp(best.x))
    return ctrl, evaluate(model, ctrl, alpha)


# ------------------------------------------------------------------------------------------------------
# Sampled-data designs for the controllers that run at dt_ctrl in the non-linear simulations
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DiscreteDesign:
    """Discrete plant and Kalman filter (filter form) at sample time ``dt``.

    Phi, Gamma : ZOH plant;  M : filter gain, x̂(k|k) = x̂(k|k−1) + M (y(k) − C x̂(k|k−1));
    Qd : process-noise covariance per sample (exact, Van Loan);  Rd : measurement-noise variance R2/dt.
    """

    dt: float
    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    M: np.ndarray
    Qd: np.ndarray
    Rd: float


def discretize(model: NormalizedModel, dt: float) -> DiscreteDesign:
    """ZOH plant, exact sampled process noise and the stationary discrete Kalman filter at ``dt`` [s]."""
    if not dt > 0:
        raise ConfigError(f"dt: expected a positive sample time [s], found {dt}")
    A, B, G = model.A, model.B, model.G
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * dt
    M[:n, n:] = B * dt
    E = scipy.linalg.expm(M)
    Phi, Gam = E[:n, :n], E[:n, n:]
    # Van Loan: Qd = ∫0^dt e^{Aτ} G Rw Gᵀ e^{Aᵀτ} dτ
    V = np.zeros((2 * n, 2 * n))
    V[:n, :n] = -A * dt
    V[:n, n:] = G @ G.T * model.Rw * dt
    V[n:, n:] = A.T * dt
    EV = scipy.linalg.expm(V)
    Qd = EV[n:, n:].T @ EV[:n, n:]
    Qd = 0.5 * (Qd + Qd.T)
    Rd = model.R2 / dt
    P = scipy.linalg.solve_discrete_are(Phi.T, model.C.T, Qd, np.array([[Rd]]))
    Mf = P @ model.C.T / (float((model.C @ P @ model.C.T)[0, 0]) + Rd)
    return DiscreteDesign(dt, Phi, Gam, model.C, Mf, Qd, Rd)


def discrete_lq_gain(model: NormalizedModel, alpha: float, dt: float) -> np.ndarray:
    """Discrete LQ gain L (ū(k) = −L x(k)) at ``dt`` with the continuous weights sampled as Q·dt, R·dt."""
    d = discretize(model, dt)
    Cz = model.criterion_outputs(alpha)
    S = scipy.linalg.solve_discrete_are(d.Phi, d.Gamma, Cz.T @ Cz * dt, np.eye(1) * dt)
    return np.linalg.solve(d.Gamma.T @ S @ d.Gamma + dt * np.eye(1), d.Gamma.T @ S @ d.Phi)
