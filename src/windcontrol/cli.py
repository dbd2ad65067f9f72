"""The ``windcontrol`` command line. Rich output lives here only; the library never prints.

Errors from the library (``WindControlError``) are printed as one line on stderr with exit status 2.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from windcontrol import emulator_cli
from windcontrol.campaign_cli import campaign_app
from windcontrol.cli_output import console, err_console
from windcontrol.cli_output import print_json as _print_json
from windcontrol.errors import WindControlError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="windcontrol: model, identify, estimate and control variable-speed wind turbines.")


@app.command("turbines")
def turbines_cmd(as_json: Annotated[bool, typer.Option("--json", help="Print a JSON list.")] = False) -> None:
    """List the turbines shipped with windcontrol."""
    from windcontrol.models.turbine import list_turbines, load_turbine

    rows = []
    for name in list_turbines():
        t = load_turbine(name)
        rows.append({"name": name, "description": t.description, "variants": list(t.variants),
                     "rated_power": t.operation.rated_power, "rotor_radius": t.radius})
    if as_json:
        _print_json(rows)
        return
    table = Table(title="Shipped turbines")
    for col in ("name", "rated power [kW]", "radius [m]", "variants", "description"):
        table.add_column(col)
    for r in rows:
        table.add_row(r["name"], f"{r['rated_power'] / 1e3:g}", f"{r['rotor_radius']:g}",
                      ", ".join(r["variants"]) or "-", r["description"])
    console.print(table)


@app.command("turbine")
def turbine_cmd(
    name_or_path: Annotated[str, typer.Argument(help="Shipped turbine name, a TOML file, an OpenFAST .fst deck, or "
                                                     "'import' (then the deck as the next argument).")],
    deck: Annotated[Path | None, typer.Argument(help="With 'import': the OpenFAST .fst deck.")] = None,
    variant: Annotated[str | None, typer.Option(help="Variant in the file (e.g. 'a-priori').")] = None,
    cp: Annotated[Path | None, typer.Option("--cp", help="ROSCO Cp_Ct_Cq file (default: DISCON.IN's "
                                                        "PerfFileName).")] = None,
    discon: Annotated[Path | None, typer.Option("--discon", help="ROSCO DISCON.IN (default: ServoDyn's "
                                                                "DLL_InFile).")] = None,
    out: Annotated[Path | None, typer.Option(help="With 'import': the NAME.toml to write.")] = None,
    allow_floating: Annotated[bool, typer.Option("--allow-floating", help="Import a floating deck's rotor, drive "
                                                 "train and fixed-base tower (noted in 'assumed').")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object (SI units).")] = False,
) -> None:
    """Show one turbine: geometry, cp maximum, region-2 gain and drive-train modes (γ = 0, converter).

    `windcontrol turbine import PATH.fst --out NAME.toml` writes a turbine file from an OpenFAST deck (units and
    provenance comments); `windcontrol turbine PATH.fst --json` shows a deck directly.
    """
    from windcontrol import openfast_cli
    from windcontrol.linear.summary import turbine_summary
    from windcontrol.models.turbine import load_turbine

    if name_or_path == "import":
        if deck is None:
            from windcontrol.errors import ConfigError

            raise ConfigError("turbine import: expected the OpenFAST .fst deck after 'import', found none")
        written = openfast_cli.import_turbine(deck, out, cp=cp, discon=discon, allow_floating=allow_floating)
        console.print(f"Turbine file: [bold]{written}[/bold]")
        return
    if openfast_cli.is_deck(name_or_path):
        s = openfast_cli.deck_summary(name_or_path, cp=cp, discon=discon, allow_floating=allow_floating)
    else:
        s = turbine_summary(load_turbine(name_or_path, variant=variant))
    if as_json:
        _print_json(s)
        return
    _print_turbine(s)


def _print_turbine(s: dict) -> None:
    table = Table(title=f"{s['name']}" + (f" ({s['variant']})" if s["variant"] else ""), show_header=False)
    table.add_column("quantity")
    table.add_column("value")
    table.add_row("rotor radius", f"{s['rotor_radius']:g} m")
    table.add_row("gearbox ratio", f"{s['gearbox_ratio']:g}")
    table.add_row("cp_max / λ_opt", f"{s['cp_max']:.4f} / {s['tsr_opt']:.3f}")
    table.add_row("K (low-speed side)", f"{s['k_opt_lss']:.5g} N m s²/rad²")
    table.add_row("K (generator side)", f"{s['k_opt_hss']:.5g} N m s²/rad²")
    table.add_row("JT / JG / Ks", f"{s['J_t']:.4g} kg m² / {s['J_g']:.4g} kg m² / {s['K_s']:.4g} N m/rad")
    for m in s["modes"]:
        table.add_row("drive-train mode", f"ωn = {m['wn_rad_s']:.3f} rad/s, ζ = {m['zeta']:.4f}")
    table.add_row("anti-resonance √(Ks/JT)", f"{s['antiresonance_rad_s']:.3f} rad/s")
    console.print(table)


@app.command("demo")
def demo_cmd(
    out: Annotated[Path, typer.Option(help="Output folder of the study report.")] = Path("demo-out"),
) -> None:
    """The main job: shipped turbines, then Novak's 1995 identify → design → compare study."""
    from windcontrol.linear.summary import turbine_summary
    from windcontrol.models.turbine import list_turbines, load_turbine

    for name in list_turbines():
        _print_turbine(turbine_summary(load_turbine(name)))
    try:
        from windcontrol.studies import novak1995  # noqa: F401
    except ImportError:
        console.print("[yellow]The Novak study is not available in this build.[/yellow]")
        return
    from windcontrol.studies.registry import study

    _run_study(study("novak1995"), out, quick=False, seed=1)


