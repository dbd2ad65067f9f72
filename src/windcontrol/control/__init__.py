"""Controller design and controllers: LQ family, gain scheduling, LPV by LMIs.

``windcontrol.control.lpv`` holds the LMI synthesis (``lpv.synthesize``, ``lpv.check``).
"""

from windcontrol.control import lpv
from windcontrol.control.lq import (
    EstimatorResult,
    LQGController,
    LQGParams,
    LQIController,
    LQIResult,
    LQResult,
    StateFeedbackParams,
    bryson,
    dlqe,
    dlqr,
    lq_loop_gain,
    lqe,
    lqg,
    lqg_controller_ss,
    lqg_loop_gain,
    lqi,
    lqr,
    ltr_noise,
)
from windcontrol.control.schedule import (
    DesignPoint,
    GainSchedule,
    ScheduledController,
    ScheduledParams,
    ScheduleTable,
    blend,
    design_schedule,
    interp_table,
    pchip_slopes,
)

__all__ = [
    "lpv",
    "EstimatorResult", "LQGController", "LQGParams", "LQIController", "LQIResult", "LQResult",
    "StateFeedbackParams", "bryson", "dlqe", "dlqr", "lq_loop_gain", "lqe", "lqg", "lqg_controller_ss",
    "lqg_loop_gain", "lqi", "lqr", "ltr_noise",
    "DesignPoint", "GainSchedule", "ScheduledController", "ScheduledParams", "ScheduleTable", "blend",
    "design_schedule", "interp_table", "pchip_slopes",
]
