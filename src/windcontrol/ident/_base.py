"""Shared pieces of the identification estimators: not-fitted checks, data checks, polynomial helpers."""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg

from windcontrol.errors import DataError, IdentificationError
from windcontrol.ident.data import IdData

__all__ = ["NotFittedError", "ClosedLoopBiasWarning", "check_data", "check_fitted", "stabilize",
           "max_root", "shift", "lstsq"]


class NotFittedError(IdentificationError, AttributeError):
    """An estimator was used (predict, simulate, to_ss, …) before ``fit`` ran."""


class ClosedLoopBiasWarning(UserWarning):
    """A method known to be biased in closed loop was applied to data flagged ``closed_loop=True``."""


def check_fitted(est: object, attr: str = "theta_") -> None:
    """Raise `NotFittedError` unless ``est`` has the fitted attribute ``attr``."""
    if not hasattr(est, attr):
        raise NotFittedError(f"{type(est).__name__}: not fitted yet; call fit(data) first")


def check_data(data: object, *, siso: bool, method: str, biased_closed_loop: bool,
               stacklevel: int = 4) -> IdData:
    """Validate the record handed to ``fit`` and warn when a closed-loop-biased method meets closed-loop
    data."""
    if not isinstance(data, IdData):
        raise DataError(f"data: expected an IdData record, found {type(data).__name__}")
    if siso and (data.n_inputs != 1 or data.n_outputs != 1):
        raise DataError(f"data: {method} is single-input single-output; expected 1 input and 1 output, "
                        f"found {data.n_inputs} and {data.n_outputs} (use N4SID for MIMO)")
    if biased_closed_loop and data.closed_loop:
        warnings.warn(f"{method} is biased on closed-loop data (the input is correlated with the noise); "
                      "use ARMAX/BJ, N4SID with a reference, or the indirect spectral estimate",
                      ClosedLoopBiasWarning, stacklevel=stacklevel)
    return data


def max_root(poly: np.ndarray) -> float:
    """Largest root modulus of a monic polynomial in q⁻¹ (0 for a constant)."""
    poly = np.asarray(poly, dtype=float)
    if poly.size <= 1:
        return 0.0
    return float(np.max(np.abs(np.roots(poly))))


def stabilize(poly: np.ndarray, radius: float = 0.99) -> np.ndarray:
    """Reflect roots of a monic q⁻¹ polynomial outside ``radius`` into the unit disc (keeps the spectrum
    shape up to a gain)."""
    poly = np.asarray(poly, dtype=float)
    if poly.size <= 1 or max_root(poly) < radius:
        return poly
    r = np.roots(poly)
    out = np.abs(r) >= radius
    r[out] = radius**2 / np.conj(r[out]) if radius < 1 else 1.0 / np.conj(r[out])
    return np.real(np.poly(r))


def shift(x: np.ndarray, k: int) -> np.ndarray:
    """``x`` delayed by ``k`` samples with zero initial values."""
    if k <= 0:
        return x
    out = np.zeros_like(x)
    out[k:] = x[:-k] if k < x.size else 0.0
    return out


def lstsq(Phi: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares solution of ``Phi θ ≈ y`` for tall, well-posed problems.

    Normal equations on the column-scaled regressors with one step of iterative refinement (accuracy
    close to an SVD solve, several times faster on tall matrices); falls back to ``numpy.linalg.lstsq``
    when the Gram matrix is numerically singular.
    """
    scale = np.sqrt(np.sum(Phi * Phi, axis=0))
    if np.any(scale == 0):
        return np.linalg.lstsq(Phi, y, rcond=None)[0]
    P = Phi / scale
    G = P.T @ P
    try:
        cho = scipy.linalg.cho_factor(G)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(Phi, y, rcond=None)[0]
    if np.linalg.cond(G) > 1e12:
        return np.linalg.lstsq(Phi, y, rcond=None)[0]
    th = scipy.linalg.cho_solve(cho, P.T @ y)
    th += scipy.linalg.cho_solve(cho, P.T @ (y - P @ th))
    return th / scale
