"""Input validation and stability checks of the linear-quadratic designs (moved out of lq.py unchanged; lq.py
re-exports ``as_matrix`` and ``square``, which lpv.py and schedule.py import from it)."""

from __future__ import annotations

from typing import Any

import numpy as np

from windcontrol.errors import DesignError

__all__ = ["as_matrix", "square", "check_weight", "fmt_complex", "is_unstable", "check_stabilisable",
           "check_boundary_modes", "closed_loop_check"]


def as_matrix(M: Any, name: str, shape: tuple[int | None, int | None] | None = None) -> np.ndarray:
    """``M`` as a finite float 2-D array, optionally of a given shape (``None`` = any) else DesignError."""
    try:
        a = np.asarray(M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DesignError(f"{name}: expected a real matrix, found {type(M).__name__} ({exc})") from exc
    if a.ndim == 0:
        a = a.reshape(1, 1)
    if a.ndim != 2:
        raise DesignError(f"{name}: expected a 2-D matrix, found an array of shape {a.shape}")
    if shape is not None:
        for k, want in enumerate(shape):
            if want is not None and a.shape[k] != want:
                exp = ", ".join("*" if s is None else str(s) for s in shape)
                raise DesignError(f"{name}: expected shape ({exp}), found {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DesignError(f"{name}: expected finite entries, found NaN or inf")
    return a


def square(M: Any, name: str) -> np.ndarray:
    """``M`` as a square float matrix, else DesignError naming ``name``."""
    a = as_matrix(M, name)
    if a.shape[0] != a.shape[1]:
        raise DesignError(f"{name}: expected a square matrix, found shape {a.shape}")
    return a


def check_weight(M: np.ndarray, name: str, definite: bool) -> np.ndarray:
    """Check a weight/covariance is symmetric and positive (semi-)definite; return its symmetric part."""
    scale = max(1.0, float(np.max(np.abs(M))) if M.size else 1.0)
    if not np.allclose(M, M.T, atol=1e-10 * scale, rtol=1e-10):
        raise DesignError(f"{name}: expected a symmetric matrix, found max |{name} - {name}ᵀ| = "
                          f"{np.max(np.abs(M - M.T)):.3g}")
    Ms = 0.5 * (M + M.T)
    ev = np.linalg.eigvalsh(Ms) if Ms.size else np.zeros(0)
    lo = float(ev.min()) if ev.size else 0.0
    if definite and lo <= 1e-14 * scale:
        raise DesignError(f"{name}: expected a positive definite matrix, found smallest eigenvalue {lo:.3g}")
    if not definite and lo < -1e-10 * scale:
        raise DesignError(f"{name}: expected a positive semidefinite matrix, found smallest eigenvalue "
                          f"{lo:.3g}")
    return Ms


def fmt_complex(z: complex) -> str:
    """``z`` as ``a+bj`` with four significant digits (for error messages)."""
    z = complex(z)
    return f"{z.real:.4g}{z.imag:+.4g}j"


def is_unstable(lam: np.ndarray, discrete: bool, margin: float = 1e-9) -> np.ndarray:
    """Which eigenvalues ``lam`` lie outside the stable region (|λ| < 1 discrete, Re λ < 0 continuous) less
    ``margin``."""
    return np.abs(lam) >= 1.0 - margin if discrete else lam.real >= -margin


def check_stabilisable(A: np.ndarray, B: np.ndarray, discrete: bool, label: str = "(A, B)",
                       verb: str = "stabilisable") -> None:
    """PBH test: every eigenvalue of A outside the stable region must be controllable through B."""
    n = A.shape[0]
    scale = max(1.0, np.linalg.norm(A, 2), np.linalg.norm(B, 2) if B.size else 0.0)
    for lam in np.linalg.eigvals(A):
        if not is_unstable(np.array([lam]), discrete)[0]:
            continue
        M = np.hstack([A - lam * np.eye(n), B])
        smin = np.linalg.svd(M, compute_uv=False)[-1] if n else 1.0
        if smin < 1e-9 * scale:
            raise DesignError(f"{label} not {verb}: mode at {fmt_complex(lam)} is "
                              f"{'uncontrollable' if verb == 'stabilisable' else 'unobservable'}")


def check_boundary_modes(A: np.ndarray, Q: np.ndarray, discrete: bool, label: str) -> None:
    """A mode of A on the stability boundary (imaginary axis / unit circle) that Q does not see makes the
    Riccati equation lack a stabilising solution: raise DesignError naming it."""
    n = A.shape[0]
    scale = max(1.0, np.linalg.norm(A, 2), np.linalg.norm(Q, 2))
    for lam in np.linalg.eigvals(A):
        on = abs(abs(lam) - 1.0) < 1e-9 if discrete else abs(lam.real) < 1e-9 * max(1.0, abs(lam))
        if not on:
            continue
        smin = np.linalg.svd(np.vstack([A - lam * np.eye(n), Q]), compute_uv=False)[-1]
        if smin < 1e-9 * scale:
            where = "unit circle" if discrete else "imaginary axis"
            raise DesignError(f"{label}: mode at {fmt_complex(lam)} on the {where} is not weighted, so the Riccati "
                              "equation has no stabilising solution")


def closed_loop_check(Acl: np.ndarray, discrete: bool, what: str) -> np.ndarray:
    """The poles of ``Acl``; DesignError naming ``what`` where one is not stable (no stabilising Riccati
    solution)."""
    p = np.linalg.eigvals(Acl)
    bad = p[is_unstable(p, discrete, margin=1e-10)] if p.size else p
    if bad.size:
        raise DesignError(f"{what}: Riccati equation has no stabilising solution (closed-loop pole at "
                          f"{fmt_complex(bad[0])})")
    return p
