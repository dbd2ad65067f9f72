"""Campaign files: the schema, the cross-checks, and refusal before any work starts (field named)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from windcontrol.campaign import (
    controller_types,
    expand_cases,
    get_controller_type,
    load_campaign,
    parse_campaign,
    register_controller,
    run_campaign,
)
from windcontrol.errors import ConfigError

N_TINY = 10


def write_campaign(folder: Path, text: str) -> Path:
    p = folder / "c.toml"
    p.write_text(text)
    return p


def test_tiny_campaign_expands_deterministically(tiny_file: Path, tiny_text: str) -> None:
    camp, text = load_campaign(tiny_file)
    assert text == tiny_text
    cases = expand_cases(camp)
    assert len(cases) == N_TINY
    assert [c.case_id for c in cases] == list(range(N_TINY))
    # grid point, then wind entry, speed, seed
    assert [(c.variant, c.wind_type, c.wind_speed, c.seed) for c in cases[:5]] == [
        (0, "ntm", 8.0, 1), (0, "ntm", 8.0, 2), (0, "ntm", 14.0, 1), (0, "ntm", 14.0, 2), (0, "eog", 12.0, 0)]
    assert dict(cases[5].settings) == {"zeta": 0.7, "omega_n": 0.6}
    assert camp.digest() == load_campaign(tiny_file)[0].digest()
    assert "baseline" in controller_types()


@pytest.mark.parametrize(("old", "new", "match"), [
    ('name = "baseline"', 'name = "lqr9"', r"field 'controllers\.0\.name': expected a registered controller among "
                                           r"\[.*'baseline'.*\], found 'lqr9'"),
    ("grid = { omega_n = [0.4, 0.6] }", "grid = { omega_n = [] }",
     r"field 'controllers\.0\.grid': expected at least one value for grid setting 'omega_n', found an empty list"),
    ("speeds = [8.0, 14.0]", "speeds = [8.0, 30.0]",
     r"field 'winds\.0\.speeds': expected speeds within nrel5mw's operating range \[3, 25\] m/s, found 30"),
    ("speeds = [12.0]", "speeds = [1.0]", r"field 'winds\.1\.speeds': expected speeds within .*found 1"),
    ("batch_size = 2", "batch_size = 2\nbatchsize = 3", r"field 'batchsize': expected no such field \(unknown\)"),
    ("t_start = 10.0", "t_start = 10.0\ncolour = 1", r"field 'winds\.1\.colour': expected no such field"),
    ("grid = { omega_n = [0.4, 0.6] }", "grid = { omega_nn = [0.4] }",
     r"field 'controllers\.0'\.omega_nn: expected a setting of controller 'baseline' among \[.*'omega_n'"),
    ("grid = { omega_n = [0.4, 0.6] }", "grid = { omega_n = [0.4, -1.0] }",
     r"field 'controllers\.0': invalid settings for controller 'baseline': baseline\.omega_n: expected a positive"),
    ('name = "nrel5mw"', 'name = "nrel6mw"', r"field 'turbines\.0': turbine: expected a shipped name"),
    ('type = "eog"', 'type = "gust"', r"field 'winds\.1\.type': expected one of ntm, steady, eog"),
    ('signal = "torque_shaft"', 'signal = "blade_root"',
     r"field 'postprocess\.dels\.0\.signal': expected a signal among \[.*\], found 'blade_root'"),
    ("duration = 30.0", "duration = 30.01", r"duration: expected an integer multiple of dt = 0\.025 s"),
    ("seeds = 2", "seeds = 0", r"field 'winds\.0\.seeds': expected a positive number of seeds, found 0"),
])
def test_invalid_campaigns_are_refused_naming_the_field(tmp_path: Path, tiny_text: str, old: str, new: str,
                                                        match: str) -> None:
    assert old in tiny_text
    bad = write_campaign(tmp_path, tiny_text.replace(old, new, 1))
    with pytest.raises(ConfigError, match=match):
        load_campaign(bad)
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match=match):
        run_campaign(bad, out)
    assert not out.exists()  # refused before any work started


def test_missing_required_field_and_bad_toml(tmp_path: Path, tiny_text: str) -> None:
    TINY = tiny_text
    with pytest.raises(ConfigError, match=r"field 'duration': expected a value, found none \(missing\)"):
        parse_campaign(TINY.replace("duration = 30.0\n", ""))
    with pytest.raises(ConfigError, match=r"field 'controllers': List should have at least 1 item"):
        parse_campaign("controllers = []\n" + TINY.split("[[controllers]]")[0] + "[[winds]]"
                       + TINY.split("[[winds]]", 1)[1])
    with pytest.raises(ConfigError, match="expected valid TOML"):
        parse_campaign("name = ")
    with pytest.raises(ConfigError, match="cannot read the campaign file"):
        load_campaign(tmp_path / "nope.toml")


def test_cli_refuses_an_invalid_file_with_one_line_and_exit_2(tmp_path: Path, tiny_text: str, monkeypatch,
                                                              capsys) -> None:
    from windcontrol import cli

    bad = write_campaign(tmp_path, tiny_text.replace('name = "baseline"', 'name = "unknown_ctrl"'))
    out = tmp_path / "out"
    monkeypatch.setattr(sys, "argv", ["windcontrol", "campaign", "run", str(bad), "--out", str(out),
                                      "--local-cluster", "2"])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    assert exc.value.code == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "field 'controllers.0.name'" in lines[0] and "unknown_ctrl" in lines[0]
    assert not out.exists()  # refused before the cluster or the store was started


def test_registry_is_extendable_with_one_call(tiny_text: str) -> None:
    from dataclasses import dataclass

    from windcontrol.control.baseline import baseline_controller

    @dataclass(frozen=True)
    class SlowSettings:
        omega_n: float = 0.3

    def build(turbine, dt, s):
        from windcontrol.control.baseline import BaselineSettings

        return baseline_controller(turbine, dt=dt, settings=BaselineSettings(omega_n=s.omega_n))

    entry = register_controller("test-slow-baseline", build, SlowSettings, replace=True)
    assert get_controller_type("test-slow-baseline") is entry and entry.fields == ("omega_n",)
    camp = parse_campaign(tiny_text.replace('name = "baseline"\nsettings = { zeta = 0.7 }',
                                       'name = "test-slow-baseline"'))
    assert len(expand_cases(camp)) == N_TINY
    with pytest.raises(ConfigError, match="already registered"):
        register_controller("test-slow-baseline", build, SlowSettings)
    with pytest.raises(ConfigError, match=r"static: expected settings among \['omega_n'\], found 'n'"):
        register_controller("test-other", build, SlowSettings, static=("n",))
