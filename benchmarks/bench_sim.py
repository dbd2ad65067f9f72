"""Closed-loop simulator timings (issue 3): nrel5mw full 8-state plant + baseline controller, dt = 0.01 s.

Prints:

* compile time (first call minus a compiled call) of a 600 s run;
* wall and CPU time of a compiled 600 s run (60,000 RK4 steps, controller every step), with the CLI's logging
  (all 29 signals at 10 Hz) and with lean logging (3 signals at 1 Hz);
* scenario-steps per second of a batch of 1000 seeds (NTM class B, 12 m/s, sensor noise per seed) under vmap,
  per CPU-second and per wall-second;
* the stepping driver with a trivial and a PI plain-Python controller (controller steps/s, goal 20,000; issue 20);
* interleaved (same process, alternating, ``--repeat`` rounds; min and median) the compiled 600 s lean run with the
  shared plant and controller parameters compiled in as constants (what ``simulate`` does) against the same loop
  with them as run-time arguments (the engine before 2026-12-13), and their largest difference.

Run: ``.venv/bin/python benchmarks/bench_sim.py [--seeds 1000] [--chunk 250]``. CPU times are process times
(all threads); on a shared machine wall times include waiting for the CPU.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable

import jax
import numpy as np

import windcontrol  # noqa: F401  (float64)
from windcontrol.control.baseline import baseline_controller
from windcontrol.models import wind as W
from windcontrol.models.turbine import load_turbine
from windcontrol.sim import ActuatorLimits, Sensor, simulate, simulate_batch, simulate_stepping
from windcontrol.sim import engine as E

MEAN, DURATION, DT = 12.0, 600.0, 0.01
LEAN = ["omega_r", "pitch", "power"]


def best(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Best wall and CPU time of ``repeat`` calls [s]."""
    walls, cpus = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn())
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus)


