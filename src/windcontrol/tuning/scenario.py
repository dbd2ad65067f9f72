"""One way to describe a closed-loop run: a :class:`Scenario` (turbine, plant model, controller, wind, sensors,
actuators, time steps, seeds) that the command line, the campaigns and the studies build alike and that turns into
the keyword arguments of :func:`~windcontrol.sim.simulate`, :func:`~windcontrol.sim.simulate_batch` and
:func:`~windcontrol.sim.simulate_stepping` (or runs itself).

It lives in the tuning layer, next to the one controller registry (:mod:`windcontrol.tuning.registry`) that
:meth:`Scenario.from_names` builds controllers with; studies, campaigns and the CLI sit above it. A scenario adds no
computation: its runs are the simulator's, with the same arguments, bit for bit.

Validation: a scenario checks its own fields (types, names, seeds, the batch shape) at construction and raises a
``ConfigError`` naming the field, what was expected and what was found; the time grid (``duration``, ``dt_plant``,
the controller's ``dt``, ``decimation``) and the wind samples are checked by the simulator, with the same kind of
message, when the scenario runs.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from windcontrol.errors import ConfigError

__all__ = ["FROM_TURBINE", "PLANT_MODELS", "Scenario", "WindSpec"]

#: ``Scenario.actuators`` default: the turbine's own limits, :meth:`ActuatorLimits.for_turbine`.
FROM_TURBINE = "turbine"

#: The plant models a turbine assembles (:meth:`windcontrol.models.turbine.Turbine.plant`).
PLANT_MODELS = ("rigid", "two_mass", "full")


@dataclass(frozen=True)
class WindSpec:
    """A wind named as on the command line (``windcontrol simulate --wind KIND --mean V ...``).

    Attributes
    ----------
    kind : str
        ``steady``, ``step``, ``ramp``, ``ntm``, ``novak``, ``eog``, ``edc``, ``ecd``, ``ews`` or ``file:PATH``
        (CSV/Parquet, a TurbSim .bts, an InflowWind .wnd/.hh), see :func:`windcontrol.models.wind.wind_from_spec`.
    mean : float
        Mean hub-height wind speed [m/s].
    turbulence_class, turbine_class : str
        IEC turbulence category (A+, A, B, C) and turbine class (I, II, III).
    t_event : float
        Start of a step/ramp/gust event [s].
    delta : float
        Wind change of a step/ramp [m/s].
    """

    kind: str = "ntm"
    mean: float = 12.0
    turbulence_class: str = "B"
    turbine_class: str = "I"
    t_event: float = 10.0
    delta: float = 2.0

    def records(self, turbine: Any, duration: float, dt: float, seeds: Sequence[int]) -> list[Any]:
        """One :class:`~windcontrol.models.wind.WindSeries` per seed, ``duration`` [s] at ``dt`` [s], for the rotor
        of ``turbine`` (an OpenFAST-chain file is read once, and is the same for every seed)."""
        from windcontrol.io.winds import wind_from_openfast_file
        from windcontrol.models.wind import wind_from_spec

        of_wind = wind_from_openfast_file(self.kind, duration, turbine.radius, turbine.hub_height, dt=dt)
        return [of_wind or wind_from_spec(self.kind, self.mean, duration, dt, s, self.turbulence_class,
                                          turbine_class=self.turbine_class, rotor_diameter=2.0 * turbine.radius,
                                          hub_height=turbine.hub_height, t_event=self.t_event, delta=self.delta)
                for s in seeds]

    def wind(self, turbine: Any, duration: float, dt: float, seeds: Sequence[int]) -> Any:
        """The ``Scenario.wind`` of these seeds: the one record of a single seed, else the list of the records'
        samples (one per seed, a batch)."""
        recs = self.records(turbine, duration, dt, seeds)
        return recs[0] if len(recs) == 1 else [r.values for r in recs]


def _check_seeds(seeds: Any) -> tuple[int, ...] | None:
    if seeds is None:
        return None
    if isinstance(seeds, str | bytes) or not isinstance(seeds, Sequence) or len(seeds) == 0:
        raise ConfigError(f"seeds: expected a non-empty sequence of non-negative integers, found {seeds!r}")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, numbers.Integral) or s < 0:
            raise ConfigError(f"seeds: expected non-negative integers, found {s!r} in {list(seeds)!r}")
    return tuple(seeds)


def _check_parts(sc: Scenario) -> None:
    """The checks of :class:`Scenario` on its turbine, controller, plant model and options."""
    if sc.turbine is None:
        if sc.plant is None:
            raise ConfigError("turbine: expected a Turbine (windcontrol.models.turbine.load_turbine), or None with a "
                              "plant, found None and no plant")
    elif not (callable(getattr(sc.turbine, "plant", None)) and hasattr(sc.turbine, "params")):
        raise ConfigError(f"turbine: expected a Turbine (windcontrol.models.turbine.load_turbine), found "
                          f"{type(sc.turbine).__name__}")
    if not (hasattr(sc.controller, "dt") and callable(getattr(sc.controller, "step", None))):
        raise ConfigError(f"controller: expected a DiscreteController (with dt and step), found "
                          f"{type(sc.controller).__name__}")
    if sc.plant is None and sc.plant_model not in PLANT_MODELS:
        raise ConfigError(f"plant_model: expected one of {list(PLANT_MODELS)}, found {sc.plant_model!r}")
    if isinstance(sc.decimation, bool) or not isinstance(sc.decimation, int) or sc.decimation < 1:
        raise ConfigError(f"decimation: expected a positive integer, found {sc.decimation!r}")
    if sc.sensors is not None and not (isinstance(sc.sensors, Mapping) and all(isinstance(k, str) for k in sc.sensors)):
        raise ConfigError(f"sensors: expected a mapping of measurement name to Sensor, found {sc.sensors!r}")
    if sc.wind is None or (isinstance(sc.wind, list | tuple) and len(sc.wind) == 0):
        raise ConfigError(f"wind: expected a wind speed [m/s], a record or a non-empty list of records, found "
                          f"{sc.wind!r}")


def _check_batch(sc: Scenario) -> None:
    """Zipped batch inputs (no common random numbers) must have one entry per scenario."""
    if sc.common_random_numbers or not isinstance(sc.wind, list | tuple) or sc.seeds is None:
        return
    if len(sc.seeds) not in (1, len(sc.wind)):
        raise ConfigError(f"seeds: expected one seed per wind record ({len(sc.wind)}), found {len(sc.seeds)}")


def _turbine_for(name: str, turbine: Any) -> Any:
    """The turbine a ``"turbine"`` value of field ``name`` takes its settings from (refused without one)."""
    if turbine is None:
        raise ConfigError(f"{name}: expected no {FROM_TURBINE!r} without a turbine (pass the settings or None), "
                          f"found {FROM_TURBINE!r}")
    return turbine


def _resolve_actuators(actuators: Any, turbine: Any) -> Any:
    from windcontrol.sim import ActuatorLimits

    if isinstance(actuators, str) and actuators == FROM_TURBINE:
        return ActuatorLimits.for_turbine(_turbine_for("actuators", turbine))
    if actuators is None or isinstance(actuators, ActuatorLimits):
        return actuators
    raise ConfigError(f"actuators: expected an ActuatorLimits, None (no limits) or {FROM_TURBINE!r} (the turbine's "
                      f"limits), found {actuators!r}")


def _resolve_supervisor(supervisor: Any, turbine: Any) -> Any:
    """The SupervisorSettings of ``Scenario.supervisor`` (None: no supervisor)."""
    if supervisor is None:
        return None
    from windcontrol.control.supervisor import SupervisorSettings

    if isinstance(supervisor, str) and supervisor == FROM_TURBINE:
        return SupervisorSettings.for_turbine(_turbine_for("supervisor", turbine))
    if isinstance(supervisor, SupervisorSettings):
        return supervisor
    raise ConfigError(f"supervisor: expected a SupervisorSettings, None (no supervisor) or {FROM_TURBINE!r} (the "
                      f"turbine's settings), found {supervisor!r}")


@dataclass(frozen=True, eq=False)
class Scenario:
    """One closed-loop run, or a batch of them, on one turbine with one controller structure.

    Attributes
    ----------
    turbine : Turbine or None
        None for a plant that is not a turbine's (``plant`` given; then ``actuators`` and ``supervisor`` are not
        ``"turbine"``), e.g. the crane study's electro-hydraulic plant.
    controller : DiscreteController
        A JAX-traceable controller (or, for :meth:`run` with ``stepping=True``, any stepping controller); its
        ``dt`` is the controller sample time [s] (:attr:`dt_ctrl`). :meth:`from_names` builds it from a name of
        the controller registry.
    wind : float, array, WindSeries, or list of them
        One record [m/s] (a single run), or one per scenario (a list: a batch, :meth:`batch_kwargs`).
    duration : float
        Simulated time [s].
    dt_plant : float
        RK4 step [s].
    plant_model : str
        ``"rigid"``, ``"two_mass"`` or ``"full"`` (default): the plant ``turbine.plant(plant_model)``.
    plant : Plant, optional
        The plant object itself (a cached or a wrapped one); default ``turbine.plant(plant_model)``.
    sensors : mapping of measurement name to Sensor, optional
        Default ideal measurements.
    actuators : ActuatorLimits, None or ``"turbine"``
        ``"turbine"`` (default): :meth:`~windcontrol.sim.ActuatorLimits.for_turbine`; None: no limits. Resolved
        at construction (the attribute then holds the ActuatorLimits).
    decimation : int
        Log every N plant steps [-].
    seeds : tuple of int, optional
        Sensor-noise seed of the run (its one entry), or one per scenario of a batch; None: the simulator's
        default (0).
    x0, u0 : array, optional
        Initial plant state and inputs [SI] (default: the controller's operating point).
    log : tuple of str, optional
        Logged signals (default all).
    controller_params : pytree or list of pytrees, optional
        Controller parameters (a list: one set per variant of a batch).
    common_random_numbers : bool
        Batch: every parameter set on every wind/noise realisation (see ``simulate_batch``).
    metadata : mapping, optional
        Extra JSON-ready metadata stored in the result.
    supervisor : SupervisorSettings, None or ``"turbine"``
        None (default): the controller runs as given. Else the controller runs under the supervisor
        (:func:`~windcontrol.control.supervisor.supervised`; ``"turbine"``:
        :meth:`~windcontrol.control.supervisor.SupervisorSettings.for_turbine`), and :meth:`run` adds the replayed
        ``supervisor_mode`` signal and ``metadata["supervisor"]``
        (:func:`~windcontrol.control.supervisor.annotate_supervisor`). Resolved at construction: the attribute
        then holds the settings and ``controller`` the supervised controller.
    """

    turbine: Any
    controller: Any
    wind: Any
    duration: float
    dt_plant: float = 0.01
    plant_model: str = "full"
    plant: Any = None
    sensors: Mapping[str, Any] | None = None
    actuators: Any = FROM_TURBINE
    decimation: int = 1
    seeds: tuple[int, ...] | None = None
    x0: Any = None
    u0: Any = None
    log: tuple[str, ...] | None = None
    controller_params: Any = None
    common_random_numbers: bool = False
    metadata: Mapping[str, Any] | None = None
    supervisor: Any = None

    def __post_init__(self) -> None:
        _check_parts(self)
        object.__setattr__(self, "seeds", _check_seeds(self.seeds))
        _check_batch(self)
        if self.log is not None:
            if isinstance(self.log, str) or not all(isinstance(n, str) for n in self.log):
                raise ConfigError(f"log: expected a sequence of signal names, found {self.log!r}")
            object.__setattr__(self, "log", tuple(self.log))
        if self.plant is None:
            object.__setattr__(self, "plant", self.turbine.plant(self.plant_model))
        object.__setattr__(self, "actuators", _resolve_actuators(self.actuators, self.turbine))
        supervisor = _resolve_supervisor(self.supervisor, self.turbine)
        object.__setattr__(self, "supervisor", supervisor)
        if supervisor is not None:
            from windcontrol.control.supervisor import SupervisedController, supervised

            c = self.controller  # a replace() of a supervised scenario keeps its supervised controller
            if not isinstance(c, SupervisedController):
                object.__setattr__(self, "controller", supervised(c, supervisor))
            elif c.settings != supervisor:
                raise ConfigError(f"supervisor: expected None or the settings of the controller's own supervisor "
                                  f"(it runs under one already), found other settings: {supervisor!r}")

    @property
    def dt_ctrl(self) -> float:
        """The controller sample time [s] (the controller's ``dt``)."""
        return float(self.controller.dt)

    @property
    def is_batch(self) -> bool:
        """Whether this is a batch (several wind records, seeds or parameter sets, or common random numbers)."""
        return (isinstance(self.wind, list | tuple) or (self.seeds is not None and len(self.seeds) > 1)
                or isinstance(self.controller_params, list) or self.common_random_numbers)

    @classmethod
    def from_names(cls, turbine: Any, controller: Any, wind: Any, *, duration: float, dt_plant: float = 0.01,
                   dt_ctrl: float | None = None, settings: Any = None, variant: str | None = None,
                   plant_model: str = "full", sensors: Mapping[str, Any] | None = None, actuators: Any = FROM_TURBINE,
                   decimation: int = 1, seeds: Sequence[int] | None = None, log: Sequence[str] | None = None,
                   metadata: Mapping[str, Any] | None = None, supervisor: Any = None) -> Scenario:
        """A scenario from names: a shipped turbine (or its file, or a Turbine), a controller of the registry (or
        a controller object) and a :class:`WindSpec` (or the wind itself).

        The wind is built before the controller (a bad wind file fails before any design); a :class:`WindSpec`
        gives one record per seed (``seeds`` default ``(0,)``), see :meth:`WindSpec.wind`. A registry controller
        is built at ``dt_ctrl`` (default ``dt_plant``) [s] with ``settings`` (a mapping of its settings, a settings
        object, or None for its defaults), see :func:`~windcontrol.tuning.registry.build_controller`.

        Raises
        ------
        ConfigError
            Unknown turbine, controller or setting; ``settings`` or a different ``dt_ctrl`` with a controller
            object; a field :class:`Scenario` refuses.
        """
        from windcontrol.tuning.registry import build_controller

        if isinstance(turbine, str):
            from windcontrol.models.turbine import load_turbine

            turbine = load_turbine(turbine, variant=variant)
        if isinstance(wind, WindSpec):
            seeds = _check_seeds((0,) if seeds is None else seeds)
            wind = wind.wind(turbine, duration, dt_plant, seeds)
        if isinstance(controller, str):
            controller = build_controller(controller, turbine, dt_plant if dt_ctrl is None else dt_ctrl, settings)
        elif settings is not None:
            raise ConfigError(f"settings: expected None with a controller object (settings are for a registry "
                              f"name), found {settings!r}")
        elif dt_ctrl is not None and abs(float(getattr(controller, "dt", dt_ctrl)) - dt_ctrl) > 1e-12 * dt_ctrl:
            raise ConfigError(f"dt_ctrl: expected the controller's dt = {controller.dt:g} s, found {dt_ctrl:g} s")
        return cls(turbine, controller, wind, duration, dt_plant, plant_model=plant_model, sensors=sensors,
                   actuators=actuators, decimation=decimation, seeds=seeds, log=log,
                   metadata=metadata, supervisor=supervisor)

    def _common(self) -> dict[str, Any]:
        return dict(duration=self.duration, dt_plant=self.dt_plant, x0=self.x0, u0=self.u0, sensors=self.sensors,
                    actuators=self.actuators, log=self.log, decimation=self.decimation,
                    controller_params=self.controller_params, metadata=self.metadata)

    def simulate_kwargs(self) -> dict[str, Any]:
        """The arguments of ``simulate(**kwargs)`` (and of ``simulate_stepping``) for this single run.

        Raises
        ------
        ConfigError
            A batch (:attr:`is_batch`): use :meth:`batch_kwargs`.
        """
        if self.is_batch:
            raise ConfigError(f"wind, seeds, controller_params: expected a single run for simulate, found a batch "
                              f"({type(self.wind).__name__} wind, seeds {self.seeds}); use batch_kwargs")
        return dict(plant=self.plant, controller=self.controller, wind=self.wind,
                    seed=0 if self.seeds is None else self.seeds[0], **self._common())

    def batch_kwargs(self) -> dict[str, Any]:
        """The arguments of ``simulate_batch(**kwargs)`` (add its ``chunk_size`` and ``progress``)."""
        wind = list(self.wind) if isinstance(self.wind, tuple) else self.wind
        return dict(plant=self.plant, controller=self.controller, wind=wind,
                    seeds=None if self.seeds is None else list(self.seeds),
                    common_random_numbers=self.common_random_numbers, **self._common())

    def run(self, *, stepping: bool = False, chunk_size: int | None = None,
            progress: Callable[[int, int], None] | None = None) -> Any:
        """Run it: ``simulate`` (a single run), ``simulate_stepping`` (``stepping``: the controller is called from
        Python, e.g. a DISCON library) or ``simulate_batch`` (a batch, in chunks of ``chunk_size`` with
        ``progress(done, total)`` after each). Returns the :class:`~windcontrol.sim.SimResult`, annotated with the
        supervisor's modes and transitions when the scenario has a ``supervisor``."""
        from windcontrol.sim import simulate, simulate_batch, simulate_stepping

        if stepping:
            res = simulate_stepping(**self.simulate_kwargs())
        elif self.is_batch:
            res = simulate_batch(**self.batch_kwargs(), chunk_size=chunk_size, progress=progress)
        else:
            res = simulate(**self.simulate_kwargs())
        if self.supervisor is None:
            return res
        from windcontrol.control.supervisor import annotate_supervisor

        return annotate_supervisor(self.controller, res, approximate=True)
