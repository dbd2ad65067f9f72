"""Static (matplotlib, Agg) figures. Every function returns a Figure; nothing is shown or printed."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_frequency_overlay"]


def _response(item: object, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(omega [rad/s], complex response) of a FrequencyResponseEstimate, StateSpace or fitted model."""
    from windcontrol.ident.spectral import FrequencyResponseEstimate
    from windcontrol.linear.statespace import StateSpace

    if isinstance(item, FrequencyResponseEstimate):
        return item.omega, item.response
    ss = item if isinstance(item, StateSpace) else item.to_ss()
    w = omega if ss.dt is None else omega[omega < np.pi / ss.dt]
    return w, ss.freqresp(w)[:, 0, 0]


def plot_frequency_overlay(estimates: Mapping[str, object], omega: np.ndarray | None = None,
                           title: str = "Frequency response", mark: Mapping[str, float] | None = None):
    """Bode overlay of black-box, grey-box and spectral estimates.

    Parameters
    ----------
    estimates : mapping of str to estimate
        Label → `FrequencyResponseEstimate`, `StateSpace` (continuous or discrete) or fitted estimator
        with ``to_ss()``.
    omega : array, optional
        Angular frequencies for the parametric models [rad/s] (default 0.1…100 rad/s, log-spaced).
    title : str
    mark : mapping of str to float, optional
        Vertical lines, label → frequency [rad/s] (e.g. the resonance).

    Returns
    -------
    matplotlib.figure.Figure
    """
    omega = np.logspace(-1, 2, 400) if omega is None else np.asarray(omega, dtype=float)
    fig, (ax_m, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for label, item in estimates.items():
        w, G = _response(item, omega)
        ok = w > 0
        ax_m.loglog(w[ok], np.abs(G[ok]), label=label)
        ax_p.semilogx(w[ok], np.degrees(np.unwrap(np.angle(G[ok]))), label=label)
    for label, w0 in (mark or {}).items():
        for ax in (ax_m, ax_p):
            ax.axvline(w0, color="0.5", ls="--", lw=0.8)
        ax_m.annotate(label, (w0, 1), xycoords=("data", "axes fraction"), va="top", fontsize=8)
    ax_m.set_ylabel("magnitude [-]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_m.set_title(title)
    ax_m.legend(fontsize=8)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig
