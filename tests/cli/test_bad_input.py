"""Bad input at the CLI's boundary (issue 19, points 5, 6 and 8): every case ends in ONE stderr line naming the
field, what was expected and what was found, and exit status 2 — no traceback, no garbage accepted, nothing run
first. Through the real entry point ``windcontrol.cli.main`` in this process (fast: no interpreter start-up)."""

from __future__ import annotations

import json
import shutil
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import windcontrol
from windcontrol.cli import main
from windcontrol.errors import ConfigError

DATA = Path(windcontrol.__file__).parent / "data"


def run_main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``windcontrol ARGV``."""
    with pytest.raises(SystemExit) as e:
        main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return e.value.code, out, err


def assert_one_line(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    assert err.startswith("error: ") and err.strip().count("\n") == 0, err
    for n in needles:
        assert n in err, (n, err)


# ---------------------------------------------------------------------------------------------------------------
# turbine files (point 5: binary; point 6: physically impossible values)
# ---------------------------------------------------------------------------------------------------------------
@pytest.fixture
def nrel_copy(tmp_path: Path) -> tuple[Path, str]:
    shutil.copy(DATA / "Cp_Ct_Cq.NREL5MW.txt", tmp_path)
    return tmp_path, (DATA / "nrel5mw.toml").read_text()


def _variant(folder: Path, text: str, old: str, new: str) -> Path:
    assert old in text, old
    p = folder / "bad.toml"
    p.write_text(text.replace(old, new, 1))
    return p


def test_binary_turbine_file(tmp_path: Path, capsys) -> None:
    p = tmp_path / "turbine.toml"
    p.write_bytes(bytes(range(256)) * 8)  # 0x80 at byte 128 is no UTF-8 start byte
    assert_one_line(*run_main(["turbine", p], capsys)[::2], str(p), "UTF-8", "byte 128")


@pytest.mark.parametrize("old,new,needles", [
    ("n_blades = 3", "n_blades = -3", ("field 'rotor.n_blades'", "at least one blade", "found -3")),
    ('max = "90 deg"', 'max = "-5 deg"', ("field 'pitch.min'", "below the maximum -5 deg", "found 0 deg")),
    ('efficiency = "94.4 %"', 'efficiency = "150 %"', ("field 'generator.efficiency'", "(0, 1]", "'150 %'")),
    ('efficiency = "94.4 %"', 'efficiency = "94.4 %"\npole_pairs = -4',
     ("field 'generator.pole_pairs'", "at least one pole pair", "found -4")),
    ('rho = "1.225 kg/m^3"', "rho = 1e30", ("field 'rotor.rho'", "0.5-2 kg/m^3", "1e+30")),
])
def test_impossible_turbine_values(nrel_copy, capsys, old: str, new: str, needles: tuple[str, ...]) -> None:
    folder, text = nrel_copy
    code, _, err = run_main(["turbine", _variant(folder, text, old, new), "--json"], capsys)
    assert_one_line(code, err, *needles)


def test_cp_table_above_betz(nrel_copy, capsys) -> None:
    """The NREL 5-MW table ×10 (cp_max 4.8 > 16/27): refused naming the table, the field and the largest value."""
    folder, text = nrel_copy
    lines, key = [], None
    for ln in (folder / "Cp_Ct_Cq.NREL5MW.txt").read_text().splitlines():
        s = ln.strip()
        if s.startswith("#"):
            key = "cp" if "power coefficient" in s.lower() else "other"
        elif key == "cp" and s:
            ln = " ".join(f"{10 * float(v):.6f}" for v in s.split())
        lines.append(ln)
    (folder / "cp10.txt").write_text("\n".join(lines) + "\n")
    bad = _variant(folder, text, 'file = "Cp_Ct_Cq.NREL5MW.txt"', 'file = "cp10.txt"')
    code, _, err = run_main(["turbine", bad, "--json"], capsys)
    assert_one_line(code, err, "cp10.txt", "field 'cp'", "Betz limit 16/27 = 0.5926", "found 4.")


def test_analytic_cp_above_betz(tmp_path: Path, capsys) -> None:
    """small300w's Heier fit has cp_max ≈ 0.22 at cp_scale 0.458; cp_scale 4.58 gives ≈ 2.2 > 16/27."""
    text = (DATA / "small300w.toml").read_text()
    p = _variant(tmp_path, text, "cp_scale = 0.458", "cp_scale = 4.58")
    assert_one_line(*run_main(["turbine", p], capsys)[::2], "field 'cp'", "Betz")


