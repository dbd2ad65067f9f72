"""Supervisory state machine (Bottasso): idling, start-up, power production, normal shutdown, emergency shutdown,
as a controller component wrapping a production controller.

Transitions (checked every controller sample, in this priority):

* to **emergency shutdown** from start-up, production or normal shutdown: rotor overspeed (Ω > ``omega_overspeed``),
  high rotor acceleration (|Ω̇| > ``accel_max``, Ω̇ from the low-passed speed), vibration (|tower velocity| >
  ``vibration_max``) or a failure (the optional ``fault`` measurement of :func:`supervised` above 0.5, e.g. a
  grid-loss or e-stop flag). Latched: no automatic restart.
* idling → **start-up**: averaged wind V̄ > cut-in + hysteresis and V̄ < cut-out − hysteresis (cause: wind above
  cut-in);
* start-up → **production**: Ω > ``omega_cut_in`` (cause: rotor speed above cut-in) once the start-up has
  brought the rotor up through its cut-in speed; a rotor already above cut-in when the start-up began (a
  feathered rotor free-wheeling fast, e.g. on the restart after a cut-out shutdown) stays in start-up, its pitch
  ramped down from feather at the start-up rate with no torque, until the speed is regulated: Ω ≥
  ``omega_regulated`` (the production controller's set point) or the measured pitch within ``feather_tolerance``
  of fine (the ramp is complete) — so production does not take over at feather, far from its trim pitch;
* start-up / production → **normal shutdown**: V̄ < cut-in (wind below cut-in) or V̄ > cut-out (wind above cut-out);
* normal shutdown → **idling**: Ω < ``omega_idle`` (rotor slowed down) or the measured pitch within
  ``feather_tolerance`` of feather (blades feathered: the shutdown manoeuvre is complete; a feathered rotor may
  keep turning slowly, and in a model whose cp table ends at a moderate pitch it keeps turning fast).

V̄ is a first-order average of the anemometer (``wind`` measurement) over ``wind_window``. Commands: idling —
pitch to feather at the normal rate, no torque; start-up — pitch to fine at the start-up rate, no torque;
production — the wrapped controller's commands (its state re-initialised on entering production, so that it
starts from the measured pitch and speed: a bumpless transfer); normal shutdown — pitch to feather at the normal
rate, torque of the wrapped controller ramped down to zero at ``shutdown_torque_rate`` (the generator brakes while
the pitch moves, then lets go); emergency — pitch to feather at the emergency rate, torque of the wrapped
controller ramped down as in a normal shutdown ("hold") or zero at once ("zero", ``emergency_torque``).

The machine decides from the measurements alone, so :func:`supervisor_trace` replays it on a logged measurement
history (``<name>_meas`` signals of a :class:`~windcontrol.sim.SimResult`) and lists every transition with its
cause — the transition log of a closed-loop run, bit for bit when the run was logged at the controller rate
(:func:`annotate_supervisor` adds the replayed ``supervisor_mode`` signal and the transitions to a result).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from windcontrol.errors import ConfigError

__all__ = ["MODES", "CAUSES", "SupervisorSettings", "SupervisorState", "SupervisedController", "Transition",
           "supervised", "supervisor_trace", "transitions_from_result", "annotate_supervisor"]

Array = jax.Array
MODES = ("idling", "start-up", "power production", "normal shutdown", "emergency shutdown")
IDLE, START, PROD, STOP, EMERG = range(5)
CAUSES = ("", "wind above cut-in", "rotor speed above cut-in", "wind below cut-in", "wind above cut-out",
          "overspeed", "high rotor acceleration", "vibration", "rotor slowed down", "failure", "blades feathered")


@dataclass(frozen=True)
class SupervisorSettings:
    """Thresholds and rates of the supervisor (SI).

    Parameters
    ----------
    wind_cut_in, wind_cut_out : [m/s];  hysteresis : on both wind limits [m/s];  wind_window : averaging [s]
    omega_cut_in : rotor speed that ends start-up [rad/s];  omega_idle : speed that ends a normal shutdown [rad/s]
    omega_overspeed : emergency threshold [rad/s];  accel_max : emergency |Ω̇| [rad/s²]
    vibration_max : emergency |tower-top velocity| [m/s];  accel_tau : filter of the speed derivative [s]
    pitch_fine, pitch_feather : [rad];  rate_startup, rate_normal, rate_emergency : pitch rates [rad/s]
    emergency_torque : "hold" (wrapped controller's torque, ramped down at ``shutdown_torque_rate``) or "zero"
    initial_mode : index into MODES
    shutdown_torque_rate : ramp of the generator torque to zero in a normal shutdown [N m/s] (inf: at once)
    feather_tolerance : measured pitch this close to feather ends a normal shutdown (this close to fine ends a
        start-up that began above cut-in speed) [rad]
    omega_regulated : rotor speed that ends a start-up begun above ``omega_cut_in`` [rad/s] (inf: only the pitch
        reaching fine ends it)
    """

    wind_cut_in: float
    wind_cut_out: float
    omega_cut_in: float
    omega_idle: float
    omega_overspeed: float
    hysteresis: float = 1.0
    wind_window: float = 30.0
    accel_max: float = 0.5
    vibration_max: float = 2.0
    accel_tau: float = 0.5
    pitch_fine: float = 0.0
    pitch_feather: float = math.radians(90.0)
    rate_startup: float = math.radians(2.0)
    rate_normal: float = math.radians(4.0)
    rate_emergency: float = math.radians(8.0)
    emergency_torque: str = "hold"
    initial_mode: int = PROD
    shutdown_torque_rate: float = math.inf
    feather_tolerance: float = math.radians(1.0)
    omega_regulated: float = math.inf

    def __post_init__(self) -> None:
        for name in ("wind_cut_in", "wind_cut_out", "omega_cut_in", "omega_overspeed", "wind_window", "accel_max",
                     "vibration_max", "accel_tau", "rate_startup", "rate_normal", "rate_emergency",
                     "feather_tolerance"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"supervisor.{name}: expected a positive finite number, found {v!r}")
        if not self.wind_cut_in + 2 * self.hysteresis < self.wind_cut_out:
            raise ConfigError(f"supervisor.hysteresis: expected cut-in + 2·hysteresis < cut-out, found "
                              f"{self.wind_cut_in:g} + 2·{self.hysteresis:g} ≥ {self.wind_cut_out:g} m/s")
        if not 0 <= self.omega_idle < self.omega_cut_in < self.omega_overspeed:
            raise ConfigError(f"supervisor.omega_*: expected 0 ≤ omega_idle < omega_cut_in < omega_overspeed, found "
                              f"{self.omega_idle:g}, {self.omega_cut_in:g}, {self.omega_overspeed:g} rad/s")
        if not (isinstance(self.omega_regulated, int | float) and self.omega_regulated > self.omega_cut_in):
            raise ConfigError(f"supervisor.omega_regulated: expected a speed above omega_cut_in = "
                              f"{self.omega_cut_in:g} rad/s (inf: none), found {self.omega_regulated!r}")
        if not (isinstance(self.shutdown_torque_rate, int | float) and self.shutdown_torque_rate > 0):
            raise ConfigError(f"supervisor.shutdown_torque_rate: expected a positive rate [N m/s] (inf: at once), "
                              f"found {self.shutdown_torque_rate!r}")
        if self.emergency_torque not in ("hold", "zero"):
            raise ConfigError("supervisor.emergency_torque: expected 'hold' or 'zero', found "
                              f"{self.emergency_torque!r}")
        if self.initial_mode not in range(5):
            raise ConfigError(f"supervisor.initial_mode: expected 0…4 ({MODES}), found {self.initial_mode!r}")

    @classmethod
    def for_turbine(cls, turbine: Any, overspeed_factor: float = 1.2, initial_mode: int = PROD,
                    shutdown_time: float = 5.0) -> SupervisorSettings:
        """Defaults from a turbine: cut-in/cut-out winds, start-up ends at the minimum rotor speed, idling below
        half of it, overspeed at ``overspeed_factor`` × rated speed, a normal shutdown ramps rated torque to zero
        in ``shutdown_time`` [s], a start-up begun above cut-in speed ends at rated speed."""
        op, tp = turbine.operation, turbine.params
        w_min = op.min_rotor_speed if op.min_rotor_speed > 0 else 0.5 * op.rated_rotor_speed
        return cls(op.wind_cut_in, op.wind_cut_out, w_min, 0.5 * w_min, overspeed_factor * op.rated_rotor_speed,
                   pitch_fine=tp.pitch_fine, pitch_feather=tp.pitch_max, rate_emergency=tp.pitch_rate_max,
                   initial_mode=initial_mode, shutdown_torque_rate=turbine.rated_torque / shutdown_time,
                   omega_regulated=op.rated_rotor_speed)


class SupervisorState(NamedTuple):
    """Mode (index into MODES), cause of the last transition (index into CAUSES), averaged wind [m/s], filtered
    speed [rad/s] and its rate [rad/s²], supervisor's pitch and torque commands, started flag, whether the speed was
    at or below cut-in in the current start-up (1/0), inner state."""

    mode: Array
    cause: Array
    wind_avg: Array
    omega_f: Array
    accel: Array
    pitch_cmd: Array
    torque_cmd: Array
    started: Array
    startup_low: Array
    inner: Any


def _decide(s: SupervisorSettings, dt: float, st: SupervisorState, omega: Array, wind: Array, vib: Array,
            fault: Array | float = 0.0, pitch: Array | float = 0.0):
    """New (mode, cause, wind_avg, omega_f, accel, startup_low) from the measurements (pure; shared by the
    controller and the trace)."""
    first = st.started == 0
    a_w = math.exp(-dt / s.wind_window)
    a_o = math.exp(-dt / s.accel_tau)
    v_avg = jnp.where(first, wind, a_w * st.wind_avg + (1 - a_w) * wind)
    w_f = jnp.where(first, omega, a_o * st.omega_f + (1 - a_o) * omega)
    acc = jnp.where(first, 0.0, (w_f - st.omega_f) / dt)
    mode = st.mode
    running = (mode == START) | (mode == PROD) | (mode == STOP)
    over = omega > s.omega_overspeed
    hi_acc = jnp.abs(acc) > s.accel_max
    vibr = jnp.abs(vib) > s.vibration_max
    failed = fault > 0.5
    emerg = running & (over | hi_acc | vibr | failed)
    e_cause = jnp.where(failed, 9, jnp.where(over, 5, jnp.where(hi_acc, 6, 7)))
    low, high = v_avg < s.wind_cut_in, v_avg > s.wind_cut_out
    go = (mode == IDLE) & (v_avg > s.wind_cut_in + s.hysteresis) & (v_avg < s.wind_cut_out - s.hysteresis)
    low_now = omega <= s.omega_cut_in
    regulated = (omega >= s.omega_regulated) | (pitch <= s.pitch_fine + s.feather_tolerance)
    prod = (mode == START) & (omega > s.omega_cut_in) & ((st.startup_low != 0) | regulated)
    stop = ((mode == START) | (mode == PROD)) & (low | high)
    slow = omega < s.omega_idle
    idle = (mode == STOP) & (slow | (pitch >= s.pitch_feather - s.feather_tolerance))
    new_mode = jnp.where(emerg, EMERG, jnp.where(stop, STOP, jnp.where(prod, PROD, jnp.where(
        go, START, jnp.where(idle, IDLE, mode)))))
    new_cause = jnp.where(emerg, e_cause, jnp.where(stop, jnp.where(low, 3, 4), jnp.where(prod, 2, jnp.where(
        go, 1, jnp.where(idle, jnp.where(slow, 8, 10), 0)))))
    changed = new_mode != mode
    cause = jnp.where(changed, new_cause, st.cause)
    low = jnp.where(new_mode == START, jnp.where(mode == START, (st.startup_low != 0) | low_now, low_now), False)
    return new_mode, cause, v_avg, w_f, acc, low.astype(jnp.float64)


@dataclass(frozen=True, eq=False)
class SupervisedController:
    """A production controller under the supervisor (DiscreteController protocol). Build with :func:`supervised`.

    Measurements: the inner controller's, then ``omega_g``, ``wind`` (anemometer), ``tower_v`` (vibration) and
    ``pitch``, and the ``fault`` flag when one is named; commands: the inner controller's (``torque_gen_cmd``,
    ``pitch_cmd``).
    """

    inner: Any
    settings: SupervisorSettings
    measurement_names: tuple[str, ...]
    command_names: tuple[str, ...] = ("torque_gen_cmd", "pitch_cmd")
    _idx: tuple[int, ...] = field(default=(), repr=False)
    fault: str | None = None

    @property
    def dt(self) -> float:
        return float(self.inner.dt)

    @property
    def params(self) -> Any:
        return self.inner.params

    @property
    def description(self) -> str:
        return f"supervisor over {getattr(self.inner, 'description', type(self.inner).__name__)}"

    def init(self, params: Any) -> SupervisorState:
        z = jnp.zeros((), dtype=jnp.float64)
        s = self.settings
        return SupervisorState(jnp.asarray(s.initial_mode), jnp.asarray(0), z, z, z, z + s.pitch_fine, z, z, z,
                               self.inner.init(params))

    def step(self, params: Any, state: SupervisorState, measurement: Array, t: Array):
        s, dt = self.settings, self.dt
        n_in = len(self.inner.measurement_names)
        omega, wind, vib = measurement[n_in], measurement[n_in + 1], measurement[n_in + 2]
        pitch_m = measurement[n_in + 3]
        fault = measurement[n_in + 4] if self.fault is not None else 0.0
        mode, cause, v_avg, w_f, acc, low = _decide(s, dt, state, omega, wind, vib, fault, pitch_m)
        # bumpless transfer: entering production the inner controller starts afresh from the measurements (its
        # state went stale while the supervisor commanded; e.g. a restart at 24 m/s with the blades feathered)
        entering = (mode == PROD) & (state.mode != PROD) & (state.started != 0)
        inner_in = jax.tree_util.tree_map(lambda a, b: jnp.where(entering, a, b), self.inner.init(params),
                                          state.inner)
        inner_state, cmd = self.inner.step(params, inner_in, measurement[:n_in], t)
        i_q, i_b = self._idx
        q_in, b_in = cmd[i_q], cmd[i_b]
        first = state.started == 0
        b_prev = jnp.where(first, b_in, state.pitch_cmd)
        target = jnp.where(mode == START, s.pitch_fine, s.pitch_feather)
        rate = jnp.where(mode == START, s.rate_startup, jnp.where(mode == EMERG, s.rate_emergency, s.rate_normal))
        b_sup = b_prev + jnp.clip(target - b_prev, -rate * dt, rate * dt)
        pitch = jnp.where(mode == PROD, b_in, b_sup)
        q_prev = jnp.where(first, q_in, state.torque_cmd)
        q_stop = jnp.minimum(jnp.maximum(q_prev - s.shutdown_torque_rate * dt, 0.0), q_in)
        q_emerg = q_stop if s.emergency_torque == "hold" else 0.0 * q_in
        torque = jnp.where(mode == PROD, q_in, jnp.where(mode == STOP, q_stop, jnp.where(mode == EMERG, q_emerg, 0.0)))
        out = cmd.at[i_q].set(torque).at[i_b].set(pitch)
        new = SupervisorState(mode, cause, v_avg, w_f, acc, pitch, torque, jnp.ones((), dtype=jnp.float64), low,
                              inner_state)
        return new, out

    def initial_plant_state(self, plant: Any, wind: float) -> tuple[np.ndarray, np.ndarray]:
        """The inner controller's steady initial state; idling starts feathered and at rest instead."""
        x0, u0 = self.inner.initial_plant_state(plant, wind)
        if self.settings.initial_mode == IDLE:
            x0, u0 = np.array(x0, float), np.array(u0, float)
            for n in ("omega_r", "omega_g", "theta_s", "torque_gen"):
                if n in plant.state_names:
                    x0[plant.state_names.index(n)] = 0.0
            if "pitch" in plant.state_names:
                x0[plant.state_names.index("pitch")] = self.settings.pitch_feather
            for n, v in (("torque_gen_cmd", 0.0), ("pitch_cmd", self.settings.pitch_feather)):
                if n in plant.input_names:
                    u0[plant.input_names.index(n)] = v
        return x0, u0


