"""THE closed-loop core: :func:`rollout`, one pure function (no validation, no numpy on traced values, no host
callbacks) that ``jax.jit``, ``jax.vmap`` and ``jax.grad`` go through, and the loop pieces every driver shares.

The drivers on top (:func:`~windcontrol.sim.simulate`, :func:`~windcontrol.sim.simulate_batch`, the stepping
driver) validate their inputs, build the same :class:`LoopSpec` (the static structure: hashable, keys the compile
cache) and :class:`LoopInputs` (the arrays: vmappable and differentiable) and run :func:`run_loop` or its pieces,
so all of them give the same trajectories (see the engine's module docstring for the time grid).

The loop state travels as a named pytree (:class:`LoopState`), not as positional tuples.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from windcontrol.models.plant import INTEGRATORS, Plant
from windcontrol.models.sensors import Sensor, SensorSet, SensorStructure, measure

__all__ = ["LoopInputs", "LoopOutput", "LoopSpec", "LoopState", "actuate", "advance_period", "controller_step",
           "log_sources", "measure_signals", "pick_signals", "rk4_step_interp", "rollout", "run_loop",
           "sensor_draws", "step_interp", "steps_of"]

Array = jax.Array
_UNROLL = 1


def step_interp(f: Callable, x: Array, u: Array, d0: Array, d1: Array, dt: float, params: Any,
                scheme: str = "rk4") -> Array:
    """One fixed step of ``scheme`` (``windcontrol.models.plant.INTEGRATORS``) with ``u`` held and the disturbance
    linear from ``d0`` (start) to ``d1`` (end): the stage at node ``c`` sees ``d0``, the midpoint or ``d1``.

    Parameters
    ----------
    f : callable ``(x, u, d, params) -> dx/dt``
    x : state at the start [state units];  u : inputs [input units]
    d0, d1 : disturbances at the start and the end of the step [disturbance units]
    dt : step [s];  params : plant parameter pytree;  scheme : integrator name
    """
    dm = 0.5 * (d0 + d1)

    def rhs(c: float, xc: Array) -> Array:
        d = d0 if c == 0.0 else d1 if c == 1.0 else dm if c == 0.5 else d0 + c * (d1 - d0)
        return f(xc, u, d, params)

    return INTEGRATORS[scheme](rhs, x, dt)


def rk4_step_interp(f: Callable, x: Array, u: Array, d0: Array, d1: Array, dt: float, params: Any) -> Array:
    """One RK4 step with ``u`` held and the disturbance linear from ``d0`` (start) to ``d1`` (end) (see
    :func:`step_interp`)."""
    return step_interp(f, x, u, d0, d1, dt, params, "rk4")


# ------------------------------------------------------------------------------------------------------
# Static structure (hashable: keys the compile cache), arrays (vmappable), loop state (named pytree)
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopSpec:
    """The static structure of a closed loop (hashable; every field is a Python value).

    ``M`` plant steps per controller step; ``r`` log points per controller step (decimation < M) or ``q``
    controller steps per log point (decimation >= M); ``meas_idx``/``log_idx`` where each measured/logged signal
    comes from (see :func:`log_sources`); ``cmd_idx`` the plant inputs commanded; ``scheme`` the integrator.
    """

    f: Callable
    h: Callable
    n_u: int
    n_d: int
    controller: Any
    n_ctrl: int
    M: int
    r: int
    q: int
    dt_plant: float
    dt_ctrl: float
    meas_idx: tuple[tuple[str, int], ...]
    cmd_idx: tuple[int, ...]
    log_idx: tuple[tuple[str, int], ...]
    log_meas: bool
    sensors: SensorStructure
    actuators: bool
    check_finite: bool = False
    scheme: str = "rk4"
    checkpoint: bool = False


class LoopInputs(NamedTuple):
    """The arrays of one run (a pytree: vmap over any field, differentiate through the float ones)."""

    plant_params: Any
    ctrl_params: Any
    x0: Array
    u0: Array
    wind: Array  # (n_steps + 1, n_d)
    key: Array
    std: Array
    res: Array
    lo: Array
    hi: Array
    rate: Array


class LoopState(NamedTuple):
    """The carry of the controller-step scan."""

    x: Array            # plant state [SI]
    u: Array            # plant inputs as applied (held) [SI]
    ctrl: Any           # controller state
    delay_buf: Any      # sensor delay buffer (D + 1, m), or None
    bad_step: Array     # first controller step with a non-finite state (-1: none; only with check_finite)
    bad_state: Array    # index of that state


class LoopOutput(NamedTuple):
    logs: Array         # (n_log, n_signals)
    x_end: Array        # final plant state
    bad_step: Array
    bad_state: Array


def log_sources(plant: Plant, names: Sequence[str]) -> tuple[tuple[str, int], ...]:
    """Where each signal comes from: ``("x", i)`` a state (preferred when an output has a state's name, so no output
    function has to run), ``("y", i)`` an output, ``("u", i)`` an input, ``("d", i)`` a disturbance."""
    out = []
    for n in names:
        if n in plant.state_names:
            out.append(("x", plant.state_names.index(n)))
        elif n in plant.output_names:
            out.append(("y", plant.output_names.index(n)))
        elif n in plant.input_names:
            out.append(("u", plant.input_names.index(n)))
        else:
            out.append(("d", plant.disturbance_names.index(n)))
    if any(k == "y" for k, _ in out):  # the output function runs anyway: take every output from it (contiguous)
        out = [("y", plant.output_names.index(n)) if n in plant.output_names else ki
               for n, ki in zip(names, out, strict=True)]
    return tuple(out)


def pick_signals(S: LoopSpec, src: tuple[tuple[str, int], ...], x: Array, u: Array, d: Array, p: Any) -> Array:
    """The signals ``src`` (see :func:`log_sources`) as a vector; the output function runs only if one is needed."""
    if not src:
        return jnp.zeros((0,))
    y = S.h(x, u, d, p) if any(k == "y" for k, _ in src) else None
    vec = {"x": x, "y": y, "u": u, "d": d}
    run: list[list] = []
    for k, i in src:  # contiguous runs become slices (one op each instead of one per signal)
        if run and run[-1][0] == k and run[-1][2] == i:
            run[-1][2] = i + 1
        else:
            run.append([k, i, i + 1])
    parts = [vec[k][a:b] for k, a, b in run]
    return parts[0] if len(parts) == 1 else jnp.concatenate(parts)


def measure_signals(S: LoopSpec, inp: LoopInputs, x: Array, u: Array, d: Array, z: Array | None,
                    buf: Array | None) -> tuple[Array, Array | None]:
    """The controller's measurement at one sample (through the sensor models) and the new delay buffer."""
    y = pick_signals(S, S.meas_idx, x, u, d, inp.plant_params)
    return measure(S.sensors, inp.std, inp.res, y, z, buf)


