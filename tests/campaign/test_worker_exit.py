"""``kill -9`` of a campaign runner (issue 19, point 4): its worker processes exit (none left after 5 s), with the
local process pool and with a real Dask ``LocalCluster`` (its worker processes are the runner's children too),
``status`` shows no batch as running, and a resume completes every case exactly once."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from windcontrol.campaign import CampaignStore, LocalExecutor, run_campaign
from windcontrol.cli import main

RUNNER = textwrap.dedent("""\
    import sys, time
    from windcontrol.campaign import DaskExecutor, LocalExecutor, run_campaign

    def slow(p):  # a slow consumer: the runner is still alive, with its workers, when the kill lands
        time.sleep(1.0)

    if __name__ == "__main__":  # spawned workers import this file too
        if sys.argv[3] == "dask":  # a real dask.distributed LocalCluster, worker processes on 127.0.0.1
            from distributed import Client, LocalCluster
            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=None)
            executor = DaskExecutor(Client(cluster))
        else:
            executor = LocalExecutor(workers=2)
        run_campaign(sys.argv[1], sys.argv[2], executor=executor, progress=slow)
    """)


def _children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (from /proc: the real process table, no helper library)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _done_batches(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(db, timeout=1.0) as conn:
            return conn.execute("SELECT COUNT(*) FROM batches WHERE status = 'done'").fetchone()[0]
    except sqlite3.OperationalError:  # tables not created yet
        return 0


@pytest.mark.parametrize("executor", ["local", "dask"])
def test_kill_9_of_the_runner_leaves_no_worker_and_resume_completes(tmp_path: Path, tiny_file: Path,
                                                                    runner_env: dict[str, str], capsys,
                                                                    executor: str) -> None:
    out = tmp_path / "out"
    script = tmp_path / "runner.py"
    script.write_text(RUNNER)
    proc = subprocess.Popen([sys.executable, str(script), str(tiny_file), str(out), executor], env=runner_env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 600  # generous: worker start-up and compile under load
        while _done_batches(out / "catalogue.sqlite") < 1 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.05)
        # the pool's workers: spawned interpreters (the resource tracker is a child too, but not a worker)
        workers = [c for c in _children(proc.pid) if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]
        assert len(workers) == 2, workers
        os.kill(proc.pid, signal.SIGKILL)  # the runner only, as `kill -9 PID` does: not its process group
        proc.wait(timeout=30)
        t0 = time.monotonic()
        while any(_alive(w) for w in workers) and time.monotonic() - t0 < 5.0:
            time.sleep(0.05)
        left = [w for w in workers if _alive(w)]
        assert left == [], f"workers {left} still alive 5 s after the runner died"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
        for w in workers:  # never leave our own test's orphans behind, whatever failed
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    st = CampaignStore.open(out)
    assert 2 <= st.counts()["done"] < 10  # killed mid-way; the catalogue still says some batches are 'running'
    assert st.counts()["running"] > 0 and not st.runner_alive()
    with pytest.raises(SystemExit) as e:
        main(["campaign", "status", str(out), "--json"])
    obj = json.loads(capsys.readouterr().out)
    assert e.value.code == 0 and obj["batches"]["running"] == 0 and obj["cases"]["running"] == 0
    assert obj["stale_running"] > 0 and obj["cases"]["pending"] + obj["cases"]["done"] == 10

    s = run_campaign(tiny_file, out, executor=LocalExecutor(workers=0))  # the resume
    assert s.counts == {"pending": 0, "running": 0, "done": 10, "failed": 0, "total": 10}
    ids = [i for f in sorted((out / "results").iterdir()) for i in pq.read_table(f).column("case_id").to_pylist()]
    assert sorted(ids) == list(range(10))  # exactly once across all parts
    assert CampaignStore.open(out).verify() == []
