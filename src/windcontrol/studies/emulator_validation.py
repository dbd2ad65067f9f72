"""Emulator validation study (issue 10 item 7; SPEC §6, the source's Figs. 29–35): the real-time loop against the
virtual rig, reached only through its serial ports, compared with the turbine model.

Stages (each reports through ``progress``):

1. **steady state** — at ``wind`` (9 m/s) for each load of the rig's bank: the loop is started at the model's
   equilibrium (compensation on, inertia emulation off), and the last ``average`` seconds of its measurements
   (speed from the drive, RMS voltage and current from the meters) give power, voltage, current, electrical
   frequency, TSR, rpm and generator torque, each beside :func:`windcontrol.emulator.reference.steady_state`.
2. **load steps** — a step of the load resistance (increase and decrease of the electrical load) with
   compensation on and off (inertia emulation on): the measured speed beside the model's transient
   J_t dω/dt = Q_aero(ω) − Q_gen(ω, R) integrated from the old equilibrium.
3. **report** — ``report.html`` with tables and figures, ``steady_state.csv``, ``load_steps.csv`` and
   ``results.json``.

The virtual rig runs as its own process (``windcontrol rig --virtual``, seeded); the loop runs in this process
at its real-time rate, so the study lasts as long as its runs (≈ 50 s by default, ≈ 25 s for ``quick``).
"""

from __future__ import annotations

import json
import logging
import math
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.integrate

from windcontrol.errors import ConfigError

__all__ = ["ValidationSettings", "ValidationResult", "StepCase", "run", "steady_point", "load_step",
           "model_step_response"]

log = logging.getLogger(__name__)

_DEFAULT_LOADS = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0)


@dataclass(frozen=True)
class StepCase:
    """One load step: resistance ``load_from`` → ``load_to`` [Ω] with compensation on or off."""

    load_from: float
    load_to: float
    compensation: bool

    @property
    def name(self) -> str:
        kind = "load increase" if self.load_to < self.load_from else "load decrease"
        comp = "compensation on" if self.compensation else "compensation off"
        return f"{kind} {self.load_from:g}→{self.load_to:g} Ω, {comp}"


def _default_steps() -> tuple[StepCase, ...]:
    return (StepCase(3.0, 1.5, True), StepCase(3.0, 1.5, False), StepCase(1.5, 3.0, True),
            StepCase(1.5, 3.0, False))


@dataclass(frozen=True)
class ValidationSettings:
    """Settings of the study (SI units).

    Parameters
    ----------
    turbine : str  shipped turbine name or TOML path (its [rig] and [generator] sections drive the rig)
    wind : float  wind speed of the steady-state sweep and the steps [m/s]
    loads : tuple of float  load resistances of the sweep, from the rig's bank [Ω] (0.5 Ω stalls the rotor at
        9 m/s, λ ≈ 0.3, so the default leaves it out)
    settle, average : float  seconds run before averaging, and averaged, per steady-state point [s]
    steps : tuple of StepCase  the load steps
    step_at, step_after : float  time of the step after the start, and run time after it [s]
    period : float  loop period [s]
    seed : int  seed of the virtual rig (meter noise, friction drift)
    """

    turbine: str = "small300w"
    wind: float = 9.0
    loads: tuple[float, ...] = _DEFAULT_LOADS
    settle: float = 1.5
    average: float = 1.0
    steps: tuple[StepCase, ...] = field(default_factory=_default_steps)
    step_at: float = 1.0
    step_after: float = 3.0
    period: float = 0.01
    seed: int = 7

    def __post_init__(self) -> None:
        from windcontrol.emulator.rig import LOAD_BANK

        if not (math.isfinite(self.wind) and 3.0 <= self.wind <= 20.0):
            raise ConfigError(f"wind: expected 3–20 m/s, found {self.wind!r}")
        if not self.loads:
            raise ConfigError("loads: expected at least one load resistance, found none")
        for r in list(self.loads) + [x for s in self.steps for x in (s.load_from, s.load_to)]:
            if r not in LOAD_BANK:
                raise ConfigError(f"loads: expected values of the load bank {list(LOAD_BANK)} Ω, found {r!r}")
        for name in ("settle", "average", "step_at", "step_after"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 < v <= 60):
                raise ConfigError(f"{name}: expected 0–60 s, found {v!r}")
        if not 0.001 <= self.period <= 0.1:
            raise ConfigError(f"period: expected 0.001–0.1 s, found {self.period!r}")

    @classmethod
    def quick(cls, seed: int = 7) -> ValidationSettings:
        """Reduced size (≈ 15 s of loop time): the two ends of the load bank, the same steps, shorter runs."""
        return cls(loads=(1.0, 12.0), settle=1.0, average=0.8, step_at=0.5, step_after=2.0, seed=seed)

    @property
    def duration(self) -> float:
        """Loop time of all the runs [s]."""
        return len(self.loads) * (self.settle + self.average) + len(self.steps) * (self.step_at + self.step_after)


