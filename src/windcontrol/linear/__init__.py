"""Linear models: exact linearisation, trim, state-space objects, c2d/d2c, poles and modes."""

from windcontrol.linear.linearize import TrimResult, linearize, trim
from windcontrol.linear.statespace import ModeTable, StateSpace, c2d, d2c, modes, zeros

__all__ = ["StateSpace", "ModeTable", "TrimResult", "linearize", "trim", "c2d", "d2c", "modes", "zeros"]

from windcontrol.linear.covariance import (  # noqa: E402
    CovarianceResult,
    CriterionResult,
    optimize_quadratic_criterion,
    quadratic_criterion,
    stability_margin,
    state_covariance,
    stationary_covariance,
)
from windcontrol.linear.frequency import (  # noqa: E402
    BodeData,
    LoopSensitivities,
    Margins,
    bode_data,
    loop_sensitivities,
    margins,
    to_lti,
)

__all__ += [
    "CovarianceResult", "CriterionResult", "optimize_quadratic_criterion", "quadratic_criterion",
    "stability_margin", "state_covariance", "stationary_covariance",
    "BodeData", "LoopSensitivities", "Margins", "bode_data", "loop_sensitivities", "margins", "to_lti",
]

from windcontrol.linear.operating import OperatingSchedule, check_winds, operating_schedule, rated_wind  # noqa: E402

__all__ += ["OperatingSchedule", "check_winds", "operating_schedule", "rated_wind"]

from windcontrol.linear.summary import turbine_summary  # noqa: E402

__all__ += ["turbine_summary"]
