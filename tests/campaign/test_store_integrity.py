"""Damaged result stores (issue 19, point 7): a real store (SQLite catalogue, Parquet parts) damaged one way at a
time. ``campaign status`` lists each problem naming the file and exits 1; ``campaign report`` refuses with ONE
stderr line and exit 2; a store it cannot read at all gives one line and exit 2 from both; nothing is a traceback."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from windcontrol.campaign import CampaignStore, expand_cases, load_campaign
from windcontrol.campaign.store import write_parquet_atomic
from windcontrol.cli import main


def _rows(ids: list[int]) -> pd.DataFrame:
    """Per-case results of the shape a worker returns (the values are arbitrary but fixed)."""
    return pd.DataFrame({"case_id": ids, "power_mean": [1.0e6 + 1e3 * i for i in ids],
                         "wind_mean": [10.0] * len(ids), "del_torque_shaft_m3": [2.0e5 + i for i in ids]})


@pytest.fixture
def finished(tmp_path: Path, tiny_file: Path) -> Path:
    """The tiny campaign's store with all 5 batches committed (2 cases each)."""
    camp, text = load_campaign(tiny_file)
    cases = expand_cases(camp)
    st = CampaignStore.create(tmp_path / "out", camp, text, cases, [c.case_id // 2 for c in cases], "test")
    for b in range(5):
        st.commit_batch(b, _rows([2 * b, 2 * b + 1]), None, "here:1", 0.1)
    return st.folder


def _cli(args: list[str], capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as e:
        main([str(a) for a in args])
    out, err = capsys.readouterr()
    return e.value.code, out, err


def _sql(folder: Path, stmt: str, args: tuple = ()) -> None:
    with sqlite3.connect(folder / "catalogue.sqlite") as conn:
        conn.execute(stmt, args)


def _status_lists(folder: Path, capsys, *needles: str) -> None:
    code, out, err = _cli(["campaign", "status", folder], capsys)
    assert code == 1, (out, err)
    problems = [ln for ln in out.splitlines() if ln.startswith("problem: ")]
    assert problems, out
    for n in needles:
        assert any(n in p for p in problems), (n, problems)


def _report_refuses(folder: Path, capsys, *needles: str) -> None:
    code, out, err = _cli(["campaign", "report", folder, "--json"], capsys)
    assert code == 2 and out == "", (out, err)
    assert err.startswith("error: ") and err.strip().count("\n") == 0, err
    for n in needles:
        assert n in err, (n, err)
    assert not (folder / "report" / "report.html").exists()


def test_a_sound_store_passes(finished: Path, capsys) -> None:
    code, out, err = _cli(["campaign", "status", finished], capsys)
    assert code == 0, (out, err)
    assert "checksums and catalogue verified" in out and "problem:" not in out
    assert CampaignStore.open(finished).verify() == []


@pytest.mark.parametrize("damage,needle", [
    ("{not json", "campaign.json: expected a JSON record"),
    ('{"campaign": {"name": 3}}', "campaign.json: expected the store's validated campaign"),
    ("[1, 2]", "campaign.json: expected a JSON object"),
])
def test_corrupt_campaign_json(finished: Path, capsys, damage: str, needle: str) -> None:
    (finished / "campaign.json").write_text(damage)
    for cmd in ("status", "report"):
        code, out, err = _cli(["campaign", cmd, finished], capsys)
        assert code == 2 and err.strip().count("\n") == 0 and needle in err, (cmd, out, err)


def test_corrupt_sqlite_header(finished: Path, capsys) -> None:
    db = finished / "catalogue.sqlite"
    data = bytearray(db.read_bytes())
    data[:16] = b"not a database!!"  # the 16-byte magic "SQLite format 3\0"
    db.write_bytes(bytes(data))
    for cmd in ("status", "report"):
        code, out, err = _cli(["campaign", cmd, finished], capsys)
        assert code == 2 and err.strip().count("\n") == 0, (cmd, out, err)
        assert "catalogue.sqlite: expected a readable SQLite catalogue" in err


def test_null_batch_file(finished: Path, capsys) -> None:
    _sql(finished, "UPDATE batches SET file = NULL WHERE batch_id = 2")
    _status_lists(finished, capsys, "batch 2: field 'file'", "found None")
    _report_refuses(finished, capsys, "batch 2: field 'file'")


def test_text_wind_speed(finished: Path, capsys) -> None:
    _sql(finished, "UPDATE cases SET wind_speed = 'fast' WHERE case_id = 3")
    _status_lists(finished, capsys, "case 3: field 'wind_speed': expected 14.0", "found 'fast'")
    _report_refuses(finished, capsys, "case 3: field 'wind_speed'")


def test_edited_catalogue_case(finished: Path, capsys) -> None:
    """A case row that no longer matches the campaign it was expanded from (here its seed) is flagged."""
    _sql(finished, "UPDATE cases SET seed = 99 WHERE case_id = 1")
    _status_lists(finished, capsys, "case 1: field 'seed': expected 2", "found 99")


def test_parquet_part_without_case_id(finished: Path, capsys) -> None:
    part = finished / "results" / "batch-00001.parquet"
    write_parquet_atomic(pq.read_table(part).to_pandas().drop(columns="case_id"), part)
    _status_lists(finished, capsys, f"{part}: expected a 'case_id' column")
    _report_refuses(finished, capsys, "expected a 'case_id' column")


@pytest.mark.parametrize("table,key", [("cases", "case_id = 4"), ("batches", "batch_id = 4")])
def test_bogus_status(finished: Path, capsys, table: str, key: str) -> None:
    _sql(finished, f"UPDATE {table} SET status = 'bogus' WHERE {key}")
    _status_lists(finished, capsys, "field 'status': expected one of ['pending', 'running', 'done', 'failed'], "
                                    "found 'bogus'")
    assert CampaignStore.open(finished).counts()["total"] == 10  # the bogus case is not silently dropped
    _report_refuses(finished, capsys, "found 'bogus'")


@pytest.mark.parametrize("kind", ["absolute", "escaping"])
def test_catalogue_paths_must_stay_inside_the_store(finished: Path, tmp_path: Path, capsys, kind: str) -> None:
    """A catalogue pointing at a (perfectly valid) part of another folder: report must not read it."""
    other = tmp_path / "elsewhere"
    other.mkdir()
    shutil.copy(finished / "results" / "batch-00000.parquet", other / "batch-00000.parquet")
    name = str(other / "batch-00000.parquet") if kind == "absolute" else "../../elsewhere/batch-00000.parquet"
    _sql(finished, "UPDATE batches SET file = ? WHERE batch_id = 0", (name,))
    _status_lists(finished, capsys, "batch 0: field 'file': expected a file name relative to and inside")
    _report_refuses(finished, capsys, "relative to and inside")


def test_edited_value_is_detected_by_its_checksum(finished: Path, capsys) -> None:
    part = finished / "results" / "batch-00003.parquet"
    df = pq.read_table(part).to_pandas()
    df.loc[0, "power_mean"] *= 1.01  # a plausible-looking edit: same cases, same columns
    write_parquet_atomic(df, part)
    _status_lists(finished, capsys, f"{part}: expected SHA-256", "changed after it was written")
    _report_refuses(finished, capsys, "changed after it was written")


def test_missing_checksum_is_a_problem(finished: Path, capsys) -> None:
    _sql(finished, "UPDATE batches SET sha256 = NULL WHERE batch_id = 1")
    _status_lists(finished, capsys, "batch-00001.parquet: expected a SHA-256 recorded in the catalogue")


def test_checksums_of_an_old_store_are_recorded_only_for_sound_parts(finished: Path, capsys) -> None:
    """A store written before the checksums existed (NULL sha256): `status --record-checksums` records them for
    the parts that read back whole with their cases, and the store passes; a part whose cases were edited gets
    none and stays a problem; a second call records nothing."""
    import json

    _sql(finished, "UPDATE batches SET sha256 = NULL")
    bad = finished / "results" / "batch-00002.parquet"
    df = pq.read_table(bad).to_pandas()
    df.loc[0, "case_id"] = 9  # another batch's case: a foreign part
    write_parquet_atomic(df, bad)
    code, out, _ = _cli(["campaign", "status", finished, "--json", "--record-checksums"], capsys)
    obj = json.loads(out)
    assert code == 1 and sorted(Path(p).name for p in obj["checksums_recorded"]) == [
        f"batch-0000{b}.parquet" for b in (0, 1, 3, 4)]
    assert len(obj["problems"]) == 1 and "batch-00002.parquet: expected cases [4, 5], found [5, 9]" in \
        obj["problems"][0], obj["problems"]
    with sqlite3.connect(finished / "catalogue.sqlite") as conn:
        sums = dict(conn.execute("SELECT batch_id, sha256 FROM batches").fetchall())
    from windcontrol.campaign.integrity import file_sha256

    assert sums[2] is None and all(sums[b] == file_sha256(finished / "results" / f"batch-0000{b}.parquet")
                                   for b in (0, 1, 3, 4))
    write_parquet_atomic(_rows([4, 5]), bad)  # the part restored: its checksum is recorded on the next call
    code, out, _ = _cli(["campaign", "status", finished, "--json", "--record-checksums"], capsys)
    obj = json.loads(out)
    assert code == 0 and [Path(p).name for p in obj["checksums_recorded"]] == ["batch-00002.parquet"]
    code, out, _ = _cli(["campaign", "status", finished, "--json", "--record-checksums"], capsys)
    assert code == 0 and json.loads(out)["checksums_recorded"] == []


def test_status_json_exits_1_with_problems(finished: Path, capsys) -> None:
    import json

    (finished / "results" / "batch-00004.parquet").unlink()
    code, out, _ = _cli(["campaign", "status", finished, "--json"], capsys)
    obj = json.loads(out)
    assert code == 1 and len(obj["problems"]) == 1 and "batch-00004.parquet" in obj["problems"][0]
