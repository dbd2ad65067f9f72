"""Grey-box (direct physical) identification of any `Plant` with chosen free parameters.

The plant is linearised at an operating point by ``jax.jacfwd`` (as `windcontrol.linear.linearize`),
discretised by the exact zero-order hold (matrix exponential) and used as the predictor

    x̂(t+1) = Ad x̂(t) + Bd u(t) + K (y(t) − Cd x̂(t) − Dd u(t)),    ε(t) = y(t) − Cd x̂(t) − Dd u(t)

with the Kalman gain K free (``noise_model="kalman"``, innovations form on the plant's own states: consistent
in closed loop when the noise is white process plus measurement noise), K = 0 (``"none"``, output error), or
(``"disturbance"``) the plant augmented with coloured-disturbance states on named disturbance inputs and
the stationary Kalman gain of that augmented model, whose time constants and intensities are estimated
with the physical parameters (`windcontrol.ident.disturbance`): a coloured disturbance entering at the
rotor is then not absorbed by the physical parameters. The prediction error is
minimised by Levenberg–Marquardt with the exact Jacobian (forward-mode JAX through ``lax.scan``).
Parameters are estimated relative to their initial values, the parameter covariance is
``σ² (JᵀJ)⁻¹`` and every free parameter gets a standard deviation, a 95 % interval, its correlations and
a flag when poorly determined (`windcontrol.ident.uncertainty`). With ``n_starts > 1`` the fit is
repeated from seeded random initial guesses (log-normal spread ``start_spread``) and the report
(``starts_``, ``sensitivity_``) shows how much the result depends on the initial guess.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import DataError, IdentificationError
from windcontrol.ident._base import check_data, check_fitted
from windcontrol.ident.data import IdData
from windcontrol.ident.disturbance import augmented_predictor, parse_disturbances
from windcontrol.ident.subspace import kstep_predict
from windcontrol.ident.uncertainty import summarize
from windcontrol.linear.statespace import StateSpace
from windcontrol.models.plant import Plant

__all__ = ["GreyBox"]

_CACHE: dict[tuple, tuple[Any, Any, Any]] = {}


def _plant_mats(plant: Plant, free, iu, iy, theta, scale, base, op):
    nf = len(free)
    vals = theta[:nf] * scale
    params = dataclasses.replace(base, **{nm: vals[i] for i, nm in enumerate(free)})
    x0, u0, d0 = op
    f = lambda x, u, d: plant.derivatives_fn(x, u, d, params)  # noqa: E731
    h = lambda x, u: plant.outputs_fn(x, u, d0, params)  # noqa: E731
    A, B, Bd = jax.jacfwd(f, argnums=(0, 1, 2))(x0, u0, d0)
    C, D = jax.jacfwd(h, argnums=(0, 1))(x0, u0)
    return A, B[:, iu], Bd, C[iy], D[iy, iu]


def _build(plant: Plant, free: tuple[str, ...], iu: int, iy: int, n_k: int, dist: tuple = ()):
    """Jitted residual, Jacobian and matrices functions, cached per plant structure."""
    key = (plant.derivatives_fn, plant.outputs_fn, type(plant.params), free, iu, iy, n_k,
           tuple((i, kind) for i, kind, _ in dist),
           plant.n_states, plant.n_inputs, plant.n_disturbances)
    if key in _CACHE:
        return _CACHE[key]
    n = plant.n_states
    nf = len(free)
    n_tau = sum(kind == "first_order" for _, kind, _ in dist)

    def matrices(theta, scale, base, op, dt):
        A, b, Bd, c, d = _plant_mats(plant, free, iu, iy, theta, scale, base, op)
        if dist:
            log_tau = jnp.zeros(len(dist))
            j = 0
            for i, (_, kind, _) in enumerate(dist):
                if kind == "first_order":
                    log_tau = log_tau.at[i].set(theta[nf + j])
                    j += 1
            log_q = theta[nf + n_tau:]
            Ad, bd, cd, dd, K, _ = augmented_predictor(A, b, Bd, c, d, dist, log_tau, log_q, dt)
            return Ad, bd, cd, dd, K
        M = jnp.zeros((n + 1, n + 1)).at[:n, :n].set(A * dt).at[:n, n].set(b * dt)
        E = jax.scipy.linalg.expm(M)
        K = theta[nf:] if n_k else jnp.zeros(n)
        return E[:n, :n], E[:n, n], c, d, K

    def residual(theta, scale, base, op, dt, u, y):
        Ad, bd, c, d, K = matrices(theta, scale, base, op, dt)

        def step(x, uy):
            ut, yt = uy
            e = yt - c @ x - d * ut
            return Ad @ x + bd * ut + K * e, e

        _, eps = jax.lax.scan(step, jnp.zeros(Ad.shape[0]), (u, y))
        return eps

    res = jax.jit(residual)
    jac = jax.jit(jax.jacfwd(residual))
    mats = jax.jit(matrices)
    grid = jax.jit(jax.vmap(lambda th, *a: jnp.sum(residual(th, *a) ** 2), in_axes=(0,) + (None,) * 6))
    _CACHE[key] = (res, jac, mats, grid)
    return _CACHE[key]


class GreyBox:
    """Prediction-error estimate of chosen physical parameters of a `Plant`.

    Parameters
    ----------
    plant : Plant
        Model whose ``params`` (a frozen dataclass pytree) hold the initial guesses.
    free : sequence of str
        Field names of ``plant.params`` to estimate (e.g. ``("J_t", "J_g", "K_s", "B_s", "gamma")``).
    input, output : str
        Names of the plant input and output that correspond to the record's input and output.
    x0, u0, d0 : array_like, optional
        Operating point of the linearisation [state/input/disturbance units]; default zeros. The record
        holds deviations from it.
    noise_model : {"kalman", "disturbance", "none"}
        Free Kalman gain (innovations form on the plant's own states), the plant augmented with
        coloured-disturbance states on named disturbance inputs and its stationary Kalman predictor
        (`windcontrol.ident.disturbance`), or output error.
    disturbances : mapping, optional
        For ``"disturbance"``: ``{disturbance_name: kind}`` or ``{name: {"kind": kind, "tau": τ0 [s]}}``, kind
        ``"first_order"`` (time constant and intensity estimated) or ``"random_walk"`` (intensity).
    input_scale_known : bool
        ``False`` when the record's input is in an unknown scale (normalised signals): then a set of free
        parameters that this scale leaves undetermined (e.g. every inertia when only ratios are
        identifiable) is refused.
    burn_in : float
        Length at the start of the record whose prediction errors are left out of the criterion (the
        predictor starts from a zero state; its transient is not noise) [s].
    n_starts : int
        Number of starts (the first from the given guess).
    start_spread : float
        Standard deviation of log(guess/initial) of the random restarts [-].
    seed : int
        Seed of the restarts.
    max_iter : int
    tol : float
        Relative Gauss–Newton decrement tolerance [-].
    """

    def __init__(self, *, plant: Plant, free: Sequence[str], input: str, output: str, x0=None, u0=None,
                 d0=None, noise_model: str = "kalman", disturbances: Mapping[str, object] | None = None,
                 input_scale_known: bool = True, burn_in: float = 0.0, n_starts: int = 1, start_spread: float = 0.3,
                 seed: int = 0, max_iter: int = 60, tol: float = 1e-10) -> None:
        self.plant = plant
        self.free = free
        self.input = input
        self.output = output
        self.x0 = x0
        self.u0 = u0
        self.d0 = d0
        self.noise_model = noise_model
        self.disturbances = disturbances
        self.input_scale_known = input_scale_known
        self.burn_in = burn_in
        self.n_starts = n_starts
        self.start_spread = start_spread
        self.seed = seed
        self.max_iter = max_iter
        self.tol = tol

    # -- set-up -------------------------------------------------------------------------------------
    def _setup(self):
        plant = self.plant
        if not isinstance(plant, Plant):
            raise DataError(f"plant: expected a Plant, found {type(plant).__name__}")
        free = tuple(self.free)
        if not free:
            raise DataError("free: expected at least one parameter name, found none")
        fields = {f.name for f in dataclasses.fields(plant.params)}
        for nm in free:
            if nm not in fields:
                raise DataError(f"free: {nm!r} is not a field of {type(plant.params).__name__}; expected one "
                                f"of {sorted(fields)}")
        if self.noise_model not in ("kalman", "disturbance", "none"):
            raise DataError(f"noise_model: expected 'kalman', 'disturbance' or 'none', found {self.noise_model!r}")
        dist = parse_disturbances(plant, self.disturbances) if self.noise_model == "disturbance" else ()
        if self.noise_model != "disturbance" and self.disturbances:
            raise DataError(f"disturbances: only used with noise_model='disturbance', found noise_model="
                            f"{self.noise_model!r}")
        iu = plant.index(self.input, "input")
        iy = plant.index(self.output, "output")
        vec = lambda v, k: jnp.zeros(k) if v is None else jnp.asarray(v, dtype=float).reshape(k)  # noqa: E731
        op = (vec(self.x0, plant.n_states), vec(self.u0, plant.n_inputs), vec(self.d0, plant.n_disturbances))
        scale = np.array([float(getattr(plant.params, nm)) for nm in free])
        if np.any(scale == 0) or not np.all(np.isfinite(scale)):
            raise DataError(f"free: initial guesses must be finite and non-zero (they set the scale), found "
                            f"{dict(zip(free, scale, strict=True))}")
        n_k = plant.n_states if self.noise_model == "kalman" else 0
        return free, iu, iy, op, scale, n_k, dist

    def _noise_start(self, fns, dist, nf, args, u, y) -> np.ndarray:
        """Initial noise parameters: the given log τ0 and the best log(q/R) of a vmapped decade grid."""
        if not dist:
            return np.zeros(0)
        ltau = [np.log(t0) for _, kind, t0 in dist if kind == "first_order"]
        grid = np.log(10.0 ** np.arange(-12.0, 31.0))
        cands = np.array([np.r_[np.ones(nf), ltau, np.full(len(dist), g)] for g in grid])
        with np.errstate(invalid="ignore"):
            costs = np.asarray(fns[3](jnp.asarray(cands), *args, u, y))
        costs = np.where(np.isfinite(costs), costs, np.inf)
        return cands[int(np.argmin(costs)), nf:]

    def _check_scale(self, fns, theta0, args, u, y, free):
        """Refuse free parameters that an unknown input scale leaves undetermined (a null direction of the
        sensitivity matrix extended by the input gain)."""
        res, jac = fns[0], fns[1]
        J = np.asarray(jac(theta0, *args, u, y))  # all columns: noise intensities may scale along
        js = np.asarray(res(theta0, *args, u, y)) - np.asarray(res(theta0, *args, jnp.zeros_like(u), y))
        M = np.column_stack([J, js])
        M = M / np.maximum(np.linalg.norm(M, axis=0), 1e-300)
        _, sv, vt = np.linalg.svd(M, full_matrices=False)
        if sv[-1] < 1e-6 * sv[0]:
            null = vt[-1, :len(free)]
            names = [nm for nm, v in zip(free, null, strict=True) if abs(v) > 0.05]
            raise DataError(f"free: {names} are fixed only by the record's normalisation (input scale unknown): "
                            "only their ratios are identifiable; expected at least one of them fixed "
                            "(e.g. an inertia or the inertia sum), found all free")

    def _lm(self, fns, theta, args, u, y):
        res, jac = fns[0], fns[1]
        eps = np.asarray(res(theta, *args, u, y))[self._skip:]
        cost = float(eps @ eps)
        mu = 1e-3
        it = 0
        for it in range(1, int(self.max_iter) + 1):
            J = np.asarray(jac(theta, *args, u, y))[self._skip:]
            g = J.T @ eps
            H = J.T @ J
            dH = np.maximum(np.diag(H), 1e-12 * np.max(np.diag(H)))
            gn = np.linalg.lstsq(H, g, rcond=None)[0]
            dec = float(g @ gn) / cost
            if dec < self.tol:
                return theta, eps, J, it, True
            while mu < 1e10:
                cand = np.clip(theta - np.linalg.solve(H + mu * np.diag(dH), g), *self._bounds)
                e_new = np.asarray(res(cand, *args, u, y))[self._skip:]
                with np.errstate(over="ignore", invalid="ignore"):  # a diverging trial step is rejected
                    c_new = float(e_new @ e_new)
                if np.isfinite(c_new) and c_new < cost:
                    break
                mu *= 10.0
            else:
                return theta, eps, J, it, dec < 100 * self.tol
            theta, eps, cost = cand, e_new, c_new
            mu = max(mu / 30.0, 1e-9)
        J = np.asarray(jac(theta, *args, u, y))[self._skip:]
        g = J.T @ eps
        dec = float(g @ np.linalg.lstsq(J.T @ J, g, rcond=None)[0]) / cost
        return theta, eps, J, it, dec < 100 * self.tol

    # -- fit ----------------------------------------------------------------------------------------
    def fit(self, data: IdData) -> GreyBox:
        """Estimate the free parameters from ``data`` (deviations from the operating point).

        Sets ``params_`` (the plant's parameter dataclass with the estimates), ``estimates_`` and
        ``std_`` (dicts by name [parameter units]), ``cov_`` (free physical parameters), ``uncertainty_``
        (`ParameterUncertainty`: 95 % intervals, correlations, flags), ``noise_`` (disturbance time constants
        and intensities, measurement-noise std, each with its std), ``K_``, ``noise_variance_`` [output
        units²], ``cost_``, ``n_iter_``, ``starts_`` and ``sensitivity_``.
        """
        data = check_data(data, siso=True, method="GreyBox", biased_closed_loop=self.noise_model == "none",
                          stacklevel=3)
        free, iu, iy, op, scale, n_k, dist = self._setup()
        nf = len(free)
        n_noise = n_k + sum(kind == "first_order" for _, kind, _ in dist) + len(dist)
        npar = nf + n_noise
        data.check_excitation(npar)
        if data.n_samples < 10 * npar:
            raise DataError(f"data: expected at least 10 samples per estimated parameter ({10 * npar} for "
                            f"{npar} parameters), found {data.n_samples} samples")
        fns = _build(self.plant, free, iu, iy, n_k, dist)
        if not (isinstance(self.burn_in, int | float) and 0 <= self.burn_in < 0.5 * data.n_samples * data.dt):
            raise DataError(f"burn_in: expected a time in [0, half the record = {0.5 * data.n_samples * data.dt:g}) "
                            f"[s], found {self.burn_in!r}")
        self._skip = int(round(self.burn_in / data.dt))
        # trial steps are projected into a box: physical parameters keep their initial sign within a factor
        # 1000, disturbance time constants stay between one sample and 100 record lengths (outside, the sampled
        # model is numerically meaningless and its cost cannot be trusted)
        n_tau = sum(kind == "first_order" for _, kind, _ in dist)
        T = data.n_samples * data.dt
        self._bounds = (np.r_[np.full(nf, 1e-3), np.full(n_k, -np.inf), np.full(n_tau, np.log(data.dt)),
                              np.full(len(dist), -80.0)],
                        np.r_[np.full(nf, 1e3), np.full(n_k, np.inf), np.full(n_tau, np.log(100 * T)),
                              np.full(len(dist), 140.0)])
        args = (jnp.asarray(scale), self.plant.params, op, float(data.dt))
        u, y = jnp.asarray(data.u[:, 0]), jnp.asarray(data.y[:, 0])
        noise0 = self._noise_start(fns, dist, nf, args, u, y) if dist else np.zeros(n_k)
        if not self.input_scale_known:
            self._check_scale(fns, np.r_[np.ones(nf), noise0], args, u, y, free)
        rng = np.random.default_rng(self.seed)
        starts = []
        best = None
        for s in range(max(int(self.n_starts), 1)):
            z0 = np.ones(nf) if s == 0 else np.exp(self.start_spread * rng.standard_normal(nf))
            theta, eps, J, it, ok = self._lm(fns, np.r_[z0, noise0], args, u, y)
            cost = float(eps @ eps / eps.size)
            starts.append({"initial": dict(zip(free, (z0 * scale).tolist(), strict=True)),
                           "estimate": dict(zip(free, (theta[:nf] * scale).tolist(), strict=True)),
                           "cost": cost, "iterations": it, "converged": bool(ok)})
            if ok and (best is None or cost < best[0]):
                best = (cost, theta, eps, J, it)
        if best is None:
            last = starts[-1]
            raise IdentificationError(f"GreyBox: no start converged ({len(starts)} starts; last: "
                                      f"{last['iterations']} iterations, last cost {last['cost']:.6g})")
        self._store(best, starts, free, scale, n_k, dist, npar, fns, args, data)
        return self

    def _store(self, best, starts, free, scale, n_k, dist, npar, fns, args, data) -> None:
        cost, theta, eps, J, it = best
        nf = len(free)
        N = eps.size
        sig2 = float(eps @ eps / max(N - npar, 1))
        cov_full = sig2 * np.linalg.pinv(J.T @ J)
        S = np.diag(scale)
        cov = S @ cov_full[:nf, :nf] @ S
        est = theta[:nf] * scale
        self.estimates_ = dict(zip(free, est.tolist(), strict=True))
        self.std_ = dict(zip(free, np.sqrt(np.diag(cov)).tolist(), strict=True))
        self.cov_ = cov
        self.cov_theta_ = cov_full
        self.uncertainty_ = summarize(free, est, cov)
        self.theta_ = theta
        self.params_ = dataclasses.replace(self.plant.params, **{k: float(v) for k, v in self.estimates_.items()})
        self._fns, self._args = fns, args
        mats = [np.asarray(m) for m in fns[2](jnp.asarray(theta), *args)]
        self._aug = mats
        self.K_ = mats[4] if self.noise_model != "none" else np.zeros(self.plant.n_states)
        self.noise_ = self._noise_report(dist, theta, cov_full, sig2, nf, args) if dist else {}
        self.noise_variance_ = sig2
        self.residuals_ = np.asarray(eps)
        self.cost_ = cost
        self.n_iter_ = it
        self.starts_ = starts
        conv = [st for st in starts if st["converged"]]
        self.sensitivity_ = {nm: float(np.std([st["estimate"][nm] for st in conv]) / abs(self.estimates_[nm]))
                             for nm in free}
        self.dt_ = data.dt

    def _noise_report(self, dist, theta, cov_full, sig2, nf, args) -> dict[str, dict[str, float]]:
        """Disturbance time constants [s] and stationary std (first order) or intensity (random walk), and
        the measurement-noise std, with std by the delta method on the log-parameters (the uncertainty of the
        innovation variance itself, relative ≈ √(2/N), is neglected)."""
        A, b, Bd, c, d = _plant_mats(self.plant, tuple(self.free), self.plant.index(self.input, "input"),
                                     self.plant.index(self.output, "output"), jnp.asarray(theta), *args[:3])
        n_tau = sum(kind == "first_order" for _, kind, _ in dist)
        log_tau = np.zeros(len(dist))
        tau_pos = {}
        j = 0
        for i, (_, kind, _) in enumerate(dist):
            if kind == "first_order":
                log_tau[i] = theta[nf + j]
                tau_pos[i] = nf + j
                j += 1
        log_q = np.asarray(theta[nf + n_tau:])
        Sv = float(augmented_predictor(A, b, Bd, c, d, dist, jnp.asarray(log_tau), jnp.asarray(log_q),
                                       args[3])[5])
        R = sig2 / Sv
        out: dict[str, dict[str, float]] = {"measurement": {"std": float(np.sqrt(R)), "std_std": float("nan")}}
        names = self.plant.disturbance_names
        for i, (idx, kind, _) in enumerate(dist):
            iq = nf + n_tau + i
            q = float(np.exp(log_q[i]) * R)
            if kind == "first_order":
                it = tau_pos[i]
                tau = float(np.exp(log_tau[i]))
                var_ls = 0.25 * (cov_full[iq, iq] + cov_full[it, it] + 2 * cov_full[iq, it])
                sd = float(np.sqrt(q * tau / 2))
                out[names[idx]] = {"kind": kind, "tau": tau, "tau_std": tau * float(np.sqrt(cov_full[it, it])),
                                   "sigma": sd, "sigma_std": sd * float(np.sqrt(var_ls)), "intensity": q}
            else:
                out[names[idx]] = {"kind": kind, "intensity": q,
                                   "intensity_std": q * float(np.sqrt(cov_full[iq, iq]))}
        return out

    # -- use ----------------------------------------------------------------------------------------
    def to_ss(self) -> StateSpace:
        """Discrete (ZOH) input→output model of the plant at the estimates (sample time ``dt_`` [s]); the
        disturbance states of ``noise_model="disturbance"`` do not reach it from the input and are left out."""
        check_fitted(self)
        n = self.plant.n_states
        Ad, bd, c, d, _ = self._aug
        return StateSpace(Ad[:n, :n], bd[:n, None], c[None, :n], np.array([[float(d)]]), self.dt_,
                          state_names=self.plant.state_names, input_names=(self.input,),
                          output_names=(self.output,))

    def to_tf(self):
        """Discrete input→output ``control.TransferFunction``."""
        import control

        return control.ss2tf(self.to_ss().to_control())

    def simulate(self, data_or_u: IdData | np.ndarray) -> np.ndarray:
        """Simulated output (K = 0, zero initial state) [output units], shape (N,)."""
        check_fitted(self)
        u = data_or_u.u[:, 0] if isinstance(data_or_u, IdData) else np.asarray(data_or_u, dtype=float)
        ss = self.to_ss()
        x = np.zeros(ss.n_states)
        out = np.empty(u.size)
        A, b, c, d = ss.A, ss.B[:, 0], ss.C[0], float(ss.D[0, 0])
        for t in range(u.size):
            out[t] = c @ x + d * u[t]
            x = A @ x + b * u[t]
        return out

    def predict(self, data: IdData, k: int = 1) -> np.ndarray:
        """k-step-ahead prediction ``ŷ(t | t−k)`` with the estimated Kalman predictor [output units],
        shape (N,)."""
        check_fitted(self)
        if not isinstance(data, IdData) or data.n_inputs != 1 or data.n_outputs != 1:
            raise DataError("predict: expected a SISO IdData record (needs the measured output)")
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise DataError(f"k: expected a positive integer prediction horizon [samples], found {k!r}")
        Ad, bd, c, d, K = self._aug
        return kstep_predict(Ad, bd[:, None], c[None, :], np.array([[float(d)]]), np.asarray(K)[:, None],
                             data.u, data.y, int(k))[:, 0]