def _run_study(entry: object, out: Path, *, quick: bool, seed: int) -> None:
    """Run a study of the registry with a progress display: a bar over its declared stages, else a spinner."""
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    settings = entry.settings(seed, quick=quick)
    stages = entry.stages()
    columns = ((TextColumn("{task.description}"), BarColumn()) if stages else
               (SpinnerColumn(), TextColumn("{task.description}")))
    with Progress(*columns, TimeElapsedColumn(), console=console) as prog:
        task = prog.add_task(f"{entry.name}: starting", total=len(stages) if stages else None)

        def on_stage(stage: str) -> None:
            prog.update(task, advance=1, description=f"{entry.name}: {stage} done")

        result = entry.run(settings, out, progress=on_stage)
    console.print(f"Report: [bold]{result.report_path or out / 'report.html'}[/bold]")


def _study_names() -> tuple[str, ...]:
    from windcontrol.studies.registry import study_names

    return study_names()


@app.command("study")
def study_cmd(
    name: Annotated[str | None, typer.Argument(
        help=f"Study name: one of {', '.join(_study_names())} (--list describes them).")] = None,
    out: Annotated[Path, typer.Option(help="Output folder (created).")] = Path("study-out"),
    seed: Annotated[int, typer.Option(help="Seed of every random draw.")] = 1,
    quick: Annotated[bool, typer.Option(help="Reduced sizes (seconds instead of minutes).")] = False,
    list_: Annotated[bool, typer.Option("--list", help="Print the studies, one a line, and exit.")] = False,
) -> None:
    """Run an end-to-end study and write its report (HTML with embedded figures, CSV/JSON numbers)."""
    from windcontrol.report import writable_folder
    from windcontrol.studies.registry import STUDIES, study

    if list_:
        width = max(len(s.name) for s in STUDIES)
        for s in STUDIES:
            sys.stdout.write(f"{s.name:<{width}}  {s.description}\n")
        return
    if name is None:
        raise _usage_error("Missing argument 'NAME'.")
    entry = study(name)
    writable_folder(out, "--out")  # before any progress output: a bad folder is one line on stderr, nothing else
    _run_study(entry, out, quick=quick, seed=seed)


def _usage_error(message: str) -> Exception:
    """click's usage error (exit status 2, printed as one line by :func:`main`)."""
    try:  # typer >= 0.22 vendors click as typer._click; older ones use click itself
        from typer._click import exceptions as cx
    except ImportError:
        from click import exceptions as cx
    return cx.UsageError(message)


