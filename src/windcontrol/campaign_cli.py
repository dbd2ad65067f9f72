"""The ``windcontrol campaign run|status|report`` commands (the CLI layer; moved out of cli.py unchanged, which
registers ``campaign_app`` on the one ``windcontrol`` app as ``campaign``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from windcontrol.cli_output import console, err_console
from windcontrol.cli_output import print_json as _print_json

__all__ = ["campaign_app"]

campaign_app = typer.Typer(add_completion=False, no_args_is_help=True,
                           help="Load-case campaigns: declarative sweeps, a result store, local or Dask execution.")


def _campaign_executor(out: Path, scheduler: str | None, local_cluster: int | None, workers: int | None):
    """(executor, closer): the executor the options ask for and a function that releases what it started."""
    from windcontrol.campaign import DaskExecutor, LocalExecutor
    from windcontrol.errors import ConfigError

    if scheduler is not None and local_cluster is not None:
        raise ConfigError("--scheduler, --local-cluster: expected at most one of them, found both")
    if local_cluster is not None and local_cluster < 1:
        raise ConfigError(f"--local-cluster: expected a positive number of workers, found {local_cluster}")
    if workers is not None and workers < 0:
        raise ConfigError(f"--workers: expected a non-negative number of processes, found {workers}")
    if workers is not None and (scheduler is not None or local_cluster is not None):
        raise ConfigError("--workers: expected it only for local execution (without --scheduler or "
                          "--local-cluster), found both")
    if scheduler is None and local_cluster is None:
        import os

        n = min(2, os.cpu_count() or 1) if workers is None else workers
        return LocalExecutor(workers=n, compilation_cache=out / ".jax-cache"), lambda: None
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"--scheduler: expected a reachable Dask scheduler, found none at {scheduler!r} "
                              f"({exc})") from exc
        return DaskExecutor(client), client.close
    cluster = LocalCluster(n_workers=local_cluster, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    client = Client(cluster)

    def close() -> None:
        client.close()
        cluster.close()

    return DaskExecutor(client), close


@campaign_app.command("run")
def campaign_run_cmd(
    file: Annotated[Path, typer.Argument(help="Campaign file (TOML).")],
    out: Annotated[Path, typer.Option("--out", help="Result folder (created; an existing one of the same campaign "
                                                    "is resumed: finished cases are skipped).")],
    scheduler: Annotated[str | None, typer.Option(help="Address of a Dask scheduler, e.g. tcp://host:8786.")]
    = None,
    local_cluster: Annotated[int | None, typer.Option(help="Start a dask.distributed LocalCluster with N worker "
                                                           "processes on this machine.")] = None,
    workers: Annotated[int | None, typer.Option(help="Local execution (default): number of worker processes "
                                                     "(0 = in this process; default min(2, CPUs)).")] = None,
    retry_failed: Annotated[bool, typer.Option(help="Also rerun batches that failed earlier.")] = False,
) -> None:
    """Run or resume a campaign: batches of vmapped cases, progress with rate and ETA; Ctrl-C keeps finished
    results (rerun the same command to resume)."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from windcontrol.campaign import load_campaign, run_plan
    from windcontrol.report import writable_folder

    camp, text = load_campaign(file)  # validated before any cluster starts
    writable_folder(out, "--out")  # so is the result folder (created), before any worker starts
    executor, close = _campaign_executor(out, scheduler, local_cluster, workers)
    try:
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TextColumn("ETA"),
                      TimeRemainingColumn(), console=err_console) as prog:
            task = prog.add_task(f"{camp.name} [{executor.description}]", total=None, rate="")

            def on_progress(p) -> None:
                prog.update(task, total=p.total, completed=p.done,
                            rate=f"{p.rate_per_min:.1f} runs/min" + (f", {p.failed} failed" if p.failed else ""))

            summary = run_plan(camp, text, out, executor=executor, progress=on_progress, retry_failed=retry_failed)
    except KeyboardInterrupt:
        from windcontrol.campaign import CampaignStore

        c = CampaignStore.open(out).counts() if (out / "campaign.json").exists() else {"done": 0, "total": 0}
        err_console.print(f"interrupted: {c['done']} of {c['total']} cases done and kept in {out}; run the same "
                          "command to resume", markup=False, highlight=False)
        raise typer.Exit(130) from None
    finally:
        close()
    c = summary.counts
    console.print(f"{c['done']} of {c['total']} cases done ({c['failed']} failed) in {summary.wall_s:.1f} s; "
                  f"results: [bold]{out}[/bold]")
    if c["failed"]:
        raise typer.Exit(1)


