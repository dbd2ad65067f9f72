"""Stepping driver: the same plant, sensor, actuator and logging pieces as :func:`~windcontrol.sim.simulate`, but the
controller is called from Python once per controller sample — for plain-Python (non-traceable) controllers, user
code, DISCON libraries and the emulator. Each controller period is ONE small jitted call of the core's pieces
(actuate, integrate, measure) with one flat float64 vector in (the loop state: plant state, held inputs, sensor
delay buffer, step counter; it lives on the host between calls) and one out (the next loop state, the next
measurement, a finiteness flag and the logs of the period); the constants of the run (wind, sensor draws, sensor and
actuator values) sit in one device vector built once, and the plant parameters are compiled in. The trajectory
equals the jitted driver's to rounding; logs go into preallocated rows (figures in BENCHMARKS.md).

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
from typing import Any, NamedTuple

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
    pick_signals,
    sensor_draws,
)
from windcontrol.sim.engine import ActuatorLimits, BakedParams, prepare_run
from windcontrol.sim.result import SimResult

__all__ = ["Stepper", "simulate_stepping"]


class _Layout(NamedTuple):
    """Static offsets of the flat float64 vectors of the stepping driver.

    The step vector ``o`` (the output of one step and the input of the next): ``[x (n_x) | u (n_u) | delay buffer
    ((D + 1) · m, empty without delays) | k | measurement (m) | finite flag | states at the r log points of the
    period (r · n_x, only when r > 1)]``; its first ``n_s`` entries are the loop state. The constants ``C`` (built
    once per run): ``[wind ((n_steps + 1) · n_d) | sensor draws (n_ctrl · m, empty without noise) | noise std (m) |
    resolution (m) | lower (n_c) | upper (n_c) | rate (n_c)]``.
    """

    n_x: int
    n_u: int
    n_buf: int      # rows of the delay buffer (0: none)
    m: int          # measured signals
    n_c: int        # commands
    n_d: int
    n_w: int        # wind samples (n_steps + 1)
    n_z: int        # sensor-draw rows (n_ctrl, 0 without noise)
    r: int          # log points per controller period

    @property
    def n_s(self) -> int:
        return self.n_x + self.n_u + self.n_buf * self.m + 1

    @property
    def i_ok(self) -> int:
        return self.n_s + self.m

    @property
    def o_z(self) -> int:
        return self.n_w * self.n_d

    @property
    def o_p(self) -> int:
        return self.o_z + self.n_z * self.m


def _layout(S: LoopSpec, n_x: int) -> _Layout:
    m = len(S.meas_idx)
    D = max(S.sensors.delays, default=0)
    return _Layout(n_x, S.n_u, D + 1 if D > 0 else 0, m, len(S.cmd_idx), S.n_d, S.n_ctrl * S.M + 1,
                   S.n_ctrl if S.sensors.has_noise else 0, S.r)


class _Fns(NamedTuple):
    first: Any      # (x0, u0, C, pp) -> o_0
    tick: Any       # (o_k, cmd, C, pp) -> o_k+1
    signals: Any    # (x, u, d, pp) rows -> logged plant signals, or None (no output function needed)


@functools.lru_cache(maxsize=32)
def _tick_fns(S: LoopSpec, baked: BakedParams | None, L: _Layout) -> _Fns:
    """The jitted pieces of the stepping driver (see :class:`_Layout`): ``first`` (the step vector at sample 0) and
    ``tick`` (actuate, integrate one controller period, take the next measurement): one device vector in and one
    out per controller step, the constants of the run in ``C``, the plant parameters compiled in (``pp`` is None
    then). The logged signals are not computed per step: the host keeps the states, inputs and disturbances of the
    log points, and ``signals`` evaluates the output function on all of them at once (in :meth:`Stepper.result`).
    """
    M, n_d, m, n_c, n_s = S.M, L.n_d, L.m, L.n_c, L.n_s
    o_z, o_p = L.o_z, L.o_p
    # states at the block starts of a period (the log points inside it): pick_signals of x only, no outputs
    S_x = replace(S, log_idx=tuple(("x", i) for i in range(L.n_x)))

    def params(pp: Any) -> Any:
        return pp if baked is None else baked.fields()["plant_params"]

    def inputs(C: jax.Array, pp: Any) -> LoopInputs:
        p = [C[o_p + i * m:o_p + (i + 1) * m] for i in range(2)]
        a = [C[o_p + 2 * m + i * n_c:o_p + 2 * m + (i + 1) * n_c] for i in range(3)]
        return LoopInputs(params(pp), None, None, None, None, None, p[0], p[1], a[0], a[1], a[2])

    def draw(C: jax.Array, k: Any) -> jax.Array | None:
        if not S.sensors.has_noise:
            return None
        return jax.lax.dynamic_slice(C, (o_z + k * m,), (m,))

    def flat(*parts: Any) -> jax.Array:
        return jnp.concatenate([jnp.asarray(v, dtype=jnp.float64).reshape(-1) for v in parts if v is not None])

    def first(x0, u0, C, pp):
        inp = inputs(C, pp)
        W = C[:o_z].reshape(L.n_w, n_d)
        buf = initial_delay_buffer(S, inp._replace(x0=x0, u0=u0, wind=W))
        meas, buf = measure_signals(S, inp, x0, u0, W[0], draw(C, 0), buf)
        return flat(x0, u0, buf, 0.0, meas, 1.0, jnp.zeros(L.r * L.n_x if L.r > 1 else 0))

    def tick(o, cmd, C, pp):
        inp = inputs(C, pp)
        x, u, kf = o[:L.n_x], o[L.n_x:L.n_x + L.n_u], o[n_s - 1]
        buf = o[L.n_x + L.n_u:n_s - 1].reshape(L.n_buf, m) if L.n_buf else None
        k = kf.astype(jnp.int32)
        u = actuate(S, inp, u, cmd)
        wk = jax.lax.dynamic_slice(C, (k * (M * n_d),), ((M + 1) * n_d,)).reshape(M + 1, n_d)
        x, xs = advance_period(S_x, inp.plant_params, x, u, wk[:-1], wk[1:], L.r > 1)
        # the next sample's draw (after the last step the index clamps: that measurement is never used)
        meas, buf = measure_signals(S, inp, x, u, wk[-1], draw(C, jnp.minimum(k + 1, max(L.n_z - 1, 0))), buf)
        ok = jnp.all(jnp.isfinite(x)).astype(jnp.float64)
        return flat(x, u, buf, kf + 1.0, meas, ok, xs if L.r > 1 else None)

    signals = None
    if any(kind == "y" for kind, _ in S.log_idx):
        def rows(x, u, d, pp):
            p = params(pp)
            return jax.vmap(lambda xi, ui, di: pick_signals(S, S.log_idx, xi, ui, di, p))(x, u, d)

        signals = jax.jit(rows)
    return _Fns(jax.jit(first), jax.jit(tick), signals)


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
        dyn = prep.dyn
        # the plant parameters always compiled in: every leaf passed per call would cost dispatch time
        baked = BakedParams.of(None, dyn.plant_params, max_size=1 << 24)
        L = self._L = _layout(S, int(dyn.x0.shape[0]))
        self._fns = _tick_fns(S, baked, L)
        parts = [dyn.wind.reshape(-1)]
        if S.sensors.has_noise:  # the jitted driver's draws
            parts.append(sensor_draws(dyn.key, S.n_ctrl, L.m).reshape(-1))
        self._C = jnp.concatenate([*parts, dyn.std, dyn.res, dyn.lo, dyn.hi, dyn.rate])
        self._pp = None if baked is not None else dyn.plant_params
        self._W = np.asarray(dyn.wind)
        self._dev = self._fns.first(dyn.x0, dyn.u0, self._C, self._pp)   # the step vector, on the device ...
        self._o: np.ndarray = np.asarray(self._dev)                      # ... and read on the host
        self._k = 0
        self._n = S.n_ctrl
        # what the log needs, per logging controller step (preallocated): the states at its r log points, the
        # inputs applied in the period, the measurement
        rows = -(-S.n_ctrl // S.q)
        self._X = np.zeros((rows, L.r * L.n_x))
        self._U = np.zeros((rows, L.n_u))
        self._Y = np.zeros((rows if S.log_meas else 0, L.m))
        self._n_logged = 0

    # -- loop --------------------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Time of the current controller sample [s]."""
        return self._k * self._S.dt_ctrl

    @property
    def done(self) -> bool:
        return self._k >= self._n

    @property
    def state(self) -> np.ndarray:
        """Current plant state [SI]."""
        return self._o[:self._L.n_x].copy()

    def measure(self) -> np.ndarray:
        """The measurement at the current sample (through the sensor models), ``controller.measurement_names``
        (read-only)."""
        if self._k >= self._n:
            raise ConfigError(f"measure: the run ended at {self.t:g} s, found another call")
        return self._o[self._L.n_s:self._L.i_ok]

    def apply(self, command: Any) -> None:
        """Apply ``command`` (``controller.command_names``) through the actuator limits and integrate one
        controller period.

        Raises
        ------
        ConfigError
            The run has ended, or a wrong command length.
        SimulationError
            A state became non-finite (``.partial`` holds the log until then).
        """
        self.measure()
        cmd = _command(command, self._L.n_c)
        k, prev = self._k, self._o
        dev = self._fns.tick(self._dev, cmd, self._C, self._pp)
        o = np.asarray(dev)
        if k % self._S.q == 0:
            self._log(k, prev, o)
        if o[self._L.i_ok] != 1.0:
            self._diverged(o)
        self._dev, self._o, self._k = dev, o, k + 1

    def _log(self, k: int, prev: np.ndarray, o: np.ndarray) -> None:
        """Keep what the log needs of controller step ``k`` (``prev``/``o``: the step vectors before/after)."""
        L, j = self._L, k // self._S.q
        self._X[j] = prev[:L.n_x] if L.r == 1 else o[L.i_ok + 1:]
        self._U[j] = o[L.n_x:L.n_x + L.n_u]
        if self._S.log_meas:
            self._Y[j] = prev[L.n_s:L.i_ok]
        self._n_logged = j + 1

    def _diverged(self, o: np.ndarray) -> None:
        S = self._S
        bad = int(np.argmin(np.isfinite(o[:self._L.n_x])))
        t0, t1 = self.t, self.t + S.dt_ctrl
        part = self.result().truncated(t0 + 0.5 * S.dt_plant)
        name = self._prep.plant.state_names[bad]
        raise SimulationError(f"simulation diverged: state {name!r} became non-finite at t = {t1:.6g} s "
                              f"(in the controller step from {t0:.6g} s); {part.time.size} logged samples kept "
                              "in .partial", time=t1, state=name, partial=part)

    def _drive(self, controller: Any, params: Any, cs: Any) -> Any:
        """Run the loop to the end with ``controller.step`` (the per-step path of :func:`simulate_stepping`: what
        :meth:`measure`/:meth:`apply` do, with the lookups hoisted); returns the controller state."""
        S, L = self._S, self._L
        step, tick, log = controller.step, self._fns.tick, self._log
        C, pp, q, dt, n = self._C, self._pp, S.q, S.dt_ctrl, self._n
        n_s, i_ok, n_c = L.n_s, L.i_ok, L.n_c
        shape, asarray, ndarray, f64 = (n_c,), np.asarray, np.ndarray, np.dtype(np.float64)
        k, dev, o = self._k, self._dev, self._o
        try:
            while k < n:
                cs, command = step(params, cs, o[n_s:i_ok], k * dt)
                if not (type(command) is ndarray and command.dtype == f64 and command.shape == shape):
                    command = _command(command, n_c)
                new = tick(dev, command, C, pp)
                o_new = asarray(new)
                if not k % q:
                    log(k, o, o_new)
                if o_new[i_ok] != 1.0:
                    self._dev, self._o, self._k = dev, o, k
                    self._diverged(o_new)
                dev, o = new, o_new
                k += 1
        finally:
            self._dev, self._o, self._k = dev, o, k
        return cs

    def result(self) -> SimResult:
        """What has been logged so far."""
        S, L, prep = self._S, self._L, self._prep
        rows = self._n_logged
        x = self._X.reshape(-1, L.n_x)                       # (rows · r, n_x), all rows (one compiled shape)
        u = np.repeat(self._U, S.r, axis=0)
        # the disturbance at each log point: block b of controller step j · q starts at plant step (j q M + b M / r)
        idx = (np.arange(self._X.shape[0])[:, None] * (S.q * S.M) + np.arange(S.r)[None, :] * (S.M // S.r))
        d = self._W[idx.reshape(-1)]
        if self._fns.signals is not None:
            logs = np.asarray(self._fns.signals(x, u, d, self._pp))
        else:
            vec = {"x": x, "u": u, "d": d}
            logs = np.stack([vec[kind][:, i] for kind, i in S.log_idx], axis=1) if S.log_idx else x[:, :0]
        logs = logs[:rows * S.r]
        if S.log_meas:
            logs = np.concatenate([logs, np.repeat(self._Y[:rows], S.r, axis=0)], axis=1)
        else:
            logs = logs.copy()
        n = logs.shape[0]
        return SimResult(prep.time[:n], {nm: logs[:, i] for i, nm in enumerate(prep.names)},
                         dict(zip(prep.names, prep.units, strict=True)), dict(prep.metadata))


def _command(command: Any, n: int) -> np.ndarray:
    cmd = np.asarray(command, dtype=np.float64).reshape(-1)
    if cmd.shape[0] != n:
        raise ConfigError(f"command: expected {n} values, found shape {np.shape(command)}")
    return cmd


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
        cs = st._drive(controller, params, cs)
    finally:
        if finish is not None:
            finish(params, cs)
    return st.result()
