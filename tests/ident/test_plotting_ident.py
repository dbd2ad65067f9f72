"""plot_frequency_overlay returns a figure with one curve per estimate."""

from __future__ import annotations

import matplotlib.figure
import numpy as np

from windcontrol.ident import ARMAX, to_continuous, welch_tf
from windcontrol.plotting import plot_frequency_overlay


def test_overlay(novak_open_data):
    m = ARMAX(na=3, nb=3, nc=2).fit(novak_open_data)
    spec = welch_tf(novak_open_data, nperseg=256)
    fig = plot_frequency_overlay({"ARMAX": m, "continuous": to_continuous(m).ss, "Welch": spec},
                                 mark={"ωn": 16.79})
    assert isinstance(fig, matplotlib.figure.Figure)
    ax_m, ax_p = fig.axes
    assert len(ax_m.get_lines()) == 3 + 1  # three curves and the marker line
    # the parametric curve follows |G| of the model
    w, mag = ax_m.get_lines()[0].get_data()
    assert np.allclose(mag, np.abs(m.to_ss().freqresp(w)[:, 0, 0]))
    assert ax_p.get_xlabel() == "frequency [rad/s]"
