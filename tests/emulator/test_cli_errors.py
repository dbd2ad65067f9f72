"""`windcontrol emulate` / `rig` / `estop` / `tune-compensation` refuse bad input before starting anything: one
line on stderr, exit 2."""

import subprocess
import sys

import pytest


@pytest.mark.parametrize("args, expected", [
    (["emulate", "--rig", "/nonexistent/ports.json"], "/nonexistent/ports.json: expected a port file (JSON)"),
    (["emulate", "--turbine", "nosuch", "--rig", "virtual"], "turbine: expected a shipped name among"),
    (["emulate", "--rate", "5000"], "--rate: expected 1–1000 Hz, found 5000"),
    (["emulate", "--http", "0.0.0.0:8050", "--rig", "virtual"], "expected --token as well, found none"),
    (["estop", "--http", "localhost"], "--http: expected HOST:PORT (e.g. 127.0.0.1:8050), found 'localhost'"),
    (["estop", "--http", "127.0.0.1:8050", "--timeout", "-1"], "--timeout: expected a positive number of seconds"),
    # checked before the rig or the loop process starts (it used to fail inside the loop process only)
    (["emulate", "--kp", "-1", "--http", "127.0.0.1:0"], "compensation.kp: expected a finite number ≥ 0, found -1.0"),
    (["tune-compensation", "--kp-factor", "0.9"], "kp_factor: expected 1.05–4, found 0.9"),
    (["tune-compensation", "--rule", "cohen-coon"], "rule: expected one of"),
    # issue 19: refused before anything starts (it used to take the ~12 s of a rig and loop start-up)
    (["emulate", "--wind", "-5"], "--wind: expected a wind speed ≥ 0 m/s, found -5"),
    (["emulate", "--wind", "nan"], "--wind: expected a wind speed ≥ 0 m/s, found nan"),
    # above the turbine's cut-out: refused once the turbine is read, before the (missing) port file is opened
    (["emulate", "--wind", "50", "--rig", "/nonexistent/ports.json"], "--wind: expected 0–20 m/s (the turbine's "
                                                                      "cut-out), found 50"),
    (["reset", "--http", "127.0.0.1:8050", "--timeout", "0"], "--timeout: expected a positive number of seconds"),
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


def test_tune_compensation_cli_on_the_virtual_rig():
    """The CLI wiring of the tuning assistant end to end (virtual rig process, real ptys), sized small: a coarse
    Kp ramp (2, 5, 12.5, 31.25) that brackets the rig's ultimate gain (the limit cycle sets in between Kp ≈ 5 and
    10 depending on the run, see tests/emulator/test_tuning.py; Kp = 4 was seen oscillating once). The gains
    must follow the Tyreus–Luyben rule from the reported Ku and Tu
    (Kp = Ku/3.2, Ti = 2.2 Tu), Ku must be the geometric middle of the last two trials, and the verification run
    must hold the steady torque error small (|mean| < 0.1 N m, as in test_tuning)."""
    import json
    import math

    r = subprocess.run([sys.executable, "-m", "windcontrol.cli", "tune-compensation", "--kp-start", "2",
                        "--kp-factor", "2.5", "--kp-max", "40", "--seed", "3", "--json"],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    kps = [t["kp"] for t in out["trials"]]
    assert len(kps) >= 2 and kps == pytest.approx([2.0, 5.0, 12.5, 31.25][:len(kps)])
    assert out["trials"][-1]["oscillating"] and not any(t["oscillating"] for t in out["trials"][:-1])
    assert out["ku"] == pytest.approx(math.sqrt(kps[-2] * kps[-1]), rel=1e-12)
    assert out["kp"] == pytest.approx(out["ku"] / 3.2, rel=1e-12)
    assert out["ki"] == pytest.approx(out["kp"] / (2.2 * out["tu"]), rel=1e-12)
    assert 0.02 < out["tu"] < 0.25
    assert abs(out["verification"]["error_mean"]) < 0.1


def test_emulate_with_a_silent_drive_ends_with_one_line(tmp_path):
    """Real ptys that nobody answers (a drive switched off): the loop process cannot set the drive up, so
    `emulate` must not keep serving a page with a dead loop — it ends with exit status 2 and one error line
    naming the loop and the drive (a warning that the torque reference could not be zeroed may precede it)."""
    import json
    import os

    fds = [os.openpty() for _ in range(3)]
    try:
        names = [os.ttyname(s) for _, s in fds]
        (tmp_path / "ports.json").write_text(json.dumps({"drive": names[0], "current_meter": names[1],
                                                         "voltage_meter": names[2], "framing": "8N1"}))
        r = subprocess.run([sys.executable, "-m", "windcontrol.cli", "emulate", "--rig", str(tmp_path / "ports.json"),
                            "--http", "127.0.0.1:0"], capture_output=True, text=True, timeout=120)
    finally:
        for m, s in fds:
            os.close(m)
            os.close(s)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in r.stderr and lines
    assert lines[-1].startswith("error: emulator loop: expected it to run until stopped, found it ended with "
                                "status 3: ") and "Mentor II" in lines[-1], lines
    assert all(ln.startswith("error:") or "could not zero the torque reference" in ln for ln in lines), lines


def test_emulate_on_a_busy_port_is_one_line_exit_2():
    """Issue 19, point 8: a port in use was uvicorn's exit 3 after the rig and the loop had started; now the port
    is bound first: exit 2, one line naming --http, and no rig or loop was started (a start-up of those takes
    many seconds; the refusal comes before the turbine is even read)."""
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "windcontrol.cli", "emulate", "--http", f"127.0.0.1:{port}",
                            "--turbine", "nosuch-turbine"], capture_output=True, text=True, timeout=120)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    # the port check comes before the turbine is read: the unknown turbine is not what is reported
    assert f"--http: expected a free port at 127.0.0.1:{port}, found it in use by another program" in lines[0]
