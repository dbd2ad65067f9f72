"""DISCON in the loop (issue 22): ROSCO's compiled libdiscon.so with its NREL-5MW DISCON.IN driving windcontrol's full
8-state plant, 600 s at dt = 0.01 s (controller every plant step: 60,000 DISCON calls), Kaimal class B at 12 m/s.

Prints:

* the bare cost of one DISCON call [µs] (the library and its swap-array wrapper, no plant), replaying the
  measurements of the closed-loop run (ROSCO's cost depends on them: constant inputs take about a third of it);
* wall and CPU time of the 600 s closed-loop run through ``simulate_stepping`` (compiled pieces warm), controller
  steps per second, and the share the library takes of it;
* the same run at dt_ctrl = 0.05 s (5 plant steps per controller call) for comparison.

Target (issue 22): ≤ 3 s wall (≥ 20,000 controller steps/s). Run: ``.venv/bin/python benchmarks/bench_discon.py``.
On a shared machine wall times include waiting for the CPU; CPU times are process times.
"""

from __future__ import annotations

import os
import time

import numpy as np

import windcontrol  # noqa: F401  (float64)
from windcontrol.control.discon import DisconController, rosco_discon_in, rosco_library, steady_start
from windcontrol.models.turbine import load_turbine
from windcontrol.models.wind import kaimal
from windcontrol.sim import ActuatorLimits, simulate_stepping

DURATION, DT, MEAN = 600.0, 0.01, 12.0


class _Recorder:
    """Passes ``ctrl`` through and keeps the measurements it was given (for the replay of :func:`_bare_call_us`)."""

    def __init__(self, ctrl: DisconController) -> None:
        self.ctrl, self.ys = ctrl, []
        self.dt, self.params = ctrl.dt, None
        self.measurement_names, self.command_names = ctrl.measurement_names, ctrl.command_names

    def init(self, params=None):
        return self.ctrl.init(params)

    def step(self, params, state, y, t):
        self.ys.append(np.array(y))
        return self.ctrl.step(params, state, y, t)

    def finish(self, params, state) -> None:
        self.ctrl.finish(params, state)


def _bare_call_us(ctrl: DisconController, ys: list[np.ndarray]) -> tuple[float, float]:
    """(wall, CPU) per call of ``ctrl.step`` (the library and its swap-array wrapper) replaying ``ys`` [µs]."""
    s = ctrl.init()
    t0, c0 = time.perf_counter(), time.process_time()
    for k, y in enumerate(ys):
        s, _ = ctrl.step(None, s, y, k * ctrl.dt)
    n = len(ys)
    us, cpu = (time.perf_counter() - t0) / n * 1e6, (time.process_time() - c0) / n * 1e6
    ctrl.finish(None, s)
    return us, cpu


def _run(plant, ctrl, wind, x0, u0, lim) -> tuple[float, float]:
    w0, c0 = time.perf_counter(), time.process_time()
    simulate_stepping(plant, ctrl, wind, duration=DURATION, dt_plant=DT, x0=x0, u0=u0, actuators=lim, decimation=10)
    return time.perf_counter() - w0, time.process_time() - c0


def main() -> None:
    t = load_turbine("nrel5mw")
    plant = t.plant("full")
    lim = ActuatorLimits.for_turbine(t)
    wind = kaimal(MEAN, DURATION, DT, seed=1, hub_height=t.hub_height)
    x0, u0 = steady_start(t, plant, float(wind.values[0]))
    print(f"load average {os.getloadavg()[0]:.1f} (cores: {os.cpu_count()})")
    for dt_c in (DT, 0.05):
        c = DisconController(rosco_library(), rosco_discon_in("nrel5mw"), turbine=t, dt=dt_c)
        rec = _Recorder(c)
        # warm-up of the compiled pieces on the full-length run's shapes (recording the measurements)
        simulate_stepping(plant, rec, wind, duration=DURATION, dt_plant=DT, x0=x0, u0=u0, actuators=lim,
                          decimation=10)
        wall, cpu = _run(plant, c, wind, x0, u0, lim)
        us, us_cpu = _bare_call_us(c, rec.ys)
        n = DURATION / dt_c
        print(f"dt_ctrl {dt_c:g} s: bare DISCON step {us:.1f} us wall / {us_cpu:.1f} us CPU; 600 s closed loop "
              f"wall {wall:.2f} s, CPU {cpu:.2f} s: {n / wall:,.0f} controller steps per wall-s, {n / cpu:,.0f} per "
              f"CPU-s (library share of the CPU {n * us_cpu * 1e-6 / cpu:.0%}); target <= 3 s wall")


if __name__ == "__main__":
    main()
