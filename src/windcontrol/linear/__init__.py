"""Linear models: exact linearisation, trim, state-space objects, c2d/d2c, poles and modes.

The names below are loaded on first use (PEP 562), so that ``from windcontrol.linear.summary import ...`` or
``windcontrol.linear.StateSpace`` imports only the submodule it needs: the covariance and frequency tools bring
scipy.optimize and scipy.signal (about a second of a CLI start-up, BENCHMARKS.md) that a turbine summary never uses.
"""

from __future__ import annotations

from windcontrol._lazy import lazy_names

# Eager: the submodule ``linearize`` shares its name with its function; importing the submodule later (anyone's
# ``import windcontrol.linear.linearize``) would otherwise rebind the package attribute to the module. Both modules
# are light (JAX and numpy only).
from windcontrol.linear.linearize import TrimResult, linearize, trim
from windcontrol.linear.statespace import ModeTable, StateSpace, c2d, d2c, modes, zeros

__all__ = ["TrimResult", "linearize", "trim", "ModeTable", "StateSpace", "c2d", "d2c", "modes", "zeros"]

# the lazily loaded names -> the submodule that defines each
_WHERE = {
    "CovarianceResult": "covariance", "CriterionResult": "covariance",
    "optimize_quadratic_criterion": "covariance", "quadratic_criterion": "covariance",
    "stability_margin": "covariance", "state_covariance": "covariance", "stationary_covariance": "covariance",
    "BodeData": "frequency", "LoopSensitivities": "frequency", "Margins": "frequency", "bode_data": "frequency",
    "loop_sensitivities": "frequency", "margins": "frequency", "to_lti": "frequency",
    "OperatingSchedule": "operating", "check_winds": "operating", "operating_schedule": "operating",
    "rated_wind": "operating",
    "turbine_summary": "summary",
}

__all__ += list(_WHERE)


__getattr__, __dir__ = lazy_names(__name__, _WHERE)
