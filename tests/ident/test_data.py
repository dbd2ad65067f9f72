"""IdData: validation, loaders with column mapping, detrend, resample, split."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from windcontrol.errors import DataError
from windcontrol.ident import IdData, from_frame, load_csv, load_parquet


def _frame(n=200, dt=0.05, seed=0):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"t": 10.0 + dt * np.arange(n), "QE": rng.standard_normal(n),
                         "omega_g": rng.standard_normal(n), "prbs": np.sign(rng.standard_normal(n))})


def test_construction_and_names():
    d = IdData(y=np.arange(5.0), u=np.ones((5, 1)) * np.arange(5)[:, None], dt=0.1)
    assert d.y.shape == (5, 1) and d.n_inputs == 1 and d.n_outputs == 1 and len(d) == 5
    assert d.input_names == ("u0",) and d.output_names == ("y0",)
    assert_allclose(d.time, 0.1 * np.arange(5))


@pytest.mark.parametrize(("kw", "match"), [
    (dict(y=[1.0, np.nan, 3.0], u=[1.0, 2.0, 3.0], dt=0.1), "y: expected finite samples, found NaN/inf at sample 1"),
    (dict(y=[1.0, 2.0, 3.0], u=[1.0, np.inf, 3.0], dt=0.1), "u: expected finite samples"),
    (dict(y=[1.0, 2.0, 3.0], u=[1.0, 2.0], dt=0.1), "same number of samples, found 2 \\(u\\) and 3 \\(y\\)"),
    (dict(y=[1.0, 2.0], u=[1.0, 2.0], dt=0.0), "dt: expected a positive finite sample time"),
    (dict(y=[1.0, 2.0], u=[1.0, 2.0], dt=0.1, input_names=("a", "b")), "input_names: expected 1 names"),
    (dict(y=[1.0, 2.0], u=[1.0, 2.0], dt=0.1, ux=[1.0]), "ux: expected shape"),
    (dict(y=np.zeros((2, 2, 2)), u=[1.0, 2.0], dt=0.1), "y: expected a 1-D or 2-D array"),
])
def test_bad_input(kw, match):
    with pytest.raises(DataError, match=match):
        IdData(**kw)


def test_csv_and_parquet_column_mapping(tmp_path):
    df = _frame()
    df.to_csv(tmp_path / "rec.csv", index=False)
    df.to_parquet(tmp_path / "rec.parquet")
    for d in (load_csv(tmp_path / "rec.csv", input="QE", output="omega_g", time="t", excitation="prbs",
                       closed_loop=True),
              load_parquet(tmp_path / "rec.parquet", input=["QE"], output="omega_g", time="t",
                           excitation="prbs", closed_loop=True)):
        assert d.dt == pytest.approx(0.05) and d.t0 == pytest.approx(10.0)
        assert d.closed_loop and d.input_names == ("QE",) and d.output_names == ("omega_g",)
        assert_allclose(d.u[:, 0], df["QE"].to_numpy(), rtol=1e-15)
        assert_allclose(d.ux[:, 0], df["prbs"].to_numpy())
    d = load_csv(tmp_path / "rec.csv", input="QE", output="omega_g", dt=0.05)
    assert d.t0 == 0.0


def test_loader_errors(tmp_path):
    df = _frame()
    with pytest.raises(DataError, match="column 'speed': not found"):
        from_frame(df, "QE", "speed", dt=0.05)
    with pytest.raises(DataError, match="neither"):
        from_frame(df, "QE", "omega_g")
    bad = df.copy()
    bad.loc[5, "t"] = bad.loc[4, "t"]
    with pytest.raises(DataError, match="strictly increasing time, found t\\[5\\]"):
        from_frame(bad, "QE", "omega_g", time="t")
    bad = df.copy()
    bad.loc[100:, "t"] += 0.02
    with pytest.raises(DataError, match="uniform sampling"):
        from_frame(bad, "QE", "omega_g", time="t")
    with pytest.raises(DataError, match="given 0.1 s but the time column"):
        from_frame(df, "QE", "omega_g", time="t", dt=0.1)
    nan = df.copy()
    nan.loc[7, "omega_g"] = np.nan
    with pytest.raises(DataError, match="NaN/inf at sample 7"):
        from_frame(nan, "QE", "omega_g", dt=0.05)
    with pytest.raises(DataError, match="not found"):
        load_csv(tmp_path / "missing.csv", "QE", "omega_g", dt=0.05)
    (tmp_path / "junk.parquet").write_text("not parquet")
    with pytest.raises(DataError, match="could not be read as parquet"):
        load_parquet(tmp_path / "junk.parquet", "QE", "omega_g", dt=0.05)


def test_detrend_split_slice():
    rng = np.random.default_rng(3)
    n = 300
    t = np.arange(n)
    d = IdData(y=2.0 + 0.01 * t + rng.standard_normal(n), u=rng.standard_normal(n) + 5, dt=0.1)
    dl = d.detrend()
    assert_allclose(dl.y[:, 0], scipy.signal.detrend(d.y[:, 0]), atol=1e-12)
    assert abs(d.detrend("constant").u.mean()) < 1e-12
    est, val = d.split(0.7)
    assert est.n_samples == 210 and val.n_samples == 90
    assert val.t0 == pytest.approx(21.0)
    with pytest.raises(DataError, match="fraction"):
        d.split(1.0)
    with pytest.raises(DataError, match="contiguous slice"):
        d[::2]
    with pytest.raises(DataError, match="detrend|kind"):
        d.detrend("quadratic")


def test_resample():
    n, dt = 2000, 0.01
    t = dt * np.arange(n)
    x = np.sin(2 * np.pi * 1.0 * t)
    d = IdData(y=x, u=np.cos(2 * np.pi * 1.0 * t), dt=dt)
    r = d.resample(0.05)
    assert r.dt == pytest.approx(0.05) and r.n_samples == 400
    # 1 Hz tone, well below the new Nyquist (10 Hz): kept to 3e-3 away from the ends (measured 1.3e-3, the
    # pass-band attenuation of scipy's default Kaiser anti-alias filter)
    assert_allclose(r.y[40:-40, 0], np.sin(2 * np.pi * r.time[40:-40]), atol=3e-3)
    with pytest.raises(DataError, match="dt_new"):
        d.resample(-1.0)