def test_shipped_turbines_still_load(capsys) -> None:
    """The bounds refuse nothing real: every shipped turbine passes them."""
    code, out, err = run_main(["turbines", "--json"], capsys)
    assert code == 0, err
    assert {"nrel5mw", "nwp400", "small300w"} <= {r["name"] for r in json.loads(out)}


# ---------------------------------------------------------------------------------------------------------------
# identify (text in a numeric column; --dt against the record)
# ---------------------------------------------------------------------------------------------------------------
@pytest.fixture
def records(tmp_path: Path) -> dict[str, Path]:
    rng = np.random.default_rng(19)
    n = 400
    df = pd.DataFrame({"time": 0.05 * np.arange(n), "u": rng.standard_normal(n), "y": rng.standard_normal(n)})
    paths = {"with_time": tmp_path / "rec.csv", "no_time": tmp_path / "rec_no_time.csv",
             "text": tmp_path / "rec_text.csv"}
    df.to_csv(paths["with_time"], index=False)
    df.drop(columns="time").to_csv(paths["no_time"], index=False)
    bad = df.astype(object)
    bad.loc[17, "u"] = "cat"
    bad.to_csv(paths["text"], index=False)
    return paths


def _identify(path: Path, *extra: str) -> list:
    return ["identify", path, "--input", "u", "--output", "y", "--model", "arx:2,2,1", *extra]


def test_identify_text_in_a_numeric_column(records, capsys) -> None:
    code, _, err = run_main(_identify(records["text"], "--dt", "0.05"), capsys)
    assert_one_line(code, err, "column 'u'", "expected numbers", "'cat'", "row 18")


def test_identify_dt_against_the_time_column(records, capsys) -> None:
    code, _, err = run_main(_identify(records["with_time"], "--dt", "1e9"), capsys)
    assert_one_line(code, err, "dt:", "'time' column, 0.05 s", "found 1e+09 s")


def test_identify_dt_against_the_record_length(records, capsys) -> None:
    # 400 samples × 1e9 s = 4e11 s, ten thousand years: a unit slip, refused; × 3600 s (16.6 days) is accepted
    code, _, err = run_main(_identify(records["no_time"], "--dt", "1e9"), capsys)
    assert_one_line(code, err, "dt:", "at most a year", "1e+09 s")
    code, out, err = run_main(_identify(records["no_time"], "--dt", "3600", "--json"), capsys)
    assert code == 0, err


# ---------------------------------------------------------------------------------------------------------------
# simulate / loads: argument and output-path checks before anything runs
# ---------------------------------------------------------------------------------------------------------------
SIM = ["simulate", "--wind", "steady", "--duration", "2", "--json"]


def test_simulate_mean_beyond_any_physical_range(capsys) -> None:
    # 70 m/s = 1.4 × 50 m/s, IEC class I's 50-year extreme 3-s gust; a mean of 200 m/s is refused before the run
    assert_one_line(*run_main([*SIM, "--mean", "200"], capsys)[::2], "--mean", "0-70 m/s", "found 200 m/s")
    assert_one_line(*run_main([*SIM, "--mean", "-3"], capsys)[::2], "--mean", "found -3 m/s")


@pytest.mark.parametrize("option", ["--out", "--plot"])
@pytest.mark.parametrize("where", ["a folder", "under a file"])
def test_simulate_output_paths_refused_before_the_run(tmp_path: Path, capsys, option: str, where: str) -> None:
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    path = tmp_path / "adir" if where == "a folder" else tmp_path / "afile" / "x.out"
    code, out, err = run_main([*SIM, "--mean", "10", option, path], capsys)
    assert_one_line(code, err, option, "folder" if where == "a folder" else "under the file")
    assert out == ""  # nothing ran: no summary printed


