"""Safety supervision of the emulation loop: overspeed, over-torque, communication watchdog, e-stop, supervisor.

A trip is latched: the loop sets the torque reference to zero and keeps running (reading, logging, reporting)
until the operator resets it — and a reset is refused while its cause persists.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from windcontrol.errors import ConfigError, SafetyTrip

__all__ = ["SafetyLimits", "TripRecord", "SafetyMonitor"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SafetyLimits:
    """Trip thresholds.

    Attributes
    ----------
    overspeed : float        shaft speed trip [rad/s]
    overtorque : float       measured generator torque trip [N m]
    comm_fail_limit : int    consecutive loop periods without a valid drive exchange before the trip [-]
    """

    overspeed: float = 100.0
    overtorque: float = 12.0
    comm_fail_limit: int = 3

    def __post_init__(self) -> None:
        for name in ("overspeed", "overtorque"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"safety.{name}: expected a positive finite limit, found {v!r}")
        if not isinstance(self.comm_fail_limit, int) or self.comm_fail_limit < 1:
            raise ConfigError(f"safety.comm_fail_limit: expected an integer ≥ 1, found {self.comm_fail_limit!r}")


@dataclass(frozen=True)
class TripRecord:
    """A latched trip: ``cause`` ('overspeed', 'overtorque', 'communication', 'e-stop',
    'supervisor': the parent process died or stopped sending its heartbeat), text, time [s]."""

    cause: str
    message: str
    time: float


class SafetyMonitor:
    """Checks one tick's measurements; :meth:`check` raises :class:`SafetyTrip` when a new trip latches."""

    def __init__(self, limits: SafetyLimits) -> None:
        self.limits = limits
        self.trip: TripRecord | None = None
        self.comm_failures = 0
        self.trips: list[TripRecord] = []

    @property
    def tripped(self) -> bool:
        return self.trip is not None

    def _latch(self, cause: str, message: str, t: float) -> None:
        if self.trip is not None:
            return
        self.trip = TripRecord(cause, message, t)
        self.trips.append(self.trip)
        log.warning("safety trip at t=%.3f s: %s: %s", t, cause, message)
        raise SafetyTrip(f"{cause}: {message}")

    def drive_exchange(self, ok: bool, t: float, error: str = "") -> None:
        """Count a tick's drive exchange; the limit of consecutive failures trips 'communication'."""
        if ok:
            self.comm_failures = 0
            return
        self.comm_failures += 1
        if self.comm_failures >= self.limits.comm_fail_limit:
            self._latch("communication", f"no valid drive reply for {self.comm_failures} loop periods "
                        f"(last error: {error})", t)

    def check(self, omega: float, torque_gen: float, t: float) -> None:
        """Overspeed (|ω| [rad/s]) and over-torque (|Q_gen| [N m]) checks."""
        lim = self.limits
        if abs(omega) > lim.overspeed:
            self._latch("overspeed", f"expected |ω| ≤ {lim.overspeed:g} rad/s, found {omega:.2f} rad/s", t)
        if abs(torque_gen) > lim.overtorque:
            self._latch("overtorque", f"expected |generator torque| ≤ {lim.overtorque:g} N m, found "
                        f"{torque_gen:.2f} N m", t)

    def estop(self, t: float, source: str) -> None:
        """Operator emergency stop."""
        self._latch("e-stop", f"emergency stop from the {source}", t)

    def supervisor(self, t: float, message: str) -> None:
        """The supervising process (``windcontrol emulate``) died or hangs."""
        self._latch("supervisor", message, t)

    def reset(self, omega: float) -> None:
        """Clear a latched trip; refused (ConfigError) while overspeed persists or the drive is silent."""
        if self.trip is None:
            return
        if abs(omega) > self.limits.overspeed:
            raise ConfigError(f"reset: expected |ω| ≤ {self.limits.overspeed:g} rad/s before a reset, "
                              f"found {omega:.2f}")
        if self.comm_failures:
            raise ConfigError(f"reset: expected the drive to answer before a reset, found "
                              f"{self.comm_failures} failed periods in a row")
        log.info("safety trip reset (was %s)", self.trip.cause)
        self.trip = None
