"""Batches of closed-loop runs: planning (:func:`plan_batch` → a small, inspectable :class:`BatchPlan` that maps
winds, parameters and seeds onto an index grid; common random numbers) and execution (:func:`execute_batch`: one
``vmap`` of the core's loop, in chunks); :func:`simulate_batch` does both."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError
from windcontrol.models.plant import Plant
from windcontrol.models.sensors import Sensor
from windcontrol.sim.core import LoopInputs
from windcontrol.sim.engine import (
    ActuatorLimits,
    BakedParams,
    _check_vector,
    _compiled,
    _locate_divergence,
    prepare_run,
    unbaked,
    wind_samples,
)
from windcontrol.sim.result import SimResult

__all__ = ["BatchPlan", "execute_batch", "plan_batch", "simulate_batch"]

_Dyn = LoopInputs


@dataclass(frozen=True)
class BatchPlan:
    """Which inputs each scenario of a batch gets (inspect it before running; built by :func:`plan_batch`).

    Attributes
    ----------
    size : int                      number of scenarios B [-]
    controller_variant : ndarray (B,)  index into ``controller_params`` per scenario (or the scenario index)
    realisation : ndarray (B,)      index into the wind records / seeds / initial states per scenario
    common_random_numbers : bool    the P × S grid (every variant on every realisation), scenario ``p · S + s``
    seeds : list of int or None     sensor-noise seeds (per realisation)
    winds : list or None            wind records (per realisation); None: one shared record ``wind``
    wind : any                      the shared record (when ``winds`` is None)
    x0s, u0s : list or None         per-realisation initial states/inputs (None: shared ``x0``/``u0``)
    x0, u0 : any                    the shared ones
    controller_params : list or None  the parameter variants
    """

    size: int
    controller_variant: np.ndarray
    realisation: np.ndarray
    common_random_numbers: bool
    seeds: list[int] | None
    winds: list | None
    wind: Any
    x0s: list | None
    u0s: list | None
    x0: Any
    u0: Any
    controller_params: list | None

    def scenario(self, i: int) -> dict[str, int | None]:
        """Indices of scenario ``i``: ``{"controller_variant", "realisation", "seed"}``."""
        s = int(self.realisation[i])
        return {"controller_variant": int(self.controller_variant[i]), "realisation": s,
                "seed": self.seeds[s] if self.seeds is not None else None}


def _take(dyn: _Dyn, in_axes: _Dyn, idx: np.ndarray) -> _Dyn:
    """The scenarios ``idx`` of the batched fields of ``dyn``."""
    return _Dyn(*[v if ax is None else jax.tree_util.tree_map(lambda a: a[idx], v)
                  for v, ax in zip(dyn, in_axes, strict=True)])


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
    plan = plan_batch(plant, controller, wind, dt_plant=dt_plant, seeds=seeds, controller_params=controller_params,
                      x0=x0, u0=u0, common_random_numbers=common_random_numbers)
    return execute_batch(plan, plant, controller, duration=duration, dt_plant=dt_plant, sensors=sensors,
                         actuators=actuators, log=log, decimation=decimation, chunk_size=chunk_size,
                         progress=progress, metadata=metadata)


def plan_batch(plant: Plant, controller: Any, wind: Any, *, dt_plant: float, seeds: Sequence[int] | None = None,
               controller_params: Any = None, x0: Any = None, u0: Any = None,
               common_random_numbers: bool = False) -> BatchPlan:
    """Plan a batch (see :func:`simulate_batch` for the arguments): which wind record, seed, initial state and
    controller parameters each scenario gets. Validates the batch's shape (ConfigError naming the field).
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
    return BatchPlan(int(B), p_idx, s_idx, bool(common_random_numbers), seed_list, winds, wind, x0_list, u0_list,
                     x0, u0, plist)


def execute_batch(plan: BatchPlan, plant: Plant, controller: Any, *, duration: float, dt_plant: float,
                  sensors: Mapping[str, Sensor] | None = None, actuators: ActuatorLimits | None = None,
                  log: Sequence[str] | None = None, decimation: int = 1, chunk_size: int | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  metadata: Mapping[str, Any] | None = None) -> SimResult:
    """Run a :class:`BatchPlan` (one ``vmap`` of the core's loop, in chunks of ``chunk_size``; arguments as
    :func:`simulate_batch`)."""
    p_idx, s_idx, B = plan.controller_variant, plan.realisation, plan.size
    winds, wind, seed_list, plist = plan.winds, plan.wind, plan.seeds, plan.controller_params
    x0_list, u0_list, x0, u0 = plan.x0s, plan.u0s, plan.x0, plan.u0
    common_random_numbers = plan.common_random_numbers
    # one prepared scenario fixes the static structure; the batched leaves replace its dynamic arguments
    first_wind = winds[0] if winds is not None else wind
    prep = prepare_run(plant, controller, first_wind, duration=duration, dt_plant=dt_plant,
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
    baked = BakedParams.of(dyn.ctrl_params if in_axes.ctrl_params is None else None, dyn.plant_params)
    fn = _compiled(prep.S, in_axes, baked)
    outs = []
    for start in range(0, B, chunk):
        idx = np.arange(start, start + chunk).clip(max=B - 1)  # pad the last chunk: same shape, one compile
        part = unbaked(_take(dyn, in_axes, idx), baked)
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