@app.command("identify")
def identify_cmd(
    data: Annotated[Path, typer.Argument(help="CSV (header row) or Parquet record.")],
    input: Annotated[str, typer.Option("--input", help="Input column, e.g. the generator torque \\[N m].")],
    output: Annotated[str, typer.Option("--output", help="Output column, e.g. omega_g \\[rad/s].")],
    dt: Annotated[float | None, typer.Option(help="Sample time \\[s] (or give --time).")] = None,
    time: Annotated[str | None, typer.Option("--time", help="Time column \\[s] instead of --dt.")] = None,
    model: Annotated[str, typer.Option(help="Model: arx:na,nb,nk | armax:na,nb,nc,nk | oe:nb,nf,nk | "
                                            "bj:nb,nc,nd,nf,nk | n4sid:order.")] = "armax:3,3,2,1",
    closed_loop: Annotated[bool, typer.Option("--closed-loop", help="Data taken in closed loop (warns for "
                                              "methods biased there).")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object (SI units).")] = False,
    report: Annotated[Path | None, typer.Option(help="Also write an HTML report (model, modes, validation, "
                                                     "frequency response over the Welch estimate).")] = None,
    turbine: Annotated[str | None, typer.Option(help="greybox: shipped turbine of the initial guess.")] = None,
    variant: Annotated[str | None, typer.Option(help="greybox: turbine variant (e.g. a-priori).")] = None,
    free: Annotated[str, typer.Option(help="greybox: free parameters (J_t,J_g,K_s,B_s,gamma).")] = "J_t,J_g,K_s,B_s",
    noise: Annotated[str, typer.Option(help="greybox: disturbance | kalman | none.")] = "disturbance",
    disturbance: Annotated[str, typer.Option(help="greybox: name:kind (first_order | random_walk).")]
    = "torque_wind:first_order",
    input_scale_unknown: Annotated[bool, typer.Option("--input-scale-unknown", help="greybox: the input column "
                                                      "is in an unknown (normalised) scale.")] = False,
    from_openfast: Annotated[bool, typer.Option("--from-openfast", help="DATA is an OpenFAST .out/.outb; --input/"
                                                "--output are its channels (GenTq, GenSpeed) or glossary names, "
                                                "in SI.")] = False,
) -> None:
    """Identify a discrete model from a record; print the model, continuous poles/ωn/ζ and validation figures.
    ``--model greybox`` fits the physical two-mass parameters instead (estimates ± std, 95 % intervals,
    correlations, flags)."""
    from windcontrol.identify_cli import identify_from_file

    _output_files(("--report", report))
    if model.strip().lower() == "greybox":
        _identify_greybox(data, input, output, dt, time, turbine, variant, free, noise, disturbance,
                          not input_scale_unknown, as_json)
        return
    if from_openfast:
        from windcontrol.openfast_cli import identify_from_openfast

        res = identify_from_openfast(data, input, output, model=model, closed_loop=closed_loop, report=report)
    else:
        res = identify_from_file(data, input, output, dt=dt, time=time, model=model, closed_loop=closed_loop,
                                 report=report)
    if as_json:
        _print_json(res)
        return
    table = Table(title=f"{res['model']} (dt = {res['dt']:g} s)")
    table.add_column("mode")
    table.add_column("ωn \\[rad/s]")
    table.add_column("ζ [-]")
    for i, m in enumerate(res["modes"]):
        table.add_row(str(i + 1), f"{m['wn_rad_s']:.4g}", f"{m['zeta']:.4g}")
    console.print(table)
    console.print(f"fit (simulation) {res['fit_percent']:.1f} %, one-step {res['fit_percent_1step']:.1f} %, "
                  f"AIC {res['aic']:.4g}; residuals white: {res['residuals_white']}, independent of the input: "
                  f"{res['residuals_independent_of_input']}")


MEAN_WIND_MAX = 70.0
"""Largest mean wind [m/s] a run accepts: 1.4 V_ref of IEC class I (V_ref = 50 m/s), the 50-year extreme 3-s gust
V_e50 of IEC 61400-1; no mean wind reaches it. Between cut-out and this bound the supervisor shuts the turbine down."""


def check_mean_wind(mean: float, field_name: str) -> None:
    """Refuse a mean wind outside [0, 70] m/s (see ``MEAN_WIND_MAX``), or not finite."""
    from windcontrol.errors import ConfigError

    if not (np.isfinite(mean) and 0.0 <= mean <= MEAN_WIND_MAX):
        raise ConfigError(f"{field_name}: expected a mean wind speed within 0-{MEAN_WIND_MAX:g} m/s (the IEC class I "
                          f"50-year extreme gust), found {mean:g} m/s")


def _output_files(*options: tuple[str, Path | None]) -> None:
    """Check each (option, path) given names a writable file (folders created), before anything runs."""
    from windcontrol.report import writable_file

    for name, path in options:
        if path is not None:
            writable_file(path, name)


def _identify_greybox(data, input, output, dt, time, turbine, variant, free, noise, disturbance, scale_known,
                      as_json) -> None:
    from windcontrol.errors import ConfigError
    from windcontrol.ident.cli_greybox import greybox_from_file

    if turbine is None:
        raise ConfigError("turbine: --model greybox needs --turbine NAME (the initial guess), found none")
    res = greybox_from_file(data, input, output, turbine=turbine, variant=variant, free=free, noise=noise,
                            disturbance=disturbance, dt=dt, time=time, input_scale_known=scale_known)
    if as_json:
        _print_json(res)
        return
    table = Table(title=f"grey box ({res['noise']}), {res['n_samples']} samples at {res['dt']:g} s")
    for col in ("parameter", "estimate", "std", "95 % interval", "flag"):
        table.add_column(col)
    for r in res["estimates"]:
        table.add_row(r["parameter"], f"{r['estimate']:.5g}", f"{r['std']:.3g}",
                      f"[{r['ci95_low']:.5g}, {r['ci95_high']:.5g}]", r["flag"])
    console.print(table)
    names = res["correlation"]["names"]
    console.print("correlation: " + "; ".join(f"{names[i]}–{names[j]} {res['correlation']['matrix'][i][j]:+.3f}"
                                              for i in range(len(names)) for j in range(i + 1, len(names))))
    for name, v in res["noise_parameters"].items():
        console.print(f"{name}: " + ", ".join(f"{k} {x:.4g}" if isinstance(x, float) else f"{k} {x}"
                                              for k, x in v.items()))


_SUMMARY_ROWS = (  # (key, label, scale, unit)
    ("power_mean", "mean power", 1e-3, "kW"),
    ("rotor_speed_mean", "mean rotor speed", 60.0 / (2.0 * math.pi), "rpm"),
    ("rotor_speed_max", "max rotor speed", 60.0 / (2.0 * math.pi), "rpm"),
    ("rotor_speed_std", "rotor speed std", 60.0 / (2.0 * math.pi), "rpm"),
    ("tsr_mean", "mean tip-speed ratio", 1.0, "-"),
    ("gen_torque_std", "generator torque std (LSS)", 1e-3, "kN m"),
    ("pitch_mean", "mean pitch", 180.0 / math.pi, "deg"),
    ("wind_mean", "mean wind", 1.0, "m/s"),
    ("duration", "duration", 1.0, "s"),
)


@app.command("simulate")
def simulate_cmd(  # noqa: PLR0913 -- typer: one parameter per command-line option
    turbine: Annotated[str, typer.Option(help="Shipped turbine name (nrel5mw, nwp400) or path to a TOML file.")]
    = "nrel5mw",
    variant: Annotated[str | None, typer.Option(help="Variant in the turbine file.")] = None,
    wind: Annotated[str, typer.Option(help="Wind model: steady, step, ramp, ntm (IEC Kaimal turbulence), novak "
                                           "(first-order turbulence), eog, edc, ecd, ews, or file:PATH "
                                           "(CSV/Parquet with time \\[s] and wind \\[m/s] columns; a TurbSim .bts: "
                                           "its rotor-effective wind; an InflowWind .wnd/.hh).")] = "ntm",
    mean: Annotated[float, typer.Option(help="Mean hub-height wind speed \\[m/s].")] = 12.0,
    turbulence_class: Annotated[str, typer.Option("--class", help="IEC turbulence category A+, A, B or C "
                                                                  "(NTM intensity; also sizes the EOG).")] = "B",
    turbine_class: Annotated[str, typer.Option(help="IEC turbine class I, II or III (V_ref for the EOG/ECD).")]
    = "I",
    seed: Annotated[int, typer.Option(help="Seed of the wind and the sensor noise (first seed of a batch) \\[-].")]
    = 1,
    seeds: Annotated[int, typer.Option(help="Number of seeds: N > 1 runs a batch of seeds seed … seed+N−1 "
                                            "(one vmapped simulation, with a progress bar) \\[-].")] = 1,
    duration: Annotated[float, typer.Option(help="Simulated time \\[s].")] = 600.0,
    dt: Annotated[float, typer.Option(help="Plant (RK4) time step \\[s].")] = 0.01,
    dt_ctrl: Annotated[float, typer.Option(help="Controller sample time \\[s], an integer multiple of --dt.")]
    = 0.01,
    decimation: Annotated[int, typer.Option(help="Log every N plant steps \\[-].")] = 10,
    t_event: Annotated[float, typer.Option(help="Start of the step/ramp/gust event \\[s].")] = 10.0,
    delta: Annotated[float, typer.Option(help="Wind change of --wind step/ramp \\[m/s].")] = 2.0,
    omega_n: Annotated[float, typer.Option(help="Pitch-loop natural frequency of the baseline controller "
                                                "\\[rad/s].")] = 0.6,
    zeta: Annotated[float, typer.Option(help="Pitch-loop damping ratio of the baseline controller \\[-].")] = 0.7,
    controller: Annotated[str, typer.Option(help="baseline, rosco (ROSCO's installed libdiscon with its DISCON.IN "
                                                 "for the turbine) or discon:PATH (a Bladed-style DISCON library; "
                                                 "needs --discon-in). DISCON controllers run in the stepping "
                                                 "driver, one seed per command.")] = "baseline",
    discon_in: Annotated[Path | None, typer.Option(help="Parameter file (DISCON.IN) of --controller discon:PATH "
                                                        "(or another one for rosco).")] = None,
    speed_noise: Annotated[float, typer.Option(help="White noise on the measured generator speed (low-speed "
                                                    "side) \\[rad/s].")] = 0.0,
    tach_pulses: Annotated[int, typer.Option(help="Pulse tachometer on the generator speed: pulses per "
                                                  "revolution (low-speed side) \\[-]; 0 = ideal.")] = 0,
    out: Annotated[Path | None, typer.Option(help="Write the logged signals (SI units) to this Parquet file.")]
    = None,
    plot: Annotated[Path | None, typer.Option(help="Write a PNG of wind, rotor speed, pitch, torque, power.")]
    = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object of summary statistics in SI "
                                                         "units instead of the table.")] = False,
    supervisor: Annotated[bool, typer.Option(help="Run the baseline under the supervisor: normal shutdown above "
                                                  "cut-out and below cut-in (with hysteresis for the restart), "
                                                  "emergency shutdown on overspeed, acceleration, vibration.")]
    = True,
) -> None:
    """Closed-loop simulation of a turbine (full 8-state plant) with the baseline controller or a DISCON library.

    Summary statistics in SI units (--json): power_mean \\[W], rotor_speed_mean/max/std \\[rad/s], tsr_mean \\[-],
    gen_torque_std \\[N m], pitch_mean \\[rad], duration \\[s].
    """
    from windcontrol.errors import ConfigError
    from windcontrol.models.turbine import load_turbine
    from windcontrol.sim import Sensor, pulse_tachometer
    from windcontrol.tuning.scenario import Scenario, WindSpec

    if seeds < 1:
        raise ConfigError(f"--seeds: expected a positive number of seeds, found {seeds}")
    if seed < 0:
        raise ConfigError(f"--seed: expected a non-negative integer, found {seed}")
    if tach_pulses < 0:
        raise ConfigError(f"--tach-pulses: expected a non-negative number of pulses, found {tach_pulses}")
    check_mean_wind(mean, "--mean")
    _output_files(("--out", out), ("--plot", plot))  # before the run, not after it
    t = load_turbine(turbine, variant=variant)
    seed_list = [seed + i for i in range(seeds)]
    # the wind before the controller design, so that a bad wind file fails at once
    wind_in = WindSpec(wind, mean, turbulence_class, turbine_class, t_event, delta).wind(t, duration, dt, seed_list)
    ctrl = _simulate_controller(t, controller, discon_in, dt_ctrl, seeds, omega_n=omega_n, zeta=zeta)
    sensor = pulse_tachometer(tach_pulses, dt_ctrl, noise_std=speed_noise) if tach_pulses else Sensor(speed_noise)
    meta = {"wind": wind, "wind_mean_setting": mean, "turbulence_class": turbulence_class,
            "turbine_class": turbine_class, "wind_seeds": seed_list, "turbine_file": str(t.source)}
    baseline = controller == "baseline"  # a DISCON library runs its own supervision
    scenario = Scenario(t, ctrl, wind_in, duration, dt, sensors={"omega_g": sensor}, decimation=decimation,
                        seeds=tuple(seed_list), metadata=meta,
                        supervisor="turbine" if supervisor and baseline else None)
    res = _run_simulation(scenario, stepping=not baseline)
    if out is not None:
        res.to_parquet(out)
    if plot is not None:
        from windcontrol.plotting import plot_simulation

        plot_simulation(res).savefig(plot, dpi=110)
    if as_json:
        obj = {**res.summary(), "turbine": t.name, "wind": wind, "seeds": seed_list, "out": str(out) if out else None}
        if "supervisor" in res.metadata:
            obj["supervisor"] = res.metadata["supervisor"]
        if seeds > 1:
            obj["per_seed"] = [res.scenario(i).summary() for i in range(seeds)]
        _print_json(obj)
        return
    _print_simulation(res, f"{t.name} · wind {wind} {mean:g} m/s (class {turbulence_class}) · "
                           f"{'seed ' + str(seed) if seeds == 1 else f'{seeds} seeds (pooled)'}", out)