def supervised(inner: Any, settings: SupervisorSettings, fault: str | None = None) -> SupervisedController:
    """Wrap a production controller (commands ``torque_gen_cmd`` and ``pitch_cmd``) with the supervisor.

    ``fault`` names an extra measurement (a plant output, e.g. a grid-loss flag) whose value above 0.5 trips the
    emergency shutdown with the cause "failure"; None: no failure input.

    Raises
    ------
    ConfigError   the inner controller does not command both torque and pitch
    """
    cmds = tuple(inner.command_names)
    for c in ("torque_gen_cmd", "pitch_cmd"):
        if c not in cmds:
            raise ConfigError(f"inner.command_names: expected 'torque_gen_cmd' and 'pitch_cmd', found {list(cmds)}")
    meas = tuple(inner.measurement_names) + ("omega_g", "wind", "tower_v", "pitch") + ((fault,) if fault else ())
    return SupervisedController(inner, settings, meas, cmds, (cmds.index("torque_gen_cmd"), cmds.index("pitch_cmd")),
                                fault)


@dataclass(frozen=True)
class Transition:
    """One supervisor transition: time [s], modes (names) and cause."""

    time: float
    from_mode: str
    to_mode: str
    cause: str


def supervisor_trace(settings: SupervisorSettings, dt: float, omega: Any, wind: Any,
                     vibration: Any = None, fault: Any = None,
                     pitch: Any = None) -> tuple[np.ndarray, list[Transition]]:
    """Replay the state machine on measurement histories at the controller rate.

    Parameters
    ----------
    settings : SupervisorSettings;  dt : controller sample time [s]
    omega : (n,) measured rotor/generator speed [rad/s];  wind : (n,) anemometer wind [m/s]
    vibration : (n,) tower-top velocity [m/s] (default zeros);  fault : (n,) failure flag [-] (default zeros)
    pitch : (n,) measured blade pitch [rad] (default zeros: a normal shutdown then ends on speed alone)

    Returns
    -------
    (modes (n,) as indices into MODES, transitions in time order)
    """
    om = np.asarray(omega, float).reshape(-1)
    wv = np.asarray(wind, float).reshape(-1)
    vb = np.zeros_like(om) if vibration is None else np.asarray(vibration, float).reshape(-1)
    fl = np.zeros_like(om) if fault is None else np.asarray(fault, float).reshape(-1)
    pt = np.zeros_like(om) if pitch is None else np.asarray(pitch, float).reshape(-1)
    if not (om.shape == wv.shape == vb.shape == fl.shape == pt.shape) or om.size == 0:
        raise ConfigError(f"omega, wind, vibration, fault, pitch: expected 1-D histories of one length, found "
                          f"{om.shape}, {wv.shape}, {vb.shape}, {fl.shape}, {pt.shape}")
    z = jnp.zeros((), dtype=jnp.float64)
    st0 = SupervisorState(jnp.asarray(settings.initial_mode), jnp.asarray(0), z, z, z, z, z, z, z, None)

    def body(st, y):
        mode, cause, v_avg, w_f, acc, low = _decide(settings, dt, st, y[0], y[1], y[2], y[3], y[4])
        return st._replace(mode=mode, cause=cause, wind_avg=v_avg, omega_f=w_f, accel=acc, started=z + 1,
                           startup_low=low), (mode, cause)

    _, (modes, causes) = jax.lax.scan(body, st0, jnp.stack([jnp.asarray(om), jnp.asarray(wv), jnp.asarray(vb),
                                                               jnp.asarray(fl), jnp.asarray(pt)], 1))
    modes, causes = np.asarray(modes), np.asarray(causes)
    out = []
    prev = settings.initial_mode
    for k in np.flatnonzero(np.diff(np.concatenate([[prev], modes])) != 0):
        out.append(Transition(float(k * dt), MODES[prev], MODES[int(modes[k])], CAUSES[int(causes[k])]))
        prev = int(modes[k])
    return modes, out


