"""Torque-path pieces of the emulation loop (SPEC §6, §1.3), as small plain-float functions and classes.

* the star-equivalent PMSG in float arithmetic (the loop runs at up to 1 kHz; the JAX model in
  :mod:`windcontrol.models.generator` costs ~100 µs per call there, so the same formulas are written here and
  the tests check them against :func:`~windcontrol.models.generator.pmsg_operating_point`);
* generator torque from measured RMS line-to-line voltage, phase current and speed;
* a filtered ("dirty") derivative of speed for inertia emulation, Q_cmd = Q_aero − (J_turbine − J_rig)·dω/dt;
* the compensation PI with anti-windup and a freeze input (no valid meter reading → hold);
* the static-friction kick at standstill above cut-in;
* torque limits and a slew-rate limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from windcontrol.errors import ConfigError
from windcontrol.models.generator import PmsgCircuit

__all__ = ["pmsg_torque", "pmsg_current", "generator_torque_measured", "FilteredDerivative", "CompensationPI",
           "StictionKick", "TorqueLimiter"]


def pmsg_current(circuit: PmsgCircuit, omega_m: float, R_load: float) -> float:
    """Phase current |I| = E/√(RT² + (ωe L)²) [A] at mechanical speed ``omega_m`` [rad/s], load ``R_load`` [Ω]."""
    we = circuit.pole_pairs * abs(omega_m)
    rt = circuit.R_g + R_load
    return circuit.k_e * we / math.sqrt(rt * rt + (we * circuit.L) ** 2)


def pmsg_torque(circuit: PmsgCircuit, omega_m: float, R_load: float) -> float:
    """Mechanical torque of the loaded PMSG [N m]: (P + P_cu)/ω = 3 I² RT/ω, odd in ω and 0 at standstill."""
    p = circuit.pole_pairs
    we = p * omega_m
    rt = circuit.R_g + R_load
    return 3.0 * (circuit.k_e * p) ** 2 * omega_m * rt / (rt * rt + (we * circuit.L) ** 2)


def generator_torque_measured(circuit: PmsgCircuit, voltage_ll: float, current: float, omega_m: float,
                              omega_min: float = 1.0) -> float:
    """Generator torque from measurements: (√3 V_LL I + 3 I² R_g)/ω [N m].

    Parameters
    ----------
    voltage_ll : RMS line-to-line terminal voltage [V];  current : RMS phase current [A]
    omega_m : shaft speed [rad/s];  omega_min : below this speed the torque is reported as 0 [rad/s]
    """
    if abs(omega_m) < omega_min:
        return 0.0
    return (math.sqrt(3.0) * voltage_ll * current + 3.0 * current * current * circuit.R_g) / abs(omega_m)


class FilteredDerivative:
    """dω/dt through s/(τ s + 1), discretised by backward Euler on the measured sample interval.

    Parameters
    ----------
    tau : float  filter time constant [s] (> 0)
    """

    def __init__(self, tau: float) -> None:
        if not (tau > 0 and math.isfinite(tau)):
            raise ConfigError(f"derivative_tau: expected a positive time constant [s], found {tau!r}")
        self.tau = tau
        self.value = 0.0
        self._last: float | None = None

    def reset(self, x: float | None = None) -> None:
        """Forget the history (the next sample only primes the filter)."""
        self.value = 0.0
        self._last = x

    def update(self, x: float, dt: float) -> float:
        """New sample ``x`` after ``dt`` [s]; returns the filtered derivative [unit of x per s]."""
        if self._last is None or dt <= 0:
            self._last = x
            return self.value
        self.value = (self.tau * self.value + (x - self._last)) / (self.tau + dt)
        self._last = x
        return self.value


@dataclass
class CompensationPI:
    """PI on (required − measured) shaft torque; its output is added to the feed-forward torque.

    Attributes
    ----------
    kp : float    proportional gain [-]
    ki : float    integral gain [1/s]
    limit : float output bound ± [N m] (the integral is clamped there: anti-windup)
    """

    kp: float = 0.3
    ki: float = 6.0
    limit: float = 5.0
    integral: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "limit"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"compensation.{name}: expected a finite number ≥ 0, found {v!r}")

    def update(self, error: float, dt: float, frozen: bool = False) -> float:
        """Output [N m] for torque error ``error`` [N m] over ``dt`` [s]; ``frozen`` holds the integral."""
        if not frozen:
            self.integral = min(max(self.integral + self.ki * error * dt, -self.limit), self.limit)
        out = self.integral + (0.0 if frozen else self.kp * error)
        return min(max(out, -self.limit), self.limit)


@dataclass
class StictionKick:
    """Extra break-away torque for a short time when the shaft stands still and the wind is above cut-in.

    Attributes
    ----------
    torque : float      kick torque [N m];  duration : float  kick length [s]
    standstill : float  speed below which the shaft counts as standing [rad/s]
    """

    torque: float = 4.0
    duration: float = 0.3
    standstill: float = 0.5
    _until: float = -1.0
    _armed: bool = True

    def update(self, omega: float, wind: float, cut_in: float, t: float) -> float:
        """Kick torque [N m] at time ``t`` [s]; re-arms once the shaft has left standstill."""
        if abs(omega) >= self.standstill:
            self._armed = True
        if t < self._until:
            return self.torque
        if self._armed and abs(omega) < self.standstill and wind >= cut_in and self.torque > 0:
            self._armed = False
            self._until = t + self.duration
            return self.torque
        return 0.0


@dataclass
class TorqueLimiter:
    """Clamp to [torque_min, torque_max] [N m] and to a slew rate ± ``slew`` [N m/s]."""

    torque_min: float
    torque_max: float
    slew: float
    last: float = 0.0

    def __post_init__(self) -> None:
        if not self.torque_min < self.torque_max:
            raise ConfigError(f"torque limits: expected torque_min < torque_max, found {self.torque_min!r} "
                              f"and {self.torque_max!r} N m")
        if not self.slew > 0:
            raise ConfigError(f"torque slew limit: expected a positive rate [N m/s], found {self.slew!r}")

    def update(self, torque: float, dt: float) -> float:
        """Limited torque [N m]."""
        step = self.slew * max(dt, 0.0)
        q = min(max(torque, self.last - step), self.last + step)
        q = min(max(q, self.torque_min), self.torque_max)
        self.last = q
        return q
