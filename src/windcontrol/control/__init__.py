"""Controller design and controllers: LQ family, gain scheduling, LPV by LMIs.

``windcontrol.control.lpv`` holds the LMI synthesis (``lpv.synthesize``, ``lpv.check``).

The names below are loaded on first use (PEP 562): ``from windcontrol.control import lqr`` imports ``control.lq``
only, not cvxpy (the LMI synthesis, ~1.9 s) nor scipy.signal; a CLI command pays only for what it uses
(BENCHMARKS.md, "CLI start-up", session 7). No public name equals the name of its own submodule, so a submodule
import cannot rebind a function (the four submodules listed in ``_SUBMODULES`` are public as modules).
"""

from __future__ import annotations

from windcontrol._lazy import lazy_names

_SUBMODULES = ("lpv", "damper", "ipc", "mpc")

# public name -> the submodule that defines it
_WHERE = {
    **dict.fromkeys(("EstimatorResult", "LQGController", "LQGParams", "LQIController", "LQIResult", "LQResult",
                     "StateFeedbackParams", "bryson", "dlqe", "dlqr", "lq_loop_gain", "lqe", "lqg",
                     "lqg_controller_ss", "lqg_loop_gain", "lqi", "lqr", "ltr_noise"), "lq"),
    **dict.fromkeys(("DesignPoint", "GainSchedule", "ScheduledController", "ScheduledParams", "ScheduleTable",
                     "blend", "design_schedule", "interp_table", "pchip_slopes"), "schedule"),
    **dict.fromkeys(("MIMOLQR", "MIMOLQRSettings", "mimo_lqr"), "lqr_mimo"),
    **dict.fromkeys(("PIDGains", "WindScheduledPID", "pole_placement_pi", "wind_scheduled_pid"), "pitch"),
    **dict.fromkeys(("SupervisedController", "SupervisorSettings", "supervised", "supervisor_trace",
                     "transitions_from_result"), "supervisor"),
    **dict.fromkeys(("YawController", "YawSettings", "yaw_plant", "yaw_trace"), "yaw"),
}

__all__ = [*_SUBMODULES, *_WHERE]


__getattr__, __dir__ = lazy_names(__name__, _WHERE)