@dataclass
class ValidationResult:
    """What the study measured: one row per load and per step (dicts of SI numbers), the step traces."""

    settings: ValidationSettings
    steady: list[dict[str, Any]] = field(default_factory=list)
    steps: list[dict[str, Any]] = field(default_factory=list)
    traces: list[dict[str, np.ndarray]] = field(default_factory=list)
    report_path: Path | None = None


class _Bench:
    """The virtual rig process and its control port; runs of the loop against it (``with`` block)."""

    def __init__(self, turbine: str, seed: int, folder: Path) -> None:
        from windcontrol.emulator.rig import RigControl
        from windcontrol.emulator.session import start_virtual_rig, stop_process

        self._stop = stop_process
        self.proc, self.ports = start_virtual_rig(folder / "ports.json", seed=seed)
        try:
            self.ctl = RigControl(self.ports["control"])
        except Exception:
            stop_process(self.proc)
            raise
        self.turbine = turbine

    def __enter__(self) -> _Bench:
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.ctl.close()
        finally:
            self._stop(self.proc)

    def run(self, load: float, seconds: float, omega0: float, config: Any,
            on_tick: Callable[[Any, dict], None] | None = None) -> list[dict]:
        """One loop run of ``seconds`` [s] from rig speed ``omega0`` [rad/s] into ``load`` [Ω]; the samples."""
        from windcontrol.emulator.loop import LoopProcessSpec, build_emulator

        self.ctl.reset()
        self.ctl.set("load", load)
        emu = build_emulator(LoopProcessSpec(self.turbine, self.ports, config))
        out: list[dict] = []

        def tick(e: Any, s: dict) -> None:
            out.append(dict(s))
            if on_tick is not None:
                on_tick(e, s)

        try:
            emu.setup()
            self.ctl.set("omega", omega0)
            emu.run(seconds, on_tick=tick)
        finally:
            emu.close()
            for dev in (emu.drive, emu.current_meter, emu.voltage_meter):
                dev.close()
        return out


def steady_point(samples: Sequence[dict], t_from: float, pole_pairs: int) -> dict[str, float]:
    """Means of the measured signals from ``t_from`` [s] on: omega [rad/s], rpm, tsr [-], power [W],
    voltage_ll [V], current [A], frequency (electrical) [Hz], torque (generator, from V/I) [N m], and the
    relative standard deviation of the speed ``omega_rsd`` [-]."""
    tail = [s for s in samples if s["t"] >= t_from]
    if not tail:
        raise ConfigError(f"average: expected samples after t = {t_from:g} s, found none")
    om = np.array([s["omega"] for s in tail])
    mean = lambda k: float(np.mean([s[k] for s in tail]))  # noqa: E731
    w = float(om.mean())
    return {"omega": w, "rpm": w * 60.0 / (2 * math.pi), "tsr": mean("tsr"), "power": mean("power"),
            "voltage_ll": mean("voltage"), "current": mean("current"), "frequency": pole_pairs * w / (2 * math.pi),
            "torque": mean("torque_gen"), "omega_rsd": float(om.std() / w) if w > 0 else 0.0}


def model_step_response(turbine: Any, wind: float, load_from: float, load_to: float,
                        t: np.ndarray) -> np.ndarray:
    """The model's rotor speed [rad/s] after a load step at t = 0: J_t dω/dt = Q_aero(ω) − Q_gen(ω, R_to) from
    the equilibrium at ``load_from`` [Ω]; ``t`` [s] ≥ 0, increasing."""
    from windcontrol.emulator.compensation import pmsg_torque
    from windcontrol.emulator.loop import CqCurve
    from windcontrol.emulator.reference import circuit_of, steady_state

    curve = CqCurve(turbine)
    circ = circuit_of(turbine)
    J = float(turbine.spec.drivetrain.J_t)
    w0 = steady_state(turbine, wind, load_from)["omega"]

    def f(_t: float, x: np.ndarray) -> list[float]:
        w = float(x[0])
        qa = curve.k * curve(w * curve.radius / wind) * wind * wind
        return [(qa - pmsg_torque(circ, w, load_to)) / J]

    sol = scipy.integrate.solve_ivp(f, (0.0, float(t[-1])), [w0], t_eval=t, rtol=1e-8, atol=1e-8, max_step=0.01)
    return sol.y[0]


