"""Active yaw control (Bottasso): averaged yaw error, region-dependent realignment thresholds, low yaw rate, brake.

The nacelle is a small plant of its own (:func:`yaw_plant`: state yaw angle ψ, input yaw-rate command, disturbances
wind direction and wind speed), so the yaw controller runs in :func:`windcontrol.sim.simulate` like any controller.

Logic of :class:`YawController` every sample: the yaw error e = wrap(direction − ψ) is averaged by a first-order
filter over ``window`` (tens of seconds, to reduce the duty cycle), and so is the anemometer wind. Below cut-in
(averaged wind V̄ < ``wind_cut_in``) the source's rule is "no action": no realignment starts, and one in progress
stops with the brake engaged (cause "wind below cut-in"). Above cut-in the region is 3 when V̄ exceeds
``wind_rated``. With the brake engaged the nacelle realigns when |ē| exceeds ``threshold_region2`` (≈ 15°) or
``threshold_region3`` (≈ 8°): the brake is released and the nacelle turns at the low rate ``yaw_rate`` towards the
*instantaneous-average* error until |ē| < ``brake_threshold`` (a fraction of a degree), when the brake engages
again. :func:`yaw_trace` replays the logic on logged measurements and lists every event with its cause.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError
from windcontrol.models.plant import Plant, PlantModel, Signals

__all__ = ["YawSettings", "YawState", "YawController", "yaw_plant", "YawEvent", "yaw_trace", "wrap_angle"]

Array = jax.Array


def wrap_angle(a: Array) -> Array:
    """Wrap an angle to [−π, π) [rad]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


_YAW_STATES = Signals.of(("yaw", "rad"))
_YAW_OUTPUTS = Signals.of(("yaw", "rad"), ("yaw_error", "rad"), ("wind", "m/s"))


def _yaw_f(x, u, d, p):
    return _YAW_STATES.stack({"yaw": u[0]})


def _yaw_h(x, u, d, p):
    return _YAW_OUTPUTS.stack({"yaw": x[0], "yaw_error": wrap_angle(d[0] - x[0]), "wind": d[1]})


_YAW = PlantModel(_yaw_f, _yaw_h, states=_YAW_STATES, inputs=Signals.of(("yaw_rate_cmd", "rad/s")),
                  disturbances=Signals.of(("wind_direction", "rad"), ("wind", "m/s")), outputs=_YAW_OUTPUTS)


def yaw_plant() -> Plant:
    """Nacelle yaw kinematics: state [yaw] [rad]; input [yaw_rate_cmd] [rad/s]; disturbances [wind_direction]
    [rad], [wind] [m/s]; outputs [yaw] [rad], [yaw_error] [rad], [wind] [m/s]."""
    return _YAW.build("nacelle/yaw", jnp.zeros(()))


@dataclass(frozen=True)
class YawSettings:
    """Yaw logic settings (SI).

    Parameters
    ----------
    wind_rated : wind above which region 3 applies [m/s];  window : averaging time of error and wind [s]
    wind_cut_in : averaged wind below which the yaw takes no action [m/s] (the turbine's cut-in)
    threshold_region2, threshold_region3 : realignment thresholds [rad];  brake_threshold : [rad]
    yaw_rate : realignment rate [rad/s]
    """

    wind_rated: float
    wind_cut_in: float
    window: float = 30.0
    threshold_region2: float = math.radians(15.0)
    threshold_region3: float = math.radians(8.0)
    brake_threshold: float = math.radians(0.5)
    yaw_rate: float = math.radians(0.3)

    @classmethod
    def for_turbine(cls, turbine: Any, window: float = 30.0) -> YawSettings:
        """Defaults from a turbine: its rated and cut-in winds, the source's typical thresholds (15°, 8°, 0.5°)."""
        op = turbine.operation
        return cls(wind_rated=float(op.wind_rated), wind_cut_in=float(op.wind_cut_in), window=window)

    def __post_init__(self) -> None:
        for name in ("wind_rated", "wind_cut_in", "window", "threshold_region2", "threshold_region3",
                     "brake_threshold", "yaw_rate"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"yaw.{name}: expected a positive finite number, found {v!r}")
        if not self.wind_cut_in < self.wind_rated:
            raise ConfigError(f"yaw.wind_cut_in: expected below wind_rated = {self.wind_rated:g} m/s, found "
                              f"{self.wind_cut_in:g} m/s")
        if not self.brake_threshold < min(self.threshold_region2, self.threshold_region3):
            raise ConfigError(f"yaw.brake_threshold: expected below both realignment thresholds, found "
                              f"{math.degrees(self.brake_threshold):g}°")