def _simulate_controller(t: object, controller: str, discon_in: Path | None, dt_ctrl: float, seeds: int, *,
                         omega_n: float, zeta: float) -> object:
    """The controller of ``windcontrol simulate``: the baseline (the scenario puts it under its supervisor if
    asked), or a DISCON library (one seed per command)."""
    from windcontrol.errors import ConfigError

    if controller == "baseline":  # the registry's baseline, with --omega-n and --zeta
        from windcontrol.control.baseline import BaselineSettings
        from windcontrol.tuning.registry import build_controller

        return build_controller("baseline", t, dt_ctrl, BaselineSettings(omega_n=omega_n, zeta=zeta),
                                where="--controller")
    from windcontrol.control.discon import discon_from_spec

    ctrl = discon_from_spec(controller, discon_in, t, dt_ctrl)
    if seeds > 1:
        raise ConfigError(f"--seeds: expected 1 with --controller {controller} (the stepping driver runs one "
                          f"seed per command), found {seeds}")
    return ctrl


def _run_simulation(scenario: object, *, stepping: bool) -> object:
    """The run of a :class:`~windcontrol.tuning.scenario.Scenario`: the stepping driver for a DISCON library, else
    the scanned simulator, or a batch of seeds with a progress bar."""
    name, duration, seeds = scenario.turbine.name, scenario.duration, len(scenario.seeds)
    if stepping:
        with err_console.status(f"simulating {duration:g} s of {name} with {scenario.controller.description} …"):
            return scenario.run(stepping=True)
    if not scenario.is_batch:
        with err_console.status(f"simulating {duration:g} s of {name} (compiling on first use) …"):
            return scenario.run()
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=err_console) as prog:
        task = prog.add_task(f"{name}: {seeds} seeds × {duration:g} s", total=seeds)
        return scenario.run(chunk_size=min(seeds, 16), progress=lambda done, total: prog.update(task, completed=done))


