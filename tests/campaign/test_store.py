"""The result store with real SQLite and Parquet files: atomic batches, crash recovery, exactly-once results."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pandas as pd
import pytest

from windcontrol.campaign import CampaignStore, expand_cases, load_campaign
from windcontrol.campaign.store import write_parquet_atomic
from windcontrol.errors import ConfigError, DataError


def _rows(ids: list[int]) -> pd.DataFrame:
    return pd.DataFrame({"case_id": ids, "power_mean": [1.0e6 + i for i in ids]})


@pytest.fixture
def store(tmp_path: Path, tiny_file: Path) -> tuple[CampaignStore, list[int]]:
    camp, text = load_campaign(tiny_file)
    cases = expand_cases(camp)
    batch_of = [c.case_id // 2 for c in cases]
    return CampaignStore.create(tmp_path / "out", camp, text, cases, batch_of, "test"), batch_of


def test_commit_and_read_back(store) -> None:
    st, batch_of = store
    assert st.counts() == {"pending": 10, "running": 0, "done": 0, "failed": 0, "total": 10}
    assert (st.folder / "campaign.toml").read_text() == (st.folder.parent / "tiny.toml").read_text()
    st.mark_running([0, 1])
    assert st.counts()["running"] == 4
    st.commit_batch(0, _rows([0, 1]), None, "here:1", 0.1)
    st.fail_batch(1, "SimulationError: diverged", "here:1")
    assert st.counts() == {"pending": 6, "running": 0, "done": 2, "failed": 2, "total": 10}
    assert st.todo() == [2, 3, 4] and st.todo(retry_failed=True) == [1, 2, 3, 4]
    df = st.results_frame()
    assert df["case_id"].tolist() == [0, 1] and df["wind_type"].tolist() == ["ntm", "ntm"]
    assert st.verify() == []
    with pytest.raises(DataError, match=r"batch 2: expected results for cases \[4, 5\], found \[4\]"):
        st.commit_batch(2, _rows([4]), None, "here:1", 0.1)


def test_crash_between_rename_and_commit_and_stale_temp_files(store, tiny_file: Path) -> None:
    """A runner killed after a batch file was renamed but before its transaction, or while writing a temporary
    file: on reopen the temporary file is gone, the batch is pending, and its rerun leaves each case once."""
    st, batch_of = store
    st.commit_batch(0, _rows([0, 1]), None, "w", 0.1)
    st.mark_running([1, 2])
    write_parquet_atomic(_rows([2, 3]), st.results_dir / "batch-00001.parquet")  # renamed, never committed
    stale = st.results_dir / ".batch-00002.parquet.tmp-999"
    stale.write_bytes(b"PAR1 half a file")
    camp, text = load_campaign(tiny_file)
    st2 = CampaignStore.create(st.folder, camp, text, expand_cases(camp), batch_of, "resume")
    assert not stale.exists()
    assert st2.counts()["running"] == 0 and st2.todo() == [1, 2, 3, 4]
    for b in st2.todo():
        st2.commit_batch(b, _rows([2 * b, 2 * b + 1]), None, "w", 0.1)
    df = st2.results_frame()
    assert df["case_id"].tolist() == list(range(10))
    assert st2.verify() == [] and len(st2.sessions()) == 2
    with sqlite3.connect(st2.db_path) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone() == ("ok",)


def test_unreadable_done_file_is_requeued(store, tiny_file: Path) -> None:
    st, batch_of = store
    st.commit_batch(0, _rows([0, 1]), None, "w", 0.1)
    (st.results_dir / "batch-00000.parquet").write_bytes(b"garbage")
    assert "expected a readable Parquet file" in st.verify()[0]
    camp, text = load_campaign(tiny_file)
    st2 = CampaignStore.create(st.folder, camp, text, expand_cases(camp), batch_of, "resume")
    assert st2.todo() == [0, 1, 2, 3, 4] and st2.counts()["done"] == 0


def test_other_campaign_in_the_folder_is_refused(store, tmp_path: Path, tiny_text: str) -> None:
    st, _ = store
    other = tmp_path / "other.toml"
    other.write_text(tiny_text.replace("seeds = 2", "seeds = 3"))
    camp, text = load_campaign(other)
    with pytest.raises(ConfigError, match="found the results of a different campaign 'tiny'"):
        CampaignStore.create(st.folder, camp, text, expand_cases(camp), [0] * 14, "x")
    with pytest.raises(ConfigError, match="expected a campaign result folder"):
        CampaignStore.open(tmp_path)
