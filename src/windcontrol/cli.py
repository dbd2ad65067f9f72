"""The ``windcontrol`` command line. Rich output lives here only; the library never prints.

Errors from the library (``WindControlError``) are printed as one line on stderr with exit status 2.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from windcontrol.errors import WindControlError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="windcontrol: model, identify, estimate and control variable-speed wind turbines.")
console = Console()
err_console = Console(stderr=True)


def _print_json(obj: object) -> None:
    sys.stdout.write(json.dumps(obj, indent=None, default=float) + "\n")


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
    name_or_path: Annotated[str, typer.Argument(help="Shipped turbine name or path to a TOML file.")],
    variant: Annotated[str | None, typer.Option(help="Variant in the file (e.g. 'a-priori').")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object (SI units).")] = False,
) -> None:
    """Show one turbine: geometry, cp maximum, region-2 gain and drive-train modes (γ = 0, converter)."""
    from windcontrol.models.turbine import load_turbine

    s = load_turbine(name_or_path, variant=variant).summary()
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
    from windcontrol.models.turbine import list_turbines, load_turbine

    for name in list_turbines():
        _print_turbine(load_turbine(name).summary())
    try:
        from windcontrol.studies import novak1995  # noqa: F401
    except ImportError:
        console.print("[yellow]The Novak study is not available in this build.[/yellow]")
        return
    _run_novak(out, quick=False, seed=1)


def _run_novak(out: Path, quick: bool, seed: int) -> None:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from windcontrol.studies import novak1995

    settings = novak1995.NovakSettings.quick(seed=seed) if quick else novak1995.NovakSettings(seed=seed)
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(), console=console) as prog:
        task = prog.add_task("Novak 1995 study", total=len(novak1995.STAGES))

        def on_stage(name: str) -> None:
            prog.update(task, advance=1, description=f"Novak 1995: {name}")

        result = novak1995.run(settings, out, progress=on_stage)
    console.print(f"Report: [bold]{result.report_path}[/bold]")


@app.command("study")
def study_cmd(
    name: Annotated[str, typer.Argument(help="Study name: novak1995.")],
    out: Annotated[Path, typer.Option(help="Output folder (created).")] = Path("study-out"),
    seed: Annotated[int, typer.Option(help="Seed of every random draw.")] = 1,
    quick: Annotated[bool, typer.Option(help="Reduced sizes (seconds instead of minutes).")] = False,
) -> None:
    """Run an end-to-end study and write its report."""
    from windcontrol.errors import ConfigError

    if name != "novak1995":
        raise ConfigError(f"study: expected one of ['novak1995'], found {name!r}")
    _run_novak(out, quick=quick, seed=seed)


def main() -> None:
    """Console-script entry point: library errors become one line on stderr and exit status 2."""
    try:
        app(standalone_mode=True)
    except WindControlError as exc:
        err_console.print(f"error: {exc}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