class YawState(NamedTuple):
    """Averaged error [rad], averaged wind [m/s], moving flag, cause code of the last start or stop (0 none,
    1 region 2, 2 region 3, 3 stopped below cut-in), started flag."""

    err_avg: Array
    wind_avg: Array
    moving: Array
    cause: Array
    started: Array


def _yaw_logic(s: YawSettings, dt: float, st: YawState, err: Array, wind: Array) -> tuple[YawState, Array]:
    a = math.exp(-dt / s.window)
    first = st.started == 0
    e_avg = jnp.where(first, err, st.err_avg + (1 - a) * wrap_angle(err - st.err_avg))
    v_avg = jnp.where(first, wind, a * st.wind_avg + (1 - a) * wind)
    region3 = v_avg > s.wind_rated
    calm = v_avg < s.wind_cut_in  # below cut-in: no action
    thr = jnp.where(region3, s.threshold_region3, s.threshold_region2)
    start = (st.moving == 0) & (jnp.abs(e_avg) > thr) & ~calm
    halt = (st.moving == 1) & calm
    stop = (st.moving == 1) & (jnp.abs(e_avg) < s.brake_threshold) | halt
    moving = jnp.where(start, 1, jnp.where(stop, 0, st.moving))
    cause = jnp.where(start, jnp.where(region3, 2, 1), jnp.where(halt, 3, st.cause))
    # turning shifts the error: the average follows the nacelle (the error it will see) to stop in time
    rate = jnp.where(moving == 1, s.yaw_rate * jnp.sign(e_avg), 0.0)
    e_avg = e_avg - rate * dt
    return YawState(e_avg, v_avg, moving, cause, jnp.ones((), dtype=jnp.float64)), rate


@dataclass(frozen=True, eq=False)
class YawController:
    """Yaw logic as a DiscreteController for :func:`yaw_plant` (measurements ``yaw_error`` [rad], ``wind`` [m/s];
    command ``yaw_rate_cmd`` [rad/s])."""

    dt: float
    settings: YawSettings
    measurement_names: tuple[str, ...] = ("yaw_error", "wind")
    command_names: tuple[str, ...] = ("yaw_rate_cmd",)

    @property
    def params(self) -> Array:
        return jnp.zeros(())

    def init(self, params: Any) -> YawState:
        z = jnp.zeros((), dtype=jnp.float64)
        return YawState(z, z, jnp.asarray(0), jnp.asarray(0), z)

    def step(self, params: Any, state: YawState, measurement: Array, t: Array) -> tuple[YawState, Array]:
        new, rate = _yaw_logic(self.settings, self.dt, state, measurement[0], measurement[1])
        return new, jnp.stack([rate])


@dataclass(frozen=True)
class YawEvent:
    """A yaw event: time [s], ``"release brake, realign"`` or ``"engage brake"``, cause, averaged error [rad]."""

    time: float
    event: str
    cause: str
    error_avg: float


def yaw_trace(controller: YawController, yaw_error: Any, wind: Any) -> tuple[np.ndarray, list[YawEvent]]:
    """Replay the yaw logic on measurement histories at the controller rate (e.g. ``yaw_error_meas`` and
    ``wind_meas`` of a closed-loop run logged every controller sample).

    Returns
    -------
    (moving flags (n,), events in time order)
    """
    e = np.asarray(yaw_error, float).reshape(-1)
    v = np.asarray(wind, float).reshape(-1)
    if e.shape != v.shape or e.size == 0:
        raise ConfigError(f"yaw_error, wind: expected 1-D histories of one length, found {e.shape}, {v.shape}")
    s, dt = controller.settings, controller.dt

    def body(st, y):
        new, _ = _yaw_logic(s, dt, st, y[0], y[1])
        return new, (new.moving, new.cause, new.err_avg)

    _, (mv, cause, eav) = jax.lax.scan(body, controller.init(None), jnp.stack([jnp.asarray(e), jnp.asarray(v)], 1))
    mv, cause, eav = np.asarray(mv), np.asarray(cause), np.asarray(eav)
    events = []
    prev = 0
    names = {1: f"averaged error above the region-2 threshold {math.degrees(s.threshold_region2):g}°",
             2: f"averaged error above the region-3 threshold {math.degrees(s.threshold_region3):g}°"}
    for k in np.flatnonzero(np.diff(np.concatenate([[prev], mv])) != 0):
        if mv[k] == 1:
            events.append(YawEvent(float(k * dt), "release brake, realign", names[int(cause[k])], float(eav[k])))
        elif int(cause[k]) == 3:
            events.append(YawEvent(float(k * dt), "engage brake",
                                   f"averaged wind below cut-in {s.wind_cut_in:g} m/s (no action)", float(eav[k])))
        else:
            events.append(YawEvent(float(k * dt), "engage brake",
                                   f"averaged error below {math.degrees(s.brake_threshold):g}°", float(eav[k])))
    return mv, events
