"""First fore-aft tower mode: M ẍ + C ẋ + K x = F (SPEC §4.3)."""

from __future__ import annotations

import math

import jax

__all__ = ["tower_derivatives", "tower_from_frequency"]

Array = jax.Array


def tower_derivatives(tower_x: Array, tower_v: Array, force: Array, mass: float, damping: float,
                      stiffness: float) -> tuple[Array, Array]:
    """Tower-top fore-aft motion.

    Parameters
    ----------
    tower_x : displacement [m];  tower_v : velocity [m/s];  force : rotor thrust [N]
    mass : modal mass [kg];  damping : [N s/m];  stiffness : [N/m]

    Returns
    -------
    (dx/dt [m/s], dv/dt [m/s²])
    """
    return tower_v, (force - damping * tower_v - stiffness * tower_x) / mass


def tower_from_frequency(mass: float, frequency: float, zeta: float) -> tuple[float, float]:
    """Stiffness [N/m] and damping [N s/m] from modal mass [kg], natural frequency [rad/s] and ζ [-]."""
    k = mass * frequency**2
    return k, 2.0 * zeta * math.sqrt(k * mass)