def test_output_file_folders_are_created(tmp_path: Path) -> None:
    from windcontrol.report import writable_file

    p = writable_file(tmp_path / "new" / "deeper" / "signals.parquet", "--out")
    assert p.parent.is_dir() and list(p.parent.iterdir()) == []  # created, and the probe file removed
    with pytest.raises(ConfigError, match="--plot: expected a file name, found the folder"):
        writable_file(tmp_path / "new", "--plot")


def test_error_text_is_printed_verbatim(capsys) -> None:
    """rich would turn ':cat:' into an emoji and '[bold]' into markup; the error line keeps both as typed."""
    code, _, err = run_main(["loads", "--winds", "4:cat:2"], capsys)
    assert_one_line(code, err, "'4:cat:2'")
    assert "\N{CAT FACE}" not in err and "🐱" not in err
    code, _, err = run_main(["loads", "--winds", "[bold]x[/bold]"], capsys)
    assert_one_line(code, err, "'[bold]x[/bold]'")


# ---------------------------------------------------------------------------------------------------------------
# campaign files and folders
# ---------------------------------------------------------------------------------------------------------------
CAMPAIGN = textwrap.dedent("""\
    name = "bad-input"
    duration = 10.0
    dt = 0.05
    batch_size = 2
    imports = IMPORTS

    [[turbines]]
    name = "nrel5mw"

    [[controllers]]
    name = "baseline"

    [[winds]]
    type = "steady"
    speeds = [8.0]
    """)


def _campaign(tmp_path: Path, imports: str = "[]", extra: str = "") -> Path:
    p = tmp_path / "camp.toml"
    p.write_text(CAMPAIGN.replace("IMPORTS", imports) + extra)
    return p


@pytest.mark.parametrize("imports", ['[""]', '[".foo"]', '["os..path"]', '["import"]'])
def test_campaign_imports_must_be_dotted_module_names(tmp_path: Path, capsys, imports: str) -> None:
    code, _, err = run_main(["campaign", "run", _campaign(tmp_path, imports), "--out", tmp_path / "out"], capsys)
    assert_one_line(code, err, "field 'imports'", "dotted module names")
    assert not (tmp_path / "out").exists()


def test_campaign_imports_run_only_after_the_file_is_valid(tmp_path: Path, capsys, monkeypatch) -> None:
    """A module with a side effect at import (like `this`, which prints the Zen of Python) is not imported when
    the file is invalid elsewhere; in a valid file it is."""
    monkeypatch.syspath_prepend(str(tmp_path))
    marker = tmp_path / "imported.txt"
    (tmp_path / "side_effect_probe_19.py").write_text(f"open({str(marker)!r}, 'w').write('imported')\n")
    bad = _campaign(tmp_path, '["side_effect_probe_19"]', "\n[outputs]\ndecimation = 0\n")
    code, out, err = run_main(["campaign", "run", bad, "--out", tmp_path / "out"], capsys)
    assert_one_line(code, err, "field 'outputs.decimation'")
    assert not marker.exists() and out == ""
    from windcontrol.campaign import load_campaign

    monkeypatch.delitem(sys.modules, "side_effect_probe_19", raising=False)
    load_campaign(_campaign(tmp_path, '["side_effect_probe_19"]'))
    assert marker.read_text() == "imported"


def test_campaign_out_under_a_file(tmp_path: Path, capsys) -> None:
    (tmp_path / "afile").write_text("x")
    code, _, err = run_main(["campaign", "run", _campaign(tmp_path), "--out", tmp_path / "afile" / "res"], capsys)
    assert_one_line(code, err, "--out", "afile")


def test_binary_campaign_file(tmp_path: Path, capsys) -> None:
    p = tmp_path / "camp.toml"
    p.write_bytes(b"name = \"x\"\n\xff\xfe\x00garbage")
    assert_one_line(*run_main(["campaign", "run", p, "--out", tmp_path / "o"], capsys)[::2], "UTF-8", str(p))


@pytest.mark.parametrize("args,needle", [
    (["simulate", "--mean", "abc"], "Invalid value for '--mean'"),
    (["nosuch"], "No such command 'nosuch'"),
    (["campaign", "status"], "Missing argument 'folder'"),
])
def test_usage_errors_are_one_line_too(capsys, args: list[str], needle: str) -> None:
    """click's usage errors came as a multi-line rich box; now one line, exit 2, like every other error."""
    assert_one_line(*run_main(args, capsys)[::2], needle)
