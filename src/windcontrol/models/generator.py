"""Generator and converter models (SPEC §1.3).

* frequency converter: generator torque follows its reference with a first-order lag τ;
* induction generator on the grid: slip stiffness, QE = μ (ωG − ωS);
* synchronous generator on the grid: position coupling, QE = μ (θG − θS);
* the small permanent-magnet generator of the emulator source (Derricott §6), star-equivalent per phase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp

__all__ = [
    "converter_torque_derivative",
    "induction_torque",
    "synchronous_torque",
    "PmsgCircuit",
    "PmsgOperatingPoint",
    "pmsg_operating_point",
]

Array = jax.Array


def converter_torque_derivative(torque_gen: Array, torque_gen_cmd: Array, tau: float) -> Array:
    """dQE/dt = (QE,ref − QE)/τ [N m/s].

    Parameters
    ----------
    torque_gen : present generator torque [N m];  torque_gen_cmd : its reference [N m]
    tau : converter time constant [s] (> 0)
    """
    return (torque_gen_cmd - torque_gen) / tau


def induction_torque(omega_g: Array, omega_sync: float, mu: float) -> Array:
    """Induction generator directly on the grid: QE = μ (ωG − ωS) [N m].

    Parameters
    ----------
    omega_g : generator speed (low-speed side) [rad/s];  omega_sync : synchronous speed [rad/s]
    mu : slip stiffness [N m s/rad]
    """
    return mu * (omega_g - omega_sync)


def synchronous_torque(theta_g: Array, theta_sync: Array, mu: float) -> Array:
    """Synchronous generator on the grid: QE = μ (θG − θS) [N m] (μ in [N m/rad])."""
    return mu * (theta_g - theta_sync)


@dataclass(frozen=True)
class PmsgCircuit:
    """Star-equivalent per-phase circuit of a small permanent-magnet generator.

    Attributes
    ----------
    k_e : back-emf constant, E = k_e ωe [V s/rad] (per phase, RMS)
    R_g : internal resistance per phase [Ω] (source: 0.8485)
    L : inductance per phase [H] (source: 2.358e-3)
    pole_pairs : number of pole pairs [-] (source: ωe = 2π·rpm/15, i.e. 4)
    """

    k_e: float
    R_g: float = 0.8485
    L: float = 2.358e-3
    pole_pairs: int = 4


@dataclass(frozen=True)
class PmsgOperatingPoint:
    """Steady electrical operating point (RMS phasor magnitudes).

    Attributes: ``omega_e`` [rad/s], ``emf`` [V], ``current`` [A], ``voltage`` (terminal) [V],
    ``power`` (electrical, into the load, 3 phases) [W], ``power_copper`` [W], ``torque`` (mechanical) [N m].
    """

    omega_e: Array
    emf: Array
    current: Array
    voltage: Array
    power: Array
    power_copper: Array
    torque: Array


def pmsg_operating_point(circuit: PmsgCircuit, omega_m: Array, R_load: Array) -> PmsgOperatingPoint:
    """Generator quantities at mechanical speed ``omega_m`` [rad/s] into a resistive load ``R_load`` [Ω].

    |I| = E / √(RT² + (ωe L)²), |Vt| = |I| RL, P = 3 |Vt||I|, copper loss 3|I|²Rg, and the mechanical
    torque from the power balance Q = (P + P_cu)/ω_m (zero at standstill).
    """
    omega_e = circuit.pole_pairs * omega_m
    emf = circuit.k_e * omega_e
    r_t = circuit.R_g + R_load
    current = emf / jnp.sqrt(r_t**2 + (omega_e * circuit.L) ** 2)
    voltage = current * R_load
    power = 3.0 * voltage * current
    p_cu = 3.0 * current**2 * circuit.R_g
    torque = jnp.where(jnp.abs(omega_m) > 1e-9, (power + p_cu) / jnp.where(jnp.abs(omega_m) > 1e-9, omega_m,
                                                                             1.0), 0.0)
    return PmsgOperatingPoint(omega_e, emf, current, voltage, power, p_cu, torque)


def rpm_to_rad_s(rpm: float) -> float:
    """Convert [rpm] to [rad/s] (edge helper)."""
    return rpm * 2.0 * math.pi / 60.0