def _replay_grid(ctrl: SupervisedController, result: Any, approximate: bool) -> tuple[slice, float, bool]:
    """Rows of the log to replay and their spacing [s]: every controller sample when logged at or faster than the
    controller rate (exact), else every log sample at the log interval (``approximate`` only)."""
    t = np.asarray(result.time)
    if t.size < 2:
        return slice(None), ctrl.dt, True
    dt_log = float(t[1] - t[0])
    r = ctrl.dt / dt_log
    if abs(r - round(r)) < 1e-9 and round(r) >= 1:
        return slice(None, None, round(r)), ctrl.dt, True
    if not approximate:
        raise ConfigError(f"result: expected signals logged every controller sample ({ctrl.dt:g} s) or faster by an "
                          f"integer factor, found {dt_log:g} s (pass approximate=True to replay at the log interval)")
    return slice(None), dt_log, False


def _meas_names(ctrl: SupervisedController) -> dict[str, str]:
    """Argument of :func:`supervisor_trace` → logged signal."""
    names = {"omega": "omega_g_meas", "wind": "wind_meas", "vibration": "tower_v_meas", "pitch": "pitch_meas"}
    return names | ({"fault": f"{ctrl.fault}_meas"} if ctrl.fault else {})


def transitions_from_result(ctrl: SupervisedController, result: Any,
                            approximate: bool = False) -> tuple[np.ndarray, list[Transition]]:
    """The transitions of a closed-loop run of ``ctrl``, from its logged ``omega_g_meas``, ``wind_meas``,
    ``tower_v_meas`` and ``pitch_meas`` signals (and ``<fault>_meas``). Exact when logged at the controller rate or
    an integer multiple of it (the replay takes every controller sample); ``approximate=True`` replays a slower log at
    its own interval (the averages and the speed-derivative filter then run at that interval: transitions may move by
    about one log interval).

    Returns
    -------
    (modes at the replayed samples, transitions)

    Raises
    ------
    ConfigError   the measurement signals were not logged, or not at the controller rate (and not approximate)
    """
    for n in _meas_names(ctrl).values():
        if n not in result.signals:
            raise ConfigError(f"result: expected the logged measurement {n!r} (log it), found {list(result.signals)}")
    rows, dt, _ = _replay_grid(ctrl, result, approximate)
    hist = {k: np.asarray(result[n])[rows] for k, n in _meas_names(ctrl).items()}
    return supervisor_trace(ctrl.settings, dt, **hist)


