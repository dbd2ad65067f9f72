"""The emulator commands ``windcontrol rig|emulate|estop|reset|tune-compensation`` (issue 10; the CLI layer, moved
out of cli.py unchanged: cli.py registers them on the one ``windcontrol`` app through :func:`register`)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from windcontrol.cli_output import console
from windcontrol.cli_output import print_json as _print_json

__all__ = ["register"]


def rig_cmd(
    virtual: Annotated[bool, typer.Option("--virtual", help="Run the virtual rig (pseudo-terminals).")] = False,
    port_file: Annotated[Path | None, typer.Option(help="Write the port names (JSON) here once open.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the rig's meter noise and faults.")] = 0,
    load: Annotated[float, typer.Option(help="Initial load per phase \\[ohm], one of the load bank.")] = 2.0,
    turbine: Annotated[str, typer.Option(help="Turbine whose rig inertia and generator are simulated.")]
    = "small300w",
    watch_fd: Annotated[int | None, typer.Option(hidden=True, help="Pipe from the parent: stop at its end.")]
    = None,
    parent_pid: Annotated[int | None, typer.Option(hidden=True, help="Stop when this parent process dies.")]
    = None,
    realtime: Annotated[bool, typer.Option(help="Answer at real-time priority, as hardware would (SCHED_FIFO "
                                                "where allowed, else a higher nice priority).")] = True,
) -> None:
    """The virtual rig: DC motor + Mentor II drive + 300 W PMSG + load bank + two SCPI meters on ptys."""
    from windcontrol.emulator.rig import RigParams, serve_virtual_rig, with_load
    from windcontrol.errors import ConfigError
    from windcontrol.models.turbine import load_turbine

    if not virtual:
        raise ConfigError("rig: expected --virtual (the only rig this command runs), found no option")
    params = with_load(RigParams.from_turbine(load_turbine(turbine)), load)

    def ready(names: dict) -> None:
        for role in ("drive", "current_meter", "voltage_meter", "control"):
            console.print(f"{role}: {names[role]}")
        sys.stdout.flush()

    if realtime:
        from windcontrol.emulator.supervision import realtime_priority

        realtime_priority()
    serve_virtual_rig(params, port_file, seed=seed, on_ready=ready, watch_fd=watch_fd, parent_pid=parent_pid)


def emulate_cmd(
    turbine: Annotated[str, typer.Option(help="Shipped turbine name or turbine file.")] = "small300w",
    rig: Annotated[str, typer.Option(help="'virtual' or a port file (JSON: drive, current_meter, "
                                          "voltage_meter).")] = "virtual",
    http: Annotated[str, typer.Option(help="Dashboard HOST:PORT.")] = "127.0.0.1:8050",
    wind: Annotated[float, typer.Option(help="Initial wind speed \\[m/s].")] = 9.0,
    rate: Annotated[float, typer.Option(help="Loop rate \\[Hz] (1–1000).")] = 100.0,
    inertia: Annotated[bool, typer.Option(help="Inertia emulation.")] = True,
    compensation: Annotated[bool, typer.Option(help="Active friction compensation (PI).")] = True,
    log: Annotated[Path | None, typer.Option(help="CSV log of the loop signals (SI units).")] = None,
    token: Annotated[str | None, typer.Option(help="Token the page must send (required off 127.0.0.1).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the virtual rig.")] = 0,
    log_dir: Annotated[Path | None, typer.Option(help="Folder of the logs started from the page (Parquet; "
                                                      "default ./emulator-logs).")] = None,
    io_timeout: Annotated[float | None, typer.Option(help="Reply deadline of one device exchange \\[s] "
                                                          "(default 0.4 period, at most 20 ms).")] = None,
    kp: Annotated[float, typer.Option(help="Compensation PI gain \\[-] (see tune-compensation).")] = 0.2,
    ki: Annotated[float, typer.Option(help="Compensation PI integral gain \\[1/s].")] = 20.0,
    realtime: Annotated[bool, typer.Option(help="Run the loop process at real-time priority (SCHED_FIFO where "
                                                "allowed, else a higher nice priority).")] = True,
) -> None:
    """Real-time turbine emulator with its operator page (loop and rig in their own processes).

    Ctrl-C or SIGTERM runs the clean shutdown: torque reference 0, logs closed, rig stopped.
    """
    from windcontrol.emulator.loop import EmulatorConfig
    from windcontrol.emulator.session import run_emulate
    from windcontrol.errors import ConfigError

    if not 1.0 <= rate <= 1000.0:
        raise ConfigError(f"--rate: expected 1–1000 Hz, found {rate:g}")
    if not (wind >= 0.0 and wind < float("inf")):  # the upper bound (cut-out) once the turbine is read
        raise ConfigError(f"--wind: expected a wind speed ≥ 0 m/s, found {wind:g}")
    cfg = EmulatorConfig(period=1.0 / rate, wind=wind, inertia_emulation=inertia, compensation=compensation,
                         io_timeout=io_timeout, kp=kp, ki=ki, realtime=realtime)

    def ready(info: dict) -> None:
        rig_info = f"  rig pid {info['rig_pid']} control {info['ports']['control']}" if info.get("rig_pid") else ""
        console.print(f"dashboard: {info['url']}  loop pid {info['loop_pid']}  drive {info['ports']['drive']}"
                      + rig_info, markup=False, highlight=False, soft_wrap=True)
        sys.stdout.flush()

    run_emulate(turbine, rig, http, config=cfg, log_path=log, token=token, seed=seed, on_ready=ready,
                log_dir=log_dir)


def estop_cmd(
    http: Annotated[str, typer.Option(help="Dashboard HOST:PORT of the running emulator.")] = "127.0.0.1:8050",
    token: Annotated[str | None, typer.Option(help="The dashboard's token, if it has one.")] = None,
    timeout: Annotated[float, typer.Option(help="Deadline for the loop to report the trip \\[s].")] = 5.0,
) -> None:
    """Emergency stop of a running `windcontrol emulate` (torque reference 0, latched trip) through its dashboard."""
    from windcontrol.emulator.session import send_estop

    sample = send_estop(http, token, timeout)
    console.print(f"e-stop latched: {sample.get('trip_message') or sample.get('trip_cause')}", markup=False,
                  highlight=False)


def reset_cmd(
    http: Annotated[str, typer.Option(help="Dashboard HOST:PORT of the running emulator.")] = "127.0.0.1:8050",
    token: Annotated[str | None, typer.Option(help="The dashboard's token, if it has one.")] = None,
    timeout: Annotated[float, typer.Option(help="Deadline for the loop to report the trip cleared \\[s].")] = 5.0,
) -> None:
    """Clear a latched trip of a running `windcontrol emulate` through its dashboard (refused while the cause
    persists; the loop then stays tripped and the reason is printed)."""
    from windcontrol.emulator.session import send_reset

    sample = send_reset(http, token, timeout)
    console.print(f"trip cleared: wind {sample.get('wind')} m/s", markup=False, highlight=False)


def tune_compensation_cmd(
    turbine: Annotated[str, typer.Option(help="Shipped turbine name or turbine file.")] = "small300w",
    rig: Annotated[str, typer.Option(help="'virtual' or a port file (JSON: drive, current_meter, "
                                          "voltage_meter).")] = "virtual",
    wind: Annotated[float, typer.Option(help="Wind speed of the experiment \\[m/s].")] = 9.0,
    load: Annotated[float, typer.Option(help="Load per phase \\[ohm] (virtual rig: set before each trial).")] = 2.0,
    rule: Annotated[str, typer.Option(help="tyreus-luyben or ziegler-nichols.")] = "tyreus-luyben",
    kp_start: Annotated[float, typer.Option(help="First proportional gain \\[-].")] = 0.5,
    kp_factor: Annotated[float, typer.Option(help="Ramp factor between trials \\[-].")] = 1.4,
    kp_max: Annotated[float, typer.Option(help="Largest gain tried \\[-].")] = 40.0,
    inertia: Annotated[bool, typer.Option(help="Inertia emulation during the experiment.")] = True,
    seed: Annotated[int, typer.Option(help="Seed of the virtual rig.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object (SI units).")] = False,
) -> None:
    """Tune the emulator's compensation PI on the rig: Kp ramp until the torque error oscillates, then Ki.

    One line per trial, then the gains; the result goes into `windcontrol emulate` as the loop's kp/ki.
    JSON (SI): kp \\[-], ki \\[1/s], ku \\[-], tu \\[s], rule, trials, verification.
    """
    import tempfile

    from windcontrol.emulator.rig import RigControl
    from windcontrol.emulator.session import read_port_file, start_virtual_rig, stop_process
    from windcontrol.emulator.tuning import TuningSettings, tune_compensation

    settings = TuningSettings(wind=wind, load=load, rule=rule, kp_start=kp_start, kp_factor=kp_factor,
                              kp_max=kp_max, inertia_emulation=inertia)
    say = (lambda text: None) if as_json else \
        (lambda text: console.print(text, markup=False, highlight=False, soft_wrap=True))
    with tempfile.TemporaryDirectory(prefix="windcontrol-tune-") as tmp:
        proc = ctl = None
        try:
            if rig == "virtual":
                proc, ports = start_virtual_rig(Path(tmp) / "ports.json", seed=seed, load=load)
                ctl = RigControl(ports["control"])
            else:
                ports = read_port_file(rig)
            result = tune_compensation(turbine, ports, settings, rig_control=ctl, progress=say)
        finally:
            if ctl is not None:
                ctl.close()
            if proc is not None:
                stop_process(proc)
    if as_json:
        _print_json(result.summary())
        return
    console.print(f"Kp = {result.kp:.4g}, Ki = {result.ki:.4g} 1/s (Ku = {result.ku:.4g}, "
                  f"Tu = {result.tu * 1e3:.1f} ms, {result.rule})", markup=False, highlight=False)


def register(app: typer.Typer) -> None:
    """Register the emulator commands on ``app`` (the one ``windcontrol`` app), under their command-line names."""
    app.command("rig")(rig_cmd)
    app.command("emulate")(emulate_cmd)
    app.command("estop")(estop_cmd)
    app.command("reset")(reset_cmd)
    app.command("tune-compensation")(tune_compensation_cmd)
