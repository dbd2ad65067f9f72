"""SIGKILL the runner process mid-way, resume with the CLI: every case done exactly once, every file readable."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow.parquet as pq

from windcontrol.campaign import CampaignStore

RUNNER = textwrap.dedent("""\
    import sys, time
    from windcontrol.campaign import LocalExecutor, run_campaign

    def slow(p):  # a slow consumer, so that the kill lands between and during batches
        time.sleep(0.25)

    run_campaign(sys.argv[1], sys.argv[2], executor=LocalExecutor(workers=0), progress=slow)
    """)


def _done_batches(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(db, timeout=1.0) as conn:
            return conn.execute("SELECT COUNT(*) FROM batches WHERE status = 'done'").fetchone()[0]
    except sqlite3.OperationalError:  # tables not created yet
        return 0


def test_sigkill_mid_way_then_resume_completes_every_case_once(tmp_path: Path, tiny_file: Path,
                                                               runner_env: dict[str, str]) -> None:
    out = tmp_path / "out"
    script = tmp_path / "runner.py"
    script.write_text(RUNNER)
    proc = subprocess.Popen([sys.executable, str(script), str(tiny_file), str(out)], env=runner_env,
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while _done_batches(out / "catalogue.sqlite") < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    st = CampaignStore.open(out)
    done_before = st.counts()["done"]
    assert 4 <= done_before < 10  # killed mid-way

    r = subprocess.run([sys.executable, "-m", "windcontrol.cli", "campaign", "run", str(tiny_file), "--out", str(out),
                        "--workers", "0"], env=runner_env, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    st = CampaignStore.open(out)
    assert st.counts() == {"pending": 0, "running": 0, "done": 10, "failed": 0, "total": 10}
    ids = []
    for f in sorted((out / "results").iterdir()):
        assert not f.name.startswith("."), f"stale temporary file {f}"
        ids += pq.read_table(f).column("case_id").to_pylist()
    assert sorted(ids) == list(range(10))  # exactly once across all batch files
    for f in (out / "timeseries").iterdir():
        assert pq.read_table(f).num_rows > 0
    assert st.verify() == []
    with sqlite3.connect(out / "catalogue.sqlite") as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    assert len(st.sessions()) == 2
    assert sum(b.attempts for b in st.batches()) >= 5
    r = subprocess.run([sys.executable, "-m", "windcontrol.cli", "campaign", "status", str(out)], env=runner_env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "all read back" in r.stdout
