"""Non-parametric frequency-response estimates: ETFE, Welch, Blackman–Tukey, coherence, and the indirect
closed-loop estimate from an external excitation (Novak 1995; SPEC §2).

All estimates are single-input single-output and return a `FrequencyResponseEstimate` with angular
frequencies [rad/s]. The *direct* estimates (ETFE, Welch, Blackman–Tukey) are biased in closed loop —
towards −1/controller where the noise dominates — and warn on data flagged ``closed_loop=True``. The
indirect estimate ``G = Φ_{y,ux} / Φ_{u,ux}`` uses the cross-spectra with the external, noise-free
excitation ``ux`` and is consistent in closed loop.

Convention: the cross-spectrum ``Φ_{x,y}(ω)`` is ``E{X*(ω) Y(ω)}`` (``scipy.signal.csd(x, y)``), so the
transfer function from u to y is ``Φ_{u,y} / Φ_{u,u}``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.signal

from windcontrol.errors import DataError
from windcontrol.ident._base import ClosedLoopBiasWarning
from windcontrol.ident.data import IdData

__all__ = ["FrequencyResponseEstimate", "etfe", "welch_tf", "blackman_tukey", "coherence", "indirect_tf"]


@dataclass(frozen=True)
class FrequencyResponseEstimate:
    """A non-parametric frequency response.

    Attributes
    ----------
    omega : array   angular frequencies [rad/s]
    response : complex array   G(e^{jω dt}) [output units / input units]
    coherence : array or None   squared coherence [-] where the method provides it
    method : str
    """

    omega: np.ndarray
    response: np.ndarray
    coherence: np.ndarray | None
    method: str

    @property
    def magnitude(self) -> np.ndarray:
        """|G| [output units / input units]."""
        return np.abs(self.response)

    @property
    def phase(self) -> np.ndarray:
        """Unwrapped phase [rad]."""
        return np.unwrap(np.angle(self.response))


def _siso(data: object, method: str, direct: bool) -> tuple[np.ndarray, np.ndarray, float]:
    if not isinstance(data, IdData):
        raise DataError(f"data: expected an IdData record, found {type(data).__name__}")
    if data.n_inputs != 1 or data.n_outputs != 1:
        raise DataError(f"data: {method} expects 1 input and 1 output, found {data.n_inputs} and "
                        f"{data.n_outputs}")
    data.check_excitation(8)
    if direct and data.closed_loop:
        warnings.warn(f"{method}: the direct spectral estimate is biased on closed-loop data; use "
                      "indirect_tf with the external excitation", ClosedLoopBiasWarning, stacklevel=3)
    return data.u[:, 0], data.y[:, 0], data.dt


def _nperseg(n: int, nperseg: int | None) -> int:
    seg = min(n, 512) if nperseg is None else int(nperseg)
    if seg < 8 or seg > n:
        raise DataError(f"nperseg: expected an integer in [8, {n}] (record length), found {nperseg}")
    return seg


def etfe(data: IdData, *, smoothing: int = 1) -> FrequencyResponseEstimate:
    """Empirical transfer-function estimate ``Y(ω)/U(ω)`` at the DFT frequencies (excluding DC).

    Parameters
    ----------
    data : IdData
    smoothing : int
        Width of a Hann window [frequency bins] applied to the cross- and auto-periodograms before the
        ratio (1 = raw ETFE).
    """
    u, y, dt = _siso(data, "etfe", direct=True)
    U, Y = np.fft.rfft(u), np.fft.rfft(y)
    Puy, Puu = np.conj(U) * Y, np.abs(U) ** 2
    if smoothing > 1:
        w = np.hanning(int(smoothing) + 2)[1:-1]
        w /= w.sum()
        Puy = np.convolve(Puy, w, mode="same")
        Puu = np.convolve(Puu, w, mode="same")
    omega = 2 * np.pi * np.fft.rfftfreq(u.size, dt)
    with np.errstate(divide="ignore", invalid="ignore"):
        G = Puy / Puu
    return FrequencyResponseEstimate(omega[1:], G[1:], None, "etfe")


def welch_tf(data: IdData, *, nperseg: int | None = None, noverlap: int | None = None,
             window: str = "hann") -> FrequencyResponseEstimate:
    """Welch (averaged, windowed periodogram) estimate ``Φ_{u,y}/Φ_{u,u}`` with squared coherence.

    Parameters
    ----------
    data : IdData
    nperseg : int, optional
        Segment length [samples] (default min(N, 512)).
    noverlap : int, optional
        Overlap [samples] (default half a segment).
    window : str
        Window name understood by ``scipy.signal.get_window``.
    """
    u, y, dt = _siso(data, "welch_tf", direct=True)
    seg = _nperseg(u.size, nperseg)
    kw = dict(fs=1.0 / dt, window=window, nperseg=seg, noverlap=noverlap)
    f, Puu = scipy.signal.welch(u, **kw)
    _, Pyy = scipy.signal.welch(y, **kw)
    _, Puy = scipy.signal.csd(u, y, **kw)
    with np.errstate(divide="ignore", invalid="ignore"):
        G = Puy / Puu
        coh = np.abs(Puy) ** 2 / (Puu * Pyy)
    return FrequencyResponseEstimate(2 * np.pi * f[1:], G[1:], coh[1:], "welch")


def coherence(data: IdData, *, nperseg: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Squared input–output coherence ``|Φ_{u,y}|²/(Φ_{u,u} Φ_{y,y})`` [-] at angular frequencies
    [rad/s] (Welch averaging, Hann window)."""
    u, y, dt = _siso(data, "coherence", direct=False)
    f, c = scipy.signal.coherence(u, y, fs=1.0 / dt, nperseg=_nperseg(u.size, nperseg))
    return 2 * np.pi * f, c


