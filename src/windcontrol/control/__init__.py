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

from windcontrol.control.lqr_mimo import MIMOLQR, MIMOLQRSettings, mimo_lqr  # noqa: E402
from windcontrol.control.pitch import PIDGains, WindScheduledPID, pole_placement_pi, wind_scheduled_pid  # noqa: E402
from windcontrol.control.supervisor import (  # noqa: E402
    SupervisedController,
    SupervisorSettings,
    supervised,
    supervisor_trace,
    transitions_from_result,
)
from windcontrol.control.yaw import YawController, YawSettings, yaw_plant, yaw_trace  # noqa: E402

__all__ += [
    "MIMOLQR", "MIMOLQRSettings", "mimo_lqr",
    "PIDGains", "WindScheduledPID", "pole_placement_pi", "wind_scheduled_pid",
    "SupervisedController", "SupervisorSettings", "supervised", "supervisor_trace", "transitions_from_result",
    "YawController", "YawSettings", "yaw_plant", "yaw_trace",
]
from windcontrol.control import damper  # noqa: E402,F401  (drive-train damper: DampedController, manual_tuning, …)

__all__ += ["ipc", "mpc"]  # predictive and cyclic-pitch control (issue 13)
from windcontrol.control import ipc, mpc  # noqa: E402
