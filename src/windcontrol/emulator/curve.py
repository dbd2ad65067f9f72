"""The emulated turbine's cq(λ) curve as the loop reads it: tabulated once, read with plain float arithmetic
(no JAX in the loop's 100 Hz path)."""

from __future__ import annotations

import math

import numpy as np

from windcontrol.errors import ConfigError

__all__ = ["CqCurve"]


class CqCurve:
    """cq(λ) of a turbine tabulated once on a fine uniform grid (linear interpolation, held at the ends).

    The cp model is evaluated through :func:`windcontrol.models.aero.cq`. The grid runs from 0 to 1.2 × the
    runaway tip-speed ratio (where cq falls to zero); a cp *table* that ends while cq is still positive cannot
    cover the λ the rotor can reach and is refused.

    Parameters
    ----------
    turbine : windcontrol.models.turbine.Turbine
    pitch : float  blade pitch [rad]
    step : float   grid step in λ [-]
    """

    def __init__(self, turbine: object, pitch: float = 0.0, step: float = 0.005) -> None:
        import jax
        import jax.numpy as jnp

        from windcontrol.models import aero

        model = turbine.cp_model
        upper = float(model.tsr[-1]) if hasattr(model, "tsr") else 30.0
        probe = np.linspace(step, upper, max(int(upper / step), 10))
        cq_probe = np.asarray(jax.vmap(lambda lam: aero.cq(model, lam, pitch))(jnp.asarray(probe)))
        peak = int(np.argmax(cq_probe))
        after = np.nonzero(cq_probe[peak:] <= 0.0)[0]
        if after.size == 0:
            raise ConfigError(f"{turbine.source}: cq table: expected it to cover the reachable tip-speed ratios "
                              f"up to the runaway point (cq ≤ 0), found cq = {cq_probe[-1]:.4g} > 0 at its end "
                              f"λ = {upper:g}; extend the table beyond λ = {upper:g}")
        self.tsr_runaway = float(probe[peak + after[0]])
        self.tsr = np.arange(0.0, 1.2 * self.tsr_runaway + step, step)
        self.cq = np.asarray(jax.vmap(lambda lam: aero.cq(model, lam, pitch))(jnp.asarray(self.tsr)))
        self.cp = self.cq * self.tsr
        self.radius = float(turbine.radius)
        self.rho = float(turbine.rho)
        self.k = 0.5 * self.rho * math.pi * self.radius**3
        self._x0, self._dx, self._n = 0.0, step, self.tsr.size

    def __call__(self, tsr: float) -> float:
        """cq at ``tsr`` [-] (plain float, a few µs)."""
        u = (tsr - self._x0) / self._dx
        if u <= 0:
            return float(self.cq[0])
        i = int(u)
        if i >= self._n - 1:
            return float(self.cq[-1])
        w = u - i
        return float(self.cq[i] * (1.0 - w) + self.cq[i + 1] * w)

    def curve(self) -> dict[str, list[float]]:
        """The curve for display, thinned to ≤ 400 points: {'tsr', 'cq', 'cp'}."""
        s = max(1, self._n // 400)
        return {"tsr": self.tsr[::s].tolist(), "cq": self.cq[::s].tolist(), "cp": self.cp[::s].tolist()}