def annotate_supervisor(ctrl: SupervisedController, result: Any, approximate: bool = True) -> Any:
    """A copy of a closed-loop result of ``ctrl`` with the replayed ``supervisor_mode`` signal (index into
    :data:`MODES`, on the log's time grid) and ``metadata["supervisor"]``: the transitions (time [s], from, to,
    cause), per scenario for a batch, the final mode and whether the replay is exact (see
    :func:`transitions_from_result`)."""
    rows, dt, exact = _replay_grid(ctrl, result, approximate)
    n = np.asarray(result.time).size
    step = rows.step or 1

    def one(res: Any) -> tuple[np.ndarray, list[dict[str, Any]]]:
        modes, tr = transitions_from_result(ctrl, res, approximate)
        full = np.repeat(modes, step)[:n]
        return full, [{"time": x.time, "from": x.from_mode, "to": x.to_mode, "cause": x.cause} for x in tr]

    if result.batch_size is None:
        mode, trans = one(result)
        meta = {"transitions": trans, "final_mode": MODES[int(mode[-1])], "exact": exact}
    else:
        per = [one(result.scenario(i)) for i in range(result.batch_size)]
        mode = np.stack([m for m, _ in per])
        meta = {"transitions": [t for _, t in per], "final_mode": [MODES[int(m[-1])] for m, _ in per],
                "exact": exact}
    signals = {**result.signals, "supervisor_mode": mode.astype(float)}
    units = {**result.units, "supervisor_mode": "-"}
    return type(result)(result.time, signals, units, {**result.metadata, "supervisor": meta})