def _print_simulation(res: object, title: str, out: Path | None) -> None:
    """The summary table of ``windcontrol simulate`` (and the supervisor's transitions)."""
    summ = res.summary()
    table = Table(title=title)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for key, label, k, unit in _SUMMARY_ROWS:
        table.add_row(label, f"{summ[key] * k:.4g}", unit)
    console.print(table)
    if "supervisor" in res.metadata:
        _print_supervisor(res.metadata["supervisor"])
    if out is not None:
        console.print(f"Signals: [bold]{out}[/bold]")


def _print_supervisor(meta: dict) -> None:
    """One line per supervisor transition (of the first scenario of a batch) and the final mode."""
    trans = meta["transitions"]
    first = trans[0] if trans and isinstance(trans[0], list) else trans
    final = meta["final_mode"] if isinstance(meta["final_mode"], str) else meta["final_mode"][0]
    for x in first:
        console.print(f"supervisor: {x['from']} → {x['to']} at {x['time']:.1f} s ({x['cause']})", markup=False)
    console.print(f"supervisor: final mode {final}"
                  + ("" if meta["exact"] else " (replayed at the log interval)"), markup=False)


# the campaign group (campaign_cli.py) and the emulator commands (emulator_cli.py), at their place in --help
app.add_typer(campaign_app, name="campaign")
emulator_cli.register(app)


