"""Continuous-time equivalents of identified discrete models, and their pole/zero/ωn/ζ table.

Two conversions: the exact inverse of the zero-order hold (``"zoh"``, `windcontrol.linear.d2c`, matrix
logarithm) and matched poles and zeros (``"matched"``: ``s = ln(z)/dt`` for every pole and finite zero off
the negative real axis, DC gain matched, or the gain at the lowest non-zero frequency when a pole sits at
``z = 1``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from windcontrol.errors import DataError
from windcontrol.linear.statespace import ModeTable, StateSpace, d2c, modes, zeros

__all__ = ["ContinuousModel", "to_continuous"]


@dataclass(frozen=True)
class ContinuousModel:
    """A continuous model with its mode table.

    Attributes
    ----------
    ss : StateSpace   continuous model (dt=None)
    modes : ModeTable   poles [rad/s] with ωn [rad/s] and ζ [-]
    zeros : complex array   transmission zeros [rad/s]
    method : str
    """

    ss: StateSpace
    modes: ModeTable
    zeros: np.ndarray
    method: str

    def as_dict(self) -> dict[str, object]:
        """JSON-ready table: poles as [re, im] pairs, modes (``wn_rad_s``, ``zeta``) and zeros."""
        return {
            "method": self.method,
            "poles_continuous": [[float(p.real), float(p.imag)] for p in self.modes.poles],
            "zeros_continuous": [[float(z.real), float(z.imag)] for z in self.zeros],
            "modes": [{"wn_rad_s": r["wn_rad_s"], "zeta": r["zeta"]} for r in self.modes.as_records()],
        }


def _as_ss(model: object) -> StateSpace:
    if isinstance(model, StateSpace):
        return model
    to_ss = getattr(model, "to_ss", None)
    if to_ss is None:
        raise DataError(f"model: expected a StateSpace or a fitted estimator with to_ss(), found "
                        f"{type(model).__name__}")
    return to_ss()


def _matched(sys: StateSpace) -> StateSpace:
    import control

    dt = sys.dt
    tf = control.ss2tf(sys.to_control())
    zd = np.roots(np.atleast_1d(np.squeeze(tf.num[0][0])))
    pd = np.roots(np.atleast_1d(np.squeeze(tf.den[0][0])))
    for nm, r in (("pole", pd),):
        bad = r[(np.abs(r.imag) < 1e-12) & (r.real <= 0)]
        if bad.size:
            raise DataError(f"matched: a {nm} on the non-positive real axis ({bad[0].real:.4g}) has no "
                            "continuous equivalent")
    zd = zd[~((np.abs(zd.imag) < 1e-9) & (zd.real <= 0))]
    zc = np.log(zd.astype(complex)) / dt
    pc = np.log(pd.astype(complex)) / dt
    w0 = 1e-3 * min(np.min(np.abs(pc[np.abs(pc) > 1e-9])) if np.any(np.abs(pc) > 1e-9) else 1.0, 1.0 / dt)
    gd = complex(tf(np.exp(1j * w0 * dt)))
    kc = np.prod(1j * w0 - pc) / np.prod(1j * w0 - zc) if zc.size else np.prod(1j * w0 - pc)
    k = float(np.real(gd * kc))
    ct = control.zpk(zc, pc, k)
    out = StateSpace.from_control(ct)
    return StateSpace(out.A, out.B, out.C, out.D, None, input_names=sys.input_names,
                      output_names=sys.output_names)


def to_continuous(model: object, method: str = "zoh") -> ContinuousModel:
    """Continuous equivalent of a discrete model (a `StateSpace` or any fitted estimator) and its modes.

    Parameters
    ----------
    model : StateSpace or fitted estimator
        Discrete model with sample time dt [s].
    method : {"zoh", "matched"}

    Returns
    -------
    ContinuousModel
    """
    sys = _as_ss(model)
    if sys.dt is None:
        raise DataError("model: expected a discrete model, found a continuous one (dt=None)")
    if method == "zoh":
        cs = d2c(sys, "zoh")
    elif method == "matched":
        cs = _matched(sys)
    else:
        raise DataError(f"method: expected 'zoh' or 'matched', found {method!r}")
    return ContinuousModel(cs, modes(cs), zeros(cs), method)