def actuate(S: LoopSpec, inp: LoopInputs, u: Array, cmd: Array) -> Array:
    """Saturate and rate-limit the command and place it into the plant input vector (no scatter: static
    positions, which keeps the batched loop lean)."""
    cmd = jnp.asarray(cmd, dtype=jnp.float64).reshape(len(S.cmd_idx))
    full = S.cmd_idx == tuple(range(S.n_u))
    prev = u if full else jnp.stack([u[i] for i in S.cmd_idx])
    if S.actuators:
        step = inp.rate * S.dt_ctrl
        cmd = jnp.clip(prev + jnp.clip(cmd - prev, -step, step), inp.lo, inp.hi)
    if full:
        return cmd
    pos = {i: j for j, i in enumerate(S.cmd_idx)}
    return jnp.stack([cmd[pos[i]] if i in pos else u[i] for i in range(S.n_u)])


def advance_period(S: LoopSpec, p: Any, x: Array, u: Array, d0k: Array, d1k: Array,
                   want_log: bool = True) -> tuple[Array, Array]:
    """Integrate one controller period (M plant steps) with ``u`` held; logs (r, n_log) at block starts (an empty
    log when ``want_log`` is false: controller steps between log points compute no outputs)."""
    L = S.M // S.r
    src = S.log_idx if want_log else ()

    def sub(xc, ab):
        return step_interp(S.f, xc, u, ab[0], ab[1], S.dt_plant, p, S.scheme), None

    def block(xc, ab):
        a, b = ab
        log = pick_signals(S, src, xc, u, a[0], p)
        xc = sub(xc, (a[0], b[0]))[0] if L == 1 else jax.lax.scan(sub, xc, (a, b))[0]
        return xc, log

    d0b = d0k.reshape(S.r, L, S.n_d)
    d1b = d1k.reshape(S.r, L, S.n_d)
    if S.r == 1:
        x, log = block(x, (d0b[0], d1b[0]))
        return x, log[None]
    return jax.lax.scan(block, x, (d0b, d1b))