def _parse_winds(spec: str) -> list[float]:
    """``"4:24:2"`` (start:stop:step, inclusive) or ``"8,12,16"`` → winds [m/s]."""
    from windcontrol.errors import ConfigError

    try:
        if ":" in spec:
            a, b, c = (float(x) for x in spec.split(":"))
            if not c > 0:
                raise ValueError
            n = int(round((b - a) / c)) + 1
            return [a + i * c for i in range(max(n, 0))]
        return [float(x) for x in spec.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"--winds: expected start:stop:step (step > 0) or a comma list [m/s], found {spec!r}") \
            from None


@app.command("tune")
def tune_cmd(
    turbine: Annotated[str, typer.Option(help="Shipped turbine name or path to a TOML file.")] = "nrel5mw",
    omega_n: Annotated[float, typer.Option(help="Pitch-loop natural frequency \\[rad/s].")] = 0.6,
    zeta: Annotated[float, typer.Option(help="Pitch-loop damping ratio \\[-].")] = 0.7,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object (SI units).")] = False,
    discon_out: Annotated[Path | None, typer.Option(help="Also write the baseline controller's tuning as a ROSCO "
                                                         "2.10 DISCON.IN here (its Cp_Ct_Cq file beside it).")]
    = None,
) -> None:
    """Operating schedule (trim across winds) and pole-placement pitch gains.

    JSON (SI): cp_max, tsr_opt, k_opt_lss, k_opt_hss \\[N m s²/rad²], rated_torque_lss/hss \\[N m], wind_rated \\[m/s],
    operating (wind, omega_r, pitch, torque_gen, power, region), pitch_schedule of {wind \\[m/s], pitch \\[rad],
    kp \\[s], ki \\[-]}, aero_sensitivities of {wind, region, dQ_dpitch \\[N m/rad], dQ_dwind \\[N m s/m],
    dQ_domega \\[N m s/rad]} (aerodynamic torque, low-speed side, at each trim).
    """
    from windcontrol.control.pitch import pole_placement_pi
    from windcontrol.linear.operating import operating_schedule
    from windcontrol.models.turbine import load_turbine

    t = load_turbine(turbine)
    s = operating_schedule(t)
    g = pole_placement_pi(s, omega_n, zeta)
    obj = {"turbine": t.name, "cp_max": s.cp_max, "tsr_opt": s.tsr_opt, "k_opt_lss": s.k_opt, "k_opt_hss": s.k_opt_hss,
           "gearbox_ratio": s.gearbox_ratio, "rated_torque_lss": s.rated_torque, "rated_torque_hss": s.rated_torque_hss,
           "wind_rated": s.wind_rated, "omega_n": omega_n, "zeta": zeta, "operating": s.to_records(),
           "pitch_schedule": [{k: r[k] for k in ("wind", "pitch", "kp", "ki")} for r in g.to_records()],
           "aero_sensitivities": [{"wind": float(s.wind[i]), "region": s.region[i],
                                   "dQ_dpitch": float(s.dqa_dpitch[i]), "dQ_dwind": float(s.dqa_dwind[i]),
                                   "dQ_domega": float(s.dqa_domega[i])} for i in range(len(s))]}
    if discon_out is not None:
        from windcontrol.control.baseline import BaselineSettings, baseline_controller
        from windcontrol.io.discon_out import write_discon_in

        ex = write_discon_in(t, baseline_controller(t, dt=0.01, settings=BaselineSettings(omega_n=omega_n, zeta=zeta)),
                             discon_out)
        obj["discon_out"] = {"path": str(ex.path), "perf_file": str(ex.perf_path), "fields": ex.fields}
    if as_json:
        _print_json(obj)
        return
    head = Table(title=f"{t.name}: region-2 gain and rated point", show_header=False)
    head.add_column("quantity")
    head.add_column("value")
    head.add_row("cp_max / λ_opt", f"{s.cp_max:.4f} / {s.tsr_opt:.3f}")
    head.add_row("K low-speed / generator side", f"{s.k_opt:.5g} / {s.k_opt_hss:.5g} N m s²/rad²")
    head.add_row("rated torque low-speed / generator side", f"{s.rated_torque:.5g} / {s.rated_torque_hss:.5g} N m")
    head.add_row("rated wind of the model", f"{s.wind_rated:.3f} m/s")
    console.print(head)
    table = Table(title=f"operating schedule and pitch PI (ωn = {omega_n:g} rad/s, ζ = {zeta:g})")
    for col in ("wind [m/s]", "region", "rpm", "pitch [deg]", "torque [kN m]", "power [kW]", "kp [s]", "ki [-]"):
        table.add_column(col, justify="right")
    for r in s.to_records():
        kp, ki, _ = g.at(r["wind"]) if r["region"] == "3" else (float("nan"),) * 3
        table.add_row(f"{r['wind']:g}", r["region"], f"{r['omega_r'] * 60 / (2 * math.pi):.2f}",
                      f"{r['pitch'] * 180 / math.pi:.2f}", f"{r['torque_gen'] / 1e3:.1f}",
                      f"{r['power'] / 1e3:.0f}", f"{float(kp):.4g}", f"{float(ki):.4g}")
    console.print(table)
    if discon_out is not None:
        console.print(f"DISCON.IN (ROSCO 2.10): [bold]{discon_out}[/bold] with {obj['discon_out']['perf_file']}")


