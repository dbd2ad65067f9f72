"""Stepping driver: the same plant, sensor, actuator and logging pieces as :func:`~windcontrol.sim.simulate`, but the
controller is called from Python once per controller sample — for plain-Python (non-traceable) controllers, user
code, DISCON libraries and the emulator. Each controller period is ONE small jitted call of the core's pieces
(actuate, integrate, measure) that takes only arrays: the plant state stays on the device (donated buffers) and one
short vector (measurement, finiteness flag, logs) comes back per step, so the trajectory equals the jitted
driver's to rounding at ≥ 20,000 controller steps/s (BENCHMARKS.md).

Use :func:`simulate_stepping` for a whole run, or :class:`Stepper` to drive the loop yourself::

    st = Stepper(plant, controller, wind, duration=60.0, dt_plant=0.01)
    while not st.done:
        y = st.measure()                 # numpy vector, controller.measurement_names
        st.apply(my_command(y, st.t))    # numpy vector, controller.command_names
    res = st.result()
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError, SimulationError
from windcontrol.models.plant import Plant
from windcontrol.models.sensors import Sensor
from windcontrol.sim.core import (
    LoopInputs,
    LoopSpec,
    actuate,
    advance_period,
    initial_delay_buffer,
    measure_signals,
    sensor_draws,
)
from windcontrol.sim.engine import ActuatorLimits, BakedParams, prepare_run, unbaked
from windcontrol.sim.result import SimResult

__all__ = ["Stepper", "simulate_stepping"]


@functools.lru_cache(maxsize=32)
def _tick_fns(S: LoopSpec, baked: BakedParams | None):
    """The two jitted calls of the stepping driver: ``first`` (the measurement at sample 0) and ``tick[want_log]``
    (actuate, integrate one controller period, take the next measurement). Arrays only: the loop state (x, u,
    delay buffer) stays on the device between calls (donated, updated in place); per step ONE small vector comes
    back to the host: the next measurement, the finiteness flag and the logs of the period."""
    M, n_d = S.M, S.n_d

    def inputs(inp: LoopInputs) -> LoopInputs:
        return inp if baked is None else inp._replace(**baked.fields())

    def first(inp, W, Z):
        inp = inputs(inp)
        buf = initial_delay_buffer(S, inp._replace(wind=W))
        z = Z[0] if S.sensors.has_noise else None
        return measure_signals(S, inp, inp.x0, inp.u0, W[0], z, buf)

    def make(want_log: bool):
        def tick(x, u, buf, cmd, k, inp, W, Z):
            inp = inputs(inp)
            u = actuate(S, inp, u, cmd)
            d0k = jax.lax.dynamic_slice(W, (k * M, 0), (M, n_d))
            d1k = jax.lax.dynamic_slice(W, (k * M + 1, 0), (M, n_d))
            x, logs = advance_period(S, inp.plant_params, x, u, d0k, d1k, want_log)
            kn = k + 1
            z = jax.lax.dynamic_index_in_dim(Z, kn, keepdims=False) if S.sensors.has_noise else None
            dn = jax.lax.dynamic_index_in_dim(W, kn * M, keepdims=False)
            meas, buf = measure_signals(S, inp, x, u, dn, z, buf)
            ok = jnp.all(jnp.isfinite(x)).astype(jnp.float64)[None]
            return x, u, buf, jnp.concatenate([meas, ok, logs.reshape(-1)])

        return jax.jit(tick, donate_argnums=(0, 1, 2))

    return jax.jit(first), (make(False), make(True))


class Stepper:
    """Step a closed loop one controller sample at a time (see the module docstring).

    Parameters
    ----------
    plant, controller, wind, duration, dt_plant, x0, u0, sensors, actuators, log, decimation, seed, metadata
        As in :func:`~windcontrol.sim.simulate`. ``controller`` only has to provide ``dt`` [s],
        ``measurement_names`` and ``command_names`` (and ``params``, which may be ``None``); its ``init``/``step``
        are not called by the stepper.
    """

    def __init__(self, plant: Plant, controller: Any, wind: Any, *, duration: float, dt_plant: float,
                 x0: Any = None, u0: Any = None, sensors: Mapping[str, Sensor] | None = None,
                 actuators: ActuatorLimits | None = None, log: Sequence[str] | None = None, decimation: int = 1,
                 seed: int = 0, metadata: Mapping[str, Any] | None = None) -> None:
        proxy = _HashProxy(controller)
        prep = prepare_run(plant, proxy, wind, duration=duration, dt_plant=dt_plant, x0=x0, u0=u0, sensors=sensors,
                           actuators=actuators, log=log, decimation=decimation, seed=seed,
                           controller_params=getattr(controller, "params", None), metadata=metadata)
        prep.metadata["controller"] = type(controller).__name__
        prep.metadata["controller_description"] = getattr(controller, "description", type(controller).__name__)
        prep.metadata["driver"] = "stepping"
        S = self._S = replace(prep.S, controller=None)
        self._prep = prep
        dyn = prep.dyn._replace(ctrl_params=None)
        # the plant parameters always compiled in: every leaf passed per call would cost dispatch time
        baked = BakedParams.of(None, dyn.plant_params, max_size=1 << 24)
        first, self._ticks = _tick_fns(S, baked)
        self._W = dyn.wind
        m = len(S.meas_idx)
        # the jitted driver's draws (after the last step the index clamps: that measurement is never used)
        self._Z = sensor_draws(dyn.key, S.n_ctrl, m) if S.sensors.has_noise else jnp.zeros((0, m))
        self._inp = unbaked(dyn._replace(wind=None, key=None), baked)
        meas, self._buf = first(self._inp, self._W, self._Z)
        self._meas: np.ndarray = np.asarray(meas)
        self._x = jnp.array(dyn.x0, copy=True)   # owned (donated to each tick)
        self._u = jnp.array(dyn.u0, copy=True)
        self._m = m
        self._n_cmd = len(S.cmd_idx)
        self._k = 0
        self._logs: list[np.ndarray] = []
        self._meas_log: list[np.ndarray] = []

    # -- loop --------------------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Time of the current controller sample [s]."""
        return self._k * self._S.dt_ctrl

    @property
    def done(self) -> bool:
        return self._k >= self._S.n_ctrl

    @property
    def state(self) -> np.ndarray:
        """Current plant state [SI]."""
        return np.asarray(self._x)

    def measure(self) -> np.ndarray:
        """The measurement at the current sample (through the sensor models), ``controller.measurement_names``."""
        if self._k >= self._S.n_ctrl:
            raise ConfigError(f"measure: the run ended at {self.t:g} s, found another call")
        return self._meas

    def apply(self, command: Any) -> None:
        """Apply ``command`` (``controller.command_names``) through the actuator limits and integrate one
        controller period.

        Raises
        ------
        ConfigError
            Wrong command length.
        SimulationError
            A state became non-finite (``.partial`` holds the log until then).
        """
        S = self._S
        meas = self.measure()
        cmd = np.asarray(command, dtype=np.float64).reshape(-1)
        if cmd.shape[0] != self._n_cmd:
            raise ConfigError(f"command: expected {self._n_cmd} values, found shape {np.shape(command)}")
        want = self._k % S.q == 0
        x, u, buf, packed = self._ticks[want](self._x, self._u, self._buf, cmd, self._k, self._inp, self._W,
                                               self._Z)
        out = np.asarray(packed)
        m = self._m
        if want:
            self._logs.append(out[m + 1:].reshape(S.r, -1))
            self._meas_log.append(meas)
        if out[m] != 1.0:
            xs = np.asarray(x)
            bad = int(np.argmin(np.isfinite(xs)))
            t0, t1 = self.t, self.t + S.dt_ctrl
            part = self.result().truncated(t0 + 0.5 * S.dt_plant)
            name = self._prep.plant.state_names[bad]
            raise SimulationError(f"simulation diverged: state {name!r} became non-finite at t = {t1:.6g} s "
                                  f"(in the controller step from {t0:.6g} s); {part.time.size} logged samples kept "
                                  "in .partial", time=t1, state=name, partial=part)
        self._x, self._u, self._buf = x, u, buf
        self._k += 1
        self._meas = out[:m]

    def result(self) -> SimResult:
        """What has been logged so far."""
        S, prep = self._S, self._prep
        n_sig = len(S.log_idx)
        logs = np.concatenate(self._logs, axis=0) if self._logs else np.zeros((0, n_sig))
        if S.log_meas:
            m = np.repeat(np.stack(self._meas_log), S.r, axis=0) if self._meas_log else np.zeros((0, len(S.meas_idx)))
            logs = np.concatenate([logs, m], axis=1)
        n = logs.shape[0]
        return SimResult(prep.time[:n], {nm: logs[:, j] for j, nm in enumerate(prep.names)},
                         dict(zip(prep.names, prep.units, strict=True)), dict(prep.metadata))