def controller_step(S: LoopSpec, inp: LoopInputs, st: LoopState, k: Array, d0k: Array, d1k: Array,
                    zk: Array | None, want_log: bool = True) -> tuple[LoopState, tuple[Array, Array]]:
    """One controller sample: measure, control, actuate, integrate the period; returns the new state and
    (logs (r, n_log), measurement)."""
    meas, buf = measure_signals(S, inp, st.x, st.u, d0k[0], zk, st.delay_buf)
    cs, cmd = S.controller.step(inp.ctrl_params, st.ctrl, meas, k * S.dt_ctrl)
    u = actuate(S, inp, st.u, cmd)
    x, logs = advance_period(S, inp.plant_params, st.x, u, d0k, d1k, want_log)
    bad_k, bad_i = st.bad_step, st.bad_state
    if S.check_finite:  # only on the re-run that locates a divergence (a NaN/inf state never becomes finite)
        finite = jnp.isfinite(x)
        newly = (bad_k < 0) & ~jnp.all(finite)
        bad_k = jnp.where(newly, k, bad_k)
        bad_i = jnp.where(newly, jnp.argmin(finite), bad_i)
    return LoopState(x, u, cs, buf, bad_k, bad_i), (logs, meas)


def sensor_draws(key: Array, n: int, m: int) -> Array:
    """Standard-normal sensor draws, shape (n controller samples, m signals)."""
    return jax.random.normal(key, (n, m), dtype=jnp.float64)


def initial_delay_buffer(S: LoopSpec, inp: LoopInputs) -> Array | None:
    """The sensor delay buffer at the start: the first true measurement repeated (None without delays)."""
    D = max(S.sensors.delays, default=0)
    if D == 0:
        return None
    y0 = pick_signals(S, S.meas_idx, inp.x0, inp.u0, inp.wind[0], inp.plant_params)
    return jnp.broadcast_to(y0, (D + 1, y0.shape[0]))