@app.command("loads")
def loads_cmd(
    turbine: Annotated[str, typer.Option(help="Shipped turbine name or path to a TOML file.")] = "nrel5mw",
    controller: Annotated[str, typer.Option(help="baseline, pid-opt or lqr: a controller of the registry that "
                                                 "campaigns use (windcontrol.campaign).")] = "baseline",
    winds: Annotated[str, typer.Option(help="Mean winds start:stop:step \\[m/s] (inclusive) or a comma list.")]
    = "4:24:2",
    seeds: Annotated[int, typer.Option(help="Turbulence seeds per wind \\[-].")] = 6,
    duration: Annotated[float, typer.Option(help="Analysed time per run \\[s].")] = 600.0,
    lead_in: Annotated[float, typer.Option(help="Discarded lead-in per run \\[s].")] = 60.0,
    v_mean: Annotated[float, typer.Option(help="Annual mean wind of the Weibull law \\[m/s].")] = 8.5,
    k: Annotated[float, typer.Option(help="Weibull shape \\[-] (2 = Rayleigh).")] = 2.0,
    gains: Annotated[Path | None, typer.Option(help="JSON gain table of a controller with a 'gains' setting "
                                                    "(pid-opt: a list of {wind, kp, ki, kd}); default for pid-opt: "
                                                    "a quick optimisation at 14, 18, 22 m/s.")] = None,
    plot: Annotated[Path | None, typer.Option(help="Write a PNG of DELs and power per wind.")] = None,
    openfast_outputs: Annotated[Path | None, typer.Option("--openfast-outputs", help="Folder of OpenFAST .out/.outb "
                                                          "runs: their statistics, DELs and AEP (no simulation).")]
    = None,
    channels: Annotated[str, typer.Option("--channels", help="With --openfast-outputs: comma list of channels "
                                                             "(glossary or OpenFAST names).")]
    = "tower_base_my,blade_root_my,torque_shaft",
    m: Annotated[str, typer.Option("--m", help="With --openfast-outputs: comma list of S-N slopes \\[-].")] = "4,10",
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object (SI units).")] = False,
) -> None:
    """Load sweep: DELs (m = 3, 4, 10, per 600 s) and extremes per wind, lifetime DELs and AEP.

    With --openfast-outputs DIR: the same DEL definition (rainflow, N_eq = 1 Hz x duration) over OpenFAST runs.
    """
    if openfast_outputs is not None:
        _openfast_loads(openfast_outputs, channels, m, v_mean, k, as_json)
        return
    from windcontrol.linear.operating import check_winds
    from windcontrol.models.turbine import load_turbine
    from windcontrol.studies.loads import LoadSweepSettings

    _output_files(("--plot", plot))
    t = load_turbine(turbine)
    wl = _parse_winds(winds)
    settings = LoadSweepSettings(winds=tuple(wl), seeds=seeds, duration=duration, lead_in=lead_in, v_mean=v_mean, k=k)
    check_winds(t, wl, "--winds")
    ctrl = _registered_controller(t, controller, gains)
    res = _run_load_sweep(t, ctrl, settings, controller, transient=as_json)
    if plot is not None:
        from windcontrol.plotting import plot_load_sweep

        plot_load_sweep(res).savefig(plot, dpi=110)
    if as_json:
        _print_json({"turbine": t.name, "controller": controller, "aep_J": res.aep, "aep_MWh": res.aep / 3.6e9,
                     "lifetime_del": res.lifetime, "extremes": res.extremes, "seconds": res.seconds,
                     "per_wind": res.per_wind.to_dict(orient="records")})
        return
    _print_load_sweep(t.name, controller, res, v_mean, k)


#: controller sample time of ``windcontrol loads`` [s]
_LOADS_DT = 0.01


def _openfast_loads(folder: Path, channels: str, m: str, v_mean: float, k: float, as_json: bool) -> None:
    """``loads --openfast-outputs``: statistics, DELs and AEP of OpenFAST runs (no simulation)."""
    from windcontrol.analysis.openfast_loads import openfast_loads
    from windcontrol.errors import ConfigError

    try:
        slopes = [float(x) for x in m.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"--m: expected a comma list of S-N slopes, found {m!r}") from None
    res_of = openfast_loads(folder, [c.strip() for c in channels.split(",") if c.strip()], slopes, v_mean=v_mean, k=k)
    if as_json:
        _print_json(res_of)
        return
    table = Table(title=f"{folder} · DEL per run (N_eq = 1 Hz x duration)")
    keys = list(res_of["runs"][0]["DEL"])
    for col in ("run", "wind [m/s]", *keys):
        table.add_column(col, justify="right")
    for r in res_of["runs"]:
        table.add_row(r["file"], f"{r['wind_mean']:.2f}", *(f"{r['DEL'][key]:.4g}" for key in keys))
    console.print(table)
    console.print(f"AEP over the runs' winds: {res_of['aep_J'] / 3.6e9:.1f} MWh")


