"""Second-order pitch actuator with position and rate limits (Bottasso's reduced model, SPEC §4.3)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["pitch_actuator_derivatives"]

Array = jax.Array


def pitch_actuator_derivatives(pitch: Array, pitch_rate: Array, pitch_cmd: Array, omega: float, zeta: float,
                               rate_max: float, pitch_min: float, pitch_max: float) -> tuple[Array, Array]:
    """β̈ = ω²(βc − β) − 2ζωβ̇ with βc clipped to [min, max] and the rate held inside ±rate_max.

    Parameters
    ----------
    pitch : blade pitch β [rad];  pitch_rate : β̇ [rad/s];  pitch_cmd : command βc [rad]
    omega : actuator natural frequency [rad/s];  zeta : damping ratio [-]
    rate_max : rate limit [rad/s];  pitch_min, pitch_max : position limits [rad]

    Returns
    -------
    (dβ/dt [rad/s], dβ̇/dt [rad/s²]). At a rate limit, acceleration further outward is zeroed; at a position
    limit, motion further outward is stopped.
    """
    cmd = jnp.clip(pitch_cmd, pitch_min, pitch_max)
    acc = omega**2 * (cmd - pitch) - 2.0 * zeta * omega * pitch_rate
    at_rate = ((pitch_rate >= rate_max) & (acc > 0)) | ((pitch_rate <= -rate_max) & (acc < 0))
    acc = jnp.where(at_rate, 0.0, acc)
    rate = jnp.clip(pitch_rate, -rate_max, rate_max)
    at_pos = ((pitch >= pitch_max) & (rate > 0)) | ((pitch <= pitch_min) & (rate < 0))
    return jnp.where(at_pos, 0.0, rate), acc
