"""The one study registry behind ``windcontrol study`` (issue 25 item 3): ``--list`` names every study with a line of
description, an unknown name is one stderr line naming the known ones (exit 2), and the registry builds the same
settings the CLI built by hand before it (an if/elif per study), so every ``windcontrol study NAME`` runs as before.
Through the real entry point in this process; no study is run."""

from __future__ import annotations

import subprocess
import sys

import pytest

from windcontrol.cli import main

#: The studies of ``windcontrol study``, in the order the CLI named them before the registry (cli.py's STUDIES).
KNOWN = ("novak1995", "dtd-autotune", "crane", "emulator", "predictive", "full-range", "rosco")


def run_main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``windcontrol ARGV``."""
    with pytest.raises(SystemExit) as e:
        main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return e.value.code, out, err


def test_study_list_names_every_study_with_a_description(capsys):
    code, out, err = run_main(["study", "--list"], capsys)
    assert code == 0 and err == "", err
    lines = out.splitlines()
    assert [ln.split()[0] for ln in lines] == list(KNOWN), out
    for ln, name in zip(lines, KNOWN, strict=True):
        description = ln[len(name):].strip()
        assert len(description) > 20, ln  # a one-line description, not just the name


def test_study_list_imports_no_study():
    """Listing is cheap: the study modules (JAX models, reports) are imported only when one runs."""
    code = ("import sys\nfrom windcontrol.cli import main\ntry:\n    main(['study', '--list'])\n"
            "except SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('windcontrol.studies.') "
            "and m != 'windcontrol.studies.registry'))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "[]", p.stdout


def test_unknown_study_is_one_line_naming_the_known_ones(capsys, tmp_path):
    code, out, err = run_main(["study", "nosuch", "--out", tmp_path / "o"], capsys)
    assert code == 2 and out == "", out
    assert err.startswith("error: ") and err.strip().count("\n") == 0, err
    assert f"study: expected one of {list(KNOWN)}, found 'nosuch'" in err, err
    assert not (tmp_path / "o").exists()  # refused before anything is written


def test_missing_study_name_is_one_line(capsys):
    code, out, err = run_main(["study"], capsys)
    assert code == 2 and err.strip() == "error: Missing argument 'NAME'.", err


def test_registry_builds_the_settings_the_cli_built_by_hand():
    """For each study, ``settings(seed, quick)`` equals what cli.py's if/elif constructed before the registry
    (written out here from that code), quick and full size, at a seed other than every default."""
    from windcontrol.studies import (
        crane,
        dtd_autotune_report,
        emulator_validation,
        full_range,
        novak1995,
        predictive_study,
        rosco_study,
    )
    from windcontrol.studies.registry import study
    from windcontrol.tuning.dtd import AutotuneSettings

    seed = 5
    by_hand = {
        "novak1995": (novak1995.NovakSettings.quick(seed=seed), novak1995.NovakSettings(seed=seed)),
        "dtd-autotune": (dtd_autotune_report.StudySettings.quick(seed),
                         dtd_autotune_report.StudySettings(autotune=AutotuneSettings(seed=seed))),
        "crane": (crane.CraneSettings.quick(seed=seed), crane.CraneSettings(seed=seed)),
        "emulator": (emulator_validation.ValidationSettings.quick(seed),
                     emulator_validation.ValidationSettings(seed=seed)),
        "predictive": (predictive_study.PredictiveSettings.quick(seed),
                       predictive_study.PredictiveSettings(seed=seed)),
        "full-range": (full_range.FullRangeSettings.quick(seed), full_range.FullRangeSettings(seed=seed)),
        "rosco": (rosco_study.RoscoSettings.quick(seed), rosco_study.RoscoSettings(seed=seed)),
    }
    assert tuple(by_hand) == KNOWN
    for name, (quick, full) in by_hand.items():
        s = study(name)
        assert repr(s.settings(seed, quick=True)) == repr(quick), name
        assert repr(s.settings(seed, quick=False)) == repr(full), name
        assert repr(quick) != repr(full), name  # the two sizes differ, so the comparison tells them apart
    assert repr(study("crane").settings(seed + 1)) != repr(by_hand["crane"][1])  # the seed reaches the settings


def test_study_run_returns_the_uniform_study_result(tmp_path, monkeypatch):
    """``Study.run`` wraps any study's own result in a StudyResult: its report path, the findings of its
    results.json (else of its result), the files it wrote under ``out`` (not those already there, untouched) and
    the result itself. A stand-in study module (no study runs)."""
    import json
    import types
    from pathlib import Path

    from windcontrol.studies.registry import Study, StudyResult

    finding = {"claim": "c", "source": "s", "quantity": "q", "value": 1.0, "criterion": "> 0", "holds": True}

    def run(settings, out, progress=None):
        out = Path(out)
        (out / "fig").mkdir(parents=True, exist_ok=True)
        (out / "fig" / "a.png").write_bytes(b"png")
        (out / "report.html").write_text("<html></html>")
        if settings == "with-json":
            (out / "results.json").write_text(json.dumps({"findings": [finding]}))
        progress("done")
        return types.SimpleNamespace(report_path=out / "report.html", findings=[{**finding, "holds": False}])

    monkeypatch.setattr(Study, "_import", lambda self, module: types.SimpleNamespace(run=run))
    entry = Study("fake", "a stand-in", "fake", "fake", "FakeSettings")
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("kept")
    stages = []
    res = entry.run("with-json", out, progress=stages.append)
    assert isinstance(res, StudyResult) and res.name == "fake" and stages == ["done"]
    assert res.report_path == out / "report.html" and res.result.report_path == res.report_path
    assert res.findings == [finding]  # results.json's, not the result object's
    assert res.files == (out / "fig" / "a.png", out / "report.html", out / "results.json")
    again = entry.run("no-json", tmp_path / "other", progress=stages.append)
    assert again.findings == [{**finding, "holds": False}]  # no results.json: the result object's
    assert again.files == (tmp_path / "other" / "fig" / "a.png", tmp_path / "other" / "report.html")


def test_stages_are_the_declared_ones(monkeypatch):
    """``Study.stages()`` gives the study module's ``STAGES`` (or its settings module's), which the CLI's progress
    bar counts; None where a study declares none (the CLI then shows a spinner). Real modules for the declared
    ones; a stand-in for the undeclared case."""
    import types

    from windcontrol.studies import dtd_autotune_report, full_range, novak1995
    from windcontrol.studies.registry import Study, study

    assert study("novak1995").stages() == tuple(novak1995.STAGES)
    assert study("full-range").stages() == tuple(full_range.STAGES)
    assert study("dtd-autotune").stages() == tuple(dtd_autotune_report.STAGES)  # in its settings module
    monkeypatch.setattr(Study, "_import", lambda self, module: types.SimpleNamespace())
    assert Study("fake", "a stand-in", "fake", "fake", "FakeSettings").stages() is None
