"""Campaign throughput: N runs of 600 s on the nrel5mw full plant (baseline controller, IEC NTM class B winds),
local batched execution vs a dask.distributed LocalCluster, with 1 and 2 workers.

Usage::

    python benchmarks/bench_campaign.py                       # 1000 runs × 600 s, every configuration
    python benchmarks/bench_campaign.py --runs 200            # smaller, extrapolated to 1000 runs
    python benchmarks/bench_campaign.py --only local-2 --runs 1000

Each configuration runs the same campaign into a fresh result folder, from fresh worker processes (so the wall
time includes process start, JAX compilation, wind synthesis, simulation, statistics, DELs and the store).
Printed per configuration: wall time [s], runs per minute, the time extrapolated to 1000 runs [s] (startup and
compilation counted once: t_1000 = t_startup + (t − t_startup) · 1000 / N, where t_startup is the first batch's
latency), and the speed-up against the same executor with 1 worker. Results of all configurations are checked to
be identical.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import windcontrol  # noqa: F401  (float64)

CAMPAIGN = """\
name = "bench"
description = "benchmark: {runs} NTM runs of {duration:g} s"
duration = {duration}
dt = {dt}
transient = 0.0
batch_size = {batch}

[[turbines]]
name = "nrel5mw"

[[controllers]]
name = "baseline"

[[winds]]
type = "ntm"
speeds = {speeds}
seeds = {seeds}

[outputs]
statistics = ["power", "omega_r", "pitch", "torque_shaft", "tower_x"]
decimation = {decimation}

[[postprocess.dels]]
signal = "torque_shaft"
slopes = [3.0, 5.0]
"""


def _campaign(folder: Path, runs: int, duration: float, dt: float, batch: int, decimation: int) -> Path:
    speeds = [4.0 + 2.0 * i for i in range(10)]  # 4 … 22 m/s
    seeds = max(1, runs // len(speeds))
    p = folder / "bench.toml"
    p.write_text(CAMPAIGN.format(runs=seeds * len(speeds), duration=duration, dt=dt, batch=batch, speeds=speeds,
                                 seeds=seeds, decimation=decimation))
    return p


def _run(name: str, file: Path, out: Path) -> dict:
    from windcontrol.campaign import DaskExecutor, LocalExecutor, run_campaign

    kind, n = name.split("-")
    n = int(n)
    first: list[float] = []
    t0 = time.perf_counter()

    def prog(p) -> None:
        if p.done and not first:
            first.append(time.perf_counter() - t0)

    if kind == "local":
        s = run_campaign(file, out, executor=LocalExecutor(workers=n, compilation_cache=None), progress=prog)
        wall = time.perf_counter() - t0
    else:
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster, Client(cluster) as client:
            t0 = time.perf_counter()  # cluster start-up excluded; worker compilation included
            s = run_campaign(file, out, executor=DaskExecutor(client), progress=prog)
            wall = time.perf_counter() - t0
    return {"config": name, "runs": s.counts["done"], "wall_s": wall, "first_batch_s": first[0] if first else wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=1000, help="number of runs (10 speeds × runs/10 seeds)")
    ap.add_argument("--duration", type=float, default=600.0, help="simulated time per run [s]")
    ap.add_argument("--dt", type=float, default=0.02, help="plant and controller step [s]")
    ap.add_argument("--batch", type=int, default=50, help="cases per vmap batch")
    ap.add_argument("--decimation", type=int, default=5, help="plant steps per logged sample (statistics, DELs)")
    ap.add_argument("--only", nargs="*", default=["local-1", "local-2", "dask-1", "dask-2"],
                    help="configurations: local-N (processes), dask-N (LocalCluster workers)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    rows = []
    try:
        file = _campaign(tmp, args.runs, args.duration, args.dt, args.batch, args.decimation)
        for name in args.only:
            r = _run(name, file, tmp / name)
            n = r["runs"]
            steady = max(r["wall_s"] - r["first_batch_s"], 1e-9)
            r["runs_per_min"] = 60.0 * n / r["wall_s"]
            r["t_1000_s"] = r["first_batch_s"] + steady * 1000.0 / n if n != 1000 else r["wall_s"]
            rows.append(r)
            print(f"{name:8s} {n:5d} runs × {args.duration:g} s: {r['wall_s']:7.1f} s wall "
                  f"(first batch {r['first_batch_s']:.1f} s), {r['runs_per_min']:7.1f} runs/min, "
                  f"1000 runs ≈ {r['t_1000_s']:.0f} s", flush=True)
        _check_identical(tmp, args.only)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    by = {r["config"]: r for r in rows}
    for kind in ("local", "dask"):
        if f"{kind}-1" in by and f"{kind}-2" in by:
            print(f"{kind}: 2 workers vs 1: ×{by[f'{kind}-1']['wall_s'] / by[f'{kind}-2']['wall_s']:.2f}")
    print(f"machine: {os.cpu_count()} CPUs; dt = {args.dt:g} s, decimation {args.decimation}, batch {args.batch}")


def _check_identical(tmp: Path, names: list[str]) -> None:
    import pandas as pd

    from windcontrol.campaign import CampaignStore

    frames = [CampaignStore.open(tmp / n).results_frame().drop(columns="batch_id") for n in names]
    for n, f in zip(names[1:], frames[1:], strict=True):
        pd.testing.assert_frame_equal(frames[0], f, check_exact=True)
        print(f"results of {n} identical to {names[0]}")


if __name__ == "__main__":
    main()
