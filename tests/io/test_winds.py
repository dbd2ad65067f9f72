"""TurbSim .bts written by openfast_io's own TurbSimFile writer (an independent implementation) read back by
windcontrol; the uniform InflowWind files shipped with ROSCO."""

from __future__ import annotations

import numpy as np
import pytest
from openfast_io.turbsim_file import TurbSimFile

from windcontrol.errors import DataError
from windcontrol.io.openfast import read_inflow_wind, read_turbsim, wind_from_openfast_file
from windcontrol.models.wind import WindSeries


@pytest.fixture()
def bts(tmp_path):
    rng = np.random.default_rng(21)  # seeded field
    nt, ny, nz = 201, 5, 7
    ts = TurbSimFile()
    ts["u"] = np.stack([11.0 + rng.normal(0, 1.5, (nt, ny, nz)), rng.normal(0, 1.0, (nt, ny, nz)),
                        rng.normal(0, 0.5, (nt, ny, nz))])
    ts["t"] = np.arange(nt) * 0.05
    ts["y"] = np.linspace(-60.0, 60.0, ny)
    ts["z"] = np.linspace(60.0, 120.0, nz)
    ts["zRef"], ts["uRef"] = 90.0, 11.0
    path = tmp_path / "field.bts"
    ts.write(str(path))
    return path, ts["u"].copy()


def test_bts_reads_back_the_written_values(bts):
    path, u = bts
    wf = read_turbsim(path)
    assert wf.u.shape == u.shape and wf.dt == pytest.approx(0.05)
    np.testing.assert_allclose(wf.z, np.linspace(60.0, 120.0, 7), rtol=1e-6)  # single-precision header
    # int16 storage: one quantisation step (range / 65535) per component, plus float32 rounding
    for k in range(3):
        lsb = (u[k].max() - u[k].min()) / 65535
        assert np.max(np.abs(wf.u[k] - u[k])) <= 1.01 * lsb
    ref = TurbSimFile(str(path))  # openfast_io's reader: the same numbers
    np.testing.assert_array_equal(wf.u, ref["u"])


def test_hub_and_rotor_effective_series(bts):
    path, _ = bts
    wf = read_turbsim(path)
    hub = wf.hub()
    assert isinstance(hub, WindSeries) and hub.n == 201
    np.testing.assert_allclose(hub.values, wf.u[0, :, 2, 3], rtol=1e-12)  # y = 0, z = 90 m are grid points
    # between grid points: bilinear; (15 m, 95 m) is the centre of the cell y in [0, 30], z in [90, 100]
    u = wf.u[0]
    expect = 0.25 * (u[:, 2, 3] + u[:, 3, 3] + u[:, 2, 4] + u[:, 3, 4])
    np.testing.assert_allclose(wf.at(15.0, 95.0), expect, rtol=1e-12)
    with pytest.raises(DataError, match=r"z: expected a point inside the grid \[60, 120\] m, found 130"):
        wf.at(0.0, 130.0)
    rot = wf.rotor_effective(31.0)
    pts = [(i, j) for i, y in enumerate(wf.y) for j, z in enumerate(wf.z) if y**2 + (z - 90.0) ** 2 <= 31.0**2]
    assert len(pts) == 9  # y = 0: z = 60 … 120 (7 points, |z - 90| <= 30); y = ±30 m: z = 90 m only (2)
    np.testing.assert_allclose(rot.values, np.mean([u[:, i, j] for i, j in pts], axis=0), rtol=1e-12)
    s = wind_from_openfast_file(f"file:{path}", 5.0, 31.0, 90.0)
    assert s.duration == pytest.approx(5.0) and s.meta["model"].startswith("turbsim:rotor_effective")


def test_truncated_bts_gives_one_line(bts, tmp_path):
    path, _ = bts
    cut = tmp_path / "cut.bts"
    cut.write_bytes(path.read_bytes()[:5000])
    with pytest.raises(DataError, match=r"cut\.bts: expected") as e:
        read_turbsim(cut)
    assert "\n" not in str(e.value)


def test_rosco_uniform_wind_files(test_cases):
    for f in sorted(test_cases.rglob("*.wnd")):
        raw = np.loadtxt(f, comments="!", ndmin=2)  # independent read of the same text
        w = read_inflow_wind(f)
        idx = np.rint((raw[:, 0] - raw[0, 0]) / w.dt).astype(int)
        ok = idx < w.n
        np.testing.assert_allclose(w.values[idx[ok]], raw[ok, 1], atol=1e-9)  # rows fall on the grid
        assert w.meta["ignored"] == ()  # (meta values are frozen to tuples)
    w = read_inflow_wind(test_cases / "Wind" / "NoShr_3-15_50s.wnd")
    assert w.dt == pytest.approx(0.1) and w.values[0] == 5.0 == w.values[499]
