"""Execution on real processes: local batches vs a real LocalCluster (identical results), a worker killed during
a batch (retried, nothing lost), and the status/report commands on the stores."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from windcontrol.campaign import CampaignStore, DaskExecutor, LocalExecutor, run_campaign
from windcontrol.cli import app


def _values(folder: Path) -> pd.DataFrame:
    return CampaignStore.open(folder).results_frame()


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory, tiny_text: str) -> Path:
    d = tmp_path_factory.mktemp("local")
    f = d / "tiny.toml"
    f.write_text(tiny_text)
    seen = []
    s = run_campaign(f, d / "out", executor=LocalExecutor(workers=2), progress=seen.append)
    assert s.counts["done"] == 10 and s.batches_run == 5
    assert [p.done for p in seen] == [0, 2, 4, 6, 8, 10] and seen[-1].eta_s == 0.0 and seen[-1].rate_per_min > 0
    return d / "out"


def test_worker_killed_during_a_batch_is_retried(dask_client, local_run: Path, tiny_file: Path,
                                                 tmp_path: Path) -> None:
    client = dask_client
    pids = client.run(os.getpid)
    out = tmp_path / "killed"
    box: dict = {}

    def runner() -> None:
        try:
            box["summary"] = run_campaign(tiny_file, out, executor=DaskExecutor(client))
        except BaseException as exc:  # noqa: B036  (re-raised in the test thread below)
            box["error"] = exc

    th = threading.Thread(target=runner, daemon=True)
    th.start()
    victim = None
    deadline = time.monotonic() + 90
    while victim is None and time.monotonic() < deadline:
        for addr, ks in client.processing().items():
            ks = [k for k in ks if "windcontrol-batch" in str(k)]
            if ks and addr in pids:
                victim = addr
                break
        time.sleep(0.02)
    assert victim is not None, "no batch started on the cluster"
    os.kill(pids[victim], signal.SIGKILL)  # the worker process dies in the middle of its batch
    th.join(timeout=180)
    assert not th.is_alive()
    if "error" in box:
        raise box["error"]
    assert box["summary"].counts["done"] == 10
    client.wait_for_workers(2, timeout=60)
    assert pids[victim] not in client.run(os.getpid).values()  # the nanny replaced the killed process
    st = CampaignStore.open(out)
    assert st.verify() == [] and st.counts()["done"] == 10
    pd.testing.assert_frame_equal(_values(out).drop(columns="batch_id"), _values(local_run).drop(columns="batch_id"),
                                  check_exact=True)


def test_local_and_local_cluster_give_identical_results(dask_client, local_run: Path, tiny_file: Path,
                                                        tmp_path: Path) -> None:
    out = tmp_path / "cluster"
    s = run_campaign(tiny_file, out, executor=DaskExecutor(dask_client))
    assert s.counts["done"] == 10 and s.executor.startswith("dask (tcp://127.0.0.1:")
    a, b = _values(local_run), _values(out)
    assert a["case_id"].tolist() == list(range(10))
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    sa, sb = CampaignStore.open(local_run), CampaignStore.open(out)
    for case in (0, 7):
        pd.testing.assert_frame_equal(sa.timeseries_frame(case), sb.timeseries_frame(case), check_exact=True)
    # a second run of a finished campaign does nothing
    again = run_campaign(tiny_file, out, executor=DaskExecutor(dask_client))
    assert again.batches_run == 0 and again.counts["done"] == 10


def test_status_and_report_commands(local_run: Path) -> None:
    r = CliRunner().invoke(app, ["campaign", "status", str(local_run), "--json"])
    assert r.exit_code == 0, r.output
    import json

    obj = json.loads(r.stdout)
    assert obj["cases"]["done"] == 10 and obj["batches"]["done"] == 5 and obj["problems"] == []
    r = CliRunner().invoke(app, ["campaign", "report", str(local_run), "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.stdout)
    assert len(rep["lifetime_del"]) == 2 and len(rep["aep"]) == 2
    ld = rep["lifetime_del"][0]
    assert ld["del_torque_shaft_m3"] > 0 and ld["del_torque_shaft_m5_ratio"] == 1.0
    assert 0.5 < rep["aep"][1]["aep_ratio"] < 2.0 and rep["aep"][0]["aep_MWh"] > 1000
    html = Path(rep["report"]).read_text()
    assert "Lifetime damage-equivalent loads" in html and "fig-power_curve" in html
    assert (local_run / "report" / "statistics.csv").exists()