def _xcov(a: np.ndarray, b: np.ndarray, max_lag: int) -> np.ndarray:
    """Biased cross-covariance R_ab(τ) = (1/N) Σ a(t) b(t+τ) for τ = −M…M."""
    n = a.size
    full = scipy.signal.correlate(b - b.mean(), a - a.mean(), mode="full", method="fft") / n
    mid = n - 1
    return full[mid - max_lag:mid + max_lag + 1]


def blackman_tukey(data: IdData, *, lag_window: int | None = None,
                   n_freq: int = 512) -> FrequencyResponseEstimate:
    """Blackman–Tukey estimate: covariances up to lag M, Hann lag window, Fourier transform; ratio
    ``Φ_{u,y}/Φ_{u,u}`` with squared coherence.

    Parameters
    ----------
    data : IdData
    lag_window : int, optional
        Lag-window half width M [samples] (default min(30, N/10), as MATLAB's ``spa``).
    n_freq : int
        Number of frequencies on (0, π/dt].
    """
    u, y, dt = _siso(data, "blackman_tukey", direct=True)
    M = int(min(30, u.size // 10)) if lag_window is None else int(lag_window)
    if M < 2 or M >= u.size:
        raise DataError(f"lag_window: expected an integer in [2, {u.size - 1}], found {lag_window}")
    lags = np.arange(-M, M + 1)
    w = 0.5 * (1 + np.cos(np.pi * lags / M))
    Ruu, Ryy, Ruy = _xcov(u, u, M), _xcov(y, y, M), _xcov(u, y, M)
    omega = np.linspace(np.pi / dt / n_freq, np.pi / dt, int(n_freq))
    E = np.exp(-1j * np.outer(omega * dt, lags))
    Puu = (E @ (w * Ruu)).real
    Pyy = (E @ (w * Ryy)).real
    Puy = E @ (w * Ruy)
    with np.errstate(divide="ignore", invalid="ignore"):
        G = Puy / Puu
        coh = np.abs(Puy) ** 2 / (Puu * Pyy)
    return FrequencyResponseEstimate(omega, G, coh, "blackman_tukey")


def indirect_tf(data: IdData, *, nperseg: int | None = None,
                window: str = "hann") -> FrequencyResponseEstimate:
    """Indirect closed-loop estimate ``G = Φ_{ux,y} / Φ_{ux,u}`` from the external excitation ``ux``.

    ``data.ux`` must hold the external, disturbance-free signal added to the controller output (Novak's
    PRBS). The coherence returned is that between ``ux`` and ``y`` [-].

    Parameters
    ----------
    data : IdData
        Closed-loop record with ``ux``.
    nperseg : int, optional
        Welch segment length [samples] (default min(N, 512)).
    window : str
    """
    u, y, dt = _siso(data, "indirect_tf", direct=False)
    if data.ux is None:
        raise DataError("data.ux: the indirect estimate needs the external excitation column, found none")
    r = data.ux[:, 0]
    if np.ptp(r) <= 0:
        raise DataError("data.ux: expected an exciting (non-constant) external signal, found a constant one")
    seg = _nperseg(u.size, nperseg)
    kw = dict(fs=1.0 / dt, window=window, nperseg=seg)
    f, Pry = scipy.signal.csd(r, y, **kw)
    _, Pru = scipy.signal.csd(r, u, **kw)
    _, Prr = scipy.signal.welch(r, **kw)
    _, Pyy = scipy.signal.welch(y, **kw)
    with np.errstate(divide="ignore", invalid="ignore"):
        G = Pry / Pru
        coh = np.abs(Pry) ** 2 / (Prr * Pyy)
    return FrequencyResponseEstimate(2 * np.pi * f[1:], G[1:], coh[1:], "indirect")
