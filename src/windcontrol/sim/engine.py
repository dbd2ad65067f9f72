"""The closed-loop engine: plant (fixed-step RK4) + sensors + discrete controller (zero-order hold) + actuator
limits + wind, run as one jitted ``lax.scan`` (:func:`simulate`) or under ``vmap`` (:func:`simulate_batch`).

Time grid
---------
The plant is integrated with classical RK4 at ``dt_plant``; the wind (disturbance) samples live on that grid and
are interpolated linearly inside a step (stage 1 at the start, stages 2-3 at the midpoint, stage 4 at the end),
so a smooth wind record is integrated to fourth order. The controller runs every ``M = dt_ctrl / dt_plant``
plant steps (an integer, else ``ConfigError``): at ``t_k = k dt_ctrl`` it receives the measurement (plant outputs
at ``t_k`` with the command held so far, through the sensor models), returns a command that passes the actuator
saturation and rate limits and is held (ZOH) over the next ``M`` plant steps. Signals are logged every
``decimation`` plant steps (a multiple or a divisor of ``M``), at the start of each interval, so the log covers
``[0, duration)``.

The loop is a nested scan: over log groups of controller steps, over controller steps, over plant substeps; all
shapes are static, so one compilation (cached per shape and structure) serves every run and every batch member.
Plant and controller parameters shared by all scenarios are compiled in as constants (a performance choice:
XLA folds the parameter arithmetic); the cache is keyed by their values, so new values compile anew, while
``controller_params`` batched in ``simulate_batch`` stay run-time arguments.

Signals that can be logged: the plant outputs, the plant states that are not outputs (e.g. ``theta_s``,
``pitch_rate``), the plant inputs as applied (``torque_gen_cmd``, ``pitch_cmd``), the disturbances (``wind``) and the
measurements as the controller saw them (``<name>_meas``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from types import SimpleNamespace
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError, DataError, SimulationError
from windcontrol.models.plant import Plant
from windcontrol.sim.result import SimResult
from windcontrol.sim.sensors import Sensor, SensorSet, measure

__all__ = ["ActuatorLimits", "OpenLoop", "simulate", "simulate_batch", "signal_names", "rk4_step_interp",
           "wind_samples"]

Array = jax.Array
_UNROLL = 1


# ------------------------------------------------------------------------------------------------------
# Pieces
# ------------------------------------------------------------------------------------------------------
def rk4_step_interp(f: Callable, x: Array, u: Array, d0: Array, d1: Array, dt: float, params: Any) -> Array:
    """One RK4 step with ``u`` held and the disturbance linear from ``d0`` (start) to ``d1`` (end).

    Parameters
    ----------
    f : callable ``(x, u, d, params) -> dx/dt``
    x : state at the start [state units];  u : inputs [input units]
    d0, d1 : disturbances at the start and the end of the step [disturbance units]
    dt : step [s];  params : plant parameter pytree
    """
    dm = 0.5 * (d0 + d1)
    h2 = 0.5 * dt
    k1 = f(x, u, d0, params)
    k2 = f(x + h2 * k1, u, dm, params)
    k3 = f(x + h2 * k2, u, dm, params)
    k4 = f(x + dt * k3, u, d1, params)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@dataclass(frozen=True)
class ActuatorLimits:
    """Saturation and rate limits applied to each controller command before it reaches the plant.

    Parameters
    ----------
    lower, upper : mapping of command name -> float
        Saturation [command unit] (missing = unbounded).
    rate : mapping of command name -> float
        Rate limit [command unit / s] (missing = unlimited), applied per controller sample.
    """

    lower: Mapping[str, float]
    upper: Mapping[str, float]
    rate: Mapping[str, float]

    @classmethod
    def for_turbine(cls, turbine: Any, torque_max_factor: float = 1.2) -> ActuatorLimits:
        """Limits of a :class:`~windcontrol.models.turbine.Turbine` for the full plant's inputs: generator torque
        in ``[0, torque_max_factor · rated torque]`` [N m] at the file's ``torque_rate_max`` [N m/s]; pitch within
        the actuator's position limits [rad] and rate limit [rad/s]."""
        p, op = turbine.params, turbine.operation
        rate_q = op.torque_rate_max if op.torque_rate_max is not None else math.inf
        return cls(lower={"torque_gen_cmd": 0.0, "pitch_cmd": p.pitch_min},
                   upper={"torque_gen_cmd": torque_max_factor * turbine.rated_torque, "pitch_cmd": p.pitch_max},
                   rate={"torque_gen_cmd": rate_q, "pitch_cmd": p.pitch_rate_max})

    def arrays(self, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        for field_name in ("lower", "upper", "rate"):
            for k, v in getattr(self, field_name).items():
                if k not in names:
                    raise ConfigError(f"actuators.{field_name}: expected keys among the commands {list(names)}, "
                                      f"found {k!r}")
                if not (isinstance(v, int | float) and not math.isnan(v)):
                    raise ConfigError(f"actuators.{field_name}[{k!r}]: expected a number, found {v!r}")
        lo = np.array([self.lower.get(n, -math.inf) for n in names], float)
        hi = np.array([self.upper.get(n, math.inf) for n in names], float)
        rate = np.array([self.rate.get(n, math.inf) for n in names], float)
        if np.any(rate <= 0):
            raise ConfigError(f"actuators.rate: expected positive rates, found {dict(zip(names, rate, strict=True))}")
        if np.any(lo > hi):
            raise ConfigError("actuators: expected lower <= upper, found "
                              f"lower={lo.tolist()}, upper={hi.tolist()} for {list(names)}")
        return lo, hi, rate


@dataclass(frozen=True)
class OpenLoop:
    """A controller that holds constant commands (open-loop runs through the same drivers).

    Parameters
    ----------
    dt : float
        Sample time [s].
    command_names : tuple of str
        Plant inputs it commands.
    commands : tuple of float
        The commands [input units]; also its ``params`` (so a batch can vmap over them).
    """

    dt: float
    command_names: tuple[str, ...]
    commands: tuple[float, ...]
    measurement_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if len(self.commands) != len(self.command_names):
            raise ConfigError(f"commands: expected {len(self.command_names)} values for {list(self.command_names)}, "
                              f"found {len(self.commands)}")

    @property
    def params(self) -> Array:
        return jnp.asarray(self.commands, dtype=jnp.float64)

    def init(self, params: Array) -> Array:
        return jnp.zeros(())

    def step(self, params: Array, state: Array, measurement: Array, t: Array) -> tuple[Array, Array]:
        return state, params


def signal_names(plant: Plant, measurement_names: Sequence[str] = ()) -> tuple[list[str], list[str]]:
    """Names and units of every signal that :func:`simulate` can log for ``plant`` (outputs, states that are not
    outputs, inputs, disturbances, then ``<name>_meas`` for each measurement)."""
    extra = [i for i, n in enumerate(plant.state_names) if n not in plant.output_names]
    names = (list(plant.output_names) + [plant.state_names[i] for i in extra] + list(plant.input_names)
             + list(plant.disturbance_names))
    units = (_units(plant.output_units, plant.n_outputs) + [_units(plant.state_units, plant.n_states)[i] for i in extra]
             + _units(plant.input_units, plant.n_inputs) + _units(plant.disturbance_units, plant.n_disturbances))
    pos = {n: i for i, n in enumerate(names)}
    for m in measurement_names:
        names.append(f"{m}_meas")
        units.append(units[pos[m]] if m in pos else "")
    return names, units


def _units(u: tuple[str, ...], n: int) -> list[str]:
    return list(u) if len(u) == n else [""] * n


# ------------------------------------------------------------------------------------------------------
# Static structure (hashable: keys the compile cache) and dynamic arguments (arrays: vmappable)
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Static:
    f: Callable
    h: Callable
    n_u: int
    n_d: int
    controller: Any
    n_ctrl: int
    M: int
    r: int  # log points per controller step (decimation < M)
    q: int  # controller steps per log point (decimation >= M)
    dt_plant: float
    dt_ctrl: float
    meas_idx: tuple[tuple[str, int], ...]
    cmd_idx: tuple[int, ...]
    log_idx: tuple[tuple[str, int], ...]
    log_meas: bool
    sensors: tuple
    actuators: bool
    check_finite: bool = False


class _Dyn(NamedTuple):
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


def _sources(plant: Plant, names: Sequence[str]) -> tuple[tuple[str, int], ...]:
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
        out = [("y", plant.output_names.index(n)) if n in plant.output_names else ki for n, ki in zip(names, out,
                                                                                                       strict=True)]
    return tuple(out)


def _pick(S: _Static, src: tuple[tuple[str, int], ...], x: Array, u: Array, d: Array, p: Any) -> Array:
    """The signals ``src`` (see :func:`_sources`) as a vector; the output function runs only if one is needed."""
    if not src:
        return jnp.zeros((0,))
    y = S.h(x, u, d, p) if any(k == "y" for k, _ in src) else None
    vec = {"x": x, "y": y, "u": u, "d": d}
    parts, run = [], []
    for k, i in src:  # contiguous runs become slices (one op each instead of one per signal)
        if run and run[-1][0] == k and run[-1][2] == i:
            run[-1][2] = i + 1
        else:
            run.append([k, i, i + 1])
    parts = [vec[k][a:b] for k, a, b in run]
    return parts[0] if len(parts) == 1 else jnp.concatenate(parts)


def _measure(S: _Static, dyn: _Dyn, x: Array, u: Array, d: Array, z: Array | None,
             buf: Array | None) -> tuple[Array, Array | None]:
    y = _pick(S, S.meas_idx, x, u, d, dyn.plant_params)
    return measure(S.sensors, dyn.std, dyn.res, y, z, buf)


def _actuate(S: _Static, dyn: _Dyn, u: Array, cmd: Array) -> Array:
    """Saturate and rate-limit the command and place it into the plant input vector (no scatter: static
    positions, which keeps the batched loop lean)."""
    cmd = jnp.asarray(cmd, dtype=jnp.float64).reshape(len(S.cmd_idx))
    if S.cmd_idx == tuple(range(S.n_u)):
        prev = u
    else:
        prev = jnp.stack([u[i] for i in S.cmd_idx])
    if S.actuators:
        step = dyn.rate * S.dt_ctrl
        cmd = jnp.clip(prev + jnp.clip(cmd - prev, -step, step), dyn.lo, dyn.hi)
    if S.cmd_idx == tuple(range(S.n_u)):
        return cmd
    pos = {i: j for j, i in enumerate(S.cmd_idx)}
    return jnp.stack([cmd[pos[i]] if i in pos else u[i] for i in range(S.n_u)])


def _advance(S: _Static, p: Any, x: Array, u: Array, d0k: Array, d1k: Array,
             want_log: bool = True) -> tuple[Array, Array]:
    """Integrate one controller period (M plant steps) with ``u`` held; logs (r, n_log) at block starts (an empty
    log when ``want_log`` is false: controller steps between log points compute no outputs)."""
    L = S.M // S.r
    src = S.log_idx if want_log else ()

    def sub(xc, ab):
        return rk4_step_interp(S.f, xc, u, ab[0], ab[1], S.dt_plant, p), None

    def block(xc, ab):
        a, b = ab
        log = _pick(S, src, xc, u, a[0], p)
        if L == 1:
            xc = sub(xc, (a[0], b[0]))[0]
        else:
            xc = jax.lax.scan(sub, xc, (a, b))[0]
        return xc, log

    d0b = d0k.reshape(S.r, L, S.n_d)
    d1b = d1k.reshape(S.r, L, S.n_d)
    if S.r == 1:
        x, log = block(x, (d0b[0], d1b[0]))
        return x, log[None]
    return jax.lax.scan(block, x, (d0b, d1b))


def _ctrl_step(S: _Static, dyn: _Dyn, carry, xs, want_log: bool = True):
    x, u, cs, buf, bad_k, bad_i = carry
    k, d0k, d1k, zk = xs
    meas, buf = _measure(S, dyn, x, u, d0k[0], zk, buf)
    cs, cmd = S.controller.step(dyn.ctrl_params, cs, meas, k * S.dt_ctrl)
    u = _actuate(S, dyn, u, cmd)
    x, logs = _advance(S, dyn.plant_params, x, u, d0k, d1k, want_log)
    if S.check_finite:  # only on the re-run that locates a divergence (a NaN/inf state never becomes finite)
        finite = jnp.isfinite(x)
        newly = (bad_k < 0) & ~jnp.all(finite)
        bad_k = jnp.where(newly, k, bad_k)
        bad_i = jnp.where(newly, jnp.argmin(finite), bad_i)
    return (x, u, cs, buf, bad_k, bad_i), (logs, meas)


def _noise(key: Array, n: int, m: int) -> Array:
    """Standard-normal sensor draws, shape (n controller samples, m signals)."""
    return jax.random.normal(key, (n, m), dtype=jnp.float64)


def _run(S: _Static, baked: _Baked | None, dyn: _Dyn):
    if baked is not None:  # parameters compiled in as constants (see _Baked)
        dyn = dyn._replace(**baked.fields())
    M, n_ctrl = S.M, S.n_ctrl
    W = dyn.wind
    d0 = W[:-1].reshape(n_ctrl, M, S.n_d)
    d1 = W[1:].reshape(n_ctrl, M, S.n_d)
    has_noise = S.sensors[1]
    z = _noise(dyn.key, n_ctrl, len(S.meas_idx)) if has_noise else jnp.zeros((n_ctrl, 0))
    y0 = _pick(S, S.meas_idx, dyn.x0, dyn.u0, W[0], dyn.plant_params)
    D = max(S.sensors[3], default=0)
    buf0 = jnp.broadcast_to(y0, (D + 1, y0.shape[0])) if D > 0 else None
    cs0 = S.controller.init(dyn.ctrl_params)
    carry0 = (dyn.x0, dyn.u0, cs0, buf0, jnp.asarray(-1), jnp.asarray(0))
    ks = jnp.arange(n_ctrl)

    def step(carry, xs, want_log=True):
        k, a, b, zz = xs
        return _ctrl_step(S, dyn, carry, (k, a, b, zz if has_noise else None), want_log)

    def quiet(carry, xs):
        return step(carry, xs, False)[0], None

    xs = (ks, d0, d1, z)
    if S.q == 1:
        carry, (logs, meas) = jax.lax.scan(step, carry0, xs, unroll=_UNROLL)
    else:
        grp = jax.tree_util.tree_map(lambda a: a.reshape((n_ctrl // S.q, S.q) + a.shape[1:]), xs)

        def group(carry, g):
            carry, out0 = step(carry, jax.tree_util.tree_map(lambda a: a[0], g))
            carry, _ = jax.lax.scan(quiet, carry, jax.tree_util.tree_map(lambda a: a[1:], g), unroll=_UNROLL)
            return carry, out0

        carry, (logs, meas) = jax.lax.scan(group, carry0, grp)
    logs = logs.reshape(logs.shape[0] * logs.shape[1], logs.shape[2])  # (n_log, n_sig)
    if S.log_meas:
        meas_rep = jnp.repeat(meas, S.r, axis=0)
        logs = jnp.concatenate([logs, meas_rep], axis=1)
    x_end, _, _, _, bad_k, bad_i = carry
    return logs, x_end, bad_k, bad_i


_BAKE_MAX = 4096  # largest parameter pytree compiled in as constants [elements]


class _Baked:
    """Shared plant and/or controller parameters compiled into the loop as constants, hashable by value.

    Performance only: with the parameters as constants XLA folds the parameter arithmetic (``1 - alpha``,
    ``rate * dt``, divisions by parameters become multiplications by folded reciprocals) and each fused kernel of
    the loop body takes fewer arguments. On the nrel5mw full plant with the baseline controller this takes a
    600 s run from ≈ 101 to ≈ 81 ms (BENCHMARKS.md); results change at round-off level only (≈ 1e-14 relative).
    The compile cache is keyed by the values, so changed parameters never reuse a stale compilation (they compile
    anew, as a new controller object already does).
    """

    def __init__(self, trees: dict[str, Any], key: tuple) -> None:
        self._trees = trees
        self._key = key
        self._hash = hash(key)

    @classmethod
    def of(cls, ctrl_params: Any = None, plant_params: Any = None) -> _Baked | None:
        """The bakeable ones of the given pytrees (numeric leaves, at most ``_BAKE_MAX`` elements), or None."""
        trees, key = {}, []
        for name, tree in (("ctrl_params", ctrl_params), ("plant_params", plant_params)):
            fp = _fingerprint(tree)
            if fp is not None:
                trees[name] = tree
                key.append((name, fp))
        return cls(trees, tuple(key)) if trees else None

    def fields(self) -> dict[str, Any]:
        """The baked ``_Dyn`` fields, every leaf a (concrete) JAX array as a run-time argument would be, so the
        controller and plant code sees the same types (``jnp.asarray`` keeps Python scalars weakly typed)."""
        return {k: jax.tree_util.tree_map(jnp.asarray, v) for k, v in self._trees.items()}

    def names(self) -> tuple[str, ...]:
        return tuple(self._trees)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Baked) and self._key == other._key


def _fingerprint(tree: Any) -> tuple | None:
    """Hashable value of a parameter pytree (structure, and dtype, shape and bytes of each leaf), or None when it
    has non-numeric or traced leaves or more than ``_BAKE_MAX`` elements."""
    if tree is None:
        return None
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    parts, size = [], 0
    for leaf in leaves:
        if isinstance(leaf, jax.core.Tracer):
            return None
        a = np.asarray(leaf)
        if a.dtype.kind not in "biuf":
            return None
        size += a.size
        if size > _BAKE_MAX:
            return None
        parts.append((type(leaf).__name__, a.dtype.str, a.shape, a.tobytes()))
    try:
        hash(treedef)
    except TypeError:
        return None
    return treedef, tuple(parts)


def _unbaked(dyn: _Dyn, baked: _Baked | None) -> _Dyn:
    """``dyn`` without the baked fields (None: nothing to pass at run time)."""
    return dyn if baked is None else dyn._replace(**dict.fromkeys(baked.names()))


@functools.lru_cache(maxsize=64)
def _compiled(S: _Static, in_axes: _Dyn | None, baked: _Baked | None = None) -> Callable:
    fn = functools.partial(_run, S, baked)
    if in_axes is not None:
        fn = jax.vmap(fn, in_axes=(in_axes,))
    return jax.jit(fn)


# ------------------------------------------------------------------------------------------------------
# Boundary: validation and preparation (runs once per call, in Python)
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Prepared:
    S: _Static
    dyn: _Dyn
    names: list[str]
    units: list[str]
    time: np.ndarray
    metadata: dict[str, Any]
    plant: Plant


def _steps(duration: float, dt_plant: float, dt_ctrl: float, decimation: int) -> tuple[int, int, int, int]:
    for name, v in (("duration", duration), ("dt_plant", dt_plant), ("controller.dt", dt_ctrl)):
        if not (isinstance(v, int | float | np.floating) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{name}: expected a positive finite time [s], found {v!r}")
    M = round(dt_ctrl / dt_plant)
    if M < 1 or abs(M * dt_plant - dt_ctrl) > 1e-9 * dt_ctrl:
        raise ConfigError(f"controller.dt: expected an integer multiple of dt_plant = {dt_plant:g} s, "
                          f"found {dt_ctrl:g} s (ratio {dt_ctrl / dt_plant:.6g})")
    n_steps = round(duration / dt_plant)
    if n_steps < 1 or abs(n_steps * dt_plant - duration) > 1e-9 * duration:
        raise ConfigError(f"duration: expected an integer multiple of dt_plant = {dt_plant:g} s, found {duration:g} s")
    if n_steps % M:
        raise ConfigError(f"duration: expected an integer multiple of controller.dt = {dt_ctrl:g} s, "
                          f"found {duration:g} s")
    n_ctrl = n_steps // M
    if not (isinstance(decimation, int | np.integer) and decimation >= 1):
        raise ConfigError(f"decimation: expected a positive integer number of plant steps, found {decimation!r}")
    if decimation < M:
        if M % decimation:
            raise ConfigError(f"decimation: expected a divisor or a multiple of the {M} plant steps per controller "
                              f"step, found {decimation}")
        r, q = M // decimation, 1
    else:
        if decimation % M or n_ctrl % (decimation // M):
            raise ConfigError(f"decimation: expected a multiple of the {M} plant steps per controller step that "
                              f"divides the {n_ctrl} controller steps, found {decimation}")
        r, q = 1, decimation // M
    return n_steps, M, r, q


def wind_samples(wind: Any, n_steps: int, dt_plant: float, n_d: int = 1, field_name: str = "wind") -> np.ndarray:
    """Disturbance samples on the plant grid, shape (n_steps + 1, n_d) [disturbance units].

    ``wind`` is a number (steady), an array of samples on the plant grid (``n_steps + 1`` or more samples are
    used from the start; exactly ``n_steps`` samples are extended by holding the last), or a wind series object
    with ``values`` and ``dt`` (resampled linearly onto the plant grid when its ``dt`` differs).

    Raises
    ------
    DataError
        Non-finite samples (with their index and time) or a record shorter than the run.
    """
    if hasattr(wind, "values") and hasattr(wind, "dt"):
        vals = np.asarray(wind.values, dtype=float)
        if vals.ndim != 1:
            raise DataError(f"{field_name}: expected a single wind series of shape (n,), found shape {vals.shape} "
                            "(pass a batch to simulate_batch)")
        dt_w = float(wind.dt)
        t0 = float(getattr(wind, "t0", 0.0))
        if abs(dt_w - dt_plant) > 1e-12 * dt_plant or t0 != 0.0:
            t_w = t0 + dt_w * np.arange(vals.shape[0])
            t_p = dt_plant * np.arange(n_steps + 1)
            if t_p[-1] > t_w[-1] + 1e-9 * dt_plant or t_p[0] < t_w[0]:
                raise DataError(f"{field_name}: expected a record covering [0, {t_p[-1]:g}] s, found "
                                f"[{t_w[0]:g}, {t_w[-1]:g}] s")
            vals = np.stack([np.interp(t_p, t_w, v) for v in vals.reshape(vals.shape[0], -1).T], axis=1)
    elif np.ndim(wind) == 0:
        v = float(np.asarray(wind, dtype=float))
        if not math.isfinite(v):
            raise DataError(f"{field_name}: expected a finite value [m/s], found {v}")
        vals = np.full((n_steps + 1, n_d), v)
    else:
        vals = np.asarray(wind, dtype=float)
    vals = vals.reshape(vals.shape[0], -1)
    if vals.shape[1] != n_d:
        raise DataError(f"{field_name}: expected {n_d} disturbance column(s), found {vals.shape[1]}")
    if vals.shape[0] == n_steps:
        vals = np.concatenate([vals, vals[-1:]], axis=0)
    if vals.shape[0] < n_steps + 1:
        raise DataError(f"{field_name}: expected at least {n_steps + 1} samples at dt_plant = {dt_plant:g} s, "
                        f"found {vals.shape[0]}")
    vals = vals[: n_steps + 1]
    bad = ~np.isfinite(vals)
    if bad.any():
        i = int(np.argwhere(bad)[0, 0])
        raise DataError(f"{field_name}: expected finite samples, found {vals[i, 0]} at sample {i} "
                        f"(t = {i * dt_plant:g} s)")
    return vals


def _prepare(plant: Plant, controller: Any, wind: Any, *, duration: float, dt_plant: float, x0: Any, u0: Any,
             sensors: Mapping[str, Sensor] | None, actuators: ActuatorLimits | None, log: Sequence[str] | None,
             decimation: int, seed: int, controller_params: Any, metadata: Mapping[str, Any] | None) -> _Prepared:
    if not isinstance(plant, Plant):
        raise ConfigError(f"plant: expected a windcontrol Plant, found {type(plant).__name__}")
    for attr in ("dt", "measurement_names", "command_names", "init", "step"):
        if not hasattr(controller, attr):
            raise ConfigError(f"controller: expected the DiscreteController protocol (missing {attr!r}), "
                              f"found {type(controller).__name__}")
    if getattr(controller, "stepping_only", False):
        raise ConfigError(f"controller: expected a JAX-traceable controller for simulate/simulate_batch, found "
                          f"{type(controller).__name__} (plain Python): run it with simulate_stepping or Stepper")
    try:
        hash(controller)
    except TypeError as exc:
        raise ConfigError(f"controller: expected a hashable object (it is a static argument), found "
                          f"{type(controller).__name__}") from exc
    dt_ctrl = float(controller.dt)
    n_steps, M, r, q = _steps(duration, dt_plant, dt_ctrl, decimation)
    meas_names = tuple(controller.measurement_names)
    names, units = signal_names(plant)
    for m in meas_names:
        if m not in names:
            raise ConfigError(f"controller.measurement_names: expected plant signals among {names}, found {m!r}")
    for c in controller.command_names:
        if c not in plant.input_names:
            raise ConfigError(f"controller.command_names: expected plant inputs among {list(plant.input_names)}, "
                              f"found {c!r}")
    all_names, all_units = signal_names(plant, meas_names)
    if log is None:
        log_sel = list(all_names)
    else:
        log_sel = [log] if isinstance(log, str) else list(log)
        for n in log_sel:
            if n not in all_names:
                raise ConfigError(f"log: expected signal names among {all_names}, found {n!r}")
    base = [n for n in log_sel if not n.endswith("_meas") or n not in all_names[len(names):]]
    meas_logged = [n for n in log_sel if n not in base]
    log_meas = bool(meas_logged)
    out_names = base + ([f"{m}_meas" for m in meas_names] if log_meas else [])
    out_units = [all_units[all_names.index(n)] for n in out_names]

    wind_arr = wind_samples(wind, n_steps, dt_plant, plant.n_disturbances)
    if x0 is None:
        init = getattr(controller, "initial_plant_state", None)
        if init is None:
            raise ConfigError("x0: expected an initial plant state (the controller offers no "
                              "initial_plant_state), found None")
        x0, u0_c = init(plant, float(wind_arr[0, 0]))
        u0 = u0_c if u0 is None else u0
    x0 = _check_vector(x0, plant.state_names, "x0")
    u0 = np.zeros(plant.n_inputs) if u0 is None else _check_vector(u0, plant.input_names, "u0")
    sset = SensorSet.build(meas_names, sensors)
    cmd_names = tuple(controller.command_names)
    if actuators is not None:
        lo, hi, rate = actuators.arrays(cmd_names)
    else:
        lo = hi = rate = np.zeros(len(cmd_names))
    if not (isinstance(seed, int | np.integer) and seed >= 0):
        raise ConfigError(f"seed: expected a non-negative integer, found {seed!r}")
    S = _Static(f=plant.derivatives_fn, h=plant.outputs_fn,
                n_u=plant.n_inputs, n_d=plant.n_disturbances, controller=controller, n_ctrl=n_steps // M, M=M,
                r=r, q=q, dt_plant=float(dt_plant), dt_ctrl=dt_ctrl,
                meas_idx=_sources(plant, meas_names),
                cmd_idx=tuple(plant.input_names.index(c) for c in cmd_names),
                log_idx=_sources(plant, base), log_meas=log_meas, sensors=sset.static_key,
                actuators=actuators is not None)
    params = controller.params if controller_params is None else controller_params
    dyn = _Dyn(plant.params, params, jnp.asarray(x0), jnp.asarray(u0), jnp.asarray(wind_arr),
               jax.random.PRNGKey(int(seed)), jnp.asarray(sset.noise_std), jnp.asarray(sset.resolution),
               jnp.asarray(lo), jnp.asarray(hi), jnp.asarray(rate))
    dec = decimation
    time = dec * float(dt_plant) * np.arange(n_steps // dec)
    meta = _metadata(plant, controller, duration, dt_plant, dt_ctrl, dec, seed, sset)
    meta.update(dict(metadata or {}))
    return _Prepared(S, dyn, out_names, out_units, time, meta, plant)


def _metadata(plant: Plant, controller: Any, duration: float, dt_plant: float, dt_ctrl: float, decimation: int,
              seed: int, sset: SensorSet) -> dict[str, Any]:
    import windcontrol

    return {
        "plant": plant.name, "turbine": plant.name.split("/")[0], "controller": type(controller).__name__,
        "controller_description": getattr(controller, "description", type(controller).__name__),
        "duration": float(duration), "dt_plant": float(dt_plant), "dt_ctrl": float(dt_ctrl),
        "decimation": int(decimation), "seeds": [int(seed)], "measurements": list(sset.names),
        "sensor_noise_std": sset.noise_std.tolist(), "sensor_resolution": sset.resolution.tolist(),
        "sensor_delay": list(sset.delays),
        "versions": {"windcontrol": windcontrol.__version__, "jax": jax.__version__, "numpy": np.__version__},
    }


def _divergence(prep: _Prepared, result: SimResult, bad_k: int, bad_i: int, scenario: int | None) -> SimulationError:
    S = prep.S
    t0, t1 = bad_k * S.dt_ctrl, (bad_k + 1) * S.dt_ctrl
    state = prep.plant.state_names[bad_i]
    where = "" if scenario is None else f"scenario {scenario}: "
    part = result.truncated(t0 + 0.5 * S.dt_plant)
    return SimulationError(f"{where}simulation diverged: state {state!r} became non-finite at t = {t1:.6g} s "
                           f"(in the controller step from {t0:.6g} s); {part.time.size} logged samples kept in "
                           f".partial", time=t1, state=state, partial=part)


# ------------------------------------------------------------------------------------------------------
# Public drivers
# ------------------------------------------------------------------------------------------------------
def simulate(plant: Plant, controller: Any, wind: Any, *, duration: float, dt_plant: float, x0: Any = None,
             u0: Any = None, sensors: Mapping[str, Sensor] | None = None, actuators: ActuatorLimits | None = None,
             log: Sequence[str] | None = None, decimation: int = 1, seed: int = 0, controller_params: Any = None,
             metadata: Mapping[str, Any] | None = None) -> SimResult:
    """Closed-loop simulation, the whole run jitted as one ``lax.scan`` (compiled once per shape and structure).

    Parameters
    ----------
    plant : Plant
        Continuous-time plant (e.g. ``load_turbine("nrel5mw").plant("full")``).
    controller : DiscreteController
        JAX-traceable controller; its ``dt`` [s] must be an integer multiple of ``dt_plant``.
    wind : float, array or wind series
        Disturbance on the plant grid [m/s] (see :func:`wind_samples`).
    duration : float
        Simulated time [s], a multiple of ``controller.dt``.
    dt_plant : float
        RK4 step [s].
    x0, u0 : array, optional
        Initial state and inputs [SI]; default: ``controller.initial_plant_state(plant, wind(0))`` if the controller
        has it (the baseline controller does), else ``ConfigError``. Inputs not commanded hold ``u0``.
    sensors : mapping of measurement name -> Sensor, optional
        Noise, quantisation and delay per measured signal (default: ideal).
    actuators : ActuatorLimits, optional
        Saturation and rate limits on the commands (e.g. ``ActuatorLimits.for_turbine(turbine)``).
    log : sequence of str, optional
        Signals to log (default: all, see :func:`signal_names`). Asking for one ``<name>_meas`` logs all the
        measurements.
    decimation : int
        Log every ``decimation`` plant steps [-] (a divisor or a multiple of the plant steps per controller step).
    seed : int
        Seed of the sensor noise [-].
    controller_params : pytree, optional
        Controller parameters (default ``controller.params``).
    metadata : mapping, optional
        Extra JSON-ready metadata (e.g. the wind seed) stored in the result.

    Returns
    -------
    SimResult

    Raises
    ------
    ConfigError, DataError
        Invalid settings or data (named field, expected and found value).
    SimulationError
        A state became non-finite: ``.time`` [s], ``.state`` (its name) and ``.partial`` (the log until then).
    """
    prep = _prepare(plant, controller, wind, duration=duration, dt_plant=dt_plant, x0=x0, u0=u0, sensors=sensors,
                    actuators=actuators, log=log, decimation=decimation, seed=seed,
                    controller_params=controller_params, metadata=metadata)
    baked = _Baked.of(prep.dyn.ctrl_params, prep.dyn.plant_params)
    logs, x_end, _, _ = _compiled(prep.S, None, baked)(_unbaked(prep.dyn, baked))
    logs = np.asarray(logs)
    res = SimResult(prep.time, {n: logs[:, j] for j, n in enumerate(prep.names)},
                    dict(zip(prep.names, prep.units, strict=True)), prep.metadata)
    if not np.all(np.isfinite(np.asarray(x_end))):
        raise _locate_divergence(prep, prep.dyn, res, None)
    return res


def _locate_divergence(prep: _Prepared, dyn: _Dyn, res: SimResult, scenario: int | None) -> SimulationError:
    """Re-run one diverged scenario with the per-step finite check to find when and which state."""
    baked = _Baked.of(dyn.ctrl_params, dyn.plant_params)  # as in the run that diverged (same constants)
    _, _, bad_k, bad_i = _compiled(replace(prep.S, check_finite=True), None, baked)(_unbaked(dyn, baked))
    k = int(bad_k)
    if k < 0:  # not reproduced (cannot happen for a deterministic run); report the end of the run
        k = prep.S.n_ctrl - 1
    return _divergence(prep, res, k, int(bad_i), scenario)


def _take(dyn: _Dyn, in_axes: _Dyn, idx: np.ndarray) -> _Dyn:
    """The scenarios ``idx`` of the batched fields of ``dyn``."""
    return _Dyn(*[v if ax is None else jax.tree_util.tree_map(lambda a: a[idx], v)
                  for v, ax in zip(dyn, in_axes, strict=True)])


def _check_vector(value: Any, names: Sequence[str], field_name: str) -> np.ndarray:
    """``value`` as a flat float vector of one finite entry per name, else ConfigError naming ``field_name``."""
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (len(names),) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{field_name}: expected {len(names)} finite values {list(names)}, found {v}")
    return v


def _initial_batch(plant: Plant, controller: Any, x0: Any, u0: Any, winds: list | None, wind: Any,
                   dt_plant: float) -> tuple[list | None, list | None]:
    """Per-scenario initial states/inputs (None where one value is shared)."""
    x0_list = u0_list = None
    if isinstance(x0, str):
        if x0 != "operating_point":
            raise ConfigError(f"x0: expected an array or 'operating_point', found {x0!r}")
        init = getattr(controller, "initial_plant_state", None)
        if init is None:
            raise ConfigError("x0: expected a controller with initial_plant_state for 'operating_point', found "
                              f"{type(controller).__name__}")
        records = winds if winds is not None else [wind]
        pairs = [init(plant, float(wind_samples(w, 1, dt_plant, plant.n_disturbances, f"wind[{i}]")[0, 0]))
                 for i, w in enumerate(records)]
        x0_list = [p[0] for p in pairs]
        if u0 is None:
            u0_list = [p[1] for p in pairs]
        if winds is None:  # one record: every scenario starts at the same point
            x0 = x0_list[0]
            u0 = u0_list[0] if u0_list is not None else u0
            x0_list = u0_list = None
    elif x0 is not None and np.ndim(x0) == 2:
        x0_list = list(np.asarray(x0, dtype=float))
    if u0 is not None and not isinstance(u0, str) and np.ndim(u0) == 2:
        u0_list = list(np.asarray(u0, dtype=float))
    return x0_list, u0_list


def _stack(items: Sequence[Any]) -> Any:
    return jax.tree_util.tree_map(lambda *a: jnp.stack([jnp.asarray(v) for v in a]), *items)


def simulate_batch(plant: Plant, controller: Any, wind: Any, *, duration: float, dt_plant: float,
                   seeds: Sequence[int] | None = None, controller_params: Any = None, x0: Any = None, u0: Any = None,
                   sensors: Mapping[str, Sensor] | None = None, actuators: ActuatorLimits | None = None,
                   log: Sequence[str] | None = None, decimation: int = 1, common_random_numbers: bool = False,
                   chunk_size: int | None = None, progress: Callable[[int, int], None] | None = None,
                   metadata: Mapping[str, Any] | None = None) -> SimResult:
    """Many closed-loop runs in one ``vmap`` over noise seeds, controller parameters and/or wind records.

    Parameters
    ----------
    plant, controller, duration, dt_plant, x0, u0, sensors, actuators, log, decimation, metadata
        As in :func:`simulate` (shared by all scenarios).
    wind : float, array (n,), array (B, n), a batch wind series (``values`` of shape (B, n)), or a list
        One record shared by all scenarios, or one per scenario [m/s]. (For a plant with several disturbances pass
        a list of (n, n_d) arrays.) The default ``x0`` is the controller's operating point at the first record's
        first sample, for every scenario.
    x0, u0 : array (n_x,) / (n_u,), array (B, n_x) / (B, n_u), or ``"operating_point"``, optional
        One initial plant state/input shared by all scenarios, one per scenario (batched like ``wind`` and
        ``seeds``: zipped, or one per realisation with ``common_random_numbers``), or ``x0="operating_point"``:
        each scenario starts at the controller's operating point at its own wind record's first sample (a sweep
        over mean wind speeds then starts every scenario in equilibrium). ``u0`` follows ``x0`` unless given.
    seeds : sequence of int, optional
        Sensor-noise seed per scenario (default: 0 for all).
    controller_params : pytree with a leading batch axis, or a list of pytrees, optional
        One parameter set per controller variant (default: ``controller.params`` shared).
    common_random_numbers : bool
        If true, every controller variant (P of them) runs on every wind/noise realisation (S of them): the batch
        is the P × S grid, scenario index ``p · S + s``, so variants are compared on the same wind and noise.
        If false, batched inputs are zipped and must have the same length.
    chunk_size : int, optional
        Run the batch in chunks of this many scenarios (one compilation; bounds memory).
    progress : callable ``(done, total)``, optional
        Called after each chunk (the library itself never prints).

    Returns
    -------
    SimResult
        Signals of shape (B, n); ``metadata["seeds"]`` per scenario. ``result.scenario(i)`` gives one run.

    Raises
    ------
    ConfigError, DataError
        As :func:`simulate`; batched inputs of different lengths.
    SimulationError
        For the first diverged scenario (its index in the message; ``.partial`` that scenario's log).
    """
    winds = None
    if hasattr(wind, "values") and np.ndim(wind.values) == 2:  # a batch WindSeries (e.g. kaimal_batch)
        winds = [SimpleNamespace(values=row, dt=wind.dt, t0=getattr(wind, "t0", 0.0)) for row in wind.values]
    elif isinstance(wind, list | tuple) or (np.ndim(wind) == 2 and not hasattr(wind, "values")):
        winds = list(wind)
    x0_list, u0_list = _initial_batch(plant, controller, x0, u0, winds, wind, dt_plant)
    plist = None
    if controller_params is not None:
        if isinstance(controller_params, list | tuple) and not hasattr(controller_params, "_fields"):
            plist = list(controller_params)
        else:
            leaves = jax.tree_util.tree_leaves(controller_params)
            nb = int(np.shape(leaves[0])[0]) if leaves else 0
            plist = [jax.tree_util.tree_map(lambda a, i=i: a[i], controller_params) for i in range(nb)]
    sizes = {k: len(v) for k, v in (("seeds", seeds), ("wind", winds), ("x0", x0_list), ("u0", u0_list),
                                    ("controller_params", plist)) if v is not None}
    if not sizes:
        raise ConfigError("simulate_batch: expected at least one batched input (seeds, wind records or "
                          "controller_params), found none")
    if any(n < 1 for n in sizes.values()):
        raise ConfigError(f"simulate_batch: expected non-empty batched inputs, found sizes {sizes}")
    if common_random_numbers and plist is not None:
        rnd = {k: n for k, n in sizes.items() if k != "controller_params"}
        if len(set(rnd.values())) > 1:
            raise ConfigError(f"seeds, wind: expected the same number of realisations, found {rnd}")
        n_s = next(iter(rnd.values()), 1)
        n_p = len(plist)
        p_idx = np.repeat(np.arange(n_p), n_s)
        s_idx = np.tile(np.arange(n_s), n_p)
    else:
        if len(set(sizes.values())) > 1:
            raise ConfigError(f"simulate_batch: expected batched inputs of one length (or "
                              f"common_random_numbers=True), found {sizes}")
        B = next(iter(sizes.values()))
        p_idx = s_idx = np.arange(B)
    B = p_idx.size
    seed_list = [int(s) for s in seeds] if seeds is not None else None
    if seed_list is not None:
        for s in seed_list:
            if not (isinstance(s, int) and s >= 0):
                raise ConfigError(f"seeds: expected non-negative integers, found {s!r}")
    # one prepared scenario fixes the static structure; the batched leaves replace its dynamic arguments
    first_wind = winds[0] if winds is not None else wind
    prep = _prepare(plant, controller, first_wind, duration=duration, dt_plant=dt_plant,
                    x0=x0_list[0] if x0_list is not None else x0, u0=u0_list[0] if u0_list is not None else u0,
                    sensors=sensors, actuators=actuators, log=log, decimation=decimation,
                    seed=seed_list[0] if seed_list else 0, controller_params=plist[0] if plist else None,
                    metadata=metadata)
    n_steps = prep.S.n_ctrl * prep.S.M
    dyn = prep.dyn
    axes = dict.fromkeys(_Dyn._fields, None)
    if winds is not None:
        warr = np.stack([wind_samples(w, n_steps, dt_plant, plant.n_disturbances, f"wind[{i}]")
                         for i, w in enumerate(winds)])
        dyn = dyn._replace(wind=jnp.asarray(warr[s_idx]))
        axes["wind"] = 0
    if seed_list is not None:
        keys = jnp.stack([jax.random.PRNGKey(s) for s in seed_list])
        dyn = dyn._replace(key=keys[jnp.asarray(s_idx)])
        axes["key"] = 0
    for name, rows, names in (("x0", x0_list, plant.state_names), ("u0", u0_list, plant.input_names)):
        if rows is not None:
            arr = np.stack([_check_vector(r, names, f"{name}[{i}]") for i, r in enumerate(rows)])
            dyn = dyn._replace(**{name: jnp.asarray(arr[s_idx])})
            axes[name] = 0
    if plist is not None:
        dyn = dyn._replace(ctrl_params=_stack([plist[i] for i in p_idx]))
        axes["ctrl_params"] = 0
    in_axes = _Dyn(**axes)
    chunk = B if chunk_size is None else int(chunk_size)
    if chunk < 1:
        raise ConfigError(f"chunk_size: expected a positive integer, found {chunk_size!r}")
    baked = _Baked.of(dyn.ctrl_params if in_axes.ctrl_params is None else None, dyn.plant_params)
    fn = _compiled(prep.S, in_axes, baked)
    outs = []
    for start in range(0, B, chunk):
        idx = np.arange(start, start + chunk).clip(max=B - 1)  # pad the last chunk: same shape, one compile
        part = _unbaked(_take(dyn, in_axes, idx), baked)
        logs, x_end, _, _ = fn(part)
        n_real = min(chunk, B - start)
        outs.append((np.asarray(logs)[:n_real], ~np.all(np.isfinite(np.asarray(x_end)[:n_real]), axis=1)))
        if progress is not None:
            progress(start + n_real, B)
    logs = np.concatenate([o[0] for o in outs])
    bad = np.concatenate([o[1] for o in outs])
    meta = dict(prep.metadata)
    meta["seeds"] = [seed_list[i] for i in s_idx] if seed_list is not None else [0] * B
    meta["batch"] = {"size": B, "controller_variant": p_idx.tolist(), "realisation": s_idx.tolist(),
                     "common_random_numbers": bool(common_random_numbers)}
    res = SimResult(prep.time, {n: logs[:, :, j] for j, n in enumerate(prep.names)},
                    dict(zip(prep.names, prep.units, strict=True)), meta)
    diverged = np.flatnonzero(bad)
    if diverged.size:
        i = int(diverged[0])
        one = _Dyn(*[v if ax is None else jax.tree_util.tree_map(lambda a: a[i], v)
                     for v, ax in zip(dyn, in_axes, strict=True)])
        raise _locate_divergence(prep, one, res.scenario(i), i)
    return res