def load_step(bench: _Bench, turbine: Any, case: StepCase, s: ValidationSettings) -> tuple[dict, dict]:
    """Run one step case; returns its summary row and its traces (t [s], omega measured/model [rad/s]).

    The row has the model's equilibria before and after (``omega_before_model``, ``omega_settled_model``
    [rad/s]), the mean measured and model speed over the last 0.5 s (``omega_end``, ``omega_end_model``
    [rad/s]) and their difference ``end_error_pct`` [%], and the RMS difference of the traces after the step
    in percent of the model's speed change (``track_rms_pct_of_step``).
    """
    from windcontrol.emulator.loop import EmulatorConfig
    from windcontrol.emulator.reference import steady_state

    before = steady_state(turbine, s.wind, case.load_from)
    after = steady_state(turbine, s.wind, case.load_to)
    ev: dict[str, float] = {}

    def step(e: Any, sample: dict) -> None:
        if sample["t"] >= s.step_at and "t" not in ev:
            bench.ctl.set("load", case.load_to)
            ev["t"] = sample["t"]

    cfg = EmulatorConfig(period=s.period, wind=s.wind, compensation=case.compensation, inertia_emulation=True)
    out = bench.run(case.load_from, s.step_at + s.step_after, before["omega"], cfg, on_tick=step)
    t = np.array([x["t"] for x in out]) - ev.get("t", s.step_at)
    om = np.array([x["omega"] for x in out])
    m = t >= 0
    model = np.full_like(om, before["omega"])
    model[m] = model_step_response(turbine, s.wind, case.load_from, case.load_to, t[m] - t[m][0]) \
        if m.sum() > 1 else before["omega"]
    end = t >= t[-1] - 0.5
    final, final_model = float(np.mean(om[end])), float(np.mean(model[end]))
    dw = after["omega"] - before["omega"]
    row = {"case": case.name, "load_from": case.load_from, "load_to": case.load_to,
           "compensation": case.compensation, "omega_before_model": before["omega"],
           "omega_settled_model": after["omega"], "omega_end": final, "omega_end_model": final_model,
           "end_error_pct": 100.0 * (final / final_model - 1.0),
           "track_rms_pct_of_step": 100.0 * float(np.sqrt(np.mean((om[m] - model[m]) ** 2))) / abs(dw),
           "tripped": bool(any(x["tripped"] for x in out))}
    return row, {"name": case.name, "t": t, "omega": om, "omega_model": model}


def _figures(report: Any, result: ValidationResult) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result.steady
    loads = [r["load"] for r in rows]
    panels = [("power", "power [W]"), ("voltage_ll", "line voltage [V]"), ("current", "current [A]"),
              ("frequency", "electrical frequency [Hz]"), ("tsr", "TSR [-]"), ("rpm", "rotor speed [rpm]"),
              ("torque", "generator torque [N m]")]
    fig, axes = plt.subplots(2, 4, figsize=(14, 6))
    for ax, (k, label) in zip(axes.flat, panels, strict=False):
        ax.plot(loads, [r[f"{k}_model"] for r in rows], "k-", label="turbine model")
        ax.plot(loads, [r[f"{k}_emulator"] for r in rows], "ro", label="emulator (virtual rig)")
        ax.set_xlabel("load [Ω]")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    axes.flat[-1].axis("off")
    fig.suptitle(f"Steady state at {result.settings.wind:g} m/s across the load bank")
    report.figure(fig, "steady_state", "Measured by the emulator (drive speed, RMS meters) vs the turbine model.")
    if result.traces:
        fig, axes = plt.subplots(1, len(result.traces), figsize=(3.6 * len(result.traces), 3.4), squeeze=False)
        for ax, tr in zip(axes[0], result.traces, strict=True):
            ax.plot(tr["t"], tr["omega"], "r-", lw=1, label="emulator")
            ax.plot(tr["t"], tr["omega_model"], "k--", lw=1, label="model (J_t)")
            ax.set_title(tr["name"], fontsize=8)
            ax.set_xlabel("time after step [s]")
            ax.grid(True, alpha=0.3)
        axes[0][0].set_ylabel("rotor speed [rad/s]")
        axes[0][0].legend(fontsize=8)
        report.figure(fig, "load_steps", "Load steps with inertia emulation, compensation on and off.")


