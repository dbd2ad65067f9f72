"""Exceptions raised by windcontrol.

Every error message names the field (or matrix, or signal), what was expected and what was found.
"""

from __future__ import annotations

import math

__all__ = [
    "WindControlError",
    "ConfigError",
    "DataError",
    "IdentificationError",
    "DesignError",
    "DeviceError",
    "SafetyTrip",
    "SimulationError",
    "require_positive",
]


class WindControlError(Exception):
    """Base class of all windcontrol errors."""


class ConfigError(WindControlError, ValueError):
    """A configuration (turbine file, settings, CLI option) is invalid."""


class DataError(WindControlError, ValueError):
    """Input data (time series, matrices) are invalid: NaN, wrong shape, non-increasing time, …"""


class IdentificationError(WindControlError, RuntimeError):
    """An identification method failed (no convergence, insufficient excitation, …)."""


class DesignError(WindControlError, ValueError):
    """A control or estimator design failed (not stabilisable, infeasible LMI, non-PSD weight, …)."""


class DeviceError(WindControlError, RuntimeError):
    """A serial device did not answer, answered garbage, or failed its checksum."""


class SafetyTrip(WindControlError, RuntimeError):
    """A safety limit tripped (overspeed, overtorque, lost communication)."""


class SimulationError(WindControlError, RuntimeError):
    """A simulation diverged. ``partial`` holds what was logged until then (or ``None``)."""

    def __init__(self, message: str, *, time: float | None = None, state: str | None = None,
                 partial: object | None = None) -> None:
        super().__init__(message)
        self.time = time
        self.state = state
        self.partial = partial


def require_positive(obj: object, names: tuple[str, ...], prefix: str = "") -> None:
    """Check that the attributes ``names`` of ``obj`` (a settings dataclass) are positive finite numbers.

    Raises
    ------
    ConfigError
        ``{prefix}{name}: expected a positive number, found {value!r}`` for the first that is not (a bool is not a
        number here).
    """
    for name in names:
        v = getattr(obj, name)
        if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{prefix}{name}: expected a positive number, found {v!r}")
