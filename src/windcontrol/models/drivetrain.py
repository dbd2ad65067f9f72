"""Drive-train mechanics (Novak §Physical Modeling, SPEC §1.1): one-mass and two-mass models.

All quantities are referred to the low-speed (rotor) side through an ideal gearbox of ratio N.
"""

from __future__ import annotations

import jax

__all__ = [
    "shaft_torque",
    "two_mass_derivatives",
    "one_mass_derivative",
    "inertia_to_lss",
    "torque_to_lss",
    "speed_to_hss",
    "two_mass_energy",
]

Array = jax.Array


def shaft_torque(theta_s: Array, omega_r: Array, omega_g: Array, K_s: float, B_s: float) -> Array:
    """Shaft torque Q = Ks θ + Bs (ωT − ωG) [N m].

    Parameters
    ----------
    theta_s : shaft twist [rad];  omega_r, omega_g : rotor and generator (low-speed side) speeds [rad/s]
    K_s : torsional stiffness [N m/rad];  B_s : torsional damping [N m s/rad]
    """
    return K_s * theta_s + B_s * (omega_r - omega_g)


def two_mass_derivatives(omega_r: Array, omega_g: Array, theta_s: Array, torque_aero: Array,
                         torque_gen: Array, J_t: float, J_g: float, K_s: float,
                         B_s: float) -> tuple[Array, Array, Array]:
    """Two-mass drive train: JT ω̇T = QA − Q, JG ω̇G = Q − QE, θ̇ = ωT − ωG.

    Parameters
    ----------
    omega_r, omega_g : rotor / generator speed (low-speed side) [rad/s]
    theta_s : shaft twist [rad]
    torque_aero : aerodynamic torque QA [N m];  torque_gen : generator torque QE (low-speed side) [N m]
    J_t, J_g : rotor / generator inertia (low-speed side) [kg m²]
    K_s, B_s : shaft stiffness [N m/rad] and damping [N m s/rad]

    Returns
    -------
    (dω_r/dt [rad/s²], dω_g/dt [rad/s²], dθ/dt [rad/s])
    """
    q = shaft_torque(theta_s, omega_r, omega_g, K_s, B_s)
    return (torque_aero - q) / J_t, (q - torque_gen) / J_g, omega_r - omega_g


def one_mass_derivative(torque_aero: Array, torque_gen: Array, J_total: float) -> Array:
    """Rigid drive train: (JT + JG) ω̇ = QA − QE [rad/s²].

    Parameters
    ----------
    torque_aero, torque_gen : [N m] (low-speed side);  J_total : JT + JG [kg m²]
    """
    return (torque_aero - torque_gen) / J_total


def inertia_to_lss(J_hss: float, gearbox_ratio: float) -> float:
    """High-speed-side inertia referred to the low-speed side: N² J [kg m²]."""
    return gearbox_ratio**2 * J_hss


def torque_to_lss(torque_hss: Array, gearbox_ratio: float) -> Array:
    """High-speed-side torque referred to the low-speed side: N Q [N m]."""
    return gearbox_ratio * torque_hss


def speed_to_hss(omega_lss: Array, gearbox_ratio: float) -> Array:
    """Low-speed-side speed seen on the high-speed (generator) side: N ω [rad/s]."""
    return gearbox_ratio * omega_lss


def two_mass_energy(omega_r: Array, omega_g: Array, theta_s: Array, J_t: float, J_g: float,
                    K_s: float) -> Array:
    """Kinetic plus spring energy ½JTωT² + ½JGωG² + ½Ksθ² [J]."""
    return 0.5 * J_t * omega_r**2 + 0.5 * J_g * omega_g**2 + 0.5 * K_s * theta_s**2
