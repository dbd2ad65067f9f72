"""`windcontrol identify` end to end through the real console entry point (subprocess)."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import scipy.signal

from windcontrol.ident import prbs

A = [1.0, -2.27, 2.19, -0.91]   # Novak's ARMAX(3,3,2) (SPEC §2)
B = [0.0, 0.26, -0.45, 0.24]
C = [1.0, -1.46, 0.78]


def _run(*args):
    return subprocess.run([sys.executable, "-m", "windcontrol.cli", "identify", *args], capture_output=True,
                          text=True, timeout=300)


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    rng = np.random.default_rng(7)
    n = 6000
    u = prbs(n, n_bits=10, amplitude=1.0, seed=3)
    e = 0.02 * rng.standard_normal(n)
    y = scipy.signal.lfilter(B, A, u) + scipy.signal.lfilter(C, A, e)
    path = tmp_path_factory.mktemp("id") / "rec.csv"
    pd.DataFrame({"time": 0.05 * np.arange(n), "QE": u, "omega_g": y}).to_csv(path, index=False)
    # the true continuous resonance of Novak's model (ZOH equivalent of its complex pole pair)
    z = np.roots(A)
    s = np.log(z[np.abs(z.imag) > 1e-9][0].astype(complex)) / 0.05
    return path, abs(s)


def test_identify_json_recovers_resonance(record, tmp_path):
    path, wn_true = record
    rep = tmp_path / "id_report.html"
    r = _run(str(path), "--input", "QE", "--output", "omega_g", "--time", "time", "--model", "armax:3,3,2,1",
             "--json", "--report", str(rep))
    html = rep.read_text()
    assert html.count('src="data:image/png;base64,') == 1 and "Continuous-time modes" in html
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["dt"] == pytest.approx(0.05)
    wn = [m["wn_rad_s"] for m in out["modes"] if m["zeta"] < 0.5]
    # 6000 samples at SNR ≈ 25: ARMAX's resonance error is well under 0.5 % (issue 5's bound)
    assert min(abs(w / wn_true - 1) for w in wn) < 0.005
    assert out["fit_percent_1step"] > 90
    assert all(len(p) == 2 for p in out["poles_continuous"])


def test_identify_bad_column_one_line_exit_2(record):
    path, _ = record
    r = _run(str(path), "--input", "nosuch", "--output", "omega_g", "--dt", "0.05")
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "nosuch" in lines[0] and "Traceback" not in r.stderr