def interleaved(fns: dict[str, Callable[[], object]], repeat: int) -> dict[str, tuple[float, float]]:
    """(min, median) wall time [s] of each function, called alternately ``repeat`` times (fair on a shared
    machine: every variant sees the same load)."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            w0 = time.perf_counter()
            jax.block_until_ready(fn())
            times[k].append(time.perf_counter() - w0)
    return {k: (min(v), statistics.median(v)) for k, v in times.items()}


def baked_vs_runtime(plant, ctrl, wind, x0, u0, act, repeat: int) -> None:
    """Interleaved: loop with the shared parameters compiled in vs as run-time arguments (lean logging)."""
    prep = E._prepare(plant, ctrl, wind, duration=DURATION, dt_plant=DT, x0=x0, u0=u0, sensors=None, actuators=act,
                      log=LEAN, decimation=100, seed=0, controller_params=None, metadata=None)
    baked = E._Baked.of(prep.dyn.ctrl_params, prep.dyn.plant_params)
    fast, slow = E._compiled(prep.S, None, baked), E._compiled(prep.S, None, None)
    dyn_fast = E._unbaked(prep.dyn, baked)
    a = np.asarray(fast(dyn_fast)[0])
    b = np.asarray(slow(prep.dyn)[0])
    t = interleaved({"constants": lambda: fast(dyn_fast), "run-time": lambda: slow(prep.dyn)}, repeat)
    diff = float(np.max(np.abs(a - b) / np.ptp(b, axis=0)))
    print(f"600 s lean run, compiled loop only, {repeat} interleaved rounds: parameters as constants "
          f"min {t['constants'][0] * 1e3:.1f} / median {t['constants'][1] * 1e3:.1f} ms, as run-time arguments "
          f"min {t['run-time'][0] * 1e3:.1f} / median {t['run-time'][1] * 1e3:.1f} ms; largest difference "
          f"{diff:.1e} of a signal's range")


class _Constant:
    """The trivial plain-Python controller: constant commands (measures the stepping driver's own overhead)."""

    def __init__(self, u0) -> None:
        self.cmd = (float(u0[0]), float(u0[1]))
        self.dt, self.params = DT, None
        self.measurement_names = ("omega_g", "pitch")
        self.command_names = ("torque_gen_cmd", "pitch_cmd")

    def init(self, params):
        return None

    def step(self, params, state, m, t):
        return state, self.cmd


class _PythonController:
    """K ω² / constant power with a fixed-gain pitch PI, in plain Python floats."""

    def __init__(self, turbine) -> None:
        op = turbine.operation
        self.k, self.w_r = turbine.k_opt, op.rated_rotor_speed
        self.p = op.rated_power / turbine.params.gen_efficiency
        self.dt, self.params = DT, None
        self.measurement_names = ("omega_g", "pitch")
        self.command_names = ("torque_gen_cmd", "pitch_cmd")

    def init(self, params):
        return 0.0

    def step(self, params, integ, m, t):
        w = float(m[0])
        e = w - self.w_r
        integ = min(max(integ + 0.4 * e * self.dt, 0.0), 0.5)
        beta = min(max(1.0 * e + integ, 0.0), 0.5)
        q = self.p / w if beta > 0.01 else min(self.k * w * w, self.p / w)
        return integ, (q, beta)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1000, help="batch size [-]")
    ap.add_argument("--chunk", type=int, default=250, help="scenarios per vmapped call [-]")
    ap.add_argument("--repeat", type=int, default=5, help="repeats of the single run [-]")
    ap.add_argument("--compare-repeat", type=int, default=9,
                    help="interleaved rounds of the constants vs run-time parameters comparison (0: skip) [-]")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
          f"JAX {jax.__version__} ({jax.default_backend()})")
    t = load_turbine("nrel5mw")
    plant = t.plant("full")
    ctrl = baseline_controller(t, dt=DT)
    act = ActuatorLimits.for_turbine(t)
    wind = W.kaimal(MEAN, DURATION, DT, 1, hub_height=t.hub_height)
    x0, u0 = ctrl.initial_plant_state(plant, float(wind.values[0]))
    n_steps = round(DURATION / DT)

    def run(log=None, dec=10):
        return simulate(plant, ctrl, wind, duration=DURATION, dt_plant=DT, x0=x0, u0=u0, actuators=act, log=log,
                        decimation=dec)

    for label, log, dec in (("CLI logging (29 signals @ 10 Hz)", None, 10), ("lean logging (3 signals @ 1 Hz)", LEAN,
                                                                             100)):
        w0, c0 = time.perf_counter(), time.process_time()
        run(log, dec)
        first_w, first_c = time.perf_counter() - w0, time.process_time() - c0
        wall, cpu = best(lambda log=log, dec=dec: run(log, dec), args.repeat)
        print(f"600 s closed loop, {label}: wall {wall * 1e3:.0f} ms, CPU {cpu * 1e3:.0f} ms "
              f"({n_steps / cpu:.3g} steps/CPU-s); compile ≈ wall {first_w - wall:.2f} s, CPU {first_c - cpu:.2f} s")

    if args.compare_repeat > 0:
        baked_vs_runtime(plant, ctrl, wind, x0, u0, act, args.compare_repeat)

    # batch of seeds: each its own Kaimal record and sensor noise
    seeds = list(range(args.seeds))
    winds = W.kaimal_batch(MEAN, DURATION, DT, seeds, hub_height=t.hub_height).values
    kw = dict(duration=DURATION, dt_plant=DT, x0=x0, u0=u0, actuators=act, log=LEAN, decimation=100,
              sensors={"omega_g": Sensor(noise_std=0.002)}, chunk_size=args.chunk)
    small = list(winds[: args.chunk])
    w0, c0 = time.perf_counter(), time.process_time()
    simulate_batch(plant, ctrl, small, seeds=seeds[: args.chunk], **kw)  # compile + one chunk
    first_w, first_c = time.perf_counter() - w0, time.process_time() - c0
    w0, c0 = time.perf_counter(), time.process_time()
    res = simulate_batch(plant, ctrl, list(winds), seeds=seeds, **kw)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    total = args.seeds * n_steps
    print(f"batch {args.seeds} seeds x 600 s (chunks of {args.chunk}): wall {wall:.1f} s, CPU {cpu:.1f} s → "
          f"{total / cpu:.3g} scenario-steps/CPU-s, {total / wall:.3g} per wall-s "
          f"(first chunk incl. compile: wall {first_w:.1f} s, CPU {first_c:.1f} s); "
          f"mean power {res.summary()['power_mean'] / 1e6:.3f} MW")

    # stepping driver: plain-Python controllers called every 10 ms for 60 s (6000 calls), warm (the same run
    # length compiled first): a trivial one (constant commands: the driver's own overhead) and a K ω² + pitch PI
    short = W.kaimal(MEAN, 60.0, DT, 1, hub_height=t.hub_height)
    for label, py in (("trivial", _Constant(u0)), ("K ω² + PI", _PythonController(t))):
        simulate_stepping(plant, py, short, duration=60.0, dt_plant=DT, x0=x0, u0=u0, actuators=act, decimation=10)
        wall, cpu = best(lambda py=py: simulate_stepping(plant, py, short, duration=60.0, dt_plant=DT, x0=x0, u0=u0,
                                                         actuators=act, decimation=10), args.repeat)
        print(f"stepping driver, {label} Python controller, 60 s (6000 controller calls): wall {wall:.3f} s, "
              f"CPU {cpu:.3f} s ({6000 / wall:.0f} controller steps/s, {6000 / cpu:.0f} per CPU-s; goal 20,000/s)")
    print(f"load average at the end: {np.round(os.getloadavg(), 2).tolist()}")


if __name__ == "__main__":
    main()