def _registered_controller(t: object, name: str, gains: Path | None) -> object:
    """The controller ``name`` of the one controller registry (:mod:`windcontrol.tuning.registry`), built for
    ``t`` at :data:`_LOADS_DT` with its default settings, or with the gain table of ``--gains`` when it takes one."""
    from windcontrol.errors import ConfigError
    from windcontrol.tuning.registry import build_controller, controller_types, get_controller_type

    if name not in controller_types():
        raise ConfigError(f"--controller: expected one of {controller_types()}, found {name!r}")
    ct = get_controller_type(name)
    settings = None  # the entry's defaults
    if gains is not None and "gains" in ct.fields:
        try:
            rows = json.loads(Path(gains).read_text())
            table = tuple(tuple(float(r[c]) for c in ("wind", "kp", "ki", "kd")) for r in rows)
            settings = ct.settings_type(gains=table)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"--gains: expected a JSON list of {{wind, kp, ki, kd}}, found an unreadable file "
                              f"({exc})") from None
    with err_console.status(f"building the {name} controller ({ct.description}) …"):
        return build_controller(name, t, _LOADS_DT, settings, where="--controller")


def _run_load_sweep(t: object, ctrl: object, settings: object, label: str, *, transient: bool) -> object:
    """:func:`windcontrol.studies.loads.load_sweep` with a progress bar on stderr."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from windcontrol.studies.loads import load_sweep

    n = len(settings.winds) * settings.seeds
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=err_console, transient=transient) as prog:
        task = prog.add_task(f"{t.name} · {label}: {len(settings.winds)} winds × {settings.seeds} seeds", total=n)
        return load_sweep(t, ctrl, settings, label=label,
                          progress=lambda done, total: prog.update(task, completed=done))


def _print_load_sweep(name: str, controller: str, res: object, v_mean: float, k: float) -> None:
    """The table of ``windcontrol loads``: DELs, extremes and power per wind; AEP and lifetime DELs."""
    table = Table(title=f"{name} · {controller} · DEL per 600 s (m = 4 tower/shaft, m = 10 blade) [kN m]")
    for col in ("wind [m/s]", "tower", "blade root", "shaft", "tower max", "rpm max", "power [kW]"):
        table.add_column(col, justify="right")
    for _, r in res.per_wind.iterrows():
        table.add_row(f"{r['wind']:g}", f"{r['DEL_tower_base_m4'] / 1e3:.0f}", f"{r['DEL_blade_root_m10'] / 1e3:.0f}",
                      f"{r['DEL_shaft_m4'] / 1e3:.0f}", f"{r['tower_base_max'] / 1e3:.0f}",
                      f"{r['omega_max'] * 60 / (2 * math.pi):.2f}", f"{r['power_mean'] / 1e3:.0f}")
    console.print(table)
    console.print(f"AEP (Weibull mean {v_mean:g} m/s, k = {k:g}): [bold]{res.aep / 3.6e9:.1f} MWh[/bold]; lifetime "
                  f"DEL tower m=4 {res.lifetime['DEL_tower_base_m4'] / 1e3:.0f} kN m, blade m=10 "
                  f"{res.lifetime['DEL_blade_root_m10'] / 1e3:.0f} kN m; batch {res.seconds:.1f} s")


def error_line(exc: BaseException | str) -> str:
    """The one stderr line of an error: ``error: <message>`` with line breaks folded, printed verbatim (no rich
    markup, emoji codes or highlighting: ``4:cat:2`` stays ``4:cat:2``)."""
    return "error: " + " ".join(str(exc).split("\n")).strip() + "\n"


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point: library errors become one line on stderr and exit status 2.

    ``argv`` (default ``sys.argv[1:]``) lets tests run the real entry point in-process.
    """
    try:  # typer >= 0.22 vendors click as typer._click; older ones use click itself
        from typer._click import exceptions as cx
    except ImportError:
        from click import exceptions as cx

    try:
        rc = app(args=argv, prog_name="windcontrol", standalone_mode=False)
    except cx.NoArgsIsHelpError as exc:  # `windcontrol`, `windcontrol campaign`: typer printed the help already
        sys.exit(exc.exit_code)
    except cx.ClickException as exc:  # a usage error (bad option value, unknown command): one line too
        sys.stderr.write(error_line(exc.format_message()))
        sys.exit(exc.exit_code)
    except typer.Abort:
        sys.stderr.write("error: aborted\n")
        sys.exit(130)
    except WindControlError as exc:
        sys.stderr.write(error_line(exc))
        sys.stderr.flush()
        sys.exit(2)
    sys.exit(rc if isinstance(rc, int) else 0)


if __name__ == "__main__":
    main()