def run_loop(S: LoopSpec, inp: LoopInputs) -> LoopOutput:
    """The whole closed loop as one nested ``lax.scan`` (pure; jit/vmap/grad-able in the array fields)."""
    M, n_ctrl = S.M, S.n_ctrl
    W = inp.wind
    d0 = W[:-1].reshape(n_ctrl, M, S.n_d)
    d1 = W[1:].reshape(n_ctrl, M, S.n_d)
    has_noise = S.sensors.has_noise
    z = sensor_draws(inp.key, n_ctrl, len(S.meas_idx)) if has_noise else jnp.zeros((n_ctrl, 0))
    st0 = LoopState(inp.x0, inp.u0, S.controller.init(inp.ctrl_params), initial_delay_buffer(S, inp),
                    jnp.asarray(-1), jnp.asarray(0))

    def make(want_log: bool) -> Callable:
        def one(st, xs):
            k, a, b, zz = xs
            return controller_step(S, inp, st, k, a, b, zz if has_noise else None, want_log)

        # gradients of long runs: recompute each controller step instead of storing its stages
        return jax.checkpoint(one) if S.checkpoint else one

    step, quiet_step = make(True), make(False)

    def quiet(st, xs):
        return quiet_step(st, xs)[0], None

    xs = (jnp.arange(n_ctrl), d0, d1, z)
    if S.q == 1:
        st, (logs, meas) = jax.lax.scan(step, st0, xs, unroll=_UNROLL)
    else:
        grp = jax.tree_util.tree_map(lambda a: a.reshape((n_ctrl // S.q, S.q) + a.shape[1:]), xs)

        def group(st, g):
            st, out0 = step(st, jax.tree_util.tree_map(lambda a: a[0], g))
            st, _ = jax.lax.scan(quiet, st, jax.tree_util.tree_map(lambda a: a[1:], g), unroll=_UNROLL)
            return st, out0

        st, (logs, meas) = jax.lax.scan(group, st0, grp)
    logs = logs.reshape(logs.shape[0] * logs.shape[1], logs.shape[2])  # (n_log, n_sig)
    if S.log_meas:
        logs = jnp.concatenate([logs, jnp.repeat(meas, S.r, axis=0)], axis=1)
    return LoopOutput(logs, st.x, st.bad_step, st.bad_state)


# ------------------------------------------------------------------------------------------------------
# The public pure entry point
# ------------------------------------------------------------------------------------------------------
def steps_of(duration: float, dt_plant: float, dt_ctrl: float, decimation: int) -> tuple[int, int, int, int]:
    """(n_steps, M, r, q) of a run, without validation (the drivers validate first)."""
    M = max(1, round(dt_ctrl / dt_plant))
    n_steps = round(duration / dt_plant)
    if decimation < M:
        return n_steps, M, M // decimation, 1
    return n_steps, M, 1, decimation // M


def signal_table(plant: Plant, measurement_names: Sequence[str] = ()) -> tuple[list[str], list[str]]:
    """Names and units of every signal a run can log (outputs, states that are not outputs, inputs, disturbances,
    then ``<name>_meas`` for each measurement)."""
    def units(u: tuple[str, ...], n: int) -> list[str]:
        return list(u) if len(u) == n else [""] * n

    extra = [i for i, n in enumerate(plant.state_names) if n not in plant.output_names]
    names = (list(plant.output_names) + [plant.state_names[i] for i in extra] + list(plant.input_names)
             + list(plant.disturbance_names))
    unit = (units(plant.output_units, plant.n_outputs) + [units(plant.state_units, plant.n_states)[i] for i in extra]
            + units(plant.input_units, plant.n_inputs) + units(plant.disturbance_units, plant.n_disturbances))
    pos = {n: i for i, n in enumerate(names)}
    for m in measurement_names:
        names.append(f"{m}_meas")
        unit.append(unit[pos[m]] if m in pos else "")
    return names, unit


def split_log(plant: Plant, meas_names: Sequence[str], log: Sequence[str] | str | None) -> tuple[list[str], bool]:
    """The logged plant signals (not ``_meas``) and whether the measurements are logged."""
    n_plain = len(signal_table(plant)[0])
    all_names = signal_table(plant, meas_names)[0]
    sel = list(all_names) if log is None else ([log] if isinstance(log, str) else list(log))
    base = [n for n in sel if not n.endswith("_meas") or n not in all_names[n_plain:]]
    return base, len(base) < len(sel)


def make_spec(plant: Plant, controller: Any, *, n_ctrl: int, M: int, r: int, q: int, dt_plant: float,
              base: Sequence[str], log_meas: bool, sensors: SensorStructure, actuators: bool,
              scheme: str = "rk4", checkpoint: bool = False) -> LoopSpec:
    """The :class:`LoopSpec` of ``plant`` closed by ``controller`` (no validation)."""
    return LoopSpec(f=plant.derivatives_fn, h=plant.outputs_fn, n_u=plant.n_inputs, n_d=plant.n_disturbances,
                    controller=controller, n_ctrl=n_ctrl, M=M, r=r, q=q, dt_plant=float(dt_plant),
                    dt_ctrl=float(controller.dt), meas_idx=log_sources(plant, controller.measurement_names),
                    cmd_idx=tuple(plant.input_names.index(c) for c in controller.command_names),
                    log_idx=log_sources(plant, base), log_meas=log_meas, sensors=sensors, actuators=actuators,
                    scheme=scheme, checkpoint=checkpoint)


def rollout(plant: Plant, controller: Any, wind: Any, *, duration: float, dt_plant: float, x0: Any,
            u0: Any = None, controller_params: Any = None, plant_params: Any = None,
            sensors: Mapping[str, Sensor] | None = None, actuators: Any = None, noise_key: Array | None = None,
            log: Sequence[str] | None = None, decimation: int = 1, scheme: str = "rk4",
            checkpoint: bool = False) -> dict[str, Array]:
    """The closed loop as one pure function: jit-, vmap- and grad-able in ``plant_params``, ``controller_params``,
    ``x0``, ``u0`` and the wind values. The fast path: it does NOT validate (use :func:`~windcontrol.sim.simulate`
    for checked inputs, a :class:`~windcontrol.sim.SimResult` and divergence reports; both give the same
    trajectories).

    Parameters
    ----------
    plant : Plant
    controller : DiscreteController
        JAX-traceable; ``dt`` [s] an integer multiple of ``dt_plant``.
    wind : float or array (n_steps + 1,) / (n_steps + 1, n_d)
        Disturbance samples on the plant grid [m/s] (``n_steps = duration / dt_plant``; longer records are cut).
    duration, dt_plant : float
        Simulated time and RK4 step [s] (``duration`` a multiple of ``controller.dt``).
    x0 : array (n_x,)
        Initial plant state [SI].
    u0 : array (n_u,), optional
        Initial inputs [SI] (default zeros).
    controller_params, plant_params : pytree, optional
        Default ``controller.params`` / ``plant.params``.
    sensors : mapping of measurement name -> Sensor, optional
        Noise, quantisation and delay (default ideal).
    actuators : ActuatorLimits, optional
        Saturation and rate limits of the commands.
    noise_key : jax PRNG key, optional
        Key of the sensor noise (default ``PRNGKey(0)``, as ``simulate(seed=0)``).
    log : sequence of str, optional
        Signals to return (default all, see :func:`~windcontrol.sim.signal_names`).
    decimation : int
        Log every ``decimation`` plant steps [-] (a divisor or a multiple of the plant steps per controller step).
    scheme : str
        Fixed-step integrator (``"rk4"``, ``"heun"``).
    checkpoint : bool
        Recompute each controller step in the backward pass (``jax.checkpoint``): memory O(controller steps) for
        gradients of long runs; forward values unchanged.

    Returns
    -------
    dict of signal name -> array (n_log,)
        Signals at ``t = decimation · dt_plant · arange(n_log)`` [SI].
    """
    dt_ctrl = float(controller.dt)
    n_steps, M, r, q = steps_of(duration, dt_plant, dt_ctrl, decimation)
    meas_names = tuple(controller.measurement_names)
    sset = SensorSet.build(meas_names, sensors)
    base, log_meas = split_log(plant, meas_names, log)
    S = make_spec(plant, controller, n_ctrl=n_steps // M, M=M, r=r, q=q, dt_plant=dt_plant, base=base,
                  log_meas=log_meas, sensors=sset.static_key, actuators=actuators is not None, scheme=scheme,
                  checkpoint=checkpoint)
    n_d = plant.n_disturbances
    w = jnp.asarray(wind, dtype=jnp.float64)
    w = jnp.full((n_steps + 1, n_d), w) if w.ndim == 0 else w.reshape(w.shape[0], -1)[: n_steps + 1]
    n_c = len(S.cmd_idx)
    if actuators is not None:
        cmd_names = tuple(controller.command_names)
        lo, hi, rate = (jnp.asarray([getattr(actuators, f).get(c, d) for c in cmd_names], dtype=jnp.float64)
                        for f, d in (("lower", -math.inf), ("upper", math.inf), ("rate", math.inf)))
    else:
        lo = hi = rate = jnp.zeros(n_c)
    inp = LoopInputs(plant.params if plant_params is None else plant_params,
                     controller.params if controller_params is None else controller_params,
                     jnp.asarray(x0, dtype=jnp.float64),
                     jnp.zeros(plant.n_inputs) if u0 is None else jnp.asarray(u0, dtype=jnp.float64), w,
                     jax.random.PRNGKey(0) if noise_key is None else noise_key,
                     jnp.asarray(sset.noise_std), jnp.asarray(sset.resolution), lo, hi, rate)
    logs = run_loop(S, inp).logs
    names = base + ([f"{m}_meas" for m in meas_names] if log_meas else [])
    return {n: logs[:, j] for j, n in enumerate(names)}
