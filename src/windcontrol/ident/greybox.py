"""Grey-box (direct physical) identification of any `Plant` with chosen free parameters.

The plant is linearised at an operating point by ``jax.jacfwd`` (as `windcontrol.linear.linearize`),
discretised by the exact zero-order hold (matrix exponential) and used as the predictor

    x̂(t+1) = Ad x̂(t) + Bd u(t) + K (y(t) − Cd x̂(t) − Dd u(t)),    ε(t) = y(t) − Cd x̂(t) − Dd u(t)

with the Kalman gain K free (``noise_model="kalman"``, innovations form: consistent in closed loop when
the noise is process plus measurement noise) or K = 0 (``"none"``, output error). The prediction error is
minimised by Levenberg–Marquardt with the exact Jacobian (forward-mode JAX through ``lax.scan``).
Parameters are estimated relative to their initial values, the parameter covariance is
``σ² (JᵀJ)⁻¹`` and every free parameter gets a standard deviation. With ``n_starts > 1`` the fit is
repeated from seeded random initial guesses (log-normal spread ``start_spread``) and the report
(``starts_``, ``sensitivity_``) shows how much the result depends on the initial guess.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import DataError, IdentificationError
from windcontrol.ident._base import check_data, check_fitted
from windcontrol.ident.data import IdData
from windcontrol.ident.subspace import kstep_predict
from windcontrol.linear.statespace import StateSpace
from windcontrol.models.plant import Plant

__all__ = ["GreyBox"]

_CACHE: dict[tuple, tuple[Any, Any, Any]] = {}


def _build(plant: Plant, free: tuple[str, ...], iu: int, iy: int, n_k: int):
    """Jitted residual, Jacobian and matrices functions, cached per plant structure."""
    key = (plant.derivatives_fn, plant.outputs_fn, type(plant.params), free, iu, iy, n_k,
           plant.n_states, plant.n_inputs, plant.n_disturbances)
    if key in _CACHE:
        return _CACHE[key]
    n = plant.n_states
    nf = len(free)

    def matrices(theta, scale, base, op, dt):
        vals = theta[:nf] * scale
        params = dataclasses.replace(base, **{nm: vals[i] for i, nm in enumerate(free)})
        x0, u0, d0 = op
        f = lambda x, u: plant.derivatives_fn(x, u, d0, params)  # noqa: E731
        h = lambda x, u: plant.outputs_fn(x, u, d0, params)  # noqa: E731
        A, B = jax.jacfwd(f, argnums=(0, 1))(x0, u0)
        C, D = jax.jacfwd(h, argnums=(0, 1))(x0, u0)
        b = B[:, iu]
        M = jnp.zeros((n + 1, n + 1)).at[:n, :n].set(A * dt).at[:n, n].set(b * dt)
        E = jax.scipy.linalg.expm(M)
        K = theta[nf:] if n_k else jnp.zeros(n)
        return E[:n, :n], E[:n, n], C[iy], D[iy, iu], K

    def residual(theta, scale, base, op, dt, u, y):
        Ad, bd, c, d, K = matrices(theta, scale, base, op, dt)

        def step(x, uy):
            ut, yt = uy
            e = yt - c @ x - d * ut
            return Ad @ x + bd * ut + K * e, e

        _, eps = jax.lax.scan(step, jnp.zeros(n), (u, y))
        return eps

    res = jax.jit(residual)
    jac = jax.jit(jax.jacfwd(residual))
    mats = jax.jit(matrices)
    _CACHE[key] = (res, jac, mats)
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
    noise_model : {"kalman", "none"}
        Free Kalman gain (innovations form) or output error.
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
                 d0=None, noise_model: str = "kalman", n_starts: int = 1, start_spread: float = 0.3,
                 seed: int = 0, max_iter: int = 60, tol: float = 1e-10) -> None:
        self.plant = plant
        self.free = free
        self.input = input
        self.output = output
        self.x0 = x0
        self.u0 = u0
        self.d0 = d0
        self.noise_model = noise_model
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
        if self.noise_model not in ("kalman", "none"):
            raise DataError(f"noise_model: expected 'kalman' or 'none', found {self.noise_model!r}")
        iu = plant.index(self.input, "input")
        iy = plant.index(self.output, "output")
        vec = lambda v, k: jnp.zeros(k) if v is None else jnp.asarray(v, dtype=float).reshape(k)  # noqa: E731
        op = (vec(self.x0, plant.n_states), vec(self.u0, plant.n_inputs), vec(self.d0, plant.n_disturbances))
        scale = np.array([float(getattr(plant.params, nm)) for nm in free])
        if np.any(scale == 0) or not np.all(np.isfinite(scale)):
            raise DataError(f"free: initial guesses must be finite and non-zero (they set the scale), found "
                            f"{dict(zip(free, scale, strict=True))}")
        n_k = plant.n_states if self.noise_model == "kalman" else 0
        return free, iu, iy, op, scale, n_k

    def _lm(self, fns, theta, args, u, y):
        res, jac, _ = fns
        eps = np.asarray(res(theta, *args, u, y))
        cost = float(eps @ eps)
        mu = 1e-3
        it = 0
        for it in range(1, int(self.max_iter) + 1):
            J = np.asarray(jac(theta, *args, u, y))
            g = J.T @ eps
            H = J.T @ J
            dH = np.maximum(np.diag(H), 1e-12 * np.max(np.diag(H)))
            gn = np.linalg.lstsq(H, g, rcond=None)[0]
            dec = float(g @ gn) / cost
            if dec < self.tol:
                return theta, eps, J, it, True
            while mu < 1e10:
                cand = theta - np.linalg.solve(H + mu * np.diag(dH), g)
                e_new = np.asarray(res(cand, *args, u, y))
                with np.errstate(over="ignore", invalid="ignore"):  # a diverging trial step is rejected
                    c_new = float(e_new @ e_new)
                if np.isfinite(c_new) and c_new < cost:
                    break
                mu *= 10.0
            else:
                return theta, eps, J, it, dec < 100 * self.tol
            theta, eps, cost = cand, e_new, c_new
            mu = max(mu / 30.0, 1e-9)
        J = np.asarray(jac(theta, *args, u, y))
        g = J.T @ eps
        dec = float(g @ np.linalg.lstsq(J.T @ J, g, rcond=None)[0]) / cost
        return theta, eps, J, it, dec < 100 * self.tol

    # -- fit ----------------------------------------------------------------------------------------
    def fit(self, data: IdData) -> GreyBox:
        """Estimate the free parameters from ``data`` (deviations from the operating point).

        Sets ``params_`` (the plant's parameter dataclass with the estimates), ``estimates_`` and
        ``std_`` (dicts by name [parameter units]), ``cov_`` (free physical parameters), ``K_``,
        ``noise_variance_`` [output units²], ``cost_``, ``n_iter_``, ``starts_`` and ``sensitivity_``.
        """
        data = check_data(data, siso=True, method="GreyBox", biased_closed_loop=self.noise_model == "none",
                          stacklevel=3)
        free, iu, iy, op, scale, n_k = self._setup()
        npar = len(free) + n_k
        data.check_excitation(npar)
        fns = _build(self.plant, free, iu, iy, n_k)
        args = (jnp.asarray(scale), self.plant.params, op, float(data.dt))
        u, y = jnp.asarray(data.u[:, 0]), jnp.asarray(data.y[:, 0])
        rng = np.random.default_rng(self.seed)
        starts = []
        best = None
        for s in range(max(int(self.n_starts), 1)):
            z0 = np.ones(len(free)) if s == 0 else np.exp(self.start_spread * rng.standard_normal(len(free)))
            theta0 = np.r_[z0, np.zeros(n_k)]
            theta, eps, J, it, ok = self._lm(fns, theta0, args, u, y)
            cost = float(eps @ eps / eps.size)
            starts.append({"initial": dict(zip(free, (z0 * scale).tolist(), strict=True)),
                           "estimate": dict(zip(free, (theta[:len(free)] * scale).tolist(), strict=True)),
                           "cost": cost, "iterations": it, "converged": bool(ok)})
            if ok and (best is None or cost < best[0]):
                best = (cost, theta, eps, J, it)
        if best is None:
            last = starts[-1]
            raise IdentificationError(f"GreyBox: no start converged ({len(starts)} starts; last: "
                                      f"{last['iterations']} iterations, last cost {last['cost']:.6g})")
        cost, theta, eps, J, it = best
        N = eps.size
        sig2 = float(eps @ eps / max(N - npar, 1))
        cov_full = sig2 * np.linalg.pinv(J.T @ J)
        S = np.diag(scale)
        cov = S @ cov_full[:len(free), :len(free)] @ S
        est = theta[:len(free)] * scale
        self.estimates_ = dict(zip(free, est.tolist(), strict=True))
        self.std_ = dict(zip(free, np.sqrt(np.diag(cov)).tolist(), strict=True))
        self.cov_ = cov
        self.theta_ = theta
        self.params_ = dataclasses.replace(self.plant.params, **{k: float(v) for k, v in self.estimates_.items()})
        self.K_ = np.asarray(theta[len(free):]) if n_k else np.zeros(self.plant.n_states)
        self.noise_variance_ = sig2
        self.residuals_ = np.asarray(eps)
        self.cost_ = cost
        self.n_iter_ = it
        self.starts_ = starts
        conv = [st for st in starts if st["converged"]]
        self.sensitivity_ = {nm: float(np.std([st["estimate"][nm] for st in conv]) / abs(self.estimates_[nm]))
                             for nm in free}
        self.dt_ = data.dt
        self._fns, self._args = fns, args
        return self

    # -- use ----------------------------------------------------------------------------------------
    def to_ss(self) -> StateSpace:
        """Discrete (ZOH) input→output model at the estimates (sample time ``dt_`` [s])."""
        check_fitted(self)
        Ad, bd, c, d, _ = (np.asarray(m) for m in self._fns[2](jnp.asarray(self.theta_), *self._args))
        return StateSpace(Ad, bd[:, None], c[None, :], np.array([[float(d)]]), self.dt_,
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
        ss = self.to_ss()
        K = np.asarray(self.K_, dtype=float)[:, None]
        return kstep_predict(np.asarray(ss.A), np.asarray(ss.B), np.asarray(ss.C), np.asarray(ss.D), K,
                             data.u, data.y, int(k))[:, 0]
