"""Model validation: fit percentage, residual tests with confidence bounds, AIC/FPE order selection.

Follows MATLAB's ``compare``/``resid`` and Ljung (1999) §16.6: residual auto-correlations of a white
sequence are ≈ N(0, 1/N) for every lag, so ``± z_{(1+c)/2} / √N`` bounds each lag, and
``N Σ_{τ=1..M} r²(τ)`` is ≈ χ²(M). The input–residual cross-correlation test uses the same bound and
``N Σ_{τ=−M..M} r²_{εu}(τ)`` ≈ χ²(2M+1) (exact when the input is white; approximate otherwise).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import scipy.signal
import scipy.stats

from windcontrol.errors import DataError
from windcontrol.ident._base import check_fitted
from windcontrol.ident.data import IdData

__all__ = ["fit_percent", "compare", "ResidualTest", "residual_test", "aic", "fpe", "select_order_by"]


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """Normalised fit ``100 (1 − ‖y − ŷ‖ / ‖y − mean(y)‖)`` [%] (100 = perfect, can be negative)."""
    y = np.asarray(y, dtype=float).reshape(-1)
    y_hat = np.asarray(y_hat, dtype=float).reshape(-1)
    if y.shape != y_hat.shape:
        raise DataError(f"y, y_hat: expected equal lengths, found {y.size} and {y_hat.size}")
    den = np.linalg.norm(y - y.mean())
    if den == 0:
        raise DataError("y: expected a varying output, found a constant one (fit undefined)")
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat) / den))


def compare(model: object, data: IdData, k: int | None = None) -> float:
    """Fit [%] of a fitted model on ``data``: simulation (``k=None``) or k-step-ahead prediction."""
    check_fitted(model)
    y_hat = model.simulate(data) if k is None else model.predict(data, k=k)
    return fit_percent(data.y[:, 0], np.asarray(y_hat).reshape(-1))


@dataclass(frozen=True)
class ResidualTest:
    """Residual analysis.

    Attributes
    ----------
    lags : int array   0…M for the auto-correlation
    autocorr : array   normalised residual auto-correlation r_εε(τ), τ = 0…M [-]
    xlags : int array   −M…M for the cross-correlation (positive: input leads residual)
    xcorr : array   normalised input–residual cross-correlation r_εu(τ) [-]
    bound : float   per-lag confidence bound z/√N [-]
    confidence : float
    whiteness_statistic, whiteness_threshold : float   N Σ r² and its χ²(M) quantile
    independence_statistic, independence_threshold : float   N Σ r_εu² and its χ²(2M+1) quantile
    """

    lags: np.ndarray
    autocorr: np.ndarray
    xlags: np.ndarray
    xcorr: np.ndarray
    bound: float
    confidence: float
    whiteness_statistic: float
    whiteness_threshold: float
    independence_statistic: float
    independence_threshold: float

    @property
    def white(self) -> bool:
        """Residuals pass the whiteness (χ²) test."""
        return self.whiteness_statistic < self.whiteness_threshold

    @property
    def independent(self) -> bool:
        """Residuals pass the input-independence (χ²) test."""
        return self.independence_statistic < self.independence_threshold


def _ncorr(a: np.ndarray, b: np.ndarray, max_lag: int) -> np.ndarray:
    """r_ab(τ) = Σ a(t) b(t+τ) / (N σ_a σ_b) for τ = −M…M."""
    a = a - a.mean()
    b = b - b.mean()
    n = a.size
    full = scipy.signal.correlate(b, a, mode="full", method="fft")
    mid = n - 1
    return full[mid - max_lag:mid + max_lag + 1] / (n * a.std() * b.std())


def residual_test(residuals: np.ndarray, u: np.ndarray, *, max_lag: int = 25,
                  confidence: float = 0.99) -> ResidualTest:
    """Whiteness and input–residual independence tests.

    Parameters
    ----------
    residuals : array, shape (N,)
        One-step prediction errors [output units].
    u : array, shape (N,)
        Input [input units].
    max_lag : int
        Largest lag M [samples].
    confidence : float
        Confidence level of the bounds (e.g. 0.99).
    """
    e = np.asarray(residuals, dtype=float).reshape(-1)
    u = np.asarray(u, dtype=float).reshape(-1)
    if e.size != u.size:
        raise DataError(f"residuals, u: expected equal lengths, found {e.size} and {u.size}")
    if not 1 <= max_lag < e.size // 2:
        raise DataError(f"max_lag: expected an integer in [1, {e.size // 2 - 1}], found {max_lag}")
    if not 0 < confidence < 1:
        raise DataError(f"confidence: expected a level in (0, 1), found {confidence}")
    n = e.size
    ree = _ncorr(e, e, max_lag)[max_lag:]
    reu = _ncorr(u, e, max_lag)
    z = scipy.stats.norm.ppf(0.5 + confidence / 2)
    return ResidualTest(np.arange(max_lag + 1), ree, np.arange(-max_lag, max_lag + 1), reu, float(z / np.sqrt(n)),
                        confidence, float(n * np.sum(ree[1:] ** 2)),
                        float(scipy.stats.chi2.ppf(confidence, max_lag)), float(n * np.sum(reu**2)),
                        float(scipy.stats.chi2.ppf(confidence, 2 * max_lag + 1)))


def _nv(model: object) -> tuple[float, int, int]:
    check_fitted(model)
    res = getattr(model, "residuals_", None)
    if res is None:
        raise DataError(f"model: {type(model).__name__} has no residuals_ for AIC/FPE")
    n = res.size
    return float(res @ res / n), int(model.theta_.size), n


def aic(model: object) -> float:
    """Akaike's information criterion ``N ln V + 2d + N (ln 2π + 1)`` (MATLAB's ``aic``), V the mean
    squared one-step prediction error, d the number of parameters."""
    V, d, n = _nv(model)
    return float(n * np.log(V) + 2 * d + n * (np.log(2 * np.pi) + 1))


def fpe(model: object) -> float:
    """Akaike's final prediction error ``V (1 + d/N)/(1 − d/N)`` [output units²]."""
    V, d, n = _nv(model)
    return float(V * (1 + d / n) / (1 - d / n))


def select_order_by(make: Callable[[int], object], orders: Iterable[int], data: IdData,
                    criterion: str = "aic") -> tuple[int, dict[int, float]]:
    """Fit ``make(order)`` for every order and return the order minimising AIC or FPE and the table.

    The table holds the normalised AIC ``ln V + 2d/N`` (or FPE), so models with different numbers of
    residuals (ARX drops its first max(na, nk+nb−1) samples) compare fairly.

    Parameters
    ----------
    make : callable
        ``order -> unfitted estimator`` (e.g. ``lambda n: ARX(na=n, nb=n)``).
    orders : iterable of int
    data : IdData
    criterion : {"aic", "fpe"}
    """
    if criterion not in ("aic", "fpe"):
        raise DataError(f"criterion: expected 'aic' or 'fpe', found {criterion!r}")

    def crit(model: object) -> float:
        # per-sample forms, comparable when models use slightly different numbers of residuals
        V, d, n = _nv(model)
        return float(np.log(V) + 2 * d / n) if criterion == "aic" else fpe(model)

    table = {int(n): crit(make(int(n)).fit(data)) for n in orders}
    if not table:
        raise DataError("orders: expected at least one order, found none")
    return min(table, key=table.__getitem__), table
