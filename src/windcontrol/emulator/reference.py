"""Reference answers from the turbine model, for validating the emulator (computed with the library's JAX
models — :func:`windcontrol.models.aero.torque_aero` and :func:`windcontrol.models.generator.pmsg_operating_point`
— independently of the loop's float path).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.optimize

from windcontrol.errors import ConfigError
from windcontrol.models.aero import torque_aero
from windcontrol.models.generator import PmsgCircuit, pmsg_operating_point

__all__ = ["steady_state", "circuit_of"]


def circuit_of(turbine: object) -> PmsgCircuit:
    """The PMSG circuit of a turbine file's [generator] section."""
    g = turbine.spec.generator
    return PmsgCircuit(k_e=g.k_e, R_g=g.R_g, L=g.L, pole_pairs=g.pole_pairs)


def steady_state(turbine: object, wind: float, R_load: float, pitch: float = 0.0) -> dict[str, float]:
    """Stable operating point of the turbine driving its PMSG into ``R_load`` [Ω] at ``wind`` [m/s].

    Returns ``omega`` [rad/s], ``tsr`` [-], ``torque`` [N m], ``power`` (electrical, into the load) [W],
    ``voltage_ll`` [V], ``current`` [A], ``frequency`` (electrical) [Hz]. The equilibrium is the largest-speed
    root of Q_aero(ω) = Q_gen(ω) (the one the rotor settles at from above and below).
    """
    circ = circuit_of(turbine)

    def f(w: float) -> float:
        qa = float(torque_aero(turbine.cp_model, w, wind, pitch, turbine.radius, turbine.rho))
        return qa - float(pmsg_operating_point(circ, w, R_load).torque)

    grid = np.linspace(0.5, 250.0, 500)
    vals = np.array([f(w) for w in grid])
    idx = np.nonzero((vals[:-1] > 0) & (vals[1:] <= 0))[0]
    if idx.size == 0:
        raise ConfigError(f"steady state: expected an equilibrium at {wind:g} m/s into {R_load:g} Ω, found none "
                          "below 250 rad/s")
    w = scipy.optimize.brentq(f, grid[idx[-1]], grid[idx[-1] + 1], xtol=1e-10)
    op = pmsg_operating_point(circ, w, R_load)
    return {"omega": w, "tsr": w * turbine.radius / wind, "torque": float(op.torque), "power": float(op.power),
            "voltage_ll": math.sqrt(3.0) * float(op.voltage), "current": float(op.current),
            "frequency": circ.pole_pairs * w / (2 * math.pi)}
