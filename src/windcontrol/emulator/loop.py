"""The real-time emulation loop (SPEC §6): one process, absolute-deadline scheduling, one tick per period.

Each tick: read shaft speed (drive) and RMS voltage/current (meters) → λ = ωR/U → cq (tabulated once from the
turbine's cp model) → Q_aero = ½ρπR³ cq U² → inertia emulation Q_req = Q_aero − (J_turbine − J_rig)·dω/dt →
active compensation (PI on Q_req − measured shaft torque, where the measured torque is the generator torque
from V, I and ω through the PMSG model plus J_rig·dω/dt, i.e. the source's steady-state measure extended to
transients) → stiction kick → limits → write the torque reference. Safety trips latch the reference at zero.

The loop never blocks on its observers: telemetry leaves as messages on the channel the parent created (an
anonymous ``AF_UNIX`` socket pair inherited by this process only, see :mod:`.supervision`; dropped when nobody
reads), commands and the parent's heartbeat arrive on the same non-blocking socket, and the log is a
line-buffered CSV (a kill -9 loses at most the line being written) or chunked Parquet. The end of the channel (the
parent died) or a heartbeat missing for ``heartbeat_timeout`` (the parent hangs) latches a 'supervisor' trip:
torque reference 0; on the parent's death the loop then logs that tick, closes its logs and exits.

Operator commands (:data:`COMMANDS`): wind, e-stop, reset, halt/start (torque reference 0 while the loop keeps
running / resume), log_start/log_stop (a new chunked Parquet log in the session's log folder, written by a thread:
the tick never waits on the disk) and stop (end the loop).
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import math
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from windcontrol.emulator.compensation import (
    CompensationPI,
    FilteredDerivative,
    StictionKick,
    TorqueLimiter,
    generator_torque_measured,
)
from windcontrol.emulator.curve import CqCurve
from windcontrol.emulator.devices.base import Drive, Meter
from windcontrol.emulator.safety import SafetyLimits, SafetyMonitor
from windcontrol.emulator.supervision import (
    HEARTBEAT,
    MAX_MESSAGE,
    channel_pair,
    parent_alive,
    parent_going,
    realtime_priority,
    set_parent_death_signal,
)
from windcontrol.errors import ConfigError, DeviceError, SafetyTrip
from windcontrol.models.generator import PmsgCircuit

__all__ = ["EmulatorConfig", "CqCurve", "Emulator", "LoopStats", "LoopProcessSpec", "run_emulator_process",
           "build_emulator", "record_run", "start_emulator_process", "LOG_SIGNALS", "COMMANDS"]

log = logging.getLogger(__name__)

#: commands the loop accepts on its socket
COMMANDS: tuple[str, ...] = ("wind", "estop", "reset", "halt", "start", "log_start", "log_stop", "stop")

#: columns of the CSV log, in order
LOG_SIGNALS: tuple[str, ...] = ("t", "wind", "omega", "tsr", "cq", "cp", "torque_aero", "torque_req", "torque_cmd",
                                "torque_gen", "voltage", "current", "power", "dwdt", "pi", "kick", "lateness",
                                "tripped", "trip_cause")


@dataclass(frozen=True)
class EmulatorConfig:
    """Settings of the loop (SI units).

    Attributes
    ----------
    period : loop period [s] (0.001–1; 100 Hz default)
    wind : initial wind speed [m/s];  wind_max : largest accepted wind [m/s] (default: the turbine's cut-out)
    pitch : blade pitch [rad]
    inertia_emulation, compensation, accel_in_measured : switches (see the module docstring)
    kp [-], ki [1/s], pi_limit [N m] : compensation PI
    derivative_tau : time constant of the filtered speed derivative [s]
    torque_min, torque_max [N m], slew [N m/s] : command limits
    kick_torque [N m], kick_duration [s], standstill [rad/s] : static-friction kick
    overspeed [rad/s], overtorque [N m], comm_fail_limit [-] : safety
    meter_stale_limit : periods a meter may fail before the PI freezes [-]
    io_timeout : reply deadline of one device exchange [s] (default 0.4 period, ≤ 20 ms);  retries [-]
    telemetry_every : send a telemetry message every n ticks [-]
    heartbeat_timeout : longest silence of the parent's heartbeat before a 'supervisor' trip [s] (counted from
        the first heartbeat; a loop without a channel has none)
    """

    period: float = 0.01
    wind: float = 9.0
    wind_max: float | None = None
    pitch: float = 0.0
    inertia_emulation: bool = True
    compensation: bool = True
    accel_in_measured: bool = True
    kp: float = 0.2
    ki: float = 20.0
    pi_limit: float = 5.0
    derivative_tau: float = 0.04
    torque_min: float = -5.0
    torque_max: float = 15.0
    slew: float = 300.0
    kick_torque: float = 4.0
    kick_duration: float = 0.3
    standstill: float = 0.5
    overspeed: float = 100.0
    overtorque: float = 12.0
    comm_fail_limit: int = 3
    meter_stale_limit: int = 5
    io_timeout: float | None = None
    retries: int = 1
    telemetry_every: int = 1
    heartbeat_timeout: float = 2.0
    realtime: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.realtime, bool):
            raise ConfigError(f"realtime: expected true or false, found {self.realtime!r}")
        if not (isinstance(self.period, float | int) and 0.001 <= self.period <= 1.0):
            raise ConfigError(f"period: expected 0.001–1 s (1 kHz–1 Hz), found {self.period!r}")
        for name in ("wind", "wind_max"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, float | int) or not math.isfinite(v)
                                  or v < 0):
                raise ConfigError(f"{name}: expected a finite wind speed ≥ 0 m/s, found {v!r}")
        if self.wind_max is not None and self.wind > self.wind_max:
            raise ConfigError(f"wind: expected at most wind_max = {self.wind_max:g} m/s, found {self.wind!r}")
        for name in ("derivative_tau", "slew", "kick_duration", "standstill", "heartbeat_timeout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name}: expected a positive finite number, found {v!r}")
        if self.io_timeout is not None and not 0 < self.io_timeout <= 1:
            raise ConfigError(f"io_timeout: expected 0–1 s, found {self.io_timeout!r}")
        for name in ("telemetry_every", "meter_stale_limit"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ConfigError(f"{name}: expected an integer ≥ 1, found {getattr(self, name)!r}")
        # the parts validate their own fields: fail here, at the boundary, not later inside the loop process
        CompensationPI(self.kp, self.ki, self.pi_limit)
        TorqueLimiter(self.torque_min, self.torque_max, self.slew)
        StictionKick(self.kick_torque, self.kick_duration, self.standstill)
        self.limits  # noqa: B018  (SafetyLimits checks overspeed, overtorque, comm_fail_limit)

    @property
    def timeout(self) -> float:
        """Reply deadline of one exchange [s]."""
        return self.io_timeout if self.io_timeout is not None else min(0.4 * self.period, 0.02)

    def limits(self) -> SafetyLimits:
        return SafetyLimits(self.overspeed, self.overtorque, self.comm_fail_limit)


@dataclass
class LoopStats:
    """Timing and error statistics of a run (period errors and lateness in [s])."""

    period: float
    ticks: int = 0
    overruns: int = 0
    starts: list[float] = field(default_factory=list, repr=False)
    lateness: list[float] = field(default_factory=list, repr=False)

    def summary(self) -> dict[str, float]:
        """mean/p50/p99/max of |period − nominal| and of lateness after the deadline [s], plus counts."""
        st = np.diff(np.asarray(self.starts)) if len(self.starts) > 1 else np.zeros(1)
        err = np.abs(st - self.period)
        late = np.asarray(self.lateness) if self.lateness else np.zeros(1)
        return {"ticks": self.ticks, "overruns": self.overruns, "period_mean": float(st.mean()),
                "period_err_mean": float(err.mean()), "period_err_p50": float(np.percentile(err, 50)),
                "period_err_p99": float(np.percentile(err, 99)), "period_err_max": float(err.max()),
                "late_p99": float(np.percentile(late, 99)), "late_max": float(late.max())}


class Emulator:
    """The turbine emulator on a drive and two meters.

    Parameters
    ----------
    turbine : windcontrol.models.turbine.Turbine   the emulated turbine (cp model, R, ρ, J_t; J_rig from its rig)
    drive : Drive;  current_meter, voltage_meter : Meter (RMS phase current [A], line-to-line voltage [V])
    config : EmulatorConfig
    log_path : path of the log, optional: ``*.parquet`` → a folder of Parquet parts flushed once a second by a
        writer thread (a crash loses at most the last second); any other name → a line-buffered CSV (appended)
    channel : the loop's end of the parent's channel (:func:`.supervision.channel_pair`), optional: telemetry
        goes out on it, commands and heartbeats come in, and its end (EOF) is the parent's death
    log_dir : folder of the operator's logs, optional: the 'log_start' command opens a new chunked Parquet log
        ``run-YYYYmmdd-HHMMSS-NNN.parquet`` inside it and 'log_stop' closes it (the loop keeps running)
    """

    def __init__(self, turbine: object, drive: Drive, current_meter: Meter | None, voltage_meter: Meter | None,
                 config: EmulatorConfig, *, log_path: Path | None = None,
                 channel: socket.socket | None = None, log_dir: Path | None = None) -> None:
        self.turbine = turbine
        self.config = config
        self.drive, self.current_meter, self.voltage_meter = drive, current_meter, voltage_meter
        op = turbine.spec.operation
        self.wind_max = config.wind_max if config.wind_max is not None else float(op.wind_cut_out)
        self.cut_in = float(op.wind_cut_in)
        self._check_wind(config.wind)
        self.wind = float(config.wind)
        self.curve = CqCurve(turbine, config.pitch)
        g = turbine.spec.generator
        self.circuit = PmsgCircuit(k_e=g.k_e, R_g=g.R_g, L=g.L, pole_pairs=g.pole_pairs)
        self.J_turbine = float(turbine.params.J_t)
        self.J_rig = float(turbine.spec.rig.J_rig)
        self.deriv = FilteredDerivative(config.derivative_tau)
        self.pi = CompensationPI(config.kp, config.ki, config.pi_limit)
        self.kick = StictionKick(config.kick_torque, config.kick_duration, config.standstill)
        self.limiter = TorqueLimiter(config.torque_min, config.torque_max, config.slew)
        self.safety = SafetyMonitor(config.limits())
        self.stats = LoopStats(config.period)
        self.omega = 0.0
        self.voltage = self.current = 0.0
        self.meter_age = 10**9
        self.meter_errors = 0
        self.stop_requested = False
        self.running = True  # False after 'halt': torque reference 0, the loop keeps reading and reporting
        self._t_last: float | None = None
        self._t0: float | None = None
        self.last: dict[str, float | str] = {}
        self._log_file = None
        self._log = None
        self._plog = None
        if log_path is not None and Path(log_path).suffix == ".parquet":
            from windcontrol.emulator.parquet_log import ParquetLog

            self._plog = ParquetLog(log_path, LOG_SIGNALS, text_columns=("trip_cause",))  # parts, flushed each second
        elif log_path is not None:
            fresh = not Path(log_path).exists() or Path(log_path).stat().st_size == 0
            self._log_file = open(log_path, "a", buffering=1, newline="")  # noqa: SIM115  (closed in close())
            self._log = csv.writer(self._log_file)
            if fresh:
                self._log.writerow(LOG_SIGNALS)
        self._chan = channel
        if channel is not None:
            channel.setblocking(False)
        self.parent_lost = False
        self._heartbeat: float | None = None  # monotonic time of the parent's last heartbeat [s]
        self.speed_age = 10**9  # ticks since the last valid speed reading (the drive answered)
        self.telemetry_dropped = 0
        self._seq = 0
        self.log_dir = Path(log_dir) if log_dir is not None else None
        if self.log_dir is not None:
            import windcontrol.emulator.parquet_log  # noqa: F401  (pandas/pyarrow now, not inside a tick)
        self._run_log = None
        self._run_log_name: str | None = None
        self._run_log_rows = 0
        self._run_logs_closing: list = []
        self._timing: dict[str, float] = {}
        self._timing_every = max(1, int(round(0.5 / config.period)))

    def _check_wind(self, wind: object) -> float:
        if not isinstance(wind, int | float) or isinstance(wind, bool) or not 0.0 <= wind <= self.wind_max:
            raise ConfigError(f"wind: expected a number in 0–{self.wind_max:g} m/s, found {wind!r}")
        return float(wind)

    # -- operator commands ---------------------------------------------------------------------------
    def set_wind(self, wind: float) -> None:
        """New wind speed [m/s] (validated; a bad value leaves the loop unchanged)."""
        self.wind = self._check_wind(wind)

    def estop(self, source: str = "operator") -> None:
        """Latch an e-stop trip (torque reference 0)."""
        try:
            self.safety.estop(self._now(), source)
        except SafetyTrip:
            self.limiter.last = 0.0

    def reset_trip(self) -> None:
        """Clear a latched trip (refused while its cause persists); PI and kick restart."""
        if self._heartbeat_stale(time.monotonic()):
            raise ConfigError(f"reset: expected the supervisor's heartbeat within {self.config.heartbeat_timeout:g}"
                              f" s, found none")
        self.safety.reset(self.omega)
        self.pi.integral = 0.0

    def halt(self) -> None:
        """Operator stop: torque reference 0 from the next tick (through the limiter's state), PI cleared; the
        loop keeps reading, logging and reporting. :meth:`start` resumes."""
        self.running = False
        self.pi.integral = 0.0
        log.info("operator stop: torque reference 0")

    def start(self) -> None:
        """Resume after :meth:`halt` (refused while a trip is latched): PI cleared, stiction kick re-armed."""
        if self.safety.tripped:
            raise ConfigError(f"start: expected no latched trip (reset it first), found trip "
                              f"{self.safety.trip.cause!r}")
        if not self.running:
            cfg = self.config
            self.pi.integral = 0.0
            self.kick = StictionKick(cfg.kick_torque, cfg.kick_duration, cfg.standstill)
            self.running = True
            log.info("operator start")

    def start_logging(self) -> str:
        """Open a new chunked Parquet log in :attr:`log_dir` (no-op if one is open); returns its folder name."""
        if self._run_log is not None:
            return self._run_log_name
        if self.log_dir is None:
            raise ConfigError("log_start: expected the loop to have a log folder (--log-dir), found none")
        from windcontrol.emulator.parquet_log import ParquetLog

        stamp = time.strftime("%Y%m%d-%H%M%S")
        n = 0
        while (self.log_dir / f"run-{stamp}-{n:03d}.parquet").exists():
            n += 1
        name = f"run-{stamp}-{n:03d}.parquet"
        self._run_log = ParquetLog(self.log_dir / name, LOG_SIGNALS, text_columns=("trip_cause",))
        self._run_log_name, self._run_log_rows = name, 0
        log.info("logging to %s", self.log_dir / name)
        return name

    def stop_logging(self) -> None:
        """Close the operator's log (its last part is written by the writer thread; the tick does not wait)."""
        if self._run_log is not None:
            self._run_log.close(wait=False)
            self._run_logs_closing.append(self._run_log)
            self._run_log = None

    def logging_state(self) -> dict[str, object]:
        """{'active': bool, 'name': folder name of the current/last log or None, 'rows': rows appended}."""
        return {"active": self._run_log is not None, "name": self._run_log_name, "rows": self._run_log_rows}

    def handle_command(self, msg: dict) -> dict:
        """Apply one command {'cmd': 'wind'|'estop'|'reset'|'halt'|'start'|'log_start'|'log_stop'|'stop',
        'value': …}; returns the answer ('stop' ends the loop; 'halt' only zeroes the torque)."""
        cmd = msg.get("cmd") if isinstance(msg, dict) else None
        try:
            if cmd == "wind":
                self.set_wind(msg.get("value"))
            elif cmd == "estop":
                self.estop(str(msg.get("source", "dashboard")))
            elif cmd == "reset":
                self.reset_trip()
            elif cmd == "halt":
                self.halt()
            elif cmd == "start":
                self.start()
            elif cmd == "log_start":
                self.start_logging()
            elif cmd == "log_stop":
                self.stop_logging()
            elif cmd == "stop":
                self.stop_requested = True
            else:
                raise ConfigError(f"command: expected cmd in {list(COMMANDS)}, found {cmd!r}")
        except ConfigError as exc:
            return {"type": "error", "cmd": cmd, "message": str(exc)}
        return {"type": "ack", "cmd": cmd, "wind": self.wind, "running": self.running,
                "logging": self.logging_state()}

    def _poll_commands(self) -> None:
        """Up to 8 messages from the parent's channel: heartbeats, JSON commands (answered), or its end."""
        if self._chan is None:
            return
        for _ in range(8):
            try:
                data = self._chan.recv(MAX_MESSAGE)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # the parent's end is gone (reset): the same as EOF
                log.debug("channel: %s", exc)
                data = b""
            if not data:
                self.supervisor_lost("the emulate process (its supervisor) ended: its channel closed")
                return
            if data == HEARTBEAT:
                self._heartbeat = time.monotonic()
                continue
            try:
                msg = json.loads(data)
            except (ValueError, RecursionError):
                msg = None
            answer = self.handle_command(msg) if isinstance(msg, dict) else \
                {"type": "error", "message": f"command: expected a JSON object, found {data[:40]!r}"}
            self._send(answer)
        if self._heartbeat_stale(time.monotonic()) and not self.safety.tripped:
            self.estop_supervisor(f"no heartbeat from the emulate process (its supervisor) for more than "
                                  f"{self.config.heartbeat_timeout:g} s")

    def _heartbeat_stale(self, now: float) -> bool:
        return self._heartbeat is not None and now - self._heartbeat > self.config.heartbeat_timeout

    def estop_supervisor(self, message: str) -> None:
        """Latch a 'supervisor' trip (torque reference 0 from the next write)."""
        try:
            self.safety.supervisor(self._now(), message)
        except SafetyTrip:
            self.limiter.last = 0.0

    def supervisor_lost(self, message: str) -> None:
        """The parent is gone: 'supervisor' trip, and the loop ends after logging one more (zero-torque) tick."""
        if not self.parent_lost:
            log.warning("emulator loop: %s; torque reference 0, stopping", message)
        self.parent_lost = True
        self.estop_supervisor(message)
        self.stop_requested = True

    def _send(self, obj: dict) -> None:
        if self._chan is None or self.parent_lost:
            return
        try:
            self._chan.send(json.dumps(obj).encode())
        except (BlockingIOError, InterruptedError):
            self.telemetry_dropped += 1  # nobody reads: drop, never wait
        except OSError as exc:  # the parent's end is gone
            log.debug("channel: %s", exc)
            self.supervisor_lost("the emulate process (its supervisor) ended: its channel closed")

    def _now(self) -> float:
        return 0.0 if self._t0 is None else time.monotonic() - self._t0

    # -- the tick ------------------------------------------------------------------------------------
    def setup(self) -> None:
        """Set up the drive (torque mode) and the meters; a failure here is a DeviceError (nothing runs yet)."""
        self.drive.setup()
        for m in (self.current_meter, self.voltage_meter):
            if m is not None:
                m.setup()
        self.drive.write_torque(0.0)

    def _read_meters(self) -> bool:
        if self.current_meter is None or self.voltage_meter is None:
            return False
        try:
            cur, volt = self.current_meter.read(), self.voltage_meter.read()
        except DeviceError as exc:
            self.meter_errors += 1
            self.meter_age += 1
            log.debug("meter: %s", exc)
            return False
        self.current, self.voltage, self.meter_age = cur, volt, 0
        return True

    def tick(self, now: float) -> dict[str, float | str]:
        """One loop step at monotonic time ``now`` [s]; returns the logged sample."""
        cfg = self.config
        if self._t0 is None:
            self._t0 = now
        t = now - self._t0
        dt = cfg.period if self._t_last is None else now - self._t_last
        self._t_last = now
        error = ""
        ok = True
        try:
            self.omega = self.drive.read_speed()
            dwdt = self.deriv.update(self.omega, dt)
            self.speed_age = 0
        except DeviceError as exc:
            ok, error, dwdt = False, str(exc), self.deriv.value
            self.speed_age += 1
        self._read_meters()
        meters_fresh = self.meter_age < cfg.meter_stale_limit
        omega, wind = self.omega, self.wind
        tsr = omega * self.curve.radius / max(wind, 0.1)
        cq = self.curve(tsr)
        q_aero = self.curve.k * cq * wind * wind
        q_req = q_aero - (self.J_turbine - self.J_rig) * dwdt if cfg.inertia_emulation else q_aero
        q_gen = generator_torque_measured(self.circuit, self.voltage, self.current, omega) if meters_fresh else 0.0
        measured = q_gen + (self.J_rig * dwdt if cfg.accel_in_measured else 0.0)
        hold = self.safety.tripped or not self.running
        pi = self.pi.update(q_req - measured, dt, frozen=not meters_fresh or hold) \
            if cfg.compensation else 0.0
        kick = self.kick.update(omega, wind, self.cut_in, t)
        q_cmd = self.limiter.update(q_req + pi + kick, dt)
        try:
            self.safety.check(omega, q_gen, t)
        except SafetyTrip:
            pass
        if self.safety.tripped or not self.running:  # latched trip or operator stop: reference 0
            q_cmd = self.limiter.last = 0.0
        try:
            self.drive.write_torque(q_cmd)
        except DeviceError as exc:
            ok, error = False, error or str(exc)
        try:
            self.safety.drive_exchange(ok, t, error)
        except SafetyTrip:
            self.limiter.last = 0.0
        trip = self.safety.trip
        sample = {"t": t, "wind": wind, "omega": omega, "tsr": tsr, "cq": cq, "cp": cq * tsr,
                  "torque_aero": q_aero, "torque_req": q_req, "torque_cmd": q_cmd, "torque_gen": q_gen,
                  "voltage": self.voltage, "current": self.current,
                  "power": math.sqrt(3.0) * self.voltage * self.current if meters_fresh else 0.0,
                  "dwdt": dwdt, "pi": pi, "kick": kick, "lateness": 0.0, "tripped": int(trip is not None),
                  "trip_cause": trip.cause if trip else ""}
        self.last = sample
        return sample

    def _record(self, sample: dict) -> None:
        if self._plog is not None:
            self._plog.append(sample)
        if self._run_log is not None:
            self._run_log.append(sample)
            self._run_log_rows += 1
        if self._log is not None:
            self._log.writerow([f"{sample[k]:.6g}" if isinstance(sample[k], float) else sample[k]
                                for k in LOG_SIGNALS])
        self._seq += 1
        if self._chan is not None and self._seq % self.config.telemetry_every == 0:
            msg = dict(sample, type="sample", seq=self._seq, pid=os.getpid(), ticks=self.stats.ticks,
                       speed_age=min(self.speed_age, 10**6) * self.config.period, sent=time.monotonic(),
                       overruns=self.stats.overruns, trip_message=self.safety.trip.message if self.safety.trip
                       else "", comm_errors=self.comm_errors(), meter_errors=self.meter_errors,
                       running=self.running, logging=self.logging_state(), timing=self._update_timing())
            self._send(msg)

    def _update_timing(self) -> dict[str, float]:
        """Loop rate [Hz] and period jitter [s] over the last ≤ 1000 ticks, recomputed every ~0.5 s."""
        st = self.stats
        if len(st.starts) > 2 and (not self._timing or st.ticks % self._timing_every == 0):
            starts = np.asarray(st.starts[-1000:])
            per = np.diff(starts)
            err = np.abs(per - self.config.period)
            self._timing = {"rate": float(1.0 / per.mean()), "jitter_p99": float(np.percentile(err, 99)),
                            "jitter_max": float(err.max()), "window": float(starts[-1] - starts[0])}
        return self._timing

    def comm_errors(self) -> dict[str, int]:
        """Error counters of the devices."""
        out = {"drive_" + k: v for k, v in self.drive.counters.as_dict().items()}
        for name, m in (("current_", self.current_meter), ("voltage_", self.voltage_meter)):
            if m is not None:
                out.update({name + k: v for k, v in m.counters.as_dict().items()})
        return out

    # -- scheduling ----------------------------------------------------------------------------------
    def run(self, duration: float | None, stop: threading.Event | None = None, on_tick=None) -> LoopStats:
        """Run ticks on absolute deadlines t0 + k·period for ``duration`` [s] (None: until stopped).

        A tick that ends after the next deadline counts as an overrun and the missed deadlines are skipped
        (never burst). ``on_tick(emulator, sample)`` is called after each tick (tests: scripted events).
        """
        period = self.config.period
        st = self.stats
        t0 = time.monotonic() + period
        k = 0
        while not self.stop_requested and (stop is None or not stop.is_set()):
            deadline = t0 + k * period
            if duration is not None and deadline - t0 >= duration:
                break
            rest = deadline - time.monotonic()
            if rest > 4e-4:
                time.sleep(rest - 3e-4)
            while time.monotonic() < deadline:
                pass
            start = time.monotonic()
            st.starts.append(start)
            st.lateness.append(start - deadline)
            sample = self.tick(start)
            sample["lateness"] = start - deadline
            self._record(sample)
            self._poll_commands()
            if on_tick is not None:
                on_tick(self, sample)
            st.ticks += 1
            k += 1
            behind = time.monotonic() - (t0 + k * period)
            if behind > 0:
                skip = int(behind / period) + 1 if behind > period * 0.5 else 0
                st.overruns += 1
                k += skip
        if self.parent_lost:
            self.final_tick()
        return st

    def final_tick(self) -> None:
        """Log the zero-torque tick that follows a 'supervisor' trip (close() zeroes the drive too)."""
        self._record(self.tick(time.monotonic()))

    def close(self) -> None:
        """Torque reference 0 (best effort), close the log and the sockets (devices stay open)."""
        try:
            self.drive.write_torque(0.0)
        except DeviceError as exc:
            log.warning("shutdown: could not zero the torque reference: %s", exc)
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        if self._plog is not None:
            self._plog.close()
            self._plog = None
        self.stop_logging()
        for plog in self._run_logs_closing:
            plog.join()
        self._run_logs_closing = []
        if self._chan is not None:
            self._chan.close()

    def shutdown(self) -> None:
        """:meth:`close`, then close the devices too (the end of a loop's life)."""
        try:
            self.close()
        finally:
            for dev in (self.drive, self.current_meter, self.voltage_meter):
                if dev is not None:
                    dev.close()


@dataclass(frozen=True)
class LoopProcessSpec:
    """What a loop process needs (picklable): turbine name/path, port paths, config, log.

    ``ports`` has keys 'drive', 'current_meter', 'voltage_meter' (as written by ``windcontrol rig``) and
    optionally 'framing' of the drive port ('7E1' default, '8N1' on the virtual rig's pseudo-terminals).
    ``duration`` [s] or None (until a 'stop' command or SIGTERM).
    """

    turbine: str
    ports: dict[str, str]
    config: EmulatorConfig = EmulatorConfig()
    log_path: str | None = None
    duration: float | None = None
    nm_per_percent: float = 0.4
    log_dir: str | None = None
    error_path: str | None = None  # where a start-up failure's one-line message goes (the parent reports it)

    def with_config(self, **changes: object) -> LoopProcessSpec:
        """A copy with some config fields changed (validated)."""
        return replace(self, config=EmulatorConfig(**{**asdict(self.config), **changes}))


def build_emulator(spec: LoopProcessSpec, channel: socket.socket | None = None) -> Emulator:
    """Open the devices named in ``spec`` and build the :class:`Emulator` (not yet set up) on ``channel``."""
    from windcontrol.emulator.devices import GwInstekGDS820C, MentorDrive, TektronixTPS2024, TorqueCalibration
    from windcontrol.models.turbine import load_turbine

    for key in ("drive", "current_meter", "voltage_meter"):
        if key not in spec.ports:
            raise ConfigError(f"ports: expected a '{key}' entry, found keys {sorted(spec.ports)}")
    turbine = load_turbine(spec.turbine)
    cfg = spec.config
    drive = MentorDrive(spec.ports["drive"], calibration=TorqueCalibration(spec.nm_per_percent),
                        timeout=cfg.timeout, retries=cfg.retries, framing=spec.ports.get("framing", "7E1"))
    cur = TektronixTPS2024(spec.ports["current_meter"], timeout=cfg.timeout, retries=cfg.retries)
    volt = GwInstekGDS820C(spec.ports["voltage_meter"], timeout=cfg.timeout, retries=cfg.retries)
    return Emulator(turbine, drive, cur, volt, cfg, log_path=Path(spec.log_path) if spec.log_path else None,
                    channel=channel, log_dir=Path(spec.log_dir) if spec.log_dir else None)


def run_emulator_process(spec: LoopProcessSpec, channel: socket.socket | None = None,
                         parent_pid: int | None = None) -> None:
    """Entry point of the loop process: build, set up, run until stop/SIGTERM/duration, then zero the torque.

    With ``parent_pid`` the kernel sends SIGTERM when the parent dies (``prctl``); that SIGTERM, like the end of
    ``channel``, is a 'supervisor' trip: one more tick at torque reference 0 is logged, the logs close, and the
    process exits. A SIGTERM while the parent lives is the ordinary clean stop.
    """
    stop = threading.Event()
    emu: Emulator | None = None
    termed: list[float] = []

    def _term(signum: int, frame: object) -> None:
        if parent_pid is not None and not parent_alive(parent_pid) and emu is not None:
            emu.supervisor_lost("the emulate process (its supervisor) died (parent-death signal)")
        termed.append(time.monotonic())
        stop.set()

    signal.signal(signal.SIGTERM, _term)
    signal.signal(signal.SIGINT, lambda s, f: stop.set())
    if parent_pid is not None:
        set_parent_death_signal(signal.SIGTERM, expected_parent=parent_pid)
    if spec.config.realtime:
        realtime_priority()
    try:
        emu = build_emulator(spec, channel)
    except (ConfigError, DeviceError) as exc:
        _startup_failed(spec, exc)
    try:
        try:
            emu.setup()
        except DeviceError as exc:  # nothing runs yet: report it to the parent and leave (the finally zeroes)
            _startup_failed(spec, exc)
        emu.run(spec.duration, stop)
        if termed and parent_pid is not None and not emu.parent_lost:
            with contextlib.suppress(DeviceError):  # torque 0 at once, while the parent's fate is judged
                emu.drive.write_torque(0.0)
            if parent_going(parent_pid, termed[0], channel):
                emu.supervisor_lost("the emulate process (its supervisor) died (parent-death signal)")
                emu.final_tick()
        log.info("loop stopped: %s", emu.stats.summary())
    finally:
        emu.shutdown()
    if emu.parent_lost:  # torque 0 written, logs closed: leave now, without the interpreter's slow teardown
        logging.shutdown()
        os._exit(0)


def record_run(spec: LoopProcessSpec, seconds: float, *, on_tick: Callable[[Emulator, dict], None] | None = None,
               after_setup: Callable[[], None] | None = None) -> tuple[list[dict], Emulator]:
    """One loop run in this process with every sample recorded (studies, the tuning assistant, tests).

    Builds the loop from ``spec``, sets the devices up, calls ``after_setup()`` (e.g. to place a virtual rig's
    shaft), runs for ``seconds`` [s] calling ``on_tick(emulator, sample)`` after each tick, then zeroes the torque
    and closes the devices (also on error). Returns the samples and the closed emulator (stats, inertias).
    """
    emu = build_emulator(spec)
    out: list[dict] = []

    def tick(e: Emulator, sample: dict) -> None:
        out.append(dict(sample))
        if on_tick is not None:
            on_tick(e, sample)

    try:
        emu.setup()
        if after_setup is not None:
            after_setup()
        emu.run(seconds, on_tick=tick)
    finally:
        emu.shutdown()
    return out, emu


def _startup_failed(spec: LoopProcessSpec, exc: Exception) -> None:
    """End the loop process with status 3, leaving the message in ``spec.error_path`` (else in the log)."""
    if spec.error_path is not None:
        Path(spec.error_path).write_text(str(exc))
    else:
        log.error("emulator loop: %s", exc)
    sys.exit(3)


def start_emulator_process(spec: LoopProcessSpec) -> tuple[multiprocessing.Process, socket.socket]:
    """Start :func:`run_emulator_process` in a fresh (spawned) process watching this one.

    Returns the process and this side's end of its channel (non-blocking ``SOCK_SEQPACKET``: JSON telemetry and
    answers come in; JSON commands and :data:`.supervision.HEARTBEAT` go out). Only the two processes hold the
    pair; closing this end, or this process dying, trips and ends the loop.
    """
    parent_end, child_end = channel_pair()
    proc = multiprocessing.get_context("spawn").Process(target=run_emulator_process,
                                                        args=(spec, child_end, os.getpid()),
                                                        name="windcontrol-emulator-loop", daemon=False)
    try:
        proc.start()
    finally:
        child_end.close()  # the child has its own copy; ours would keep the channel open after our death
    return proc, parent_end
