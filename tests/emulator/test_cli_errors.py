"""`windcontrol emulate` / `rig` refuse bad input before starting anything: one line on stderr, exit 2."""

import subprocess
import sys

import pytest


@pytest.mark.parametrize("args, expected", [
    (["emulate", "--rig", "/nonexistent/ports.json"], "/nonexistent/ports.json: expected a port file (JSON)"),
    (["emulate", "--turbine", "nosuch", "--rig", "virtual"], "turbine: expected a shipped name among"),
    (["emulate", "--rate", "5000"], "--rate: expected 1–1000 Hz, found 5000"),
    (["emulate", "--http", "0.0.0.0:8050", "--rig", "virtual"], "expected --token as well, found none"),
])
def test_emulate_bad_input_one_line_exit_2(args, expected):
    r = subprocess.run([sys.executable, "-m", "windcontrol.cli", *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and expected in lines[0] and "Traceback" not in r.stderr


def test_turbine_whose_cq_table_ends_before_runaway_is_refused(tmp_path):
    """A cp table that stops while cq is still positive cannot cover the λ the rotor can reach: refused at start
    with the range it needs (issue 10, bad input)."""
    import numpy as np

    from windcontrol import load_turbine
    from windcontrol.emulator.loop import CqCurve
    from windcontrol.errors import ConfigError
    from windcontrol.models.aero import CpTable, write_rosco_cp

    base = load_turbine("small300w")
    tsr = np.linspace(0.5, 4.0, 15)  # the curve peaks near λ 4.5 and reaches cq = 0 only near 8
    cp = np.asarray([float(base.cp_model.cp(x, 0.0)) for x in tsr])
    write_rosco_cp(CpTable(tsr, np.deg2rad([0.0, 1.0]), np.stack([cp, cp], axis=1)), tmp_path / "short_cp.txt")
    text = base.source.read_text().replace('model = "heier"\ncp_scale = 0.458\ntsr_scale = 1.8',
                                           'model = "table"\nfile = "short_cp.txt"')
    assert 'file = "short_cp.txt"' in text
    (tmp_path / "short.toml").write_text(text)
    short = load_turbine(tmp_path / "short.toml")
    with pytest.raises(ConfigError, match=r"short.toml: cq table: expected it to cover the reachable tip-speed "
                                          r"ratios up to the runaway point .* extend the table beyond λ = 4"):
        CqCurve(short)
    assert CqCurve(base).tsr_runaway > 6.0  # the shipped analytic curve does reach runaway
