"""The OpenFAST commands of the CLI on real files: loads over pCrunch's DLC 1.1 runs (DELs against an independent
100-bin rainflow count of the same arrays), turbine import, bad input as one line."""

from __future__ import annotations

import json

import numpy as np
from openfast_io.FAST_output_reader import FASTOutputFile
from typer.testing import CliRunner

from windcontrol.cli import app
from windcontrol.models.turbine import load_turbine

runner = CliRunner()


def _ranges(x: np.ndarray) -> tuple[list[float], list[float]]:
    """ASTM E1049-85 three-point rainflow (full ranges, residue half ranges) — written here, independent of the
    ``rainflow`` package windcontrol uses."""
    x = x[np.concatenate([[True], np.diff(x) != 0])]
    d = np.diff(x)
    rev = x[np.concatenate([[True], d[1:] * d[:-1] < 0, [True]])]
    stack: list[float] = []
    full: list[float] = []
    half: list[float] = []
    for p in rev:
        stack.append(float(p))
        while len(stack) >= 3:
            X, Y = abs(stack[-1] - stack[-2]), abs(stack[-2] - stack[-3])
            if X < Y:
                break
            if len(stack) == 3:
                half.append(Y)
                stack.pop(0)
            else:
                full.append(Y)
                last = stack.pop()
                del stack[-2:]
                stack.append(last)
    half += [abs(b - a) for a, b in zip(stack[:-1], stack[1:], strict=True)]
    return full, half


def _binned_dels(x: np.ndarray, m: float, n_eq: float, bins: int = 100) -> tuple[float, float, float]:
    """(lower-edge, centre, upper-edge) DEL of a ``bins``-bin range histogram (pCrunch's way of counting)."""
    full, half = _ranges(x)
    r = np.asarray(full + half)
    w = np.concatenate([np.ones(len(full)), 0.5 * np.ones(len(half))])
    counts, edges = np.histogram(r, bins=bins, range=(0.0, r.max()), weights=w)

    def dl(levels):
        return float((np.sum(counts * levels**m) / n_eq) ** (1 / m))

    return dl(edges[:-1]), dl(0.5 * (edges[:-1] + edges[1:])), dl(edges[1:])


def test_loads_over_the_dlc11_runs_match_a_100_bin_count(pcrunch_data):
    folder = pcrunch_data / "DLC1p1"
    r = runner.invoke(app, ["loads", "--openfast-outputs", str(folder), "--channels", "TwrBsMyt,RootMyc1,RotTorq",
                            "--m", "4,10", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert len(out["runs"]) == 5
    for run in out["runs"]:
        f = FASTOutputFile(str(folder / run["file"]))
        names = f.info["attribute_names"]
        t = f.data[:, 0]
        for ch, key in (("TwrBsMyt", "tower_base_my"), ("RootMyc1", "blade_root_my"), ("RotTorq", "torque_shaft")):
            x = f.data[:, names.index(ch)] * 1e3  # kN m -> N m
            assert run["stats"][key]["max"] == np.max(x)
            for m in (4.0, 10.0):
                lo, mid, hi = _binned_dels(x, m, n_eq=t[-1] - t[0])
                ours = run["DEL"][f"{key}_m{m:g}"]
                # the exact count lies between the 100-bin counts at the bins' lower and upper edges; the binned
                # (pCrunch-style, bin centres) value is within that binning difference of it
                assert lo * (1 - 1e-12) <= ours <= hi * (1 + 1e-12), (run["file"], key, m)
                assert abs(ours - mid) <= hi - lo
    assert np.isfinite(out["aep_J"]) and out["aep_wind_range"][0] > 13.9  # the set spans 14-22 m/s only


def test_turbine_import_and_deck_json(test_cases, tmp_path):
    fst = test_cases / "NREL-5MW" / "NREL-5MW.fst"
    dest = tmp_path / "nrel_deck.toml"
    r = runner.invoke(app, ["turbine", "import", str(fst), "--out", str(dest)])
    assert r.exit_code == 0, r.output
    text = dest.read_text()
    assert 'J_gen_hss = "534.116 kg m^2"    # NRELOffshrBsline5MW_Onshore_ElastoDyn.dat: GenIner' in text
    assert load_turbine(dest).params.K_s == 867637000.0
    r = runner.invoke(app, ["turbine", str(fst), "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["provenance"]["drivetrain.K_s"].endswith("DTTorSpr") and s["gearbox_ratio"] == 97.0


def test_bad_openfast_input_is_one_line(pcrunch_data, tmp_path):
    from windcontrol.cli import main  # noqa: F401  (main prints one line; the runner shows the exception)

    r = runner.invoke(app, ["loads", "--openfast-outputs", str(tmp_path), "--json"])
    assert r.exit_code != 0 and "expected .out/.outb files" in str(r.exception)
    r = runner.invoke(app, ["loads", "--openfast-outputs", str(pcrunch_data / "DLC1p1"), "--channels", "NoSuch"])
    assert "--channels ['NoSuch']" in str(r.exception)
    r = runner.invoke(app, ["turbine", "import", str(tmp_path / "none.fst"), "--out", str(tmp_path / "x.toml")])
    assert "fst_path: expected an existing OpenFAST .fst file" in str(r.exception)


def test_tune_reports_the_aero_sensitivities_its_schedule_uses():
    from windcontrol.models.aero import torque_aero

    r = runner.invoke(app, ["tune", "--turbine", "iea15mw", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    t = load_turbine("iea15mw")
    ops = {o["wind"]: o for o in out["operating"]}
    reg3 = [s for s in out["aero_sensitivities"] if s["region"] == "3"]
    assert len(reg3) >= 10 and all(s["dQ_dpitch"] < 0 < s["dQ_dwind"] for s in reg3)

    def q(om, v, b):
        return float(torque_aero(t.cp_model, om, v, b, t.radius, t.rho))

    for s in reg3[::3]:
        o = ops[s["wind"]]
        om, v, b = o["omega_r"], o["wind"], o["pitch"]
        h = 1e-4  # central differences of the interpolated table (smooth inside a cell): 1e-3 relative
        fd = ((q(om, v, b + h) - q(om, v, b - h)) / (2 * h), (q(om, v + h, b) - q(om, v - h, b)) / (2 * h),
              (q(om + h, v, b) - q(om - h, v, b)) / (2 * h))
        np.testing.assert_allclose([s["dQ_dpitch"], s["dQ_dwind"], s["dQ_domega"]], fd, rtol=1e-3)
