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
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError, DataError, SimulationError
from windcontrol.models.plant import Plant
from windcontrol.models.sensors import Sensor, SensorSet
from windcontrol.sim.core import (
    LoopInputs,
    LoopOutput,
    LoopSpec,
    make_spec,
    rk4_step_interp,
    run_loop,
    signal_table,
    split_log,
)
from windcontrol.sim.result import SimResult

__all__ = ["ActuatorLimits", "OpenLoop", "simulate", "signal_names", "rk4_step_interp",
           "wind_samples"]

Array = jax.Array


# ------------------------------------------------------------------------------------------------------
# Pieces
# ------------------------------------------------------------------------------------------------------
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
    return signal_table(plant, measurement_names)


_Static = LoopSpec     # the engine's historical names of the core's structure and arrays
_Dyn = LoopInputs


def _run(S: LoopSpec, baked: BakedParams | None, dyn: LoopInputs) -> LoopOutput:
    if baked is not None:  # parameters compiled in as constants (see BakedParams)
        dyn = dyn._replace(**baked.fields())
    return run_loop(S, dyn)


_BAKE_MAX = 16384  # largest parameter pytree compiled in as constants [elements] (nrel5mw full plant: 4276)


class BakedParams:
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
    def of(cls, ctrl_params: Any = None, plant_params: Any = None,
           max_size: int = _BAKE_MAX) -> BakedParams | None:
        """The bakeable ones of the given pytrees (numeric leaves, at most ``max_size`` elements), or None."""
        trees, key = {}, []
        for name, tree in (("ctrl_params", ctrl_params), ("plant_params", plant_params)):
            fp = _fingerprint(tree, max_size)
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
        return isinstance(other, BakedParams) and self._key == other._key


def _fingerprint(tree: Any, max_size: int = _BAKE_MAX) -> tuple | None:
    """Hashable value of a parameter pytree (structure, and dtype, shape and bytes of each leaf), or None when it
    has non-numeric or traced leaves or more than ``max_size`` elements."""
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
        if size > max_size:
            return None
        parts.append((type(leaf).__name__, a.dtype.str, a.shape, a.tobytes()))
    try:
        hash(treedef)
    except TypeError:
        return None
    return treedef, tuple(parts)


def unbaked(dyn: _Dyn, baked: BakedParams | None) -> _Dyn:
    """``dyn`` without the baked fields (None: nothing to pass at run time)."""
    return dyn if baked is None else dyn._replace(**dict.fromkeys(baked.names()))


@functools.lru_cache(maxsize=64)
def _compiled(S: _Static, in_axes: _Dyn | None, baked: BakedParams | None = None) -> Callable:
    fn = functools.partial(_run, S, baked)
    if in_axes is not None:
        fn = jax.vmap(fn, in_axes=(in_axes,))
    return jax.jit(fn)


# ------------------------------------------------------------------------------------------------------
# Boundary: validation and preparation (runs once per call, in Python)
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PreparedRun:
    S: _Static
    dyn: _Dyn
    names: list[str]
    units: list[str]
    time: np.ndarray
    metadata: dict[str, Any]
    plant: Plant


def _steps(duration: float, dt_plant: float, dt_ctrl: float, decimation: int) -> tuple[int, int, int, int]:
    """(n_steps, M, r, q) as :func:`~windcontrol.sim.core.steps_of`, validated (ConfigError naming the field)."""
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


def prepare_run(plant: Plant, controller: Any, wind: Any, *, duration: float, dt_plant: float, x0: Any, u0: Any,
             sensors: Mapping[str, Sensor] | None, actuators: ActuatorLimits | None, log: Sequence[str] | None,
             decimation: int, seed: int, controller_params: Any, metadata: Mapping[str, Any] | None) -> PreparedRun:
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
    base, log_meas = split_log(plant, meas_names, log_sel)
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
    S = make_spec(plant, controller, n_ctrl=n_steps // M, M=M, r=r, q=q, dt_plant=dt_plant, base=base,
                  log_meas=log_meas, sensors=sset.static_key, actuators=actuators is not None)
    params = controller.params if controller_params is None else controller_params
    dyn = _Dyn(plant.params, params, jnp.asarray(x0), jnp.asarray(u0), jnp.asarray(wind_arr),
               jax.random.PRNGKey(int(seed)), jnp.asarray(sset.noise_std), jnp.asarray(sset.resolution),
               jnp.asarray(lo), jnp.asarray(hi), jnp.asarray(rate))
    dec = decimation
    time = dec * float(dt_plant) * np.arange(n_steps // dec)
    meta = _metadata(plant, controller, duration, dt_plant, dt_ctrl, dec, seed, sset)
    meta.update(dict(metadata or {}))
    return PreparedRun(S, dyn, out_names, out_units, time, meta, plant)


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


def _divergence(prep: PreparedRun, result: SimResult, bad_k: int, bad_i: int, scenario: int | None) -> SimulationError:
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
    prep = prepare_run(plant, controller, wind, duration=duration, dt_plant=dt_plant, x0=x0, u0=u0, sensors=sensors,
                    actuators=actuators, log=log, decimation=decimation, seed=seed,
                    controller_params=controller_params, metadata=metadata)
    baked = BakedParams.of(prep.dyn.ctrl_params, prep.dyn.plant_params)
    logs, x_end, _, _ = _compiled(prep.S, None, baked)(unbaked(prep.dyn, baked))
    logs = np.asarray(logs)
    res = SimResult(prep.time, {n: logs[:, j] for j, n in enumerate(prep.names)},
                    dict(zip(prep.names, prep.units, strict=True)), prep.metadata)
    if not np.all(np.isfinite(np.asarray(x_end))):
        raise _locate_divergence(prep, prep.dyn, res, None)
    return res


def _locate_divergence(prep: PreparedRun, dyn: _Dyn, res: SimResult, scenario: int | None) -> SimulationError:
    """Re-run one diverged scenario with the per-step finite check to find when and which state."""
    baked = BakedParams.of(dyn.ctrl_params, dyn.plant_params)  # as in the run that diverged (same constants)
    _, _, bad_k, bad_i = _compiled(replace(prep.S, check_finite=True), None, baked)(unbaked(dyn, baked))
    k = int(bad_k)
    if k < 0:  # not reproduced (cannot happen for a deterministic run); report the end of the run
        k = prep.S.n_ctrl - 1
    return _divergence(prep, res, k, int(bad_i), scenario)


def _check_vector(value: Any, names: Sequence[str], field_name: str) -> np.ndarray:
    """``value`` as a flat float vector of one finite entry per name, else ConfigError naming ``field_name``."""
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (len(names),) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{field_name}: expected {len(names)} finite values {list(names)}, found {v}")
    return v


_prepare = prepare_run  # historical private names (tests of the baking)
_unbaked = unbaked
_Baked = BakedParams
