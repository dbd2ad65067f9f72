"""Boundary validation shared by the estimators (shapes, symmetric PSD covariances, non-finite records).

These run once, outside jitted code, and raise `DataError` (shapes, data) or `DesignError` (covariances) with a
message that names the matrix, what was expected and what was found.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from windcontrol.errors import DataError, DesignError

__all__ = ["as_matrix", "as_vec", "check_covariance", "first_nonfinite", "raise_if_nonfinite"]

_SYM_RTOL = 1e-9


def as_matrix(M: object, shape: tuple[int, int], name: str) -> np.ndarray:
    """Convert to a float64 2-D array of the given shape, or raise DataError naming ``name``."""
    a = np.asarray(M, dtype=float)
    if a.ndim == 0 and shape == (1, 1):
        a = a.reshape(1, 1)
    if a.ndim != 2 or a.shape != tuple(shape):
        raise DataError(f"{name}: expected a matrix of shape {tuple(shape)}, found shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DataError(f"{name}: expected finite entries, found NaN or inf")
    return a


def as_vec(v: object, n: int, name: str) -> np.ndarray:
    """Convert to a float64 vector of length ``n``, or raise DataError naming ``name``."""
    a = np.atleast_1d(np.asarray(v, dtype=float))
    if a.ndim != 1 or a.shape[0] != n:
        raise DataError(f"{name}: expected a vector of length {n}, found shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DataError(f"{name}: expected finite entries, found NaN or inf")
    return a


def check_covariance(M: object, n: int, name: str, *, definite: bool = False) -> np.ndarray:
    """Check that ``M`` is an ``n``×``n`` symmetric positive semi-definite (or definite) matrix.

    Parameters
    ----------
    M : array_like
        Candidate covariance [units² of the quantity].
    n : int
        Expected size.
    name : str
        Name used in the error message (``"R1"``, ``"P0"`` …).
    definite : bool
        Require positive definiteness (for matrices that are inverted, e.g. the measurement noise).

    Returns
    -------
    ndarray
        The matrix, exactly symmetrised.

    Raises
    ------
    DataError
        Wrong shape or non-finite entries.
    DesignError
        Not symmetric (relative tolerance 1e-9) or not positive (semi-)definite.
    """
    a = as_matrix(M, (n, n), name)
    scale = max(float(np.max(np.abs(a))), np.finfo(float).tiny)
    asym = float(np.max(np.abs(a - a.T)))
    if asym > _SYM_RTOL * scale:
        raise DesignError(f"{name}: expected a symmetric covariance, found max |{name} - {name}^T| = {asym:.3g} "
                          f"(scale {scale:.3g})")
    a = 0.5 * (a + a.T)
    if n == 0:
        return a
    # scale-invariant test on the correlation matrix D^-1/2 A D^-1/2 (covariances mix units: Pa², m², kg²)
    d = np.diag(a).copy()
    lo = float(np.linalg.eigvalsh(a).min())
    kind = "definite" if definite else "semi-definite"
    if np.any(d < 0) or (definite and np.any(d <= 0)):
        raise DesignError(f"{name}: expected a positive {kind} covariance, found diagonal entry {d.min():.3g} "
                          f"(smallest eigenvalue {lo:.3g})")
    zero = d <= 0
    if np.any(np.abs(a[zero]) > 0):
        raise DesignError(f"{name}: expected a positive semi-definite covariance, found a zero variance with "
                          f"non-zero covariances (smallest eigenvalue {lo:.3g})")
    s = np.where(zero, 1.0, 1.0 / np.sqrt(np.where(zero, 1.0, d)))
    lo_c = float(np.linalg.eigvalsh(a * s[:, None] * s[None, :]).min())
    if definite and not lo_c > 1e-13:
        raise DesignError(f"{name}: expected a positive definite covariance, found smallest eigenvalue {lo:.3g}")
    if lo_c < -1e-10:
        raise DesignError(f"{name}: expected a positive semi-definite covariance, found smallest eigenvalue "
                          f"{lo:.3g}")
    return a


def first_nonfinite(record: Mapping[str, object]) -> tuple[int, str] | None:
    """First step index at which any named per-step array in ``record`` is not finite, and that array's name.

    ``record`` maps names (``"P"``, ``"x"``, ``"S"``) to arrays whose leading axis is the step. Returns ``None``
    when everything is finite. When several arrays fail first at the same step, the first name wins.
    """
    best: tuple[int, str] | None = None
    for name, arr in record.items():
        a = np.asarray(arr)
        bad = ~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1) if a.ndim else ~np.isfinite(a[None])
        if bad.any():
            k = int(np.argmax(bad))
            if best is None or k < best[0]:
                best = (k, name)
    return best


def raise_if_nonfinite(record: Any, fields: tuple[str, ...], what: str) -> None:
    """Raise `DataError` naming the first step and the matrix/vector at which ``record`` went non-finite."""
    hit = first_nonfinite({f: getattr(record, f) for f in fields})
    if hit is not None:
        k, name = hit
        val = np.asarray(getattr(record, name))[k]
        raise DataError(f"{what} went non-finite at step {k}: {name} = {np.array2string(val, precision=4)}")
