"""Closed-loop simulation: plant + sensors + discrete controller + actuator limits + wind.

``rollout`` is the core: the closed loop as one pure function (jit, vmap and grad go through it; no validation).
``simulate`` runs the whole loop jitted under ``lax.scan``; ``simulate_batch`` runs many scenarios under ``vmap``
(noise seeds, controller parameters, wind records; common random numbers on request), planned by ``plan_batch``
(an inspectable ``BatchPlan``) and run by ``execute_batch``; ``simulate_stepping`` and
``Stepper`` call a plain-Python controller every controller sample. All return a :class:`SimResult`.
"""

from windcontrol.models.sensors import Sensor, SensorSet, pulse_tachometer
from windcontrol.sim.batch import BatchPlan, execute_batch, plan_batch, simulate_batch
from windcontrol.sim.core import LoopState, rollout
from windcontrol.sim.engine import (
    ActuatorLimits,
    OpenLoop,
    rk4_step_interp,
    signal_names,
    simulate,
    wind_samples,
)
from windcontrol.sim.result import SimResult
from windcontrol.sim.stepping import Stepper, simulate_stepping

__all__ = ["ActuatorLimits", "BatchPlan", "LoopState", "OpenLoop", "SimResult", "Sensor", "SensorSet", "Stepper",
           "pulse_tachometer", "rk4_step_interp", "rollout", "signal_names", "simulate", "simulate_batch",
           "simulate_stepping", "wind_samples", "plan_batch", "execute_batch"]
