"""Design by simulation (DESIGN "Layers": above ``sim`` and ``analysis``): controllers designed or judged by running
them in closed loop.

* :mod:`windcontrol.tuning.pid` — the wind-scheduled pitch PID's gain optimisation (differential evolution, then
  gradients through the simulator's core ``rollout``) and the comparison of gain tables on common turbulent winds;
* :mod:`windcontrol.tuning.cyclic` — the cyclic-pitch designs of :mod:`windcontrol.control.ipc` evaluated on their
  linear and orbit criteria and compared by simulation in steady sheared and in turbulent wind;
* :mod:`windcontrol.tuning.dtd` — the drive-train damper's automatic tuning (Mathiopoulos & Watson): experiments,
  identification, closed-loop grid search on the identified plant and selection by simulation (import the module;
  its stage names — ``tune``, ``select``, ``identify`` — are too generic to re-export here);
* :mod:`windcontrol.tuning.registry` — the one controller registry (baseline, pid-opt, lqr and whatever is
  registered) that campaigns, ``windcontrol loads`` and scenarios build controllers from;
* :mod:`windcontrol.tuning.scenario` — :class:`Scenario`, the one way the CLI, campaigns and studies describe a
  closed-loop run (turbine, plant model, controller, wind, sensors, actuators) and turn it into simulator arguments.

The names below are imported on first use: the registry and the scenario are imported by the campaign files'
validation and the command line, which must not pay for JAX's simulator and optimisers until they run one.
"""

from __future__ import annotations

from windcontrol._lazy import lazy_names

#: name -> the module of this package that defines it
_EXPORTS: dict[str, str] = {
    **dict.fromkeys(("blade_load_metrics", "compare_cyclic", "forced_lq_cost", "linear_lq_cost", "orbit_metrics",
                     "stage_cost", "turbulent_loads"), "cyclic"),
    **dict.fromkeys(("LOAD_SIGNALS", "CostWeights", "PIDOptimisation", "evaluate_pid", "optimize_pid", "rollout",
                     "smooth_del", "turbine_limits"), "pid"),
    **dict.fromkeys(("build_controller", "controller_types", "get_controller_type", "register_controller"),
                    "registry"),
    **dict.fromkeys(("Scenario", "WindSpec"), "scenario"),
}

__all__ = list(_EXPORTS)


__getattr__, __dir__ = lazy_names(__name__, _EXPORTS)
