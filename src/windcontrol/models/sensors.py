"""Sensor models of the closed-loop simulator: white noise, quantisation, delay.

A measurement is taken at every controller sample from the plant outputs named by the controller
(``controller.measurement_names``). Each measured signal passes, in this order, through

1. additive white Gaussian noise of standard deviation ``noise_std`` [signal unit], drawn from an explicit
   ``jax.random`` key (one draw per controller sample and signal, generated up front so the jitted driver and
   the stepping driver see the same numbers);
2. quantisation to a resolution ``resolution`` [signal unit] (``round(y / q) q``; 0 = none) — a pulse
   tachometer of N pulses per revolution read every controller sample ``dt`` resolves speed to
   ``2π / (N dt)`` rad/s (:func:`pulse_tachometer`);
3. a pure delay of ``delay`` controller samples (the first samples repeat the first measurement).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError

__all__ = ["Sensor", "SensorSet", "SensorStructure", "pulse_tachometer"]

Array = jax.Array


@dataclass(frozen=True)
class Sensor:
    """Model of one measured signal.

    Parameters
    ----------
    noise_std : float
        Standard deviation of additive white noise [signal unit] (0 = none).
    resolution : float
        Quantisation step [signal unit] (0 = none).
    delay : int
        Pure delay in controller samples [-] (0 = none).
    """

    noise_std: float = 0.0
    resolution: float = 0.0
    delay: int = 0

    def __post_init__(self) -> None:
        for name in ("noise_std", "resolution"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"sensor {name}: expected a finite non-negative number, found {v!r}")
        if not (isinstance(self.delay, int | np.integer) and self.delay >= 0):
            raise ConfigError(f"sensor delay: expected a non-negative integer number of samples, found {self.delay!r}")


def pulse_tachometer(n_pulses: int, dt: float, noise_std: float = 0.0, delay: int = 0) -> Sensor:
    """A speed sensor counting ``n_pulses`` pulses per revolution over each sample ``dt``.

    Parameters
    ----------
    n_pulses : int
        Pulses per revolution [-].
    dt : float
        Counting window = controller sample time [s].
    noise_std : float
        Extra white noise [rad/s].
    delay : int
        Delay [controller samples].

    Returns
    -------
    Sensor
        With resolution ``2π / (n_pulses dt)`` [rad/s].
    """
    if not (isinstance(n_pulses, int | np.integer) and n_pulses > 0):
        raise ConfigError(f"n_pulses: expected a positive integer, found {n_pulses!r}")
    if not (isinstance(dt, int | float) and dt > 0):
        raise ConfigError(f"dt: expected a positive sample time [s], found {dt!r}")
    return Sensor(noise_std=noise_std, resolution=2.0 * math.pi / (n_pulses * dt), delay=delay)


class SensorStructure(NamedTuple):
    """What of the sensors changes the compiled loop (hashable; not the values of noise or resolution)."""

    names: tuple[str, ...]
    has_noise: bool
    has_quantisation: bool
    delays: tuple[int, ...]


@dataclass(frozen=True)
class SensorSet:
    """The sensors of all measured signals, as arrays (built by :meth:`build`).

    Attributes
    ----------
    names : tuple of str     measured signal names (the controller's ``measurement_names``)
    noise_std : ndarray (m,)  [signal units]
    resolution : ndarray (m,) [signal units]
    delays : tuple of int    per signal [controller samples] (static: they size the delay buffer)
    """

    names: tuple[str, ...]
    noise_std: np.ndarray
    resolution: np.ndarray
    delays: tuple[int, ...]

    @classmethod
    def build(cls, names: tuple[str, ...], sensors: Mapping[str, Sensor] | None) -> SensorSet:
        """Sensors for ``names``; signals missing from ``sensors`` are ideal.

        Raises
        ------
        ConfigError
            A key of ``sensors`` that is not a measured signal, or a value that is not a :class:`Sensor`.
        """
        sensors = dict(sensors or {})
        for k, v in sensors.items():
            if k not in names:
                raise ConfigError(f"sensors: expected keys among the measured signals {list(names)}, found {k!r}")
            if not isinstance(v, Sensor):
                raise ConfigError(f"sensors[{k!r}]: expected a windcontrol.sim.Sensor, found {type(v).__name__}")
        ss = [sensors.get(n, Sensor()) for n in names]
        return cls(tuple(names), np.array([s.noise_std for s in ss], float),
                   np.array([s.resolution for s in ss], float), tuple(int(s.delay) for s in ss))

    @property
    def has_noise(self) -> bool:
        return bool(np.any(self.noise_std > 0))

    @property
    def has_quantisation(self) -> bool:
        return bool(np.any(self.resolution > 0))

    @property
    def max_delay(self) -> int:
        return max(self.delays, default=0)

    @property
    def static_key(self) -> SensorStructure:
        """What changes the compiled loop (not the values of noise or resolution)."""
        return SensorStructure(self.names, self.has_noise, self.has_quantisation, self.delays)


def measure(static: SensorStructure, std: Array, res: Array, y: Array, z: Array | None,
            buf: Array | None) -> tuple[Array, Array | None]:
    """Apply noise, quantisation and delay (pure; used by both drivers).

    Parameters
    ----------
    static : SensorStructure
        ``SensorSet.static_key``.
    std, res : array (m,)
        Noise standard deviations and resolutions [signal units].
    y : array (m,)
        True signal values [signal units].
    z : array (m,) or None
        Standard-normal draws for this sample.
    buf : array (D + 1, m) or None
        Delay buffer (newest first) holding the previous processed samples.

    Returns
    -------
    (measurement, new buffer)
    """
    delays = static.delays
    if static.has_noise:
        y = y + std * z
    if static.has_quantisation:
        y = jnp.where(res > 0, jnp.round(y / jnp.where(res > 0, res, 1.0)) * res, y)
    if max(delays, default=0) == 0:
        return y, buf
    buf = jnp.concatenate([y[None, :], buf[:-1]], axis=0)
    idx = jnp.asarray(delays)
    return buf[idx, jnp.arange(y.shape[0])], buf