@campaign_app.command("status")
def campaign_status_cmd(
    folder: Annotated[Path, typer.Argument(help="Campaign result folder.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    record_checksums: Annotated[bool, typer.Option(
        "--record-checksums", help="First record the SHA-256 of result files that have none (stores written "
                                   "before checksums existed) and read back whole with their cases.")] = False,
) -> None:
    """Cases and batches by status, sessions, failures, and an integrity check of the store: the catalogue against
    the campaign, every result file against its SHA-256 and cases. Exit status 1 when it lists problems."""
    from windcontrol.campaign import CampaignStore

    store = CampaignStore.open(folder)
    recorded = [str(p) for p in store.record_missing_checksums()] if record_checksums else []
    st = store.status()
    counts = st["cases"]
    failed = [{"batch_id": b.batch_id, "error": b.error} for b in store.batches() if b.status == "failed"]
    problems = store.verify()
    obj = {"campaign": store.campaign.name, "cases": counts, "batches": st["batches"],
           "stale_running": st["stale_running"], "sessions": store.sessions(), "failed": failed,
           "problems": problems, "checksums_recorded": recorded}
    if as_json:
        _print_json(obj)
    else:
        _print_status(store, folder, obj)
    if problems:
        raise typer.Exit(1)


def _print_status(store, folder: Path, obj: dict) -> None:
    counts = obj["cases"]
    table = Table(title=f"campaign {store.campaign.name} · {folder}")
    for col in ("status", "cases", "batches"):
        table.add_column(col, justify="right")
    for s in ("done", "pending", "running", "failed"):
        table.add_row(s, str(counts[s]), str(obj["batches"][s]))
    table.add_row("total", str(counts["total"]), str(sum(obj["batches"].values())))
    console.print(table)
    plain = dict(markup=False, highlight=False, emoji=False, soft_wrap=True)
    console.print(f"{len(obj['sessions'])} session(s): " + "; ".join(s["executor"] for s in obj["sessions"]), **plain)
    if obj["stale_running"]:
        console.print(f"{obj['stale_running']} batch(es) left running by a runner that is gone: counted pending "
                      "(run the campaign again to resume)", **plain)
    for f in obj["failed"]:
        console.print(f"batch {f['batch_id']} failed: {f['error']}", **plain)
    for path in obj["checksums_recorded"]:
        console.print(f"checksum recorded: {path}", **plain)
    if not obj["problems"]:
        console.print("files: all read back, checksums and catalogue verified", **plain)
    for p in obj["problems"]:
        console.print(f"problem: {p}", **plain)


@campaign_app.command("report")
def campaign_report_cmd(
    folder: Annotated[Path, typer.Argument(help="Campaign result folder.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print lifetime DELs and AEP as JSON.")] = False,
) -> None:
    """Aggregate statistics, lifetime DELs and AEP into tables, plots and DIR/report/report.html."""
    from windcontrol.campaign.report import campaign_report

    tables, path = campaign_report(folder)
    if as_json:
        _print_json({"lifetime_del": tables.lifetime_del.to_dict("records"), "aep": tables.aep.to_dict("records"),
                     "weights": tables.weights_note, "report": str(path)})
        return
    for title, df in (("Lifetime DELs", tables.lifetime_del), ("AEP [MWh]", tables.aep)):
        if df.empty:
            continue
        table = Table(title=title)
        for col in df.columns:
            table.add_column(str(col), justify="right")
        for row in df.itertuples(index=False):
            table.add_row(*[f"{v:.5g}" if isinstance(v, float) else str(v) for v in row])
        console.print(table)
    console.print(f"Report: [bold]{path}[/bold]")