def run(settings: ValidationSettings, out: str | Path,
        progress: Callable[[str], None] | None = None) -> ValidationResult:
    """Run the study and write ``out/report.html`` (PNG/CSV files and ``results.json`` beside it).

    Parameters
    ----------
    settings : ValidationSettings
    out : output folder (created; must be writable)
    progress : called with a short description after each run and stage (the library never prints)

    Raises
    ------
    ConfigError  bad settings, turbine or output folder;  DeviceError  the virtual rig did not start.
    """
    from windcontrol.emulator.loop import EmulatorConfig
    from windcontrol.emulator.reference import steady_state
    from windcontrol.models.turbine import load_turbine
    from windcontrol.report import Report, writable_folder

    if not isinstance(settings, ValidationSettings):
        raise ConfigError(f"settings: expected ValidationSettings, found {type(settings).__name__}")
    out = writable_folder(out)
    done = progress or (lambda name: None)
    s = settings
    turbine = load_turbine(s.turbine)
    p = int(turbine.spec.generator.pole_pairs)
    result = ValidationResult(s)
    with tempfile.TemporaryDirectory(prefix="wc-rig-") as tmp, _Bench(s.turbine, s.seed, Path(tmp)) as bench:
        for load in s.loads:
            ss = steady_state(turbine, s.wind, load)
            ss = dict(ss, rpm=ss["omega"] * 60 / (2 * math.pi))
            cfg = EmulatorConfig(period=s.period, wind=s.wind, inertia_emulation=False)
            samples = bench.run(load, s.settle + s.average, ss["omega"], cfg)
            meas = steady_point(samples, s.settle, p)
            row: dict[str, Any] = {"load": load}
            for k in ("power", "voltage_ll", "current", "frequency", "tsr", "rpm", "torque", "omega"):
                row[f"{k}_model"] = ss[k]
                row[f"{k}_emulator"] = meas[k]
                row[f"{k}_err_pct"] = 100.0 * (meas[k] / ss[k] - 1.0)
            row["omega_rsd"] = meas["omega_rsd"]
            row["tripped"] = bool(any(x["tripped"] for x in samples))
            result.steady.append(row)
            done(f"steady state {load:g} Ω")
        for case in s.steps:
            row, tr = load_step(bench, turbine, case, s)
            result.steps.append(row)
            result.traces.append(tr)
            done(f"step: {case.name}")
    report = Report("Emulator validation: virtual rig vs turbine model", out)
    report.settings({k: (v if not isinstance(v, tuple) else str(v)) for k, v in asdict(s).items()})
    report.heading(f"Steady state at {s.wind:g} m/s across the load bank")
    report.text("The loop starts at the model's equilibrium for each load (compensation on, inertia emulation off) "
                f"and averages its own measurements over the last {s.average:g} s. The turbine model is "
                "windcontrol.emulator.reference.steady_state (JAX aero and PMSG models, no friction).")
    cols = ("load", "power_model", "power_emulator", "power_err_pct", "voltage_ll_emulator", "voltage_ll_err_pct",
            "current_emulator", "current_err_pct", "frequency_emulator", "tsr_model", "tsr_emulator",
            "rpm_emulator", "rpm_err_pct", "torque_model", "torque_emulator", "torque_err_pct", "tripped")
    report.table([{k: r[k] for k in cols} for r in result.steady], "Emulator vs model", csv_name="steady_state.csv")
    report.heading("Load steps")
    report.text("Step of the load resistance at t = 0 with inertia emulation on; the model transient integrates "
                "J_t dω/dt = Q_aero − Q_gen from the old equilibrium. Without compensation the rig's friction "
                "(1–3 N m) leaves a steady speed error.")
    report.table(result.steps, "Load steps", csv_name="load_steps.csv")
    _figures(report, result)
    (out / "results.json").write_text(json.dumps({"steady": result.steady, "steps": result.steps}, indent=1))
    result.report_path = report.write()
    done("report")
    return result