class _HashProxy:
    """Presents a possibly unhashable controller to the shared preparation (identity hash)."""

    def __init__(self, ctrl: Any) -> None:
        for attr in ("dt", "measurement_names", "command_names"):
            if not hasattr(ctrl, attr):
                raise ConfigError(f"controller: expected the DiscreteController protocol (missing {attr!r}), "
                                  f"found {type(ctrl).__name__}")
        self.dt = ctrl.dt
        self.measurement_names = tuple(ctrl.measurement_names)
        self.command_names = tuple(ctrl.command_names)
        self.params = getattr(ctrl, "params", None)
        self._ctrl = ctrl
        init = getattr(ctrl, "initial_plant_state", None)
        if init is not None:
            self.initial_plant_state = init

    def init(self, params: Any) -> Any:
        return self._ctrl.init(params)

    def step(self, params: Any, state: Any, measurement: Any, t: Any) -> Any:
        return self._ctrl.step(params, state, measurement, t)


def simulate_stepping(plant: Plant, controller: Any, wind: Any, *, duration: float, dt_plant: float,
                      x0: Any = None, u0: Any = None, sensors: Mapping[str, Sensor] | None = None,
                      actuators: ActuatorLimits | None = None, log: Sequence[str] | None = None,
                      decimation: int = 1, seed: int = 0, controller_params: Any = None,
                      metadata: Mapping[str, Any] | None = None) -> SimResult:
    """Closed-loop run calling ``controller.init``/``controller.step`` from Python every controller sample.

    Parameters as :func:`~windcontrol.sim.simulate`; the controller may be plain Python (numpy, any state
    object): ``state = controller.init(params)``, ``state, command = controller.step(params, state, measurement, t)``
    with ``measurement`` a numpy vector and ``t`` a float [s].

    Returns
    -------
    SimResult   (the same signals as :func:`~windcontrol.sim.simulate`, equal to rounding for the same controller)

    Raises
    ------
    ConfigError, DataError, SimulationError
        As :func:`~windcontrol.sim.simulate`.
    """
    st = Stepper(plant, controller, wind, duration=duration, dt_plant=dt_plant, x0=x0, u0=u0, sensors=sensors,
                 actuators=actuators, log=log, decimation=decimation, seed=seed, metadata=metadata)
    params = controller.params if controller_params is None else controller_params
    cs = controller.init(params)
    finish = getattr(controller, "finish", None)  # e.g. a DISCON library's last call (status -1)
    try:
        while not st.done:
            cs, cmd = controller.step(params, cs, st.measure(), st.t)
            st.apply(cmd)
    finally:
        if finish is not None:
            finish(params, cs)
    return st.result()
