"""Stepping driver: the same plant, sensor, actuator and logging pieces as :func:`~windcontrol.sim.simulate`, but the
controller is called from Python once per controller sample — for plain-Python (non-traceable) controllers, user
code and the emulator. Each controller period's plant integration is one jitted call, so the trajectory equals the
jitted driver's to rounding.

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
from windcontrol.sim.engine import ActuatorLimits, _actuate, _advance, _measure, _noise, _pick, _prepare, _Static
from windcontrol.sim.result import SimResult
from windcontrol.sim.sensors import Sensor

__all__ = ["Stepper", "simulate_stepping"]


@functools.lru_cache(maxsize=32)
def _pieces(S: _Static):
    pre = jax.jit(functools.partial(_measure, S))

    def post(dyn, x, u, cmd, d0k, d1k, want_log):
        u = _actuate(S, dyn, u, cmd)
        x, logs = _advance(S, dyn.plant_params, x, u, d0k, d1k, want_log)
        return x, u, logs

    return pre, jax.jit(post, static_argnums=6)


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
        prep = _prepare(plant, proxy, wind, duration=duration, dt_plant=dt_plant, x0=x0, u0=u0, sensors=sensors,
                        actuators=actuators, log=log, decimation=decimation, seed=seed,
                        controller_params=getattr(controller, "params", None), metadata=metadata)
        prep.metadata["controller"] = type(controller).__name__
        prep.metadata["controller_description"] = getattr(controller, "description", type(controller).__name__)
        prep.metadata["driver"] = "stepping"
        self._S = replace(prep.S, controller=None)
        self._prep = prep
        self._dyn = prep.dyn._replace(ctrl_params=None)
        self._pre, self._post = _pieces(self._S)
        S = self._S
        W = np.asarray(prep.dyn.wind)
        # numpy on the host: indexing them per step must not dispatch JAX operations
        self._d0 = np.ascontiguousarray(W[:-1].reshape(S.n_ctrl, S.M, S.n_d))
        self._d1 = np.ascontiguousarray(W[1:].reshape(S.n_ctrl, S.M, S.n_d))
        m = len(S.meas_idx)
        self._z = np.asarray(_noise(prep.dyn.key, S.n_ctrl, m)) if S.sensors[1] else None
        self._x = prep.dyn.x0
        self._u = prep.dyn.u0
        D = max(S.sensors[3], default=0)
        if D > 0:
            y0 = _pick(S, S.meas_idx, self._x, self._u, jnp.asarray(W[0]), prep.dyn.plant_params)
            self._buf = jnp.broadcast_to(y0, (D + 1, m))
        else:
            self._buf = None
        self._k = 0
        self._meas: np.ndarray | None = None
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
        if self.done:
            raise ConfigError(f"measure: the run ended at {self.t:g} s, found another call")
        if self._meas is None:
            z = None if self._z is None else self._z[self._k]
            meas, self._buf = self._pre(self._dyn, self._x, self._u, self._d0[self._k, 0], z, self._buf)
            self._meas = np.asarray(meas)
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
        cmd = np.asarray(command, dtype=float).reshape(-1)
        if cmd.shape != (len(S.cmd_idx),):
            raise ConfigError(f"command: expected {len(S.cmd_idx)} values, found shape {np.shape(command)}")
        want = self._k % S.q == 0
        x, u, logs = self._post(self._dyn, self._x, self._u, cmd, self._d0[self._k], self._d1[self._k], want)
        if want:
            self._logs.append(np.asarray(logs))
            self._meas_log.append(meas)
        if not np.all(np.isfinite(np.asarray(x))):
            bad = int(np.argmin(np.isfinite(np.asarray(x))))
            t0, t1 = self.t, self.t + S.dt_ctrl
            part = self.result().truncated(t0 + 0.5 * S.dt_plant)
            name = self._prep.plant.state_names[bad]
            raise SimulationError(f"simulation diverged: state {name!r} became non-finite at t = {t1:.6g} s "
                                  f"(in the controller step from {t0:.6g} s); {part.time.size} logged samples kept "
                                  "in .partial", time=t1, state=name, partial=part)
        self._x, self._u = x, u
        self._k += 1
        self._meas = None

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
